"""Every figure the commands write, drawn with matplotlib's object API.

:func:`plot_result`
    One run (``pathfollow run --plot``): the panels of the thesis's figures.
:func:`plot_comparison`
    Several laws on one path (``pathfollow compare``).
:func:`plot_metric`, :func:`plot_map`, :func:`write_plots`
    A sweep's metrics against its varied parameters (``pathfollow sweep``).
:func:`plot_approximation`
    A polynomial approximation of a curve (``pathfollow approximate --plot``),
    like the thesis's Figures 5.1-5.6.

Figures are :class:`matplotlib.figure.Figure` on an Agg canvas, never
pyplot's: no GUI backend and no process-wide figure state, so a sweep's
threads and a host application's own pyplot are left alone. Files are
written by :func:`pathfollow.ssp.output_files.write_figure`.
"""
from __future__ import annotations

import math
import os
from pathlib import Path as FilePath
from typing import TYPE_CHECKING, Any, Callable, Mapping, Protocol, Sequence

import numpy as np

from .controllers.approximation import Approximation, Curve, curve_from_expressions
from .controllers.paths import Path
from .metrics import THRESHOLDS, ClosestPoints, Metrics, first_time_below
from .results import tangential_speed
from .ssp.master import SimulationResult
from .ssp.output_files import write_figure

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["plot_result", "plot_comparison", "plot_metric", "plot_map", "write_plots",
           "PLOT_METRICS", "MAX_LINES", "draw_approximation", "plot_approximation",
           "ComparedRun", "Compared", "agg_figure"]


class ComparedRun(Protocol):
    """What the comparison figure reads of one run (a ``pathfollow.compare.Run``).

    Said here, not imported: ``compare`` draws its figure with this module.
    """

    @property
    def label(self) -> str: ...

    @property
    def name(self) -> str: ...

    @property
    def result(self) -> SimulationResult: ...

    @property
    def closest(self) -> ClosestPoints: ...

    @property
    def metrics(self) -> Metrics: ...


class Compared(Protocol):
    """What the comparison figure reads of a comparison (a ``pathfollow.compare.Comparison``)."""

    @property
    def runs(self) -> Sequence[ComparedRun]: ...

    @property
    def path(self) -> Path: ...

    @property
    def plant(self) -> str: ...

    @property
    def settle_time(self) -> float: ...


