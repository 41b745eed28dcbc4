"""``run_sweep``: check a sweep, run what is left of it, write its table and plots."""
from __future__ import annotations

import contextlib
import hashlib
import importlib
import math
import tempfile
import time
from dataclasses import dataclass, field, replace
from pathlib import Path as FilePath
from typing import TYPE_CHECKING, Any, Callable, Mapping, get_args

from .. import interrupts
from ..controllers.errors import ExpressionError, ParameterError, PathError, one_line
from ..plants import PlantParameterError
from ..ssp.errors import ArchiveError, SystemDescriptionError
from .engine import (CONNECT_TIMEOUT, DaskBackend, LocalBackend, Outcome, default_workers,
                     execute)
from .lifetime import check_temporary_directory
from ..plots import write_plots
from ..ssp.output_files import open_output
from .output import (FORMAT, PLOTS, locked_folder, prepare_folder, read_rows, series_path,
                     write_row, write_table)
from .specs import MASTER, Dimension, Plan, SpecError, format_value, make_plan
from .worker import METRIC_COLUMNS, Job, RunSettings, Task

if TYPE_CHECKING:
    from ..ssp.master import Mode

__all__ = ["SweepSettings", "SweepReport", "run_sweep", "prepare", "require_packages",
           "INSTALL_EXTRA"]

_BAD_INPUT = (SystemDescriptionError, ArchiveError, ExpressionError, PathError, ParameterError,
              PlantParameterError)

INSTALL_EXTRA = 'pip install "pathfollow-fmu[sweep]"'
"""How to install what a sweep needs beyond the other commands."""


def require_packages(scheduler: str | None = None) -> None:
    """Import the packages of the ``sweep`` extra this sweep uses, or refuse in one line.

    The sweep's modules import them only where used, so that no other
    command needs them; :func:`run_sweep` checks them first, before it
    opens the target or writes anything.

    Parameters
    ----------
    scheduler : str, optional
        A cluster's address: the sweep then needs dask.distributed, not psutil.

    Raises
    ------
    SpecError
        Naming the missing package and :data:`INSTALL_EXTRA`.
    """
    needed = {"pyarrow.parquet": "pyarrow", "tqdm": "tqdm"}
    needed.update({"psutil": "psutil"} if scheduler is None
                  else {"distributed": "dask[distributed]"})
    for module, package in needed.items():
        try:
            importlib.import_module(module)
        except ImportError as error:
            raise SpecError(f"sweep needs the package {package} ({one_line(str(error))}); "
                            f"install the sweep extra: {INSTALL_EXTRA}") from None


@dataclass(frozen=True)
class SweepSettings:
    """What a sweep varies and how each run is run.

    Attributes
    ----------
    dimensions : tuple of Dimension
        The ``--vary`` items (:func:`pathfollow.sweep.parse_vary`).
    samples : int or None
        ``--samples``: that many sampled points; None: the full grid.
    sampling : str
        ``lhs`` or ``random``.
    seed : int
        Seed of the sample (recorded for a grid too).
    overrides : mapping
        ``(component, variable) -> text``: ``--set``, for every run.
    stop_time : float or None
        None: the system's DefaultExperiment.
    step_size : float
        Communication step [s] (unless ``master.step_size`` is varied).
    mode : {"gauss-seidel", "jacobi"}
        The stepping order.
    settle_time : float or None
        Start of the metrics' settled window [s]; None: the middle of the run.
    keep_series : bool
        Keep each run's CSV in ``runs/``.
    timeout : float or None
        Longest wall time of one run [s].
    metric : str
        What the map is coloured by (a column of
        :data:`~pathfollow.sweep.worker.METRIC_COLUMNS`).
    build_dir : path or None
        Where our FMUs are built on demand (None: the default).
    native : bool
        Export the target's native FMUs (``pathfollow export``, with the
        ``--set`` values) once and sweep them: each run then steps C code.
        A parameter fixed at export cannot be varied and is refused.
    """

    dimensions: tuple[Dimension, ...]
    samples: int | None = None
    sampling: str = "lhs"
    seed: int = 0
    overrides: Mapping[tuple[str, str], str] = field(default_factory=dict)
    stop_time: float | None = None
    step_size: float = 0.01
    mode: Mode = "gauss-seidel"
    settle_time: float | None = None
    keep_series: bool = False
    timeout: float | None = None
    metric: str = "settling_time"
    build_dir: FilePath | None = None
    native: bool = False


