"""``pathfollow compare``: several controllers, one robot, one path, one yardstick.

Each target (a scenario name, an ``.ssd`` or an ``.ssp``) is run by our
master with the same step size, stop time and stepping order; the metrics of
:mod:`pathfollow.metrics` are computed for every run from the recorded
``plant.px``, ``plant.py``, ``controller.v``, ``controller.omega`` and
``time`` alone, and written as one figure and one table (Markdown and CSV).

What a comparison requires, checked before any FMU starts (else bad input,
exit status 2, one line naming the targets and the reason):

- every target has a ``plant`` component with outputs ``px``, ``py`` and a
  ``controller`` with outputs ``v``, ``omega``; all plants are the same
  model (one robot);
- the controllers that have a path (``path_*`` parameters) have the same one
  after the overrides (``path_x``, ``path_y`` as expressions, ``path_l0``,
  ``path_l1``, ``path_closed``), and at least one has it; a controller
  without a path (the trajectory tracker) is measured against that path;
- every ``--set COMPONENT.VARIABLE=VALUE`` names a variable that at least
  one target's component has; it is applied to each target that has it.

A run that stops early keeps its rows: it is reported in the table with a
note, and the command exits 1 once everything is written.
"""
from __future__ import annotations

import contextlib
import csv
import dataclasses
import math
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path as FilePath
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from fmpy import read_model_description

from . import interrupts
from .controllers.errors import ExpressionError, ParameterError, PathError, one_line
from .controllers.paths import Path
from .metrics import THRESHOLDS, ClosestPoints, Metrics, closest_points, compute_metrics
from .plants import PlantParameterError
from .plots import plot_comparison
from .results import write_csv
from .scenarios import (Target, component_parameters, controller_path, controller_speed_ref,
                        open_target, preflight)
from .ssp.errors import SystemDescriptionError
from .ssp.output_files import check_output, open_output
from .ssp.master import LogRecord, Mode, RunOptions, SimulationResult, simulate, time_grid

__all__ = ["ComparisonError", "CompareSettings", "RunPlan", "Run", "Comparison",
           "DEFAULT_OUTPUT_DIR", "run_comparison", "markdown_table", "write_table_csv"]

DEFAULT_OUTPUT_DIR = FilePath("results") / "compare"
"""Where ``pathfollow compare`` writes when no ``--output-dir`` is given."""

FIGURE_NAME, MARKDOWN_NAME, CSV_NAME = "comparison.png", "comparison.md", "comparison.csv"
RUNS_FOLDER = "runs"
"""Subfolder of the output folder for each run's own result CSV (``<label>.csv``,
characters other than letters, digits and ``._+-`` made ``_``)."""

_BAD_INPUT = (SystemDescriptionError, ExpressionError, PathError, ParameterError,
              PlantParameterError)


class ComparisonError(ValueError):
    """Targets that cannot be compared, or bad options: bad input (exit 2)."""


@dataclass(frozen=True)
class CompareSettings:
    """How every target of a comparison is run and measured.

    Attributes
    ----------
    step_size : float
        Communication step [s].
    stop_time : float or None
        Stop time [s]; None: the targets' DefaultExperiment (the longest, if
        they differ, so that every run covers the same window).
    mode : {"gauss-seidel", "jacobi"}
        Stepping order.
    overrides : mapping
        ``(component, variable) -> value``, applied to each target that has it.
    settle_time : float or None
        Start of the settled window [s]; None: the middle of the run
        (:func:`pathfollow.metrics.default_settle_time`).
    build_dir : path or None
        Where our FMUs are built on demand (None: the default).
    """

    step_size: float = 0.01
    stop_time: float | None = None
    mode: Mode = "gauss-seidel"
    overrides: Mapping[tuple[str, str], Any] = field(default_factory=dict)
    settle_time: float | None = None
    build_dir: FilePath | None = None


