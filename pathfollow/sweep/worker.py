"""One run of a sweep, as a worker process executes it.

A worker receives the :class:`Job` once (the system packed as an ``.ssp``,
its bytes, and the settings every run shares), unpacks it and opens it once,
and keeps one :class:`~pathfollow.ssp.master.ReusableSimulation` for all the
runs it is given: the FMUs are unpacked and their libraries loaded by its
first run, and instantiated afresh for each run. A :class:`Task` is one run:
its index and its own overrides. :meth:`Job.__call__` never raises for what
happens to a run: a failure, an FMU's Discard, a timeout or anything raised
while setting the run up is the run's ``status`` and ``message`` in the row
it returns.

The row's metrics are :func:`pathfollow.metrics.compute_metrics` of the
recorded ``plant.px``, ``plant.py``, ``controller.v``, ``controller.omega``
against the controller's path (as ``pathfollow compare`` measures), plus the
largest ``|xi_i|`` of the controller's transversal outputs ``xi1..`` when it
has them (over the whole run, and after the settle time).

Start-up: the first run a process is given for a job first starts the
worker up (:func:`_start_up`): the system is opened (its archive unpacked,
its FMUs' libraries loaded) and run for one step with that run's values
(every FMU instantiated once: a Python FMU imports its sources, a law is set
up once), and that step is dropped. None of it counts against the run's
``timeout``, whose clock starts after it: on a loaded machine the start-up
of a process can take longer than a short run, and a run that finishes in
time would otherwise be recorded as a timeout. The start-up has a bound of
its own, :attr:`RunSettings.startup_timeout`. A local worker tells its
parent when its start-up begins and ends, and the parent ends it past the
bound, and the sweep with it (:meth:`pathfollow.sweep.engine.LocalBackend.gone`):
a worker that cannot start runs nothing. A dask worker's watchdog thread ends
it (and dask runs its tasks elsewhere), but not in a start-up that hangs
holding Python's global lock (loading a library), where no other thread of
the process runs.

Timeouts: the master asks before each step whether to stop, and a run past
its ``timeout`` stops there (status ``timeout``). A run stuck inside one FMU
call cannot be stopped so; a watchdog thread ends the worker process when a
run exceeds :func:`hard_deadline`, after telling the parent which run it was
(local workers), and the executor replaces the process.
"""
from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import os
import resource
import socket
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path as FilePath
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

if TYPE_CHECKING:
    from ..ssp.master import Mode

__all__ = ["RunSettings", "Task", "Job", "STATUSES", "FINISHED", "METRIC_COLUMNS",
           "STARTUP_TIMEOUT", "hard_deadline", "measure", "classify"]

STATUSES = ("ok", "failed", "discarded", "timeout", "crashed")
"""A finished run's status: it ran to the stop time; it stopped early on a
failure (an FMU error, a non-finite output, a bad value for this run); an FMU
refused a step (fmi2Discard: the laws refuse parameters they cannot use that
way, see docs/sweeps.md); it took longer than ``--timeout``; its worker process
died (a crash in an FMU's native code)."""
FINISHED = frozenset(STATUSES)
INTERRUPTED = "interrupted"
"""The status of a run stopped by the sweep's own interrupt: not finished, not recorded."""
STARTUP_TIMEOUT = 300.0
"""Default bound of a worker's start-up [s]: minutes beyond any system this package
builds (seconds for Python FMUs that derive their laws), so only a start-up that hangs
meets it."""

METRIC_COLUMNS = ("settle_time", "end_time", "path_error_rms", "path_error_max",
                  "time_below_0.01", "time_below_0.001", "settling_time",
                  "speed_error_rms", "speed_error_max", "omega_variation", "max_abs_v",
                  "max_abs_omega", "max_abs_xi", "max_abs_xi_settled")
"""Every metric of a row (None where it does not apply: no path, no speed
reference, no xi outputs, no rows)."""

_TIMEOUT = "timeout"
_STOP_POLL = 0.1  # s between two looks at the stop event (a lock each)


