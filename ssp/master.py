"""The co-simulation master: runs a parsed SSP system of FMI 2.0 FMUs.

The parsed :class:`~ssp.description.SystemDescription` stays immutable;
everything that changes during a run lives in :class:`Simulation` and its
:class:`Instance` objects.

Stepping
--------
Time runs on an integer grid ``t_k = t0 + k h`` (the last step is shortened
to end exactly at the stop time). Two orders are offered:

``gauss-seidel`` (default)
    Components step one after the other in dependency order: those whose
    outputs do not depend on their inputs (the plants) first, then the
    components with direct feedthrough (the controllers), which thus read
    the plant state at the end of the step. The loop is the sampled-data
    loop of a digital controller: ``u`` is held on ``[t_k, t_k+1)`` and
    equals the law at ``x(t_k)``.
``jacobi``
    Every component steps with the inputs of the start of the step, then
    all connections are copied at once; each connection thus adds one step
    of delay. This is the scheme of other SSP engines: ecos's plant outputs
    equal ours to rounding (its controller outputs, read after it refreshes
    the inputs, are one row ahead of ours, which record the command applied
    over the next step); fmpy's ``simulate_ssp`` runs the same loop but from
    zero inputs, without an initial exchange and without String parameters.

In both modes connected outputs are exchanged during initialization in
dependency order, so the row at ``t0`` is consistent. Each step costs one
``set`` and one ``get`` call per FMU and variable type.

Values and recording
--------------------
Connections carry every FMI 2.0 type (Real, Integer, Enumeration, Boolean,
String) between connectors of the same type (:mod:`ssp.validation` refuses
others, before any FMU starts). Every output of every component is
recorded: Real, Integer, Enumeration and Boolean outputs as columns of the
numeric table (integers exactly, Booleans as 0 or 1), String outputs beside
it (:attr:`SimulationResult.strings`). A Real output that is not finite
(NaN or infinite) stops the run at the communication point it appeared,
naming component, variable and time; the rows before it are kept.

A component may end the simulation (FMI 2.0: ``fmi2DoStep`` returns
fmi2Discard and ``fmi2GetBooleanStatus(fmi2Terminated)`` is true): the run
stops there and succeeds, with one last row at the component's
``fmi2LastSuccessfulTime`` (:attr:`SimulationResult.termination`), as fmpy
records it. A discarded step during which the component logged an error is
a failure all the same.
"""
from __future__ import annotations

import math
import shutil
import tempfile
from ctypes import byref, c_double, c_size_t, c_void_p, sizeof
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Literal, Mapping, Sequence, cast

import numpy as np
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2Boolean, fmi2Integer, fmi2LastSuccessfulTime, fmi2Real,
                       fmi2String, fmi2Terminated, fmi2ValueReference)

from . import fmi_logger
from .archive import safe_extract
from .description import SystemDescription
from .errors import SimulationError, SystemDescriptionError
from .ordering import AlgebraicLoopError, dependency_order, has_feedthrough
from .start_values import (bound_values, check_override_components, check_override_inputs,
                           convert_value)
from .validation import read_interfaces, validate_system

__all__ = ["Mode", "RunOptions", "LogRecord", "Termination", "SimulationResult", "Instance",
           "Simulation",
           "ReusableSimulation",
           "AlgebraicLoopError", "simulate", "convert_value", "time_grid", "dependency_order"]

Mode = Literal["gauss-seidel", "jacobi"]
MAX_STEPS = 10_000_000
"""Most communication steps one run may take (every row is kept in memory)."""
_STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")
_KIND = {"Real": "Real", "Integer": "Integer", "Enumeration": "Integer", "Boolean": "Boolean",
         "String": "String"}
"""FMI 2.0 variable type -> the C type it is exchanged as (fmi2Get<kind>, fmi2Set<kind>)."""
_C_TYPE = {"Real": fmi2Real, "Integer": fmi2Integer, "Boolean": fmi2Boolean, "String": fmi2String}


@dataclass(frozen=True)
class RunOptions:
    """How to run a system.

    Attributes
    ----------
    step_size : float
        Communication step ``h`` [s].
    stop_time : float or None
        Stop time; the SSD's DefaultExperiment when None.
    start_time : float or None
        Start time; the SSD's DefaultExperiment (or 0) when None.
    mode : {"gauss-seidel", "jacobi"}
        Stepping order.
    parameter_set : str or None
        Name of the parameter set to apply; all bindings when None.
    overrides : mapping
        ``(component, variable) -> value`` applied after the bindings.
    stop_requested : callable, optional
        Asked before each step; a non-empty string (why) ends the run
        there, as a failure would: the rows so far are kept and ``error``
        is that string (a caller's interrupt handling).
    """

    step_size: float = 0.01
    stop_time: float | None = None
    start_time: float | None = None
    mode: Mode = "gauss-seidel"
    parameter_set: str | None = None
    overrides: Mapping[tuple[str, str], Any] = field(default_factory=dict)
    stop_requested: Callable[[], str | None] | None = None