def agg_figure(figsize: tuple[float, float]) -> Figure:
    """A figure on its own Agg canvas, not attached to pyplot (files only: no GUI backend,
    no process-wide figure state)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=figsize)
    FigureCanvasAgg(figure)
    return figure


# ---------------------------------------------------------------------- one run

def _draw_robots(ax, result: SimulationResult, count: int = 8) -> None:
    """Draw the robot as a triangle (heading) at a few instants, as the thesis does."""
    from matplotlib.patches import Polygon

    if "plant.theta" not in result.columns:
        return
    x, y, theta = (result.column(f"plant.{n}") for n in ("x", "y", "theta"))
    size = 0.04 * max(np.ptp(x), np.ptp(y), 1.0)
    for k in np.linspace(0, len(x) - 1, count).astype(int):
        c, s_ = np.cos(theta[k]), np.sin(theta[k])
        nose = (x[k] + 1.6 * size * c, y[k] + 1.6 * size * s_)
        left = (x[k] - 0.6 * size * s_, y[k] + 0.6 * size * c)
        right = (x[k] + 0.6 * size * s_, y[k] - 0.6 * size * c)
        ax.add_patch(Polygon([nose, left, right], closed=True, fc="tab:orange", ec="k",
                             lw=0.6, alpha=0.8, zorder=3))


def plot_result(result: SimulationResult, path: Path | None, output: str | os.PathLike,
                title: str = "",
                speed_ref: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None
                ) -> FilePath:
    """Draw the panels of the thesis's figures and save them as PNG.

    Fixed-speed laws (Figs. 2.4, 2.5, 3.9): the path and the output
    trajectory with the robot drawn, the transversal states ``xi_i``, and
    the speed (the command ``v`` and the speed along the path). Dynamic laws
    (Figs. 2.7, 3.5-3.8) add the speed along the path ``eta2`` against its
    reference, ``eta1`` against time, and ``eta2`` against ``eta1``. The
    trailer's laws add what their approximation neglects: the entries of the
    exact decoupling matrix (4.18) and its determinant beside the inverted
    one's (Figs. 4.4, 4.5), or ``L_g L_f^2 alpha`` (fixed speed).

    Parameters
    ----------
    result : SimulationResult
        A run with ``plant.px``, ``plant.py`` and controller outputs.
    path : controllers.paths.Path or None
        The path to draw (None: trajectory only).
    output : path-like
        PNG file.
    title : str
        Figure title.
    speed_ref : callable, optional
        ``speed_ref(t, eta1)``, the reference of ``eta2``, drawn if given.

    Returns
    -------
    pathlib.Path
    """

    t = result.column("time")
    px, py = result.column("plant.px"), result.column("plant.py")
    dynamic = "controller.eta2" in result.columns
    # A dynamic law's arc length of the closest point and speed along the path.
    eta = (result.column("controller.eta1"), result.column("controller.eta2")) \
        if dynamic else None
    exact_matrix = "controller.d11" in result.columns
    neglected = "controller.neglected" in result.columns
    rows = (3 if dynamic else 2) + (exact_matrix or neglected)
    fig = agg_figure((12, 4.2 * rows))
    grid = fig.add_gridspec(rows, 2, height_ratios=(1.2,) + (1.0,) * (rows - 1))
    ax = fig.add_subplot(grid[0, :])
    # Frame the trajectory (an open path may be far longer than the run).
    pad = 0.15 * max(np.ptp(px), np.ptp(py), 1.0)
    box = (px.min() - pad, px.max() + pad, py.min() - pad, py.max() + pad)
    if path is not None:
        curve = path.sample(4000)
        inside = ((curve[:, 0] >= box[0]) & (curve[:, 0] <= box[1])
                  & (curve[:, 1] >= box[2]) & (curve[:, 1] <= box[3]))
        curve = np.where(inside[:, None], curve, np.nan)  # gaps outside the frame
        ax.plot(curve[:, 0], curve[:, 1], "k-", lw=1.2, label="path")
    ax.plot(px, py, "--", color="tab:blue", label="trajectory")
    ax.plot(px[0], py[0], "o", color="tab:blue")
    _draw_robots(ax, result)
    ax.set_xlim(box[0], box[1])
    ax.set_ylim(box[2], box[3])
    ax.set_xlabel("y1 [m]")
    ax.set_ylabel("y2 [m]")
    ax.set_aspect("equal", adjustable="box")
    ax.legend(loc="best")
    ax.set_title("output space")

    ax = fig.add_subplot(grid[1, 0])
    states = [c for c in result.columns if c.startswith("controller.xi")]
    panel = "transversal states"
    if not states:  # a trajectory tracker: its errors in the robot's frame (2.28)
        states = [f"controller.{n}" for n in ("x_e", "y_e", "theta_e")
                  if f"controller.{n}" in result.columns]
        panel = "tracking errors"
    for name in states:
        ax.plot(t, result.column(name), label=name.split(".")[1])
    ax.set_xlabel("t [s]")
    ax.set_title(panel)
    if states:
        ax.legend(loc="best")

    ax = fig.add_subplot(grid[1, 1])
    if "controller.v" in result.columns:
        ax.plot(t, result.column("controller.v"), label="v (command)")
    if eta is not None:
        eta1, eta2 = eta
        ax.plot(t, eta2, label="eta2 (speed along the path)")
        if speed_ref is not None:
            ax.plot(t, np.broadcast_to(speed_ref(t, eta1), t.shape), "k--", lw=1,
                    label="eta2 reference")
    elif path is not None:
        ax.plot(t, tangential_speed(path, t, px, py), label="speed along the path")
    ax.set_xlabel("t [s]")
    ax.set_title("speed")
    ax.legend(loc="best")

    if eta is not None:
        eta1, eta2 = eta
        ax = fig.add_subplot(grid[2, 0])
        ax.plot(t, eta1)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("eta1 [m]")
        ax.set_title("arc length of the closest point")
        ax = fig.add_subplot(grid[2, 1])
        ax.plot(eta1, eta2, label="eta2")
        if speed_ref is not None:
            ax.plot(eta1, np.broadcast_to(speed_ref(t, eta1), t.shape), "k--", lw=1,
                    label="reference")
        ax.set_xlabel("eta1 [m]")
        ax.set_ylabel("eta2 [m/s]")
        ax.set_title("speed along the path against arc length")
        ax.legend(loc="best")
    if exact_matrix:
        ax = fig.add_subplot(grid[rows - 1, 0])
        for name, tex in (("d11", "L_g1 L_f^2 pi"), ("d12", "L_g2 L_f^2 pi"),
                          ("d21", "L_g1 L_f^2 alpha"), ("d22", "L_g2 L_f^2 alpha")):
            ax.plot(t, result.column(f"controller.{name}"), label=f"{name} = {tex}")
        ax.set_xlabel("t [s]")
        ax.set_title("exact decoupling matrix (4.18) (Fig. 4.4)")
        ax.legend(loc="best", fontsize="small")
        ax = fig.add_subplot(grid[rows - 1, 1])
        ax.plot(t, result.column("controller.det_exact"), label="det of (4.18), exact")
        ax.plot(t, result.column("controller.det"), label="det of (4.19), inverted")
        ax.set_xlabel("t [s]")
        ax.set_title("determinants (Fig. 4.5)")
        ax.legend(loc="best")
    elif neglected:
        ax = fig.add_subplot(grid[rows - 1, :])
        ax.plot(t, result.column("controller.neglected"), label="L_g L_f^2 alpha (neglected)")
        if "controller.exact_law" in result.columns:
            ax.plot(t, result.column("controller.exact_law"), ":", label="exact law in use")
        ax.set_xlabel("t [s]")
        ax.set_title("the neglected term (4.6)")
        ax.legend(loc="best")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return write_figure(fig, output, dpi=110)


# ---------------------------------------------------------------------- comparison

Box = tuple[float, float, float, float]
"""``(x_min, x_max, y_min, y_max)`` of a panel."""


def _frame(runs: Sequence[ComparedRun]) -> Box:
    px = np.concatenate([[]] + [r.result.column("plant.px") for r in runs])
    py = np.concatenate([[]] + [r.result.column("plant.py") for r in runs])
    px, py = px[np.isfinite(px)], py[np.isfinite(py)]
    if px.size == 0:
        return (-1.0, 1.0, -1.0, 1.0)
    pad = 0.15 * max(np.ptp(px), np.ptp(py), 1.0)
    return (px.min() - pad, px.max() + pad, py.min() - pad, py.max() + pad)


def _zoom(runs: Sequence[ComparedRun], size: float) -> tuple[Box, str] | None:
    """The part of the plane the zoomed panel shows, and why.

    Where the runs differ at a glance: if some run's largest error after
    settling is visible at a tenfold zoom (above 0.2 % of the frame, as a
    chattering law's is), a window of ten times that error around where it
    occurs; otherwise the approach, the window around the points where each
    run first comes within 5 % of the frame of the path, at least 20 % of
    the frame wide.
    """
    measured = [r for r in runs if len(r.result.rows)]
    worst = max(measured, key=lambda r: np.nan_to_num(r.metrics.path_error_max, nan=-1.0),
                default=None)
    if worst is not None and worst.metrics.path_error_max > 2e-3 * size:
        t = worst.result.column("time")
        window = t >= worst.metrics.settle_time - 1e-9 * max(1.0, abs(worst.metrics.settle_time))
        k = int(np.flatnonzero(window)[np.nanargmax(worst.closest.distance[window])])
        half = min(max(10 * worst.metrics.path_error_max, 0.02 * size), 0.25 * size)
        x, y = worst.result.column("plant.px")[k], worst.result.column("plant.py")[k]
        return (x - half, x + half, y - half, y + half), \
            f"zoom: largest error after settling ({worst.label})"
    near = 0.05 * size
    joins = []
    for r in measured:
        t = r.result.column("time")
        when = first_time_below(t, r.closest.distance, near)
        if math.isfinite(when):
            k = int(np.searchsorted(t, when))
            joins.append((r.result.column("plant.px")[k], r.result.column("plant.py")[k]))
    if not joins:
        return None
    xs, ys = zip(*joins)
    cx, cy = 0.5 * (min(xs) + max(xs)), 0.5 * (min(ys) + max(ys))
    half = max(0.5 * (max(xs) - min(xs)) + near, 0.5 * (max(ys) - min(ys)) + near, 2 * near)
    return (cx - half, cx + half, cy - half, cy + half), "zoom: where the runs reach the path"


def _draw_path(ax, path: Path, box: Box, n: int) -> None:
    curve = path.sample(n)
    inside = ((curve[:, 0] >= box[0]) & (curve[:, 0] <= box[1])
              & (curve[:, 1] >= box[2]) & (curve[:, 1] <= box[3]))
    curve = np.where(inside[:, None], curve, np.nan)  # gaps outside the frame
    # dashed, over the trajectories: a run on the path must not hide it
    ax.plot(curve[:, 0], curve[:, 1], "k--", lw=0.9, label="path", zorder=3)


def plot_comparison(comparison: Compared, output: FilePath | str) -> FilePath:
    """Draw the comparison and save it as PNG.

    Panels: the output trajectories over the path with the zoom window
    marked, the zoomed window (:func:`_zoom`), the path error against time
    on a log axis (with the thresholds and the settle time), and the
    commands omega and v against time.
    """
    from matplotlib.patches import Rectangle

    runs = [r for r in comparison.runs if len(r.result.rows)]
    path = comparison.path
    colours = {r.label: f"C{k % 10}" for k, r in enumerate(comparison.runs)}
    fig = agg_figure((13, 13))
    grid = fig.add_gridspec(3, 2, height_ratios=(1.3, 1.0, 1.0))
    box = _frame(runs)
    size = max(box[1] - box[0], box[3] - box[2])
    samples = int(min(max(4000, 200 * path.length / max(size, 1e-9)), 200_000))

    ax = fig.add_subplot(grid[0, 0])
    for r in runs:
        px, py = r.result.column("plant.px"), r.result.column("plant.py")
        ax.plot(px, py, "-", color=colours[r.label], lw=1.6, label=r.name)
        ax.plot(px[0], py[0], "o", color=colours[r.label])
    _draw_path(ax, path, box, samples)
    ax.set_xlim(box[0], box[1])
    ax.set_ylim(box[2], box[3])
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("px [m]")
    ax.set_ylabel("py [m]")
    ax.set_title("output point (solid) and path (dashed)")  # the legend is the error panel's

    zoom = _zoom(runs, size)
    zax = fig.add_subplot(grid[0, 1])
    if zoom is None:
        zax.text(0.5, 0.5, "no run comes near the path", ha="center", va="center",
                 transform=zax.transAxes)
        zax.set_axis_off()
    else:
        zbox, why = zoom
        ax.add_patch(Rectangle((zbox[0], zbox[2]), zbox[1] - zbox[0], zbox[3] - zbox[2],
                               fill=False, ec="0.4", ls="--", lw=0.8))
        for r in runs:
            px, py = r.result.column("plant.px"), r.result.column("plant.py")
            zax.plot(px, py, "-", color=colours[r.label], lw=1.6, label=r.name)
            zax.plot(px[0], py[0], "o", color=colours[r.label])
        magnified = size / (zbox[1] - zbox[0])
        _draw_path(zax, path, zbox, int(min(samples * max(magnified, 1.0), 400_000)))
        zax.set_xlim(zbox[0], zbox[1])
        zax.set_ylim(zbox[2], zbox[3])
        zax.set_aspect("equal", adjustable="box")
        zax.set_xlabel("px [m]")
        zax.set_ylabel("py [m]")
        zax.set_title(why)

    eax = fig.add_subplot(grid[1, :])
    for r in runs:
        d = r.closest.distance
        eax.semilogy(r.result.column("time"), np.maximum(d, 1e-16), color=colours[r.label],
                     label=r.name)
    for threshold in THRESHOLDS:
        eax.axhline(threshold, color="0.5", ls=":", lw=0.8)
    eax.axvline(comparison.settle_time, color="0.3", ls="--", lw=0.8, label="settle time")
    eax.set_xlabel("t [s]")
    eax.set_ylabel("distance to the path [m]")
    eax.set_title("path error (point-to-set)")
    eax.legend(loc="best", fontsize="small")

    for column, (name, unit) in enumerate((("omega", "controller.omega"),
                                           ("v", "controller.v"))):
        cax = fig.add_subplot(grid[2, column])
        for r in runs:
            cax.plot(r.result.column("time"), r.result.column(unit), color=colours[r.label],
                     lw=1.0, label=r.name)
        cax.set_xlabel("t [s]")
        cax.set_title(f"command {name}")
        if runs:
            cax.legend(loc="best", fontsize="small")
    fig.suptitle(f"comparison on plant {comparison.plant}: "
                 + ", ".join(r.label for r in comparison.runs))
    fig.tight_layout()
    return write_figure(fig, output, dpi=100)


# ---------------------------------------------------------------------- sweeps

PLOT_METRICS = ("settling_time", "path_error_max", "max_abs_xi", "max_abs_omega")
"""What the metric-against-parameter figure shows, one panel each (those the runs have)."""


def _finite(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) \
        and math.isfinite(value)


def _label(metric: str) -> str:
    units = {"settling_time": "settling time (stays < 1e-3 m after) [s]",
             "time_below_0.01": "stays < 1e-2 m after [s]",
             "time_below_0.001": "stays < 1e-3 m after [s]",
             "path_error_max": "path error max after settling [m]",
             "path_error_rms": "path error RMS after settling [m]",
             "max_abs_xi": "max |xi| [-]", "max_abs_xi_settled": "max |xi| after settling",
             "max_abs_omega": "max |omega|", "max_abs_v": "max |v|",
             "speed_error_rms": "speed error RMS [m/s]", "omega_variation": "TV(omega) per s"}
    return units.get(metric, metric)


def _log_scale(values: Sequence[float]) -> bool:
    positive = [v for v in values if _finite(v) and v > 0]
    return bool(positive) and len(positive) == len([v for v in values if _finite(v)]) \
        and max(positive) / min(positive) > 100


MAX_LINES = 8
"""Most lines in one panel of :func:`plot_metric` (one per value of the other parameters)."""


def plot_metric(rows: Sequence[Mapping[str, Any]], parameter: str, metrics: Sequence[str],
                output: FilePath, others: Sequence[str] = (), title: str = "") -> FilePath:
    """Each metric against one varied parameter, one panel per metric.

    With other varied parameters (``others``), the runs that share their
    values are one line each, labelled with them, when there are at most
    :data:`MAX_LINES` such groups; otherwise every run is a dot. Runs that
    did not end ``ok`` are red crosses at the bottom of their panel; an
    ``ok`` run whose metric is NaN (never settled) a grey triangle at the top.
    """

    metrics = list(metrics)
    fig = agg_figure((8, 2.8 * len(metrics)))
    axes = fig.subplots(len(metrics), 1, squeeze=False, sharex=True)
    placed = [r for r in rows if _finite(r.get(parameter))]
    groups: dict[tuple, list[Mapping[str, Any]]] = {}
    for r in placed:
        groups.setdefault(tuple(r.get(o) for o in others), []).append(r)
    lines = len(groups) <= MAX_LINES
    if not lines:
        groups = {(): placed}
    for ax, metric in zip(axes[:, 0], metrics):
        values = []
        for k, (key, members) in enumerate(sorted(groups.items(), key=_group_order)):
            good = sorted((r[parameter], r[metric]) for r in members
                          if r.get("status") == "ok" and _finite(r.get(metric)))
            values += [g[1] for g in good]
            label = ", ".join(f"{o}={v:g}" if _finite(v) else f"{o}={v}"
                              for o, v in zip(others, key)) if lines and others else None
            if good:
                ax.plot([g[0] for g in good], [g[1] for g in good], "o-" if lines else "o",
                        ms=3, lw=1, color=f"C{k % 10}", label=label)
        never = [r[parameter] for r in placed if r.get("status") == "ok"
                 and not _finite(r.get(metric))]
        bad = [r[parameter] for r in placed if r.get("status") != "ok"]
        if _log_scale(values):
            ax.set_yscale("log")
        if never:
            ax.plot(never, [0.98] * len(never), "v", color="0.5", ms=6,
                    transform=ax.get_xaxis_transform(), label="never / n.a.")
        if bad:
            ax.plot(bad, [0.02] * len(bad), "x", color="tab:red", ms=7,
                    transform=ax.get_xaxis_transform(), label="stopped early")
        ax.set_ylabel(_label(metric), fontsize="small")
        ax.grid(True, alpha=0.3)
        if never or bad or (lines and others):
            ax.legend(loc="best", fontsize="x-small")
    if _log_scale([r[parameter] for r in placed]):
        axes[-1, 0].set_xscale("log")
    axes[-1, 0].set_xlabel(parameter)
    fig.suptitle(title or f"metrics against {parameter}")
    fig.tight_layout()
    return write_figure(fig, output, dpi=100)


def _group_order(group: tuple) -> tuple:
    return tuple((0, v, "") if _finite(v) else (1, 0.0, str(v)) for v in group[0])


def plot_map(rows: Sequence[Mapping[str, Any]], x: str, y: str, metric: str,
             output: FilePath, title: str = "") -> FilePath:
    """A map over two varied parameters, each run a point coloured by ``metric``.

    On a full grid of the two (every combination once) the map is a
    ``pcolormesh`` of cells; otherwise a scatter. Runs that did not end
    ``ok`` are red crosses; ``ok`` runs whose metric is NaN (never settled)
    grey.
    """
    fig = agg_figure((8, 6.5))
    ax = fig.subplots()
    points = [r for r in rows if _finite(r.get(x)) and _finite(r.get(y))]
    ok = [r for r in points if r.get("status") == "ok" and _finite(r.get(metric))]
    never = [r for r in points if r.get("status") == "ok" and not _finite(r.get(metric))]
    bad = [r for r in points if r.get("status") != "ok"]
    values = [r[metric] for r in ok]
    norm = None
    if _log_scale(values):
        from matplotlib.colors import LogNorm
        norm = LogNorm(min(values), max(values))
    xs = sorted({r[x] for r in points})
    ys = sorted({r[y] for r in points})
    cells = {(r[x], r[y]): r for r in points}
    grid = len(cells) == len(points) == len(xs) * len(ys) and len(xs) > 1 and len(ys) > 1
    mappable = None
    if grid:
        z = np.full((len(ys), len(xs)), np.nan)
        for r in ok:
            z[ys.index(r[y]), xs.index(r[x])] = r[metric]
        mappable = ax.pcolormesh(_edges(xs), _edges(ys), np.ma.masked_invalid(z),
                                 shading="flat", cmap="viridis", norm=norm)
        for r in never:
            ax.plot(r[x], r[y], "s", color="0.6", ms=5)
    else:
        if ok:
            mappable = ax.scatter([r[x] for r in ok], [r[y] for r in ok], c=values, s=36,
                                  cmap="viridis", norm=norm, edgecolors="none")
        if never:
            ax.scatter([r[x] for r in never], [r[y] for r in never], color="0.6", s=20,
                       label="never / n.a.")
    if bad:
        ax.scatter([r[x] for r in bad], [r[y] for r in bad], marker="x", color="tab:red",
                   s=36, label="stopped early")
    if mappable is not None:
        fig.colorbar(mappable, ax=ax, label=_label(metric))
    if never and grid:
        ax.plot([], [], "s", color="0.6", label="never / n.a.")
    if never or bad:
        ax.legend(loc="upper right", fontsize="small")
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    ax.set_title(title or f"{metric} over {x} x {y}")
    fig.tight_layout()
    return write_figure(fig, output, dpi=100)


def _edges(centres: Sequence[float]):
    """Cell edges around sorted centres (midpoints; the ends mirrored)."""
    c = np.asarray(centres, dtype=float)
    mid = 0.5 * (c[1:] + c[:-1])
    return np.concatenate(([c[0] - (mid[0] - c[0])], mid, [c[-1] + (c[-1] - mid[-1])]))


def _file_part(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in name)


def write_plots(folder: FilePath, rows: Sequence[Mapping[str, Any]], names: Sequence[str],
                numeric: Mapping[str, bool], metric: str = "settling_time") -> list[FilePath]:
    """A sweep's figures, in ``folder``: the metrics against each varied number,
    and a map of ``metric`` over the first two varied numbers.

    Returns the files written (none without a numeric varied parameter).
    """
    numbers = [n for n in names if numeric.get(n)]
    if not rows or not numbers:
        return []
    present = [m for m in dict.fromkeys([metric, *PLOT_METRICS])
               if any(_finite(r.get(m)) for r in rows)] or [metric]
    files = []
    for name in numbers:
        others = [n for n in names if n != name]
        files.append(plot_metric(rows, name, present,
                                 folder / f"metrics_vs_{_file_part(name)}.png",
                                 others=others))
    if len(numbers) >= 2:
        x, y = numbers[0], numbers[1]
        files.append(plot_map(rows, x, y, metric, folder /
                              f"map_{_file_part(x)}_{_file_part(y)}_{_file_part(metric)}.png"))
    return files


# ---------------------------------------------------------------------- approximations

CurveLike = Curve | tuple[str, str]


def draw_approximation(approximation: Approximation, curve: CurveLike, *,
                       title: str | None = None, points: int = 400):
    """Draw an approximation like thesis Figures 5.1-5.6, as a figure.

    The curve is dashed, the approximation solid (one colour per piece),
    the partition points sigma(k_i) are solid dots; the axes are equal.

    Parameters
    ----------
    approximation : Approximation
        What to draw.
    curve : callable or (str, str)
        The approximated curve: the vectorized function or the two
        expressions given to :func:`approximate`.
    title : str, optional
        Figure title; by default the method, tolerance and degrees.
    points : int, optional
        Plot points per piece.

    Returns
    -------
    matplotlib.figure.Figure
        Not attached to pyplot (no GUI backend, no global state).
    """
    if isinstance(curve, tuple):
        curve = curve_from_expressions(*curve)
    figure = agg_figure((6.0, 6.0))
    axes = figure.add_subplot()
    l0, l1 = approximation.interval
    dense = np.linspace(l0, l1, points * len(approximation.pieces))
    exact = np.asarray(curve(dense), dtype=float)
    axes.plot(exact[0], exact[1], "k--", linewidth=1.0, label="curve", zorder=3)
    for i, piece in enumerate(approximation.pieces):
        p = piece.evaluate(np.linspace(piece.l0, piece.l1, points))
        axes.plot(p[0], p[1], "-", linewidth=1.8, color=f"C{i % 10}",
                  label="approximation" if i == 0 else None)
    knots = np.asarray(curve(approximation.breakpoints), dtype=float)
    axes.plot(knots[0], knots[1], "ko", markersize=5, label="partition points", zorder=4)
    axes.set_aspect("equal", adjustable="datalim")
    axes.set_xlabel("x")
    axes.set_ylabel("y")
    axes.grid(True, linewidth=0.3)
    axes.legend(loc="best", fontsize="small")
    if title is None:
        title = (f"{approximation.method}, eps = {approximation.tol:g}, "
                 f"N = {', '.join(map(str, approximation.degrees))}")
    axes.set_title(title, fontsize="medium")
    return figure


def plot_approximation(approximation: Approximation, curve: CurveLike,
                       output: str | os.PathLike[str], *, title: str | None = None,
                       points: int = 400) -> FilePath:
    """Write :func:`draw_approximation`'s figure to ``output`` (format from the suffix).

    Returns
    -------
    pathlib.Path
        The file written.
    """
    figure = draw_approximation(approximation, curve, title=title, points=points)
    return write_figure(figure, output, dpi=120)
