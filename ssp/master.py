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
"""
from __future__ import annotations

import math
import shutil
import tempfile
from ctypes import byref
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Literal, Mapping, Sequence

import numpy as np
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy.fmi2 import calloc, fmi2Real, fmi2ValueReference, free

from .archive import safe_extract
from .description import SystemDescription
from .errors import SimulationError, SystemDescriptionError
from .start_values import (bound_values, check_override_components, check_override_inputs,
                           convert_value)
from .validation import FmuInterface, validate_system

__all__ = ["Mode", "RunOptions", "LogRecord", "SimulationResult", "Instance", "Simulation",
           "AlgebraicLoopError", "simulate", "convert_value", "time_grid", "dependency_order"]

Mode = Literal["gauss-seidel", "jacobi"]
MAX_STEPS = 10_000_000
"""Most communication steps one run may take (every row is kept in memory)."""
_STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")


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


@dataclass
class SimulationResult:
    """Recorded outputs and, if the run stopped early, why.

    Attributes
    ----------
    columns : list of str
        ``time`` then ``<component>.<variable>`` for every output.
    rows : ndarray, shape (n, len(columns))
        One row per communication point reached, from the start time.
    error : str or None
        Message of the failure that ended the run early, else None.
    log : list of LogRecord
        Every message the FMUs logged.
    """

    columns: list[str]
    rows: np.ndarray
    error: str | None = None
    log: list[LogRecord] = field(default_factory=list)

    def column(self, name: str) -> np.ndarray:
        """Return one column by name (``time`` or ``component.variable``)."""
        try:
            return self.rows[:, self.columns.index(name)]
        except ValueError:
            raise KeyError(f"no column '{name}' in the result") from None


class Instance:
    """One running FMU of the system: its slave, value references, log."""

    def __init__(self, name: str, fmu_path: Path, unpack_root: Path,
                 log: list[LogRecord], echo: Callable[[LogRecord], None] | None,
                 registry: dict[str, "Instance"]) -> None:
        self.name = name
        self.instantiated = False
        self.last_error: str | None = None
        self._log = log
        self._echo = echo
        folder = Path(tempfile.mkdtemp(prefix=f"{_ascii(name)}-", dir=unpack_root))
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
        # fmpy's C logger proxy keeps ONE static callback per process, the
        # one registered last; every instance's callback therefore routes
        # the message by instance name through the shared registry.
        registry[name] = self
        self._registry = registry
        self._callbacks = fmi2CallbackFunctions()  # kept alive with the slave
        self._callbacks.logger = fmi2CallbackLoggerTYPE(self._on_log)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        from fmpy.logging import addLoggerProxy  # formats the C varargs for us
        addLoggerProxy(byref(self._callbacks))
        self.feedthrough = self._has_feedthrough()

    def _has_feedthrough(self) -> bool:
        # Outputs without a dependencies attribute depend on every input.
        for unknown in self.description.outputs:
            if unknown.dependencies is None or unknown.dependencies:
                return True
        return False

    def _on_log(self, env, instance_name, status, category, message) -> None:
        name = (instance_name or b"").decode("utf-8", "replace")
        self._registry.get(name, self).record(status, category, message)

    def record(self, status: int, category: bytes | None, message: bytes | None) -> None:
        """Keep one FMU log message (and echo it)."""
        entry = LogRecord(self.name, _STATUS[status] if 0 <= status < 6 else str(status),
                          (category or b"").decode("utf-8", "replace"),
                          (message or b"").decode("utf-8", "replace"))
        self._log.append(entry)
        if status >= 2:
            self.last_error = entry.message
        if self._echo is not None:
            self._echo(entry)

    def variable(self, name: str, where: str):
        """Return the model variable ``name`` or raise naming ``where``."""
        try:
            return self.variables[name]
        except KeyError:
            raise SystemDescriptionError(f"{where}: '{name}' is not a variable of component "
                                         f"'{self.name}'") from None

    def instantiate(self, start_time: float) -> None:
        self.slave.instantiate(callbacks=self._callbacks, loggingOn=True)
        self.instantiated = True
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

    def bind(self, output_vrs: Sequence[int], input_vrs: Sequence[int]) -> None:
        """Prepare the per-step calls: the typed C functions, fixed arrays.

        The time loop then costs one C call per set, step and get, without
        fmpy's per-call wrapper or any allocation.
        """
        dll = self.slave.dll  # functions typed by fmpy when it loaded them
        self.c_get, self.c_set, self.c_step = dll.fmi2GetReal, dll.fmi2SetReal, dll.fmi2DoStep
        self.out_vr = (fmi2ValueReference * len(output_vrs))(*output_vrs)
        self.out = (fmi2Real * len(output_vrs))()
        self.in_vr = (fmi2ValueReference * len(input_vrs))(*input_vrs)
        self.inputs = (fmi2Real * len(input_vrs))()

    def free(self) -> None:
        if self.instantiated:
            try:
                self.slave.terminate()
            except FMICallException:
                pass  # already failed; freeing is what matters now
            # Free the instance but keep the shared library loaded: unloading
            # pythonfmu's library while the interpreter still holds objects
            # it created corrupts the heap at exit (seen after a Discard).
            self.slave.fmi2FreeInstance(self.slave.component)
            self.instantiated = False


def _one_line(error: BaseException) -> str:
    return " ".join(str(error).split()) or type(error).__name__


def _ascii(text: str) -> str:
    return "".join(c if c.isascii() and (c.isalnum() or c in "_-") else "_" for c in text)


@dataclass(frozen=True)
class _Link:
    """A connection resolved to instances and value references."""

    source: int          # index of the source instance
    source_slot: int     # position of the value in the source's output vector
    target: int
    target_vr: int


class AlgebraicLoopError(SystemDescriptionError):
    """Components whose outputs depend on their inputs feed each other in a cycle.

    Attributes
    ----------
    components : tuple of str
        The components left unordered (those in or behind the cycle).
    """

    def __init__(self, components: Sequence[str], file: Path | None = None) -> None:
        self.components = tuple(components)
        super().__init__(f"algebraic loop between components {', '.join(self.components)}",
                         file=file)

    def __reduce__(self):  # keyword-only arguments would break pickling
        return type(self), (self.components, self.file)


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
    steps = math.ceil((stop - start) / h - 1e-9)
    if steps > MAX_STEPS:
        raise SystemDescriptionError(f"{steps} steps from {start} to {stop} at step size "
                                     f"{h} (more than {MAX_STEPS}); use a larger step")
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


def dependency_order(names: Sequence[str], feedthrough: Sequence[bool],
                     links: Iterable[tuple[int, int]], file: Path | None = None) -> list[int]:
    """Order components so that each one with direct feedthrough follows its sources.

    Components whose outputs do not depend on their inputs (the plants) can
    step first whatever feeds them; a feedthrough component must wait for
    every component it reads from. Among the ready ones the first in system
    order goes first, so the order is deterministic.

    Parameters
    ----------
    names : sequence of str
        Component names, in system order.
    feedthrough : sequence of bool
        Per component: whether an output depends directly on an input.
    links : iterable of (int, int)
        ``(source, target)`` component indices of each connection.
    file : pathlib.Path, optional
        The SSD, named in the error.

    Returns
    -------
    list of int
        Component indices in stepping order.

    Raises
    ------
    AlgebraicLoopError
        When feedthrough components feed each other in a cycle.
    """
    n = len(names)
    needs: dict[int, set[int]] = {i: set() for i in range(n)}
    for source, target in links:
        if feedthrough[target] and source != target:
            needs[target].add(source)
    order: list[int] = []
    while len(order) < n:
        ready = [i for i in range(n) if i not in order and needs[i] <= set(order)]
        if not ready:
            raise AlgebraicLoopError([names[i] for i in range(n) if i not in order], file)
        order.append(ready[0])
    return order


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
        self._registry: dict[str, Instance] = {}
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
        """Refuse a system with any problem before starting an FMU."""
        interfaces = {name: FmuInterface.from_fmu(path) for name, path in self._fmus.items()
                      if name in {c.name for c in self.system.components}}
        problems = validate_system(self.system, interfaces)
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
                                           self.log, self._echo, self._registry))
        self._index = {inst.name: i for i, inst in enumerate(self.instances)}
        # Every output of every component is recorded, one get per step.
        self._outputs: list[list[str]] = []
        for inst in self.instances:
            names = [v.name for v in inst.description.modelVariables
                     if v.causality == "output" and v.type == "Real"]
            self._outputs.append(names)
        self._output_vrs = [[inst.variables[n].valueReference for n in names]
                            for inst, names in zip(self.instances, self._outputs)]
        self._links = self._resolve_links()
        self._order = self._dependency_order()

    def _resolve_links(self) -> list[_Link]:
        links = []
        for c in self.system.connections:
            if c.start_element is None or c.end_element is None:
                raise SystemDescriptionError(f"{self.system.file.name}: connections to the "
                                             "system's own connectors are not supported")
            where = f"{self.system.file.name}: connection {c.start_element}.{c.start_connector}"\
                    f" -> {c.end_element}.{c.end_connector}"
            source = self._index[c.start_element]
            target = self._index[c.end_element]
            src_var = self.instances[source].variable(c.start_connector, where)
            dst_var = self.instances[target].variable(c.end_connector, where)
            if src_var.causality != "output" or src_var.type != "Real":
                raise SystemDescriptionError(f"{where}: start must be a Real output")
            if dst_var.causality != "input" or dst_var.type != "Real":
                raise SystemDescriptionError(f"{where}: end must be a Real input")
            slot = self._outputs[source].index(c.start_connector)
            links.append(_Link(source, slot, target, dst_var.valueReference))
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
        """Resolve every input to the (instance, slot) it reads from."""
        self._sources: list[list[tuple[Instance, int]]] = []
        for i, inst in enumerate(self.instances):
            links = [l for l in self._links if l.target == i]
            inst.bind(self._output_vrs[i], [l.target_vr for l in links])
            self._sources.append([(self.instances[l.source], l.source_slot) for l in links])

    def _write(self, i: int, t: float, what: str) -> None:
        inst = self.instances[i]
        sources = self._sources[i]
        if not sources:
            return
        buffer = inst.inputs
        for j, (source, slot) in enumerate(sources):
            buffer[j] = source.out[slot]
        status = inst.c_set(inst.slave.component, inst.in_vr, len(sources), buffer)
        if status > 1:
            raise self._failure(inst, "fmi2SetReal", status, t, what)

    def _read(self, i: int, t: float, what: str) -> None:
        inst = self.instances[i]
        status = inst.c_get(inst.slave.component, inst.out_vr, len(inst.out), inst.out)
        if status > 1:
            raise self._failure(inst, "fmi2GetReal", status, t, what)

    def _step(self, i: int, t: float, h: float) -> None:
        inst = self.instances[i]
        status = inst.c_step(inst.slave.component, t, h, 1)
        if status > 1:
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
            if all(self._index[s.name] in done for s, _ in self._sources[i]):
                self._write(i, start, "initialization")
            self._read(i, start, "initialization")
            done.add(i)
        for i in self._order:  # close the loop: the plants get u(t0)
            self._write(i, start, "initialization")
        for inst in self.instances:
            self._call(inst, "exitInitializationMode", start,
                       inst.slave.exitInitializationMode)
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
        table = np.empty((0, 1))
        rows = 0
        error = None
        try:
            self._check()
            self._open()
            for i, inst in enumerate(self.instances):
                columns += [f"{inst.name}.{n}" for n in self._outputs[i]]
            self._bind()
            # Column slices of each instance's outputs in the result table,
            # and NumPy views of its output buffer to copy them from.
            slices, views, offset = [], [], 1
            for inst in self.instances:
                slices.append(slice(offset, offset + len(inst.out)))
                views.append(np.ctypeslib.as_array(inst.out) if len(inst.out) else None)
                offset += len(inst.out)
            table = np.empty((steps + 1, len(columns)))

            def record(k: int, t: float) -> None:
                table[k, 0] = t
                for sl, view in zip(slices, views):
                    if view is not None:
                        table[k, sl] = view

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
                self._advance(grid[k], grid[k + 1])
                record(k + 1, grid[k + 1])
                rows = k + 2
        except SimulationError as failure:
            if rows == 0:
                raise
            error = str(failure)
        finally:
            self.close()
        return SimulationResult(columns, table[:rows].copy(), error, self.log)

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