@dataclass(frozen=True)
class LogRecord:
    """One log message of an FMU."""

    component: str
    status: str
    category: str
    message: str


@dataclass(frozen=True)
class Termination:
    """A component ended the simulation (FMI 2.0: its step returned
    fmi2Discard and fmi2Terminated is true).

    Attributes
    ----------
    component : str
        The component that ended it.
    time : float
        Its ``fmi2LastSuccessfulTime``: the time of the run's last row.
    """

    component: str
    time: float


class _Ended(Exception):
    """Raised out of a step when a component ends the simulation."""

    def __init__(self, termination: Termination) -> None:
        super().__init__(termination)
        self.termination = termination


@dataclass
class SimulationResult:
    """Recorded outputs and, if the run stopped early, why.

    Attributes
    ----------
    columns : list of str
        ``time`` then ``<component>.<variable>`` for every Real, Integer,
        Enumeration and Boolean output, each component's in the order of
        its model description.
    rows : ndarray, shape (n, len(columns))
        One row per communication point reached, from the start time.
        Integers are exact (FMI 2.0's are 32 bits), Booleans 0.0 or 1.0.
    error : str or None
        Message of the failure that ended the run early, else None.
    log : list of LogRecord
        Every message the FMUs logged.
    types : dict of str to str
        Column name -> FMI 2.0 type of its variable, for every output
        (those of ``columns`` and of ``strings``); a name not listed is Real.
    strings : dict of str to list of str
        String outputs, ``<component>.<variable>`` -> one value per row
        (they are not numbers, so not columns of ``rows``).
    termination : Termination or None
        Set when a component ended the simulation before the stop time; the
        run then succeeded (``error`` is None) and its last row is at
        ``termination.time``.
    """

    columns: list[str]
    rows: np.ndarray
    error: str | None = None
    log: list[LogRecord] = field(default_factory=list)
    types: dict[str, str] = field(default_factory=dict)
    strings: dict[str, list[str]] = field(default_factory=dict)
    termination: Termination | None = None

    def column(self, name: str) -> np.ndarray:
        """Return one column by name (``time`` or ``component.variable``).

        A String output is returned as an array of ``str`` objects.
        """
        if name in self.strings:
            return np.array(self.strings[name], dtype=object)
        try:
            return self.rows[:, self.columns.index(name)]
        except ValueError:
            raise KeyError(f"no column '{name}' in the result") from None