@dataclass(frozen=True)
class RunSettings:
    """What every run of a sweep shares.

    Attributes
    ----------
    step_size, stop_time : float
        Communication step and stop time [s].
    mode : {"gauss-seidel", "jacobi"}
    settle_time : float
        Start of the settled window of the metrics [s], the same for every
        run (also one that stops early).
    overrides : tuple
        ``((component, variable), text)`` of ``--set``, applied to every run
        before the run's own values.
    timeout : float or None
        Longest a run may take [s] (wall time, from the end of its worker's
        start-up); None: no limit.
    keep_series : bool
        Return each run's recorded outputs with its row.
    startup_timeout : float or None
        Longest a worker's start-up may take [s] (see the module docstring);
        None: no limit.
    """

    step_size: float
    stop_time: float
    mode: Mode
    settle_time: float
    overrides: tuple[tuple[tuple[str, str], str], ...] = ()
    timeout: float | None = None
    keep_series: bool = False
    startup_timeout: float | None = STARTUP_TIMEOUT


@dataclass(frozen=True)
class Task:
    """One run: its index in the plan, its overrides, its step size if varied."""

    index: int
    overrides: tuple[tuple[tuple[str, str], str], ...]
    step_size: float | None = None


def hard_deadline(timeout: float) -> float:
    """Seconds after its start at which a run stuck in one FMU call ends its worker."""
    return timeout + max(2.0, 0.5 * timeout)


@dataclass(eq=False)
class _Loaded:
    """A worker's opened system: kept for the life of the process."""

    stack: contextlib.ExitStack
    target: Any
    simulation: Any
    folder: FilePath
    paths: dict[tuple, Any] = field(default_factory=dict)  # (path, speed_ref) by overrides

    def close(self) -> None:
        import shutil
        try:
            self.simulation.close()
        finally:
            self.stack.close()
            shutil.rmtree(self.folder, ignore_errors=True)


_LOADED: dict[str, _Loaded] = {}
_LOCK = threading.Lock()  # one run at a time per process (dask runs tasks in threads)
_CONTEXT: dict[str, Any] = {"stop": None, "notes": None, "startups": None}
"""Set by the local executor's initializer: the stop event, the queue of notes, the queue
of start-up reports."""
_WATCH: dict[str, Any] = {"deadline": None, "index": None, "note": None, "thread": None}


@dataclass(frozen=True, eq=False)
class Job:
    """What a worker needs for every run: the system and the shared settings.

    Attributes
    ----------
    payload : bytes
        The system as an ``.ssp`` archive (SSD and FMUs).
    settings : RunSettings
    digest : str
        SHA-256 of the payload: a worker opens each payload once.
    """

    payload: bytes
    settings: RunSettings
    digest: str = ""

    @classmethod
    def of(cls, payload: bytes, settings: RunSettings) -> "Job":
        return cls(payload, settings, hashlib.sha256(payload).hexdigest())

    def __call__(self, task: Task) -> dict[str, Any]:
        """Run one task in this process; return its row (never raises for the run)."""
        with _LOCK:
            return _run(self, task)


def _open(job: Job) -> _Loaded:
    from ..scenarios import open_target
    from ..ssp.master import ReusableSimulation

    loaded = _LOADED.get(job.digest)
    if loaded is not None:
        return loaded
    folder = FilePath(tempfile.mkdtemp(prefix="pathfollow-sweep-job-"))
    archive = folder / "system.ssp"
    archive.write_bytes(job.payload)
    stack = contextlib.ExitStack()
    try:
        target = stack.enter_context(open_target(str(archive)))
        simulation = ReusableSimulation(target.system, target.fmus)
    except BaseException:
        stack.close()
        raise
    loaded = _Loaded(stack, target, simulation, folder)
    _LOADED[job.digest] = loaded
    return loaded


def close_all() -> None:
    """Free every opened system of this process (its FMUs, its folders)."""
    while _LOADED:
        _, loaded = _LOADED.popitem()
        with contextlib.suppress(Exception):
            loaded.close()


