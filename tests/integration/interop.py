"""Run our packed systems in the other SSP tools: simulate_ssp, ecos, libcosim.

All three run an ``.ssp`` unchanged, but each reads parameters its own way:

* ecos applies component-level ``ssd:ParameterBinding``s, and only those
  whose set it is told by name at ``init`` (ours are named ``scenario``);
* fmpy's ``simulate_ssp`` ignores the SSD's bindings unless handed a
  parameter set with system-qualified names (``plant.x0``), cannot set
  String parameters (it raises) and turns the Boolean ``"false"`` into
  True. :func:`fmpy_parameter_set` builds the set it can use;
* OSP libcosim (``libcosimpy`` 0.0.6, libcosim 0.11.2) applies inline and
  ``.ssv`` component-level sets of every type (Real, Integer, Boolean,
  String), but its C API cannot select a set by name: it applies the
  *first* set of each component, whatever its name (ours are the only
  ones, named ``scenario``). System-level bindings are not read.

All three step Jacobi-style. ecos and simulate_ssp accumulate time
(``t += h``); libcosim keeps time as an integer number of nanoseconds, so
its grid is ``k h`` exactly whenever ``h`` is a whole number of ns.
"""
from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np

__all__ = ["fmpy_parameter_set", "run_simulate_ssp", "run_ecos", "run_libcosim",
           "libcosim_values"]


def fmpy_parameter_set(ssp: str | os.PathLike, set_name: str = "scenario"):
    """Return the ParameterSet ``simulate_ssp`` needs, built from the SSD.

    Component-level parameters get qualified names (``plant.x0``); String
    parameters are dropped (``simulate_ssp`` cannot set them, so those
    variables keep their FMU defaults) and Boolean literals converted.

    Parameters
    ----------
    ssp : path-like
        The ``.ssp`` archive (or ``.ssd`` file).
    set_name : str
        Name of the parameter set to take.

    Returns
    -------
    fmpy.ssp.ssd.ParameterSet
    """
    from fmpy.ssp.ssd import Parameter, ParameterSet, read_ssd

    ssd = read_ssd(str(ssp))
    out = ParameterSet(name=set_name)

    def add(prefix: str, bindings) -> None:
        for binding in bindings:
            for values in binding.parameterValues:
                if values.name != set_name:
                    continue
                for p in values.parameters:
                    if p.type == "String":
                        continue
                    value = p.value
                    if p.type == "Boolean":
                        value = value.strip().lower() in ("true", "1")
                    out.parameters.append(Parameter(name=prefix + p.name, type=p.type,
                                                    value=value))

    add("", ssd.system.parameterBindings)  # already qualified
    for element in ssd.system.elements:
        add(element.name + ".", element.parameterBindings)
    return out


def run_simulate_ssp(ssp: str | os.PathLike, steps: int, step_size: float,
                     set_name: str = "scenario") -> np.ndarray:
    """Run an ``.ssp`` with fmpy's ``simulate_ssp`` for exactly ``steps`` steps.

    Returns its structured array: ``steps`` rows, the ``time`` column the
    START of each step, the values those at its end (there is no t0 row).
    """
    from fmpy.ssp.simulation import simulate_ssp

    # it accumulates time and loops while t < stop: stop half a step early
    return simulate_ssp(str(ssp), start_time=0.0, stop_time=(steps - 0.5) * step_size,
                        step_size=step_size, parameter_set=fmpy_parameter_set(ssp, set_name))


@contextlib.contextmanager
def _environment(name: str, value: str) -> Iterator[None]:
    """Set an environment variable (also seen by native code) for a while."""
    old = os.environ.get(name)
    os.environ[name] = value
    try:
        yield
    finally:
        if old is None:
            del os.environ[name]
        else:
            os.environ[name] = old