class Instance:
    """One running FMU of the system: its slave, value references, log."""

    def __init__(self, name: str, fmu_path: Path, unpack_root: Path,
                 log: list[LogRecord], echo: Callable[[LogRecord], None] | None) -> None:
        self.name = name
        self.instantiated = False
        self.last_error: str | None = None
        self._log = log
        self._echo = echo
        self.errors = 0  # messages logged with fmi2Error or fmi2Fatal
        self.in_error = False  # a call returned fmi2Error: the FMU is in its error state
        self.initialized = False  # fmi2ExitInitializationMode succeeded
        self._probing = False
        self._probe_log: list[tuple[int, bytes | None, bytes | None]] = []
        folder = Path(tempfile.mkdtemp(prefix=f"{_ascii(name)[:40]}-", dir=unpack_root))
        safe_extract(fmu_path, folder)  # checks every entry before reading any
        try:
            self.description = read_model_description(str(folder), validate=False)
        except Exception as error:  # noqa: BLE001 - fmpy raises bare Exceptions
            raise SystemDescriptionError(f"{fmu_path.name}: component '{name}': cannot read "
                                         f"modelDescription.xml: {_one_line(error)}") from None
        if self.description.coSimulation is None:
            raise SystemDescriptionError(f"{fmu_path.name}: component '{name}' is not a "
                                         "co-simulation FMU")
        self.variables = {v.name: v for v in self.description.modelVariables}
        try:
            self.slave = FMU2Slave(guid=self.description.guid, unzipDirectory=str(folder),
                                   modelIdentifier=self.description.coSimulation.modelIdentifier,
                                   instanceName=name)
        except Exception as error:  # noqa: BLE001 - e.g. "Cannot find shared library"
            raise SystemDescriptionError(f"{fmu_path.name}: component '{name}': cannot load "
                                         f"the FMU: {_one_line(error)}") from None
        # The callbacks stay referenced by the slave until it is freed, as FMI
        # 2.0 requires; the one process-wide logger routes this instance's
        # messages to self.record (held weakly: no cycle keeps us alive).
        self._callbacks = fmi_logger.callbacks(self)
        self.feedthrough = has_feedthrough(self.description)
        self.readers: list[_Channel] = []
        self.writers: list[_Channel] = []

    def record(self, status: int, category: bytes | None, message: bytes | None) -> None:
        """Keep one FMU log message (and echo it)."""
        if self._probing:
            self._probe_log.append((status, category, message))
            return
        entry = LogRecord(self.name, _STATUS[status] if 0 <= status < 6 else str(status),
                          (category or b"").decode("utf-8", "replace"),
                          (message or b"").decode("utf-8", "replace"))
        self._log.append(entry)
        if status >= 2:
            self.last_error = entry.message
        if status >= 3:
            self.errors += 1
        if self._echo is not None:
            self._echo(entry)

    def ended_at(self, t: float) -> float | None:
        """After a step from ``t`` returned fmi2Discard: when the FMU ended the simulation.

        Asks ``fmi2GetBooleanStatus(fmi2Terminated)``, as FMI 2.0 provides
        for a discarded step, and then ``fmi2GetRealStatus
        (fmi2LastSuccessfulTime)`` (``t`` if the FMU cannot tell). Returns
        None when the FMU did not end it: the step failed. Many FMUs
        (pythonfmu's) answer neither inquiry and log an error saying so;
        that line is about our question, not the run, so it is kept only
        if the FMU did end the simulation.
        """
        dll, component = self.slave.dll, self.slave.component
        flag, last = fmi2Boolean(0), fmi2Real(math.nan)
        self._probing, self._probe_log = True, []
        try:
            if dll.fmi2GetBooleanStatus(component, fmi2Terminated, byref(flag)) != 0 \
                    or not flag.value:
                return None
            asked = dll.fmi2GetRealStatus(component, fmi2LastSuccessfulTime, byref(last))
        finally:
            self._probing = False
        for entry in self._probe_log:
            self.record(*entry)
        return last.value if asked == 0 and math.isfinite(last.value) else t

    def variable(self, name: str, where: str):
        """Return the model variable ``name`` or raise naming ``where``."""
        try:
            return self.variables[name]
        except KeyError:
            raise SystemDescriptionError(f"{where}: '{name}' is not a variable of component "
                                         f"'{self.name}'") from None

    def instantiate(self, start_time: float) -> None:
        fmi_logger.install()  # other code may have moved the process-wide pointer since
        self.in_error = self.initialized = False
        try:
            self.slave.instantiate(callbacks=self._callbacks, loggingOn=True)
        except Exception:  # noqa: BLE001 - fmpy's bare Exception when it returned NULL
            if self.slave.component is not None:
                raise
            # the FMU's own reason, on one line (pythonfmu logs a traceback's lines)
            detail = f": {' '.join(self.last_error.split())}" if self.last_error else ""
            raise SimulationError(f"component '{self.name}': fmi2Instantiate returned no "
                                  f"instance{detail}", component=self.name,
                                  time=start_time) from None
        self.instantiated = True
        # The per-step calls pass ready C values (the functions are untyped, see bind).
        # (fmpy types the handle as c_void_p; ctypes returns it as an int.)
        self.handle = c_void_p(cast(int, self.slave.component))
        self.slave.setupExperiment(startTime=start_time)

    def set_values(self, values: Mapping[str, Any]) -> None:
        """Set variables by name, one call per type."""
        groups: dict[str, tuple[list[int], list[Any]]] = {}
        for name, value in values.items():
            var = self.variables[name]
            vrs, vals = groups.setdefault(var.type, ([], []))
            vrs.append(var.valueReference)
            vals.append(value)
        for type_name, (vrs, vals) in groups.items():
            if type_name == "Real":
                self.slave.setReal(vrs, [float(v) for v in vals])
            elif type_name in ("Integer", "Enumeration"):
                self.slave.setInteger(vrs, [int(v) for v in vals])
            elif type_name == "Boolean":
                self.slave.setBoolean(vrs, [bool(v) for v in vals])
            else:
                self.slave.setString(vrs, [str(v) for v in vals])

    def bind(self, outputs: Mapping[str, Sequence[str]],
             inputs: Mapping[str, Sequence[str]]) -> dict[str, "_Channel"]:
        """Prepare the per-step calls: the typed C functions, fixed arrays.

        Parameters
        ----------
        outputs, inputs : mapping
            Kind (``Real``, ``Integer``, ``Boolean``, ``String``) -> the
            names of the outputs read each step, of the inputs written.

        Returns
        -------
        dict
            Kind -> the :class:`_Channel` of this instance; its readers
            and writers are those with outputs, with inputs. The time
            loop then costs one C call per set, step and get and kind,
            without fmpy's per-call wrapper or any allocation.
        """
        # dll[name] is a fresh function pointer without argtypes: called with
        # arguments that are already C values (c_void_p, arrays, c_size_t,
        # c_double), ctypes converts nothing, half the cost of fmpy's typed
        # functions per call.
        dll = self.slave.dll
        self.c_step = dll["fmi2DoStep"]
        self.step_from, self.step_size = c_double(), c_double()
        channels = {}
        for kind in _C_TYPE:
            out_names, in_names = list(outputs.get(kind, ())), list(inputs.get(kind, ()))
            if out_names or in_names:
                channels[kind] = _Channel(
                    kind, dll[f"fmi2Get{kind}"], dll[f"fmi2Set{kind}"],
                    out_names, [self.variables[n].valueReference for n in out_names],
                    [self.variables[n].valueReference for n in in_names])
        self.readers = [c for c in channels.values() if c.n_out]
        self.writers = [c for c in channels.values() if c.n_in]
        return channels

    def free(self) -> None:
        if self.instantiated:
            try:
                # FMI 2.0 allows fmi2Terminate only once initialized, and
                # after an fmi2Error only reset or free.
                if self.initialized and not self.in_error:
                    self.slave.terminate()
            except FMICallException:
                pass  # already failed; freeing is what matters now
            # The library stays loaded for a ReusableSimulation's next run;
            # pythonfmu's could not be unloaded anyway (its C++ unique
            # symbols make the loader mark it NODELETE).
            self.slave.fmi2FreeInstance(self.slave.component)
            self.instantiated = False