@dataclass(eq=False)
class RunPlan:
    """One target of a comparison as checked, before it runs.

    Attributes
    ----------
    label : str
        The target's name (the stem of a file target): legend and table row.
    target : str
        The target as given.
    controller, plant : str
        FMU model names of the ``controller`` and ``plant`` components.
    overrides : dict
        The ``--set`` values this target has.
    own_path : Path or None
        The controller's own path (None: a trajectory tracker, or not ours).
    speed_ref : callable or None
        ``speed_ref(t, eta1)`` of the controller, if it has one.
    start_time : float
        Start time of the run [s].
    notes : list of str
        What the table's note column says.
    """

    label: str
    target: str
    controller: str
    plant: str
    overrides: dict[tuple[str, str], Any]
    own_path: Path | None
    speed_ref: Callable[[np.ndarray, np.ndarray], np.ndarray] | None
    start_time: float
    notes: list[str] = field(default_factory=list)

    @property
    def name(self) -> str:
        """``label (ControllerModel)``, for legends."""
        return f"{self.label} ({self.controller})"


@dataclass(eq=False, kw_only=True)
class Run(RunPlan):
    """One target of a comparison after its run: its plan, record and figures.

    Attributes
    ----------
    label, target, controller, plant, overrides, own_path, speed_ref, start_time, notes
        As planned (:class:`RunPlan`); ``notes`` first says where a run that
        stopped early stopped.
    result : SimulationResult
        The recorded run (also the rows of one that stopped early).
    closest : ClosestPoints
        The closest points of the output trajectory on the common path.
    metrics : Metrics
        Its figures.
    """

    result: SimulationResult
    closest: ClosestPoints
    metrics: Metrics

    @property
    def failed(self) -> bool:
        """Whether the run stopped early."""
        return self.result.error is not None


@dataclass(eq=False)
class Comparison:
    """A finished comparison.

    Attributes
    ----------
    runs : list of Run
    path : Path
        The common path.
    plant : str
        The common plant model.
    settings : CompareSettings
    stop_time, settle_time : float
        As used [s].
    markdown : str
        The Markdown document (settings line and table).
    files : list of pathlib.Path
        Everything written, figure and tables first.
    """

    runs: list[Run]
    path: Path
    plant: str
    settings: CompareSettings
    stop_time: float
    settle_time: float
    markdown: str = ""
    files: list[FilePath] = field(default_factory=list)

    @property
    def failed(self) -> list[Run]:
        """The runs that stopped early."""
        return [run for run in self.runs if run.failed]


# ---------------------------------------------------------------------- checks

def _labels(targets: Sequence[str]) -> list[str]:
    """Target names: the stem of each file, the argument itself if stems clash."""
    if len(set(targets)) != len(targets):
        twice = next(t for t in targets if targets.count(t) > 1)
        raise ComparisonError(f"target '{twice}' is given twice")
    stems = [FilePath(t).stem if FilePath(t).suffix.lower() in (".ssd", ".ssp") else t
             for t in targets]
    return stems if len(set(stems)) == len(stems) else list(targets)


def _file_name(label: str) -> str:
    """A label as one file name: a scenario name as is, a path's separators as ``_``."""
    return re.sub(r"[^A-Za-z0-9._+-]+", "_", label).strip("._") or "run"


def _interface(target: Target, label: str) -> dict[str, tuple[str, set[str], set[str]]]:
    """Component -> (model name, variable names, output names)."""
    found = {}
    for component, fmu in target.fmus.items():
        md = read_model_description(str(fmu), validate=False)
        names = {v.name for v in md.modelVariables}
        outputs = {v.name for v in md.modelVariables if v.causality == "output"}
        found[component] = (md.modelName, names, outputs)
    for component, needed in (("plant", ("px", "py")), ("controller", ("v", "omega"))):
        if component not in found:
            raise ComparisonError(f"target '{label}': no component '{component}' (compare "
                                  "needs a 'plant' and a 'controller')")
        missing = [n for n in needed if n not in found[component][2]]
        if missing:
            raise ComparisonError(f"target '{label}': component '{component}' has no output "
                                  f"'{missing[0]}' (compare measures {component}."
                                  f"{needed[0]} and {component}.{needed[1]})")
    return found


def _describe(path: Path) -> str:
    spec = path.spec
    kind = "closed" if path.closed else "open"
    return (f"path_x='{spec.x}', path_y='{spec.y}', l in [{path.l0:.6g}, {path.l1:.6g}], "
            f"{kind}")