def run_ecos(ssp: str | os.PathLike, columns: Sequence[str], steps: int, step_size: float,
             tmp: str | os.PathLike, parameter_set: str | None = "scenario",
             record: bool = True) -> tuple[list[str], np.ndarray]:
    """Run an ``.ssp`` in ecos; return ``(columns, rows)`` like our results.

    Parameters
    ----------
    ssp : path-like
        The archive.
    columns : sequence of str
        ``component.variable`` names to record (``time`` is added first).
    steps : int
        Number of steps (``step()`` calls; ``step_until`` may stop one short).
    step_size : float
        Communication step.
    tmp : path-like
        Temporary folder for ecos (it leaves a copy of the SSP there).
    parameter_set : str or None
        Name of the parameter set ecos applies.
    record : bool
        Record every row (else only the last, after one ``step(steps)``).

    Returns
    -------
    columns : list of str
    rows : ndarray, shape (steps + 1, len(columns)) or (1, len(columns))
    """
    from ecospy import EcosSimulation

    names = [c for c in columns if c != "time"]
    ids = [c.replace(".", "::", 1) for c in names]
    rows = []
    with _environment("TMPDIR", str(tmp)):
        with EcosSimulation(step_size, ssp_path=str(ssp)) as sim:
            if not sim.init(parameter_set=parameter_set):
                raise RuntimeError(f"{Path(ssp).name}: ecos could not initialize")
            if record:
                rows.append([sim.get_time(), *(sim.get_real(i) for i in ids)])
                for _ in range(steps):
                    sim.step()
                    rows.append([sim.get_time(), *(sim.get_real(i) for i in ids)])
            else:
                sim.step(steps)
                rows.append([sim.get_time(), *(sim.get_real(i) for i in ids)])
            sim.terminate()
    return ["time", *names], np.array(rows, dtype=float)


def _libcosim_log_level(level: str) -> None:
    """Set libcosim's (process-wide) console log level.

    Its default prints FMI Library debug lines to stdout for every FMU.
    """
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel[level.upper()])


def _libcosim_real_samples(observer, slave: int, reference: int, count: int
                           ) -> tuple[list[int], list[int], list[float]]:
    """Return ``(steps, times_ns, values)`` of one Real variable from step 0.

    Calls ``cosim_observer_slave_get_real_samples`` directly: libcosimpy
    0.0.6's ``time_series_real_samples`` trims its result by the number of
    step numbers equal to 0, so it drops a sample whenever step 0 (the
    values after initialization) is among them.
    """
    from ctypes import POINTER, c_double, c_int, c_int64, c_size_t, c_uint32

    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy._internal import libcosimc, wrap_function

    get = wrap_function(lib=libcosimc(), funcname="cosim_observer_slave_get_real_samples",
                        argtypes=[POINTER(CosimObserver), c_int, c_uint32, c_int64, c_size_t,
                                  c_double * count, c_int64 * count, c_int64 * count],
                        restype=c_int64)
    values, steps, times = (c_double * count)(), (c_int64 * count)(), (c_int64 * count)()
    n = get(observer.ptr(), slave, reference, 0, count, values, steps, times)
    if n < 0:
        raise RuntimeError(f"libcosim: no samples of variable {reference} of slave {slave}")
    return list(steps[:n]), list(times[:n]), list(values[:n])