def _one_line(error: BaseException) -> str:
    return " ".join(str(error).split()) or type(error).__name__


def _ascii(text: str) -> str:
    return "".join(c if c.isascii() and (c.isalnum() or c in "_-") else "_" for c in text)


class _Channel:
    """The values of one C type that one instance exchanges each step.

    ``out`` holds the outputs read by ``get`` (``values`` is what the
    connections and the record read: ``out`` itself, or for Strings a
    copy of the text taken right after the call, as FMI 2.0 keeps the
    FMU's string buffers valid only until its next call); ``inputs`` is
    filled from ``sources`` (one ``(channel, slot)`` per connected input)
    and passed to ``set`` (``set_from``: see :meth:`connect`). ``view``
    and ``in_view`` are memoryviews of the numeric buffers: indexing them
    costs a fraction of indexing a ctypes array.
    """

    def __init__(self, kind: str, get: Callable, set_: Callable, out_names: Sequence[str],
                 out_vrs: Sequence[int], in_vrs: Sequence[int]) -> None:
        ctype = _C_TYPE[kind]
        self.kind = kind
        self.ctype = ctype
        self.get, self.set = get, set_
        self.get_name, self.set_name = f"fmi2Get{kind}", f"fmi2Set{kind}"
        self.out_names = list(out_names)
        self.n_out, self.n_in = len(out_vrs), len(in_vrs)
        self.count_out, self.count_in = c_size_t(self.n_out), c_size_t(self.n_in)
        self.out_vr = (fmi2ValueReference * self.n_out)(*out_vrs)
        self.out = (ctype * self.n_out)()
        self.in_vr = (fmi2ValueReference * self.n_in)(*in_vrs)
        self.inputs = (ctype * self.n_in)()
        self.sources: list[tuple[_Channel, int]] = []
        self.values: Any = [b""] * self.n_out if kind == "String" else self.out
        self.real = kind == "Real"
        self.text = kind == "String"
        # memoryviews of the numeric buffers (None for Strings, which are never viewed)
        self.view: Any = None if self.text else _memoryview(self.out)
        self.in_view: Any = None if self.text else _memoryview(self.inputs)
        self.set_from: Any = self.inputs
        self.copies: list[tuple[int, memoryview, int]] = []

    def connect(self) -> None:
        """Plan how ``inputs`` are filled, once ``sources`` is complete.

        Numeric inputs that are a run of one source's outputs, in order
        (a plant's state read by its controller), are passed to ``set``
        straight from the source's buffer, where its ``get`` wrote them:
        no copy. Others are copied value by value before each ``set``.
        """
        self.set_from, self.copies = self.inputs, []
        if self.text or not self.sources:
            return
        source, first = self.sources[0]
        if all(s is source and slot == first + j for j, (s, slot) in enumerate(self.sources)):
            self.set_from = (self.ctype * self.n_in).from_buffer(source.out,
                                                                 first * sizeof(self.ctype))
            return
        self.copies = [(j, s.view, slot) for j, (s, slot) in enumerate(self.sources)]


def _memoryview(array: Any) -> memoryview:
    """A flat memoryview of a ctypes array of numbers, in its own item format."""
    return memoryview(array).cast("B").cast(array._type_._type_)


@dataclass(frozen=True)
class _Link:
    """A connection resolved to instances, kinds and slots."""

    source: int          # index of the source instance
    kind: str            # the C type it is exchanged as
    source_slot: int     # position of the value among the source's outputs of that kind
    target: int
    target_name: str     # the input it sets