NATIVE = "native.ssp"
"""The sweep folder's copy of the system a native sweep runs (:attr:`SweepSettings.native`)."""


@dataclass
class SweepReport:
    """A sweep after :func:`run_sweep`.

    Attributes
    ----------
    folder : pathlib.Path
    plan : Plan
    rows : dict of int to dict
        Every finished run's row, by run index (earlier sweeps' included).
    resumed : int
        Rows that were there before (not run again).
    outcome : Outcome or None
        What this call ran (None if nothing was left to run).
    files : list of pathlib.Path
        The table and the plots written.
    workers : int
        Worker processes (local) or threads (cluster) used.
    signum : int or None
        The SIGINT or SIGTERM that stopped the sweep (the rows finished
        before it are kept and in the table), else None.
    lost : str or None
        Why runs are missing though no signal stopped the sweep (a cluster
        that lost its workers or its scheduler), else None. The rows
        finished are kept; the same sweep again runs the others.
    """

    folder: FilePath
    plan: Plan
    rows: dict[int, dict[str, Any]]
    resumed: int
    outcome: Outcome | None = None
    files: list[FilePath] = field(default_factory=list)
    workers: int = 0
    signum: int | None = None
    lost: str | None = None

    @property
    def complete(self) -> bool:
        return len(self.rows) == len(self.plan)

    @property
    def missing(self) -> int:
        """Runs of the plan without a row."""
        return len(self.plan) - len(self.rows)

    def counts(self) -> dict[str, int]:
        """Status -> number of rows."""
        counts: dict[str, int] = {}
        for row in self.rows.values():
            counts[row["status"]] = counts.get(row["status"], 0) + 1
        return counts


@dataclass(frozen=True)
class _Prepared:
    plan: Plan
    job: Job
    manifest: dict[str, Any]
    types: dict[str, str]