def _same_path(a: Path, b: Path) -> bool:
    """The same curve as the user gave it: expressions, interval, closure."""
    return (a.sigma_expr == b.sigma_expr and a.closed == b.closed
            and math.isclose(a.l0, b.l0, rel_tol=1e-12, abs_tol=1e-12)
            and math.isclose(a.l1, b.l1, rel_tol=1e-12, abs_tol=1e-12))


def _prepare(stack: contextlib.ExitStack, targets: Sequence[str], settings: CompareSettings
             ) -> tuple[list[RunPlan], dict[str, Target], Path, float, float]:
    """Open and check every target; nothing runs yet."""
    if not targets:
        raise ComparisonError("no target to compare")
    labels = _labels(targets)
    opened: dict[str, Target] = {}
    interfaces = {}
    for label, name in zip(labels, targets):
        try:
            if settings.build_dir is None:
                opened[label] = stack.enter_context(open_target(name))
            else:
                opened[label] = stack.enter_context(open_target(name, settings.build_dir))
        except SystemDescriptionError as error:
            raise ComparisonError(f"target '{label}': {one_line(str(error))}") from None
        interfaces[label] = _interface(opened[label], label)

    # --set: to each target whose component has the variable, to one at least
    per_target: dict[str, dict[tuple[str, str], Any]] = {label: {} for label in labels}
    for (component, variable), value in settings.overrides.items():
        users = [label for label in labels if component in interfaces[label]
                 and variable in interfaces[label][component][1]]
        if not users:
            raise ComparisonError(
                f"--set {component}.{variable}={value}: no target has a variable "
                f"'{variable}' in a component '{component}' ({', '.join(labels)})")
        for label in users:
            per_target[label][(component, variable)] = value

    runs: list[RunPlan] = []
    for label, name in zip(labels, targets):
        target, overrides = opened[label], per_target[label]
        try:
            laws = preflight(target, overrides)
            path = controller_path(target, overrides, laws=laws)
            speed_ref = controller_speed_ref(target, overrides, laws=laws)
        except _BAD_INPUT as error:
            raise ComparisonError(f"target '{label}': {one_line(str(error))}") from None
        models = interfaces[label]
        runs.append(RunPlan(label, name, models["controller"][0], models["plant"][0],
                            overrides, path, speed_ref,
                            target.system.default_experiment.start_time))

    first = runs[0]
    for run in runs[1:]:
        if run.plant != first.plant:
            raise ComparisonError(
                f"targets '{first.label}' and '{run.label}' run different plants ("
                f"{first.plant}, {run.plant}): compare needs one robot")
    with_path = [(run, run.own_path) for run in runs if run.own_path is not None]
    if not with_path:
        raise ComparisonError(
            f"no target has a path ({', '.join(labels)}): compare measures the distance to "
            "the path of a path-following controller (its path_* parameters)")
    reference, common = with_path[0]
    for run, own_path in with_path[1:]:
        if not _same_path(common, own_path):
            raise ComparisonError(
                f"targets '{reference.label}' and '{run.label}' follow different paths "
                f"({_describe(common)}; {_describe(own_path)})")
    for run in runs:
        if run.own_path is None:
            run.notes.append("no path of its own: measured to the others' path")

    notes: list[str] = []  # printed once every check has passed: exit 2 is one line
    stop = settings.stop_time
    if stop is None:
        stops: dict[str, float] = {}
        for run in runs:
            value = opened[run.label].system.default_experiment.stop_time
            if value is None:
                raise ComparisonError(f"target '{run.label}': no stop time (give --stop-time "
                                      "or a DefaultExperiment stopTime)")
            stops[run.label] = value
        stop = max(stops.values())
        if len(set(stops.values())) > 1:
            notes.append(f"the targets' stop times differ ("
                         f"{', '.join(f'{k} {v:g} s' for k, v in stops.items())}); "
                         f"all run to {stop:g} s")
    start = min(run.start_time for run in runs)
    for run in runs:
        try:
            time_grid(run.start_time, stop, settings.step_size)  # refused as the run would
        except SystemDescriptionError as error:
            raise ComparisonError(f"target '{run.label}': {one_line(str(error))}") from None
    settle = settings.settle_time
    if settle is None:
        settle = start + 0.5 * (stop - start)
    elif not (math.isfinite(settle) and start <= settle < stop):
        raise ComparisonError(f"--settle-time {settle:g}: must be in [{start:g}, {stop:g}), "
                              "the start and stop time of the runs")
    notes += _plant_differences(runs, opened)
    for note in notes:
        print(f"pathfollow: note: {note}", file=sys.stderr)
    return runs, opened, common, stop, settle