def time_grid(start: float, stop: float, step_size: float) -> np.ndarray:
    """Return the communication points ``t_k = t0 + k h``, ending at the stop time.

    Times are computed from the integer ``k``, never accumulated, so no
    rounding drift adds or loses a step; the last step is shortened to end
    exactly at ``stop`` when ``stop - start`` is not a multiple of ``h``
    (a remainder below 1e-9 h counts as none: the last step is then
    lengthened by it).

    Parameters
    ----------
    start, stop : float
        Start and stop time [s], ``stop > start``.
    step_size : float
        Communication step ``h`` [s], positive.

    Returns
    -------
    ndarray, shape (n + 1,)
        ``t_0 = start, ..., t_n = stop``; ``n`` steps, at most
        :data:`MAX_STEPS`.

    Raises
    ------
    SystemDescriptionError
        For a step size that is not positive, a stop time not after the
        start time, or more than :data:`MAX_STEPS` steps.
    """
    h = step_size
    if not (math.isfinite(h) and h > 0.0):
        raise SystemDescriptionError(f"step size must be positive, got {h}")
    if not (math.isfinite(stop) and stop > start):
        raise SystemDescriptionError(f"stop time {stop} must be after the start time {start}")
    count = (stop - start) / h - 1e-9  # a float: inf for the widest spans, never an error
    if not count <= MAX_STEPS:
        many = f"{count:.3g}" if math.isfinite(count) else "more than 1e308"
        raise SystemDescriptionError(f"{many} steps from {start:g} to {stop:g} at step size "
                                     f"{h:g} (at most {MAX_STEPS}); use a larger step")
    steps = math.ceil(count)
    # Doubles near t are ulp(t) apart: a step not far above that collapses
    # or distorts the grid (t0 = 1e16 and h = 0.01 give steps of 0 and 2 s).
    resolution = math.ulp(max(abs(start), abs(stop)))
    if resolution > 1e-6 * h:
        raise SystemDescriptionError(f"step size {h:g} is below the time resolution near "
                                     f"t = {max(abs(start), abs(stop)):g} (times there are "
                                     f"{resolution:g} s apart): the steps would not be {h:g} "
                                     "long")
    times = start + np.arange(steps + 1) * h
    # The last point is the stop time itself: t0 + n h may miss it by a
    # rounding error either way (or by less than 1e-9 h, taken as none).
    times[-1] = stop
    return times