def run_libcosim(ssp: str | os.PathLike, columns: Sequence[str], steps: int, step_size: float,
                 tmp: str | os.PathLike | None = None, record: bool = True,
                 log_level: str = "warning") -> tuple[list[str], np.ndarray]:
    """Run an ``.ssp`` in OSP libcosim; return ``(columns, rows)`` like our results.

    The execution is libcosim's ``fixed_step_algorithm`` (the SSD names no
    algorithm), from the DefaultExperiment's start time, with the first
    parameter set of each component (see the module notes). It initializes
    on the first ``step`` call, so row 0 (the values after initialization)
    comes from a time-series observer, which samples every Real column
    there and after each step.

    Parameters
    ----------
    ssp : path-like
        The archive (libcosim unpacks it and the FMUs into ``$TMPDIR``).
    columns : sequence of str
        ``component.variable`` names of Real variables (``time`` is added
        first).
    steps : int
        Number of steps, at least 1.
    step_size : float
        Communication step [s], rounded to whole nanoseconds.
    tmp : path-like or None
        Temporary folder for libcosim (``$TMPDIR``), else the system's.
    record : bool
        Record every row (else only the last, read by a last-value
        observer after one ``step(steps)`` call).
    log_level : {"trace", "debug", "info", "warning", "error", "fatal"}
        libcosim's console log level (stdout; FMU log messages come through
        it too). Process-wide: it stays set after the call.

    Returns
    -------
    columns : list of str
    rows : ndarray, shape (steps + 1, len(columns)) or (1, len(columns))
        ``time`` is libcosim's: its integer nanoseconds over 1e9.
    """
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy._internal import get_last_error_message

    if steps < 1:
        raise ValueError(f"steps = {steps}: libcosim initializes on its first step; give >= 1")
    names = [c for c in columns if c != "time"]
    step_ns = round(step_size * 1e9)
    label = Path(ssp).name
    _libcosim_log_level(log_level)
    with _environment("TMPDIR", str(tmp)) if tmp is not None else contextlib.nullcontext():
        execution = CosimExecution.from_ssp_file(str(ssp), step_size=step_ns)
        slaves = {info.name.decode(): info.index for info in execution.slave_infos()}
        references: dict[str, tuple[int, int]] = {}
        for component, index in slaves.items():
            for v in execution.slave_variables(index):
                if v.type == CosimVariableType.REAL.value:
                    references[f"{component}.{v.name.decode()}"] = (index, v.reference)
        missing = [c for c in names if c not in references]
        if missing:
            raise KeyError(f"{label}: libcosim has no Real variable {', '.join(missing)}")
        if record:
            observer = CosimObserver.create_time_series()
            execution.add_observer(observer)
            for c in names:
                if not observer.start_time_series(*references[c], CosimVariableType.REAL):
                    raise RuntimeError(f"{label}: libcosim cannot observe {c}: "
                                       f"{get_last_error_message()}")
        else:
            observer = CosimObserver.create_last_value()
            execution.add_observer(observer)
        if not execution.step(steps):
            raise RuntimeError(f"{label}: libcosim failed at "
                               f"t = {execution.status().current_time * 1e-9}: "
                               f"{get_last_error_message()}")
        if record:
            table = []
            for c in names:
                got, times, values = _libcosim_real_samples(observer, *references[c], steps + 1)
                if got != list(range(steps + 1)):
                    raise RuntimeError(f"{label}: libcosim recorded {c} at steps "
                                       f"{got[:2]}..{got[-2:]}, not 0..{steps}")
                table.append(values)
            rows = np.column_stack([np.array(times) / 1e9, *table])
        else:
            time = execution.status().current_time / 1e9
            rows = np.array([[time, *(observer.last_real_values(references[c][0],
                                                                [references[c][1]])[0]
                                      for c in names)]])
        del observer, execution  # frees the FMU instances now, in $TMPDIR's scope
    return ["time", *names], rows


def libcosim_values(ssp: str | os.PathLike, variables: Sequence[str], step_size: float = 0.01,
                    tmp: str | os.PathLike | None = None, log_level: str = "warning"
                    ) -> dict[str, Any]:
    """Return variables of any type as libcosim reads them after one step.

    For parameters that is the value the FMU holds after libcosim applied
    the parameter set (``fmi2Get*`` after initialization).

    Parameters
    ----------
    ssp : path-like
        The archive.
    variables : sequence of str
        ``component.variable`` names (Real, Integer, Boolean or String).
    step_size : float
        Communication step [s] of the one step.
    tmp : path-like or None
        Temporary folder for libcosim (``$TMPDIR``).
    log_level : str
        libcosim's console log level, as in :func:`run_libcosim`.

    Returns
    -------
    dict
        Name -> float, int, bool or str.
    """
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver

    readers = {CosimVariableType.REAL.value: "last_real_values",
               CosimVariableType.INTEGER.value: "last_integer_values",
               CosimVariableType.BOOLEAN.value: "last_boolean_values",
               CosimVariableType.STRING.value: "last_string_values"}
    out: dict[str, Any] = {}
    _libcosim_log_level(log_level)
    with _environment("TMPDIR", str(tmp)) if tmp is not None else contextlib.nullcontext():
        execution = CosimExecution.from_ssp_file(str(ssp), step_size=round(step_size * 1e9))
        observer = CosimObserver.create_last_value()
        execution.add_observer(observer)
        found = {}
        for info in execution.slave_infos():
            for v in execution.slave_variables(info.index):
                found[f"{info.name.decode()}.{v.name.decode()}"] = (info.index, v.reference,
                                                                     v.type)
        missing = [v for v in variables if v not in found]
        if missing:
            raise KeyError(f"{Path(ssp).name}: libcosim has no variable {', '.join(missing)}")
        if not execution.step(1):
            from libcosimpy._internal import get_last_error_message
            raise RuntimeError(f"{Path(ssp).name}: libcosim failed: {get_last_error_message()}")
        for name in variables:
            index, reference, kind = found[name]
            value = getattr(observer, readers[kind])(index, [reference])[0]
            out[name] = value.decode() if isinstance(value, bytes) else value
        del observer, execution
    return out