def _plant_differences(runs: Sequence[RunPlan], opened: Mapping[str, Target]) -> list[str]:
    """A note if the robots start (or are built) differently: allowed, but
    probably not meant."""
    values = {run.label: component_parameters(opened[run.label], "plant", run.overrides)
              for run in runs}
    first = runs[0].label
    differ = [name for name in values[first]
              if any(values[label].get(name) != values[first][name] for label in values)]
    if differ:
        detail = "; ".join(f"{name} (" + ", ".join(f"{label}: {values[label].get(name)!r}"
                                                   for label in values) + ")"
                           for name in differ)
        return [f"the plants' parameters differ: {detail}"]
    return []


# ------------------------------------------------------------------------ runs

def run_comparison(targets: Sequence[str], settings: CompareSettings,
                   output_dir: FilePath | str = DEFAULT_OUTPUT_DIR,
                   echo: Callable[[str, LogRecord], None] | None = None) -> Comparison:
    """Check, run and measure the targets; write the figure and the tables.

    Parameters
    ----------
    targets : sequence of str
        Scenario names, ``.ssd`` or ``.ssp`` files.
    settings : CompareSettings
        Step size, stop time, stepping order, overrides, settling time.
    output_dir : path
        Folder for ``comparison.png``, ``comparison.md``, ``comparison.csv``
        and ``runs/<label>.csv``.
    echo : callable, optional
        ``echo(label, record)`` for every FMU log record as it arrives.

    Returns
    -------
    Comparison
        Also when runs stopped early (see :attr:`Comparison.failed`).

    Raises
    ------
    ComparisonError
        Bad input, before anything runs or is written.
    """
    output_dir = FilePath(output_dir)
    with contextlib.ExitStack() as stack:
        plans, opened, path, stop, settle = _prepare(stack, targets, settings)
        for output in _outputs(output_dir, plans):
            check_output(output)  # before the runs: a bad destination loses no result
        results: list[SimulationResult] = []
        for plan in plans:
            target = opened[plan.label]
            options = RunOptions(step_size=settings.step_size, stop_time=stop,
                                 mode=settings.mode, overrides=plan.overrides,
                                 stop_requested=interrupts.stop_reason)
            report = (lambda record, label=plan.label: echo(label, record)) if echo else None
            with interrupts.deferred():  # an interrupt ends the runs; the tables are written
                results.append(simulate(target.system, target.fmus, options, echo=report))
    runs = [_measure(plan, result, path, settle) for plan, result in zip(plans, results)]
    comparison = Comparison(runs, path, runs[0].plant, settings, stop, settle)

    figure_path, markdown, table_path, *run_paths = _outputs(output_dir, runs)
    comparison.markdown = markdown_table(comparison)
    figure = plot_comparison(comparison, figure_path)
    with open_output(markdown) as handle:
        handle.write(comparison.markdown)
    table = write_table_csv(comparison, table_path)
    comparison.files = [figure, markdown, table]
    for run, run_path in zip(runs, run_paths):
        comparison.files.append(write_csv(run.result, run_path))
    return comparison


def _measure(plan: RunPlan, result: SimulationResult, path: Path, settle: float) -> Run:
    """The run of ``plan``: its record, its closest points on ``path``, its metrics."""
    t = result.column("time")
    closest = closest_points(path, result.column("plant.px"), result.column("plant.py"))
    metrics = compute_metrics(t, result.column("plant.px"), result.column("plant.py"),
                              result.column("controller.v"), result.column("controller.omega"),
                              path, speed_ref=plan.speed_ref, settle_time=settle,
                              closest=closest)
    planned = {f.name: getattr(plan, f.name) for f in dataclasses.fields(RunPlan)}
    run = Run(**{**planned, "notes": list(plan.notes)}, result=result, closest=closest,
              metrics=metrics)
    if result.error:
        reached = f"{t[-1]:g} s" if len(t) else "the start"
        run.notes.insert(0, f"stopped at {reached}: {one_line(result.error)}")
    return run