class Simulation:
    """A run of one system: instances, connections, the time loop."""

    def __init__(self, system: SystemDescription, fmus: Mapping[str, Path],
                 options: RunOptions, echo: Callable[[LogRecord], None] | None = None) -> None:
        self.system = system
        self.options = options
        self.log: list[LogRecord] = []
        self._echo = echo
        self._fmus = dict(fmus)
        self._root: Path | None = None
        self.instances: list[Instance] = []
        self._fatal = False  # after fmi2Fatal no FMI function may be called

    # -- set-up ----------------------------------------------------------------
    def _time_grid(self) -> np.ndarray:
        experiment = self.system.default_experiment
        start = self.options.start_time
        if start is None:
            start = experiment.start_time if experiment is not None else 0.0
        stop = self.options.stop_time
        if stop is None:
            stop = experiment.stop_time if experiment is not None else None
        if stop is None:
            raise SystemDescriptionError(f"{self.system.file.name}: no stop time (give "
                                         "--stop-time or a DefaultExperiment stopTime)")
        return time_grid(start, stop, self.options.step_size)

    def _check(self) -> None:
        """Refuse a system with any problem before starting an FMU.

        The checks of ``pathfollow validate`` (``for_master``): every
        refusal of a system's files comes from here, in the same words.
        """
        interfaces = read_interfaces(self.system, self._fmus)
        problems = validate_system(self.system, interfaces, for_master=True)
        if problems:
            more = f" (and {len(problems) - 1} more problems)" if len(problems) > 1 else ""
            raise SystemDescriptionError(problems[0] + more)

    def _open(self) -> None:
        self._root = Path(tempfile.mkdtemp(prefix="pathfollow-run-"))
        if not str(self._root).isascii() or "#" in str(self._root):
            # pythonfmu cannot instantiate FMUs unpacked under such paths.
            raise SystemDescriptionError(f"temporary folder {self._root} has '#' or non-ASCII "
                                         "characters, which pythonfmu cannot load FMUs from; "
                                         "set TMPDIR to a plain path")
        for component in self.system.components:
            path = self._fmus.get(component.name)
            if path is None:
                raise SystemDescriptionError(f"{self.system.file.name}: component "
                                             f"'{component.name}': no FMU for source "
                                             f"'{component.source}'")
            self.instances.append(Instance(component.name, Path(path), self._root,
                                           self.log, self._echo))
        self._index = {inst.name: i for i, inst in enumerate(self.instances)}
        # Every output of every component is recorded, one get per kind and step;
        # per instance: kind -> output names, in model-description order.
        self._outputs: list[dict[str, list[str]]] = []
        for inst in self.instances:
            by_kind: dict[str, list[str]] = {}
            for v in inst.description.modelVariables:
                if v.causality == "output" and v.type in _KIND:
                    by_kind.setdefault(_KIND[v.type], []).append(v.name)
            self._outputs.append(by_kind)
        self._links = self._resolve_links()
        self._order = self._dependency_order()

    def _resolve_links(self) -> list[_Link]:
        """Connections as (instance, kind, slot) pairs.

        Directions, causalities and types were checked by :meth:`_check`
        (an output to an input of the same type); what is left here cannot
        fail for a validated system and is refused only as a safeguard.
        """
        links = []
        for c in self.system.connections:
            where = f"{self.system.file.name}: connection {c}"
            if c.start_element is None or c.end_element is None:
                raise SystemDescriptionError(f"{where}: connections to the system's own "
                                             "connectors are not supported")
            source = self._index[c.start_element]
            target = self._index[c.end_element]
            src_var = self.instances[source].variable(c.start_connector, where)
            dst_var = self.instances[target].variable(c.end_connector, where)
            if (src_var.causality, dst_var.causality) != ("output", "input") \
                    or src_var.type != dst_var.type or src_var.type not in _KIND:
                raise SystemDescriptionError(f"{where}: expected an output and an input of "
                                             f"one type, not {src_var.causality} "
                                             f"{src_var.type} -> {dst_var.causality} "
                                             f"{dst_var.type}")
            kind = _KIND[src_var.type]
            slot = self._outputs[source][kind].index(c.start_connector)
            links.append(_Link(source, kind, slot, target, c.end_connector))
        return links

    def _dependency_order(self) -> list[int]:
        """Order instances so feedthrough components follow their sources."""
        return dependency_order([inst.name for inst in self.instances],
                                [inst.feedthrough for inst in self.instances],
                                [(link.source, link.target) for link in self._links],
                                self.system.file)

    def _apply_parameters(self) -> None:
        for inst in self.instances:
            values = bound_values(self.system, inst.name, inst.variables,
                                  self.options.parameter_set, self.options.overrides)
            if values:
                inst.set_values(values)
        check_override_components(self.options.overrides, self._index)
        check_override_inputs(self.options.overrides, self.system)

    # -- running ---------------------------------------------------------------
    def _failure(self, inst: Instance, function: str, status: int, t: float,
                 what: str) -> SimulationError:
        if status >= 4:
            self._fatal = True
        if status >= 3:
            inst.in_error = True
        label = _STATUS[status] if 0 <= status < 6 else str(status)
        detail = f": {inst.last_error}" if inst.last_error else ""
        return SimulationError(f"component '{inst.name}': {function} returned {label} at "
                               f"t = {t:.6g} during {what}{detail}", component=inst.name,
                               time=t)

    def _call(self, inst: Instance, what: str, t: float, fn: Callable[[], Any]) -> Any:
        try:
            return fn()
        except FMICallException as error:
            raise self._failure(inst, error.function, error.status, t, what) from None

    def _bind(self) -> None:
        """Create every instance's channels; resolve each input to its source slot."""
        inputs: list[dict[str, list[str]]] = [{} for _ in self.instances]
        for link in self._links:
            inputs[link.target].setdefault(link.kind, []).append(link.target_name)
        channels = [inst.bind(self._outputs[i], inputs[i])
                    for i, inst in enumerate(self.instances)]
        for link in self._links:  # in the order of inputs[]: each channel's inputs in turn
            channels[link.target][link.kind].sources.append(
                (channels[link.source][link.kind], link.source_slot))
        for by_kind in channels:
            for channel in by_kind.values():
                channel.connect()
        # Per instance: the instances it reads from.
        self._feeds = [{link.source for link in self._links if link.target == i}
                       for i in range(len(self.instances))]

    def _write(self, i: int, t: float, what: str) -> None:
        inst = self.instances[i]
        for channel in inst.writers:
            if channel.text:
                buffer = channel.inputs
                for j, (source, slot) in enumerate(channel.sources):
                    buffer[j] = source.values[slot]
            else:
                view = channel.in_view
                for j, source_view, slot in channel.copies:
                    view[j] = source_view[slot]
            status = channel.set(inst.handle, channel.in_vr, channel.count_in, channel.set_from)
            if status > 1:
                raise self._failure(inst, channel.set_name, status, t, what)

    def _read(self, i: int, t: float, what: str) -> None:
        inst = self.instances[i]
        for channel in inst.readers:
            status = channel.get(inst.handle, channel.out_vr, channel.count_out, channel.out)
            if status > 1:
                raise self._failure(inst, channel.get_name, status, t, what)
            if channel.real:
                # A sum is finite exactly when every term is, or overflowed.
                if not math.isfinite(sum(channel.view)):
                    self._check_finite(inst, channel, t, what)
            elif channel.text:
                channel.values = [b or b"" for b in channel.out]

    def _check_finite(self, inst: Instance, channel: _Channel, t: float, what: str) -> None:
        for name, value in zip(channel.out_names, channel.out):
            if not math.isfinite(value):
                raise SimulationError(f"component '{inst.name}': output '{name}' is {value} "
                                      f"at t = {t:.6g} during {what}: outputs must be finite",
                                      component=inst.name, time=t, variable=name)

    def _step(self, i: int, t: float, h: float) -> None:
        inst = self.instances[i]
        errors = inst.errors
        step_from, step_size = inst.step_from, inst.step_size
        step_from.value, step_size.value = t, h
        status = inst.c_step(inst.handle, step_from, step_size, 1)
        if status > 1:
            # A discarded step that logged an error failed, whatever the FMU
            # then says: pythonfmu 0.7 reports fmi2Terminated after every
            # discarded step, and its slaves can only discard to fail.
            if status == 2 and inst.errors == errors and (end := inst.ended_at(t)) is not None:
                raise _Ended(Termination(inst.name, end))
            raise self._failure(inst, "fmi2DoStep", status, t, "doStep")

    def _advance(self, t: float, t_next: float) -> None:
        """One communication step of every component, in the run's mode."""
        order = self._order
        dt = t_next - t
        if self.options.mode == "jacobi":  # all inputs from the start of the step
            for i in order:
                self._write(i, t, "doStep")
            for i in order:
                self._step(i, t, dt)
                self._read(i, t_next, "doStep")
        else:                              # each component reads the newest outputs
            for i in order:
                self._write(i, t, "doStep")
                self._step(i, t, dt)
                self._read(i, t_next, "doStep")

    def _initialize(self, start: float) -> None:
        for inst in self.instances:
            self._call(inst, "instantiate", start, lambda: inst.instantiate(start))
        self._apply_parameters()
        for inst in self.instances:
            self._call(inst, "enterInitializationMode", start,
                       inst.slave.enterInitializationMode)
        # Exchange in dependency order; an input whose source has not been
        # read yet keeps its start value until the second pass.
        done: set[int] = set()
        for i in self._order:
            if self._feeds[i] <= done:
                self._write(i, start, "initialization")
            self._read(i, start, "initialization")
            done.add(i)
        for i in self._order:  # close the loop: the plants get u(t0)
            self._write(i, start, "initialization")
        for inst in self.instances:
            self._call(inst, "exitInitializationMode", start,
                       inst.slave.exitInitializationMode)
            inst.initialized = True
        for i in range(len(self.instances)):
            self._read(i, start, "initialization")

    def run(self) -> SimulationResult:
        """Run the system from the start to the stop time.

        Returns
        -------
        SimulationResult
            All rows reached; ``error`` set when a component failed (the
            rows computed before the failure are kept).

        Raises
        ------
        SystemDescriptionError
            When the system cannot be set up (before any row exists).
        """
        times = self._time_grid()
        steps = len(times) - 1
        columns = ["time"]
        types: dict[str, str] = {}
        text: dict[str, list[bytes]] = {}
        table = np.empty((0, 1))
        rows = 0
        error = None
        termination: Termination | None = None
        try:
            if not self.instances:  # a ReusableSimulation's second run has them
                self._check()
                self._open()
            for inst in self.instances:
                for v in inst.description.modelVariables:
                    if v.causality == "output" and v.type in _KIND:
                        name = f"{inst.name}.{v.name}"
                        types[name] = v.type
                        if v.type == "String":
                            text[name] = []
                        else:
                            columns.append(name)
            self._bind()
            # Per channel: its columns in the result table and how to copy
            # them there. Real outputs in consecutive columns (every FMU
            # whose outputs are all Real) are copied as one memoryview slice
            # of the row; others, and Integer and Boolean outputs (stored as
            # floats), through NumPy.
            position = {name: k for k, name in enumerate(columns)}
            width = len(columns)
            table = np.empty((steps + 1, width))
            flat = table.data.cast("B").cast("d")
            runs: list[tuple[int, int, memoryview]] = []
            numeric: list[tuple[Any, np.ndarray, bool]] = []
            strings: list[tuple[list[list[bytes]], _Channel]] = []
            for inst in self.instances:
                for channel in inst.readers:
                    names = [f"{inst.name}.{n}" for n in channel.out_names]
                    if channel.text:
                        strings.append(([text[n] for n in names], channel))
                        continue
                    cols = [position[n] for n in names]
                    where: Any = cols
                    if cols == list(range(cols[0], cols[0] + len(cols))):
                        if channel.real:
                            runs.append((cols[0], cols[0] + len(cols), channel.view))
                            continue
                        where = slice(cols[0], cols[0] + len(cols))
                    numeric.append((where, np.ctypeslib.as_array(channel.out),
                                    channel.kind == "Boolean"))

            def record(k: int, t: float) -> None:
                row = k * width
                flat[row] = t
                for first, end, view in runs:
                    flat[row + first:row + end] = view
                for where, array, boolean in numeric:
                    table[k, where] = array != 0 if boolean else array
                for lists, channel in strings:
                    for values, value in zip(lists, channel.values):
                        values.append(value)

            start = float(times[0])
            self._initialize(start)
            record(0, start)
            rows = 1
            grid = times.tolist()  # Python floats: the FMI calls take doubles
            stop_requested = self.options.stop_requested
            for k in range(steps):
                if stop_requested is not None and (reason := stop_requested()):
                    error = f"{reason} at t = {grid[k]:.6g}"
                    break
                try:
                    self._advance(grid[k], grid[k + 1])
                except _Ended as ended:
                    # As fmpy and the FMI Cross-Check results do: one last row,
                    # at the FMU's last successful time, of every component's
                    # outputs as they are now (those later in the order still
                    # at t_k).
                    termination = ended.termination
                    if termination.time > grid[k]:
                        for i in range(len(self.instances)):
                            self._read(i, termination.time, "termination")
                        record(k + 1, termination.time)
                        rows = k + 2
                    break
                record(k + 1, grid[k + 1])
                rows = k + 2
        except SimulationError as failure:
            if rows == 0:
                raise
            error = str(failure)
        finally:
            self._end_run()
        decoded = {name: [b.decode("utf-8", "replace") for b in values[:rows]]
                   for name, values in text.items()}
        # The whole table when every step was taken: no copy of it.
        kept = table if rows == len(table) else table[:rows].copy()
        return SimulationResult(columns, kept, error, self.log, types, decoded, termination)

    def _end_run(self) -> None:
        """What follows a run, however it ended: :meth:`close` for a one-off run."""
        self.close()

    def close(self) -> None:
        """Free every FMU and remove the unpack folder.

        After an fmi2Fatal the FMI standard allows no further call, to any
        instance (with pythonfmu they share one interpreter): the instances
        are then left to the process's end.
        """
        for inst in self.instances if not self._fatal else ():
            try:
                inst.free()
            except Exception:  # noqa: BLE001 - freeing must not mask the real error
                pass
        self.instances = []
        if self._root is not None:
            shutil.rmtree(self._root, ignore_errors=True)
            self._root = None