def _sha256(path: FilePath) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for chunk in iter(lambda: handle.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def _check_names(target, settings: SweepSettings) -> dict[str, str]:
    """Refuse unknown or unusable names and values; return name -> FMI type."""
    from fmpy import read_model_description

    from ..ssp.start_values import convert_value

    components = [c.name for c in target.system.components]
    variables: dict[str, dict[str, Any]] = {}

    def variable(component: str, name: str, where: str):
        if component not in components:
            raise SpecError(f"{where}: no component named '{component}' (components: "
                            f"{', '.join(components)})")
        if component not in variables:
            md = read_model_description(str(target.fmus[component]), validate=False)
            variables[component] = {v.name: v for v in md.modelVariables}
        var = variables[component].get(name)
        if var is None:
            raise SpecError(f"{where}: '{name}' is not a variable of component "
                            f"'{component}'")
        if var.causality not in ("parameter", "input"):
            raise SpecError(f"{where}: '{name}' of component '{component}' has causality "
                            f"{var.causality}, not parameter")
        for c in target.system.connections:
            if (c.end_element, c.end_connector) == (component, name):
                raise SpecError(f"{where}: the input is connected (from {c.start_element}."
                                f"{c.start_connector}), so a value set on it would be "
                                "overwritten at the first step")
        return var

    if MASTER in components:
        raise SpecError(f"the system has a component named '{MASTER}', the name --vary "
                        "keeps for the master's settings")
    types: dict[str, str] = {}
    for (component, name), value in settings.overrides.items():
        where = f"--set {component}.{name}={value}"
        var = variable(component, name, where)
        convert_value(value, var.type, f"--set {component}.{name}")
        if any(d.name == f"{component}.{name}" for d in settings.dimensions):
            raise SpecError(f"{where}: also varied by --vary {component}.{name}")
    for d in settings.dimensions:
        where = f"--vary {d.name}={d.spec}"
        if d.component == MASTER:
            if not d.numeric:
                raise SpecError(f"{where}: the step size is a number")
            types[d.name] = "Real"
            continue
        var = variable(d.component, d.variable, where)
        types[d.name] = var.type
        if d.continuous and var.type != "Real":
            raise SpecError(f"{where}: a continuous range for a {var.type} variable; give "
                            "its values as a list or a lin:/log: range")
        for value in d.values:
            try:
                text = format_value(value, var.type)
            except SpecError as error:
                raise SpecError(f"{where}: {error} ({d.component}.{d.variable} is an "
                                f"{var.type})") from None
            try:
                convert_value(text, var.type, where)
            except SystemDescriptionError as error:
                raise SpecError(str(error)) from None
    return types


def _payload(target, name: str) -> bytes:
    """The system as ``.ssp`` bytes: the archive itself, or the SSD and its FMUs packed."""
    from ..ssp.packing import pack
    if FilePath(name).suffix.lower() == ".ssp":
        return FilePath(name).read_bytes()
    with tempfile.TemporaryDirectory(prefix="pathfollow-sweep-pack-") as tmp:
        archive = pack(target.system.file, target.resources, FilePath(tmp) / "system.ssp")
        return archive.read_bytes()


def prepare(target_name: str, settings: SweepSettings) -> _Prepared:
    """Check everything and build the plan and the job; nothing runs or is written.

    Raises
    ------
    SpecError
        For bad input (including the target's own problems).
    """
    from ..scenarios import open_target, preflight
    from ..ssp.master import Mode, time_grid

    # The master steps any other text as gauss-seidel: refused, not run as that.
    if settings.mode not in get_args(Mode):
        raise SpecError(f"--master {settings.mode}: expected one of "
                        f"{', '.join(get_args(Mode))}")
    if settings.timeout is not None and not (math.isfinite(settings.timeout)
                                             and settings.timeout > 0):
        raise SpecError(f"--timeout {settings.timeout:g}: must be a positive number of seconds")
    if settings.metric not in METRIC_COLUMNS:
        raise SpecError(f"--metric {settings.metric}: expected one of "
                        f"{', '.join(METRIC_COLUMNS)}")
    plan = make_plan(settings.dimensions, settings.samples, settings.sampling, settings.seed)
    try:
        with open_target(target_name, *([settings.build_dir] if settings.build_dir else [])) \
                as target:
            types = _check_names(target, settings)
            base = dict(settings.overrides)
            preflight(target, base)  # the scenario with --set: bad values are bad input
            experiment = target.system.default_experiment
            start = experiment.start_time if experiment is not None else 0.0
            start = 0.0 if start is None else float(start)
            stop = settings.stop_time
            if stop is None:
                stop = experiment.stop_time if experiment is not None else None
            if stop is None:
                raise SpecError(f"{target.system.file.name}: no stop time (give --stop-time "
                                "or a DefaultExperiment stopTime)")
            steps = {settings.step_size}
            for d in settings.dimensions:
                if d.component == MASTER:
                    steps.update(d.bounds if d.continuous else d.values)
            for h in sorted(steps):
                time_grid(start, float(stop), float(h))  # refused as the run would be
            settle = settings.settle_time
            if settle is None:
                settle = start + 0.5 * (float(stop) - start)
            elif not (math.isfinite(settle) and start <= settle < stop):
                raise SpecError(f"--settle-time {settle:g}: must be in [{start:g}, {stop:g}), "
                                "the start and stop time of the runs")
            payload = _payload(target, target_name)
            system_sha = _sha256(target.system.file)
            fmus_sha = {c: _sha256(FilePath(p)) for c, p in sorted(target.fmus.items())}
    except _BAD_INPUT as error:
        raise SpecError(one_line(str(error))) from None
    run_settings = RunSettings(
        step_size=float(settings.step_size), stop_time=float(stop), mode=settings.mode,
        settle_time=float(settle),
        overrides=tuple(sorted((key, str(value)) for key, value in settings.overrides.items())),
        timeout=settings.timeout, keep_series=settings.keep_series)
    manifest = {
        "format": FORMAT,
        "target": _target_identity(target_name),
        "system_sha256": system_sha,
        "fmus_sha256": fmus_sha,
        "vary": [d.to_json() for d in settings.dimensions],
        "samples": settings.samples,
        "sampling": settings.sampling if settings.samples is not None else None,
        "seed": plan.seed,
        "set": {f"{c}.{v}": str(value) for (c, v), value in sorted(settings.overrides.items())},
        "stop_time": float(stop),
        "step_size": float(settings.step_size),
        "master": settings.mode,
        "settle_time": float(settle),
        "timeout": settings.timeout,
        "keep_series": settings.keep_series,
        "runs": len(plan),
        "columns": {d.name: ("number" if d.numeric else "text") for d in settings.dimensions},
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    return _Prepared(plan, Job.of(payload, run_settings), manifest, types)


def _export_native(target_name: str, settings: SweepSettings, stage: FilePath
                   ) -> tuple[FilePath, SweepSettings]:
    """Export the native FMUs of ``target_name`` into ``stage``; the settings to sweep them.

    Each ``--vary`` name is checked first: a parameter that the native FMU
    holds as a constant (a String, a law's design choice: the C code is
    derived for its value) cannot vary. The ``--set`` values are exported
    with the FMUs; those fixed at export are then constants, no longer set
    by each run.

    Raises
    ------
    SpecError
        One line: a varied name fixed at export, or the export's refusal.
    """
    from fmpy import read_model_description

    from ..export import ExportError, export_system
    from ..fmus import registry
    from ..fmus.native.export import fixed_at_export, parameter_types
    from ..scenarios import open_target

    try:
        with open_target(target_name, *([settings.build_dir] if settings.build_dir else [])) \
                as target:
            models = {c.name: read_model_description(str(target.fmus[c.name]),
                                                     validate=False).modelName
                      for c in target.system.components}
    except _BAD_INPUT as error:
        raise SpecError(one_line(str(error))) from None
    for d in settings.dimensions:
        model = models.get(d.component)
        if model is None or model not in registry.model_names():
            continue  # not a component, or not ours: refused below in their own words
        types = parameter_types(model, settings.build_dir)
        if d.variable in types and fixed_at_export(d.variable, types[d.variable]):
            raise SpecError(f"--vary {d.name}={d.spec}: --native fixes this {types[d.variable]} "
                            f"parameter of {model} at export (its C code is derived for one "
                            "value), so it cannot vary; sweep without --native")
    archive = stage / NATIVE
    try:
        report = export_system(target_name, archive, settings.overrides, settings.build_dir)
    except (ExportError, *_BAD_INPUT) as error:
        raise SpecError(f"--native: {one_line(str(error))}") from None
    fixed = {(component, name) for component, names in report.fixed.items() for name in names}
    overrides = {key: value for key, value in settings.overrides.items() if key not in fixed}
    return archive, replace(settings, overrides=overrides)


def _target_identity(name: str) -> str:
    path = FilePath(name)
    if path.suffix.lower() in (".ssd", ".ssp"):
        return str(path.resolve())
    return name


def _task(plan: Plan, types: Mapping[str, str], index: int) -> Task:
    overrides = []
    step = None
    for d, value in zip(plan.dimensions, plan.points[index]):
        if d.component == MASTER:
            step = float(value)
            continue
        overrides.append(((d.component, d.variable), format_value(value, types[d.name])))
    return Task(index, tuple(overrides), step)


def run_sweep(target: str, settings: SweepSettings, output_dir: FilePath | str, *,
              workers: int | None = None, scheduler: str | None = None,
              progress: bool = True, connect_timeout: float = CONNECT_TIMEOUT,
              on_start: Callable[[int, int], None] | None = None) -> SweepReport:
    """Check a sweep, run the runs its folder does not hold yet, write table and plots.

    Parameters
    ----------
    target : str
        Scenario name, ``.ssd`` or ``.ssp`` file.
    settings : SweepSettings
    output_dir : path
        The sweep's folder (:mod:`pathfollow.sweep.output`); a folder of the
        same sweep is resumed.
    workers : int, optional
        Local worker processes (default: every core this process may use).
    scheduler : str, optional
        Address of a dask.distributed scheduler to run on instead.
    progress : bool
        Draw the progress bar on standard error.
    connect_timeout : float
        Seconds to wait for the scheduler.
    on_start : callable, optional
        ``on_start(runs to do, runs already finished)`` before the first run starts.

    Returns
    -------
    SweepReport
        Also after an interrupt (``report.signum``) or when a cluster lost
        runs (``report.lost``): the rows finished so far are in the folder
        and the table.

    Raises
    ------
    SpecError
        Bad input, before anything runs or is written (the scheduler's
        :class:`~pathfollow.sweep.engine.SchedulerError` included, and a
        missing package of the ``sweep`` extra: :func:`require_packages`).
    """
    if scheduler is not None and workers is not None:
        raise SpecError("--workers and --scheduler: give one (the cluster has its own workers)")
    if workers is not None and (isinstance(workers, bool) or workers < 1):
        raise SpecError(f"--workers {workers}: needs at least 1")
    require_packages(scheduler)
    folder = FilePath(output_dir)
    if scheduler is None:
        check_temporary_directory()  # before anything is written
    native: bytes | None = None
    if settings.native:
        with tempfile.TemporaryDirectory(prefix="pathfollow-sweep-native-") as tmp:
            archive, settings = _export_native(target, settings, FilePath(tmp))
            prepared = prepare(str(archive), settings)
            native = archive.read_bytes()
        # The export is byte-reproducible: the same command resumes the same sweep.
        prepared.manifest["target"] = f"{_target_identity(target)} (native)"
    else:
        prepared = prepare(target, settings)
    plan = prepared.plan
    numeric = {d.name: d.numeric for d in plan.dimensions}
    backend = None
    if scheduler is not None:
        backend = DaskBackend(prepared.job, scheduler, connect_timeout)
    report: SweepReport | None = None
    # From here on a signal is recorded, not raised: the engine stops at it, and the
    # table of the runs finished so far is written whole before the command ends.
    with interrupts.deferred(), contextlib.ExitStack() as held:
        try:
            # One sweep at a time in a folder, from the check to the table's last write.
            held.enter_context(locked_folder(folder))
            prepare_folder(folder, prepared.manifest)
            if native is not None:
                with open_output(folder / NATIVE, binary=True) as handle:
                    handle.write(native)
            rows = read_rows(folder, plan.points, plan.names)
            report = SweepReport(folder, plan, rows, len(rows))
            todo = [_task(plan, prepared.types, i) for i in range(len(plan)) if i not in rows]
            if on_start is not None:
                on_start(len(todo), len(rows))
            if todo and interrupts.pending() is None:
                if backend is None:
                    backend = LocalBackend(prepared.job, min(workers or default_workers(),
                                                             len(todo)))
                report.workers = backend.workers

                def on_row(row: dict[str, Any]) -> None:
                    index = int(row["run"])
                    series = row.pop("series", None)
                    row.update({name: _json_value(value)
                                for name, value in plan.assignment(index).items()})
                    row["seed"] = plan.seed
                    if series is not None:
                        _write_series(folder, index, series)
                    write_row(folder, row)
                    rows[index] = row

                failed_before = sum(1 for r in rows.values() if r.get("status") != "ok")
                report.outcome = execute(backend, todo, on_row, total=len(plan),
                                         done_before=len(rows), failed_before=failed_before,
                                         progress=progress)
        finally:
            if backend is not None:
                backend.close(kill=interrupts.pending() is not None)
        ordered = [rows[i] for i in sorted(rows)]
        if ordered:
            report.files = write_table(folder, ordered, plan.names, numeric)
            report.files += write_plots(folder / PLOTS, ordered, plan.names, numeric,
                                        settings.metric)
        report.signum = interrupts.pending()
        if report.outcome is not None and not report.complete and report.signum is None:
            report.lost = report.outcome.lost or "runs ended without a row"
    return report


def _json_value(value: Any) -> Any:
    return float(value) if isinstance(value, float) else value


def _write_series(folder: FilePath, index: int, series: Mapping[str, Any]) -> None:
    from ..results import write_csv
    from ..ssp.master import SimulationResult
    result = SimulationResult(series["columns"], series["rows"], series.get("error"), [],
                              series.get("types", {}), series.get("strings", {}))
    path = series_path(folder, index)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_csv(result, path)