def _stopper(timeout: float | None, started: float) -> Callable[[], str | None]:
    stop = _CONTEXT["stop"]
    deadline = None if timeout is None else started + timeout
    state = {"next": 0.0}

    def ask() -> str | None:
        now = time.monotonic()
        if deadline is not None and now > deadline:
            return f"{_TIMEOUT}: the run took longer than {timeout:g} s"
        if stop is not None and now >= state["next"]:
            state["next"] = now + _STOP_POLL
            if stop.is_set():
                return INTERRUPTED
        return None

    return ask


def _watchdog() -> None:
    while True:
        time.sleep(0.05)
        deadline = _WATCH["deadline"]
        if deadline is not None and time.monotonic() > deadline:
            notes = _CONTEXT["notes"]
            if notes is not None:
                with contextlib.suppress(Exception):
                    notes.put((_WATCH["index"], *_WATCH["note"]))
                    notes.close()
                    notes.join_thread()
            os._exit(75)


def _arm(index: int, timeout: float | None, started: float) -> None:
    """Have the watchdog end the process if run ``index`` passes :func:`hard_deadline`."""
    if timeout is not None:
        _arm_at(index, started + hard_deadline(timeout), (
            "timeout", f"{_TIMEOUT}: the run took longer than its timeout and did not return "
            "from an FMU call; its worker process was ended"))


def _arm_at(index: int, deadline: float, note: tuple[str, str]) -> None:
    """End the process at ``deadline`` (monotonic), telling the parent ``(status, message)``."""
    if _WATCH["thread"] is None:
        thread = threading.Thread(target=_watchdog, name="pathfollow-sweep-watchdog",
                                  daemon=True)
        thread.start()
        _WATCH["thread"] = thread
    _WATCH["index"], _WATCH["note"] = index, note
    _WATCH["deadline"] = deadline


def _disarm() -> None:
    _WATCH["deadline"] = None


def classify(error: str | None) -> str:
    """The status of a run from its :attr:`SimulationResult.error`."""
    if error is None:
        return "ok"
    if error.startswith(_TIMEOUT):
        return "timeout"
    if error.startswith(INTERRUPTED):
        return INTERRUPTED
    if " returned discard " in error:
        return "discarded"
    return "failed"


def _cached(cache: dict, key: tuple, build: Callable[[], Any]) -> Any:
    if key not in cache:
        try:
            cache[key] = build()
        except Exception:  # noqa: BLE001 - a path the run cannot use: no path metrics
            cache[key] = (None, None)
    return cache[key]


def _path_and_speed(target, overrides) -> tuple[Any, Any]:
    """The controller's path and ``speed_ref(t, eta1)``, as the metrics need them.

    :func:`~pathfollow.scenarios.controller_path` and
    :func:`~pathfollow.scenarios.controller_speed_ref` read the controller's
    parameters; a native FMU (``pathfollow export``) has its path and speed
    reference as constants (fixed at export), read here from their start values.
    """
    from fmpy import read_model_description

    from ..controllers.path_setup import path_only
    from ..fmus import registry
    from ..scenarios import (component_parameters, controller_path, controller_speed_ref,
                             speed_reference)
    from ..ssp.start_values import convert_value

    path = controller_path(target, overrides)
    speed_ref = controller_speed_ref(target, overrides)
    if path is not None or "controller" not in target.fmus:
        return path, speed_ref
    md = read_model_description(str(target.fmus["controller"]), validate=False)
    if md.modelName not in registry.model_names():
        return None, speed_ref
    params = {v.name: convert_value(v.start, v.type, f"controller.{v.name}")
              for v in md.modelVariables if v.variability == "constant" and v.start is not None}
    params.update(component_parameters(target, "controller", overrides))
    if "path_x" in params:
        path = path_only(params, md.modelName)
    if speed_ref is None and "speed_ref" in params:
        speed_ref = speed_reference(params["speed_ref"])
    return path, speed_ref