class ReusableSimulation(Simulation):
    """One system run many times, its FMUs unpacked and loaded once.

    The first :meth:`run` checks the system, unpacks every FMU, reads its
    model description and loads its shared library, as a
    :class:`Simulation` does; at the end of each run the instances are
    freed (``fmi2Terminate``, ``fmi2FreeInstance``) but the unpacked folders
    and the loaded libraries are kept, and the next run instantiates every
    FMU afresh (``fmi2Instantiate``). A run therefore starts from the FMUs'
    start values, the bindings and its own overrides, exactly as a new
    :class:`Simulation` would, without the unpacking and loading. After an
    ``fmi2Fatal`` (no further FMI call allowed) or a failure while setting
    the system up, the next run starts from the files again.

    Use it as a context manager, or call :meth:`close` when done.

    Parameters
    ----------
    system : SystemDescription
        The parsed SSD.
    fmus : mapping
        Component name -> FMU file.
    echo : callable, optional
        Called with every FMU log record as it arrives.
    """

    def __init__(self, system: SystemDescription, fmus: Mapping[str, Path],
                 echo: Callable[[LogRecord], None] | None = None) -> None:
        super().__init__(system, fmus, RunOptions(), echo)
        self._opened = False  # checked, unpacked and loaded, ready to instantiate

    def run(self, options: RunOptions | None = None) -> SimulationResult:
        """Run the system once with ``options`` (the last run's when None).

        Returns and raises as :meth:`Simulation.run`; the result's ``log``
        holds this run's messages only.
        """
        if options is not None:
            self.options = options
        if self._fatal:  # the instances may not be called again: start from the files
            self.close()
            self._fatal = False
        self.log = []
        for inst in self.instances:
            inst._log = self.log
            inst.last_error = None
        try:
            return super().run()
        except BaseException:
            if not self._opened:  # failed while checking or unpacking
                self.close()
            raise

    def _open(self) -> None:
        super()._open()
        self._opened = True

    def _end_run(self) -> None:
        if self._fatal or not self._opened:
            self.close()
            return
        for inst in self.instances:
            try:
                inst.free()
            except Exception:  # noqa: BLE001 - freeing must not mask the real error
                pass

    def close(self) -> None:
        super().close()
        self._opened = False

    def __enter__(self) -> "ReusableSimulation":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def simulate(system: SystemDescription, fmus: Mapping[str, Path],
             options: RunOptions = RunOptions(),
             echo: Callable[[LogRecord], None] | None = None) -> SimulationResult:
    """Run a system and return its recorded outputs.

    Parameters
    ----------
    system : SystemDescription
        The parsed SSD.
    fmus : mapping
        Component name -> FMU file.
    options : RunOptions
        Step size, stop time, mode, parameter set, overrides.
    echo : callable, optional
        Called with every FMU log record as it arrives.

    Returns
    -------
    SimulationResult
    """
    return Simulation(system, fmus, options, echo).run()