def _outputs(output_dir: FilePath, runs: Sequence[RunPlan]) -> list[FilePath]:
    """The files :func:`run_comparison` writes: figure, Markdown, CSV, then one per run."""
    return [output_dir / FIGURE_NAME, output_dir / MARKDOWN_NAME, output_dir / CSV_NAME,
            *(output_dir / RUNS_FOLDER / f"{_file_name(run.label)}.csv" for run in runs)]


# ---------------------------------------------------------------------- tables

def _columns(comparison: Comparison) -> list[tuple[str, str, Callable[[Run], Any]]]:
    """(CSV name, Markdown header, value) of every column, in order."""
    def metric(name: str) -> Callable[[Run], Any]:
        return lambda run: getattr(run.metrics, name)

    columns: list[tuple[str, str, Callable[[Run], Any]]] = [
        ("target", "target", lambda run: run.label),
        ("controller", "controller", lambda run: run.controller),
        ("path_error_rms", "path error RMS [m]", metric("path_error_rms")),
        ("path_error_max", "path error max [m]", metric("path_error_max")),
    ]
    for k, threshold in enumerate(THRESHOLDS):
        columns.append((f"time_below_{threshold:g}", f"stays < {threshold:g} m after [s]",
                        lambda run, k=k: run.metrics.times_below[k]))
    columns += [
        ("speed_error_rms", "speed error RMS [m/s]", metric("speed_error_rms")),
        ("speed_error_max", "speed error max [m/s]", metric("speed_error_max")),
        ("omega_variation", "TV(omega) per s", metric("omega_variation")),
        ("max_abs_v", "max \\|v\\|", metric("max_abs_v")),
        ("max_abs_omega", "max \\|omega\\|", metric("max_abs_omega")),
        ("note", "note", lambda run: "; ".join(run.notes)),
    ]
    return columns


def _cell(csv_name: str, value: Any) -> str:
    """A Markdown cell: errors and rates in 3 significant digits, times in s."""
    if value is None:
        return "-"
    if isinstance(value, str):
        return value.replace("|", "\\|")
    if math.isnan(value):
        return "never" if csv_name.startswith("time_below") else "nan"
    if csv_name.startswith("time_below"):
        return f"{value:.2f}"
    if csv_name.startswith("max_abs"):
        return f"{value:.3g}"
    return f"{value:.2e}"


def markdown_table(comparison: Comparison) -> str:
    """Return the Markdown document: what was compared, then one row per run."""
    path, s = comparison.path, comparison.settings
    lines = [
        f"Compared on plant {comparison.plant}, {_describe(path)}; step {s.step_size:g} s, "
        f"stop {comparison.stop_time:g} s, {s.mode}. RMS, max and TV(omega) (total "
        f"variation of omega per second) after the settle time {comparison.settle_time:g} s; "
        "path error: distance of (plant.px, plant.py) to the path; speed error: d(arc length "
        "of the closest point)/dt - speed_ref; stays below: from then to the end.",
        "",
    ]
    columns = _columns(comparison)
    lines.append("| " + " | ".join(header for _, header, _ in columns) + " |")
    lines.append("|" + " --- |" * len(columns))
    for run in comparison.runs:
        cells = [_cell(name, value(run)) for name, _, value in columns]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_table_csv(comparison: Comparison, output: FilePath | str) -> FilePath:
    """Write the table as CSV: one row per run, full precision.

    Also the columns ``plant``, ``settle_time`` and ``end_time`` (the last
    recorded time). A time to stay below that is never reached is ``nan``;
    a speed error without a reference is empty.
    """
    output = FilePath(output)
    columns = _columns(comparison)
    names = [name for name, _, _ in columns]
    names[2:2] = ["plant", "settle_time", "end_time"]
    with open_output(output) as handle:
        writer = csv.writer(handle)
        writer.writerow(names)
        for run in comparison.runs:
            values = [value(run) for _, _, value in columns]
            values[2:2] = [run.plant, run.metrics.settle_time, run.metrics.end_time]
            writer.writerow(["" if v is None else v if isinstance(v, str) else repr(float(v))
                             for v in values])
    return output