def _start_up(job: Job, index: int, options: Any) -> None:
    """Open ``job`` in this process and run one step of run ``index`` (``options``), dropped.

    What only the first run in a process would do (see the module docstring),
    within :attr:`RunSettings.startup_timeout`: a local worker reports its
    start-up to the parent, which ends it past the bound; a dask worker's
    watchdog does. Raises what opening the system raises; a failing step is
    left to the run itself, which meets the same failure and records it.
    """
    bound = job.settings.startup_timeout
    reports = _CONTEXT["startups"]
    if bound is not None and reports is not None:
        reports.put((os.getpid(), index, bound))  # the parent ends this process past it
    elif bound is not None:
        _arm_at(index, time.monotonic() + bound, (
            "failed", f"a worker's start-up took longer than {bound:g} s; it was ended"))
    try:
        loaded = _open(job)
        steps = iter((None,))  # asked before each step: one step, then stop
        with contextlib.suppress(Exception):
            loaded.simulation.run(dataclasses.replace(
                options, stop_requested=lambda: next(steps, "start-up done")))
    finally:
        _disarm()
        if bound is not None and reports is not None:
            reports.put((os.getpid(), index, None))


def _run(job: Job, task: Task) -> dict[str, Any]:
    from ..controllers.errors import one_line
    from ..ssp.master import RunOptions

    settings = job.settings
    row: dict[str, Any] = {"run": task.index}
    overrides = dict(settings.overrides)
    overrides.update(dict(task.overrides))
    step = settings.step_size if task.step_size is None else task.step_size
    options = RunOptions(step_size=step, stop_time=settings.stop_time,
                         mode=settings.mode, overrides=overrides)
    result = None
    started = time.monotonic()
    try:
        if job.digest not in _LOADED:
            _start_up(job, task.index, options)
        started = time.monotonic()  # the run's clock: its worker has started up
        _arm(task.index, settings.timeout, started)
        loaded = _open(job)
        result = loaded.simulation.run(dataclasses.replace(
            options, stop_requested=_stopper(settings.timeout, started)))
        status, message = classify(result.error), result.error or ""
    except Exception as error:  # noqa: BLE001 - recorded in the row, never fatal
        status, message = "failed", one_line(str(error)) or type(error).__name__
    finally:
        _disarm()
    simulated = time.monotonic()
    row["status"], row["message"] = status, one_line(message)
    metrics: dict[str, float | None] = dict.fromkeys(METRIC_COLUMNS)
    if result is not None and len(result.rows):
        controller = {var: text for (comp, var), text in overrides.items()
                      if comp == "controller"}
        path_key = tuple(sorted((k, str(v)) for k, v in controller.items()
                                if k.startswith("path_")))
        path, speed_ref = _cached(loaded.paths, path_key + (str(controller.get("speed_ref")),),
                                  lambda: _path_and_speed(loaded.target, overrides))
        try:
            metrics.update(measure(result, path, speed_ref, settings.settle_time))
        except Exception as error:  # noqa: BLE001 - a row without metrics, and why
            row["message"] = "; ".join(m for m in (row["message"],
                                                   f"metrics: {one_line(str(error))}") if m)
    row.update(metrics)
    row["ended_early"] = status != "ok"
    row["warnings"] = 0 if result is None else sum(1 for r in result.log
                                                   if r.status == "warning")
    done = time.monotonic()
    row["elapsed_s"] = done - started
    row["sim_s"] = simulated - started
    row["metrics_s"] = done - simulated
    row["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    row["worker_maxrss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    if settings.keep_series and result is not None:
        row["series"] = {"columns": list(result.columns), "rows": result.rows,
                         "types": dict(result.types), "strings": dict(result.strings),
                         "error": result.error}
    return row


def _peak_or_none(values: np.ndarray) -> float | None:
    return float(np.max(np.abs(values))) if values.size else None


def measure(result, path, speed_ref, settle_time: float) -> dict[str, Any]:
    """The metrics of one recorded run (:data:`METRIC_COLUMNS`).

    Parameters
    ----------
    result : SimulationResult
        The run (all rows reached).
    path : controllers.paths.Path or None
        The controller's path; None: no path-error metrics.
    speed_ref : callable or None
        ``speed_ref(t, eta1)``; None: no speed error.
    settle_time : float
        Start of the settled window [s].

    Returns
    -------
    dict
        Column -> value; None where a figure does not apply.
    """
    from ..metrics import compute_metrics, peak, settled, total_variation_rate

    out: dict[str, Any] = dict.fromkeys(METRIC_COLUMNS)
    columns = set(result.columns)
    time_ = result.column("time")
    window = settled(time_, settle_time)
    out["settle_time"] = float(settle_time)
    out["end_time"] = float(time_[-1])
    xi = [c for c in result.columns if c.startswith("controller.xi")
          and c[len("controller.xi"):].isdigit()]
    if xi:
        values = np.abs(np.column_stack([result.column(c) for c in xi]))
        out["max_abs_xi"] = float(np.max(values))
        out["max_abs_xi_settled"] = _peak_or_none(values[window])
    commands = {"controller.v", "controller.omega"} <= columns
    if path is not None and {"plant.px", "plant.py"} <= columns and commands:
        m = compute_metrics(time_, result.column("plant.px"), result.column("plant.py"),
                            result.column("controller.v"), result.column("controller.omega"),
                            path, speed_ref=speed_ref, settle_time=settle_time)
        out.update(path_error_rms=m.path_error_rms, path_error_max=m.path_error_max,
                   speed_error_rms=m.speed_error_rms, speed_error_max=m.speed_error_max,
                   omega_variation=m.omega_variation, max_abs_v=m.max_abs_v,
                   max_abs_omega=m.max_abs_omega)
        out["time_below_0.01"] = m.time_below(1e-2)
        out["time_below_0.001"] = m.time_below(1e-3)
        out["settling_time"] = m.time_below(1e-3)
    elif commands:
        omega = result.column("controller.omega")
        out["omega_variation"] = total_variation_rate(time_[window], omega[window])
        out["max_abs_v"] = peak(result.column("controller.v"))
        out["max_abs_omega"] = peak(omega)
    return {k: (None if v is None else float(v)) for k, v in out.items()}


# -- the executors' entry points ---------------------------------------------------

_JOB: dict[str, Job] = {}
_CLOSE_AT_EXIT = False  # close_all is registered to run when this dask worker ends


def init_local(job: Job, stop, notes, root: str, lifeline=None, startups=None) -> None:
    """Initializer of a local worker process: the job, the stop event, the notes queue.

    ``startups`` (a ``SimpleQueue``) takes ``(pid, run, bound)`` when the
    worker's start-up begins and ``(pid, run, None)`` when it ends.

    SIGINT is ignored (the parent decides: it sets the stop event); every
    temporary file goes under a folder of ``root`` that the worker removes
    when it ends (and the parent removes ``root``, whatever happened). The
    worker dies with the sweep's process (:mod:`.lifetime`): with its
    parent, the fork server, and when ``lifeline`` (the read end of a pipe
    only the sweep's process writes to) reads end-of-file.
    """
    import signal
    from multiprocessing import util

    from .lifetime import die_with_parent, watch_parent

    die_with_parent()
    if lifeline is not None:
        watch_parent(lifeline)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    tempfile.tempdir = tempfile.mkdtemp(prefix="worker-", dir=root)
    _JOB["job"] = job
    _CONTEXT["stop"], _CONTEXT["notes"], _CONTEXT["startups"] = stop, notes, startups
    util.Finalize(None, _end_local, exitpriority=10)


def _end_local() -> None:
    import shutil
    close_all()
    if tempfile.tempdir:
        shutil.rmtree(tempfile.tempdir, ignore_errors=True)


def local_call(task: Task) -> dict[str, Any]:
    """The function a local worker runs: the initializer's job on one task."""
    return _JOB["job"](task)


def dask_call(job: Job, task: Task) -> dict[str, Any]:
    """The function a dask worker runs: ``job(task)`` (the job opened once per process)."""
    global _CLOSE_AT_EXIT
    if not _CLOSE_AT_EXIT:
        import atexit
        atexit.register(close_all)
        _CLOSE_AT_EXIT = True
    return job(task)

