"""Result files: the contract's CSV, path-error analysis and plots."""
from __future__ import annotations

import csv
import os
import sys
from pathlib import Path as FilePath
from typing import Callable, Sequence

import numpy as np

from .controllers.paths import Path
from .metrics import closest_points, path_speed
from .ssp.master import SimulationResult
from .ssp.output_files import open_output, write_figure

__all__ = ["write_csv", "read_csv", "read_csv_strings", "path_distance", "tangential_speed",
           "plot_result"]


_INTEGER_TYPES = ("Integer", "Enumeration", "Boolean")


def write_csv(result: SimulationResult, path: str | os.PathLike) -> FilePath:
    """Write the result as the contract's CSV (``time``, ``comp.var``, ...).

    Real values are written as Python's shortest round-trip ``repr``;
    Integer and Enumeration values as integers, Booleans as 0 or 1 (their
    types are the result's :attr:`~SimulationResult.types`). String outputs
    follow the numeric columns, always in double quotes (a quote inside
    doubled, as CSV does), so that a String "1" is not the number 1; their
    header names are not quoted.

    The file is written next to its destination and renamed into place, so
    an interrupted write never leaves a truncated file behind; a device, a
    FIFO or a symbolic link is written through, never replaced
    (:func:`pathfollow.ssp.output_files.open_output`). ``"-"`` is the
    standard output.

    Parameters
    ----------
    result : SimulationResult
        Columns and rows to write (all rows reached, also after a failure).
    path : path-like
        Destination file, or ``"-"``.

    Returns
    -------
    pathlib.Path
    """
    path = FilePath(path)
    if str(path) == "-":
        _write_rows(result, sys.stdout)
        sys.stdout.flush()
        return path
    with open_output(path) as handle:
        _write_rows(result, handle)
    return path


def _write_rows(result: SimulationResult, handle) -> None:
    integers = [k for k, name in enumerate(result.columns)
                if result.types.get(name, "Real") in _INTEGER_TYPES]
    texts = list(result.strings.values())
    csv.writer(handle).writerow([*result.columns, *result.strings])
    # Numbers unquoted (floats as repr), every str quoted.
    writer = csv.writer(handle, quoting=csv.QUOTE_NONNUMERIC)
    for k, row in enumerate(result.rows.tolist()):
        for j in integers:
            row[j] = int(row[j])
        writer.writerow([*row, *(values[k] for values in texts)])


def _read_fields(path: str | os.PathLike) -> tuple[list[str], list[list[float | str]]]:
    with open(path, newline="") as handle:
        columns = next(csv.reader(handle))
        # Unquoted fields are numbers, quoted ones (String outputs) text.
        rows = list(csv.reader(handle, quoting=csv.QUOTE_NONNUMERIC))
    return columns, rows


def read_csv(path: str | os.PathLike) -> tuple[list[str], np.ndarray]:
    """Read a result CSV back: ``(columns, rows)`` of its numeric columns.

    Integer and Boolean columns come back as floats (exactly); String
    columns (quoted values) are left out, :func:`read_csv_strings` reads
    them.
    """
    columns, rows = _read_fields(path)
    keep = [k for k in range(len(columns)) if not rows or not isinstance(rows[0][k], str)]
    table = np.array([[row[k] for k in keep] for row in rows], dtype=float)
    return [columns[k] for k in keep], table.reshape(-1, len(keep))


def read_csv_strings(path: str | os.PathLike) -> dict[str, list[str]]:
    """Read the String columns of a result CSV: name -> one value per row."""
    columns, rows = _read_fields(path)
    if not rows:
        return {}
    return {name: [row[k] for row in rows] for k, name in enumerate(columns)
            if isinstance(rows[0][k], str)}


def path_distance(path: Path, px: Sequence[float], py: Sequence[float]) -> np.ndarray:
    """Return the distance of each output point to the closest point it follows.

    The projection is warm-started from the previous point, as a robot's
    controller would do, after a global search for the first point: within
    the tubular neighbourhood of the path this is the point-to-set distance
    (:func:`pathfollow.metrics.path_error`, which searches globally at every
    point), outside it a local minimum. Computed by
    :func:`pathfollow.metrics.closest_points` with ``exact=False``.

    Parameters
    ----------
    path : controllers.paths.Path
        The path.
    px, py : sequence of float, shape (n,)
        Output-point trajectory.

    Returns
    -------
    ndarray, shape (n,)
    """
    return closest_points(path, px, py, exact=False).distance


def tangential_speed(path: Path, time: Sequence[float], px: Sequence[float],
                     py: Sequence[float]) -> np.ndarray:
    """Return the speed along the path, d(arc length of projection)/dt.

    Parameters
    ----------
    path : controllers.paths.Path
        The path.
    time, px, py : sequence of float, shape (n,)
        Time and output-point trajectory.

    Returns
    -------
    ndarray, shape (n,)
        Central differences of the arc length ``eta1`` of the closest point
        followed as :func:`path_distance` follows it
        (:func:`pathfollow.metrics.path_speed`).
    """
    return path_speed(time, closest_points(path, px, py, exact=False).eta1)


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
    import matplotlib
    matplotlib.use("Agg")  # files only: the machines have no screen
    import matplotlib.pyplot as plt

    t = result.column("time")
    px, py = result.column("plant.px"), result.column("plant.py")
    dynamic = "controller.eta2" in result.columns
    exact_matrix = "controller.d11" in result.columns
    neglected = "controller.neglected" in result.columns
    rows = (3 if dynamic else 2) + (exact_matrix or neglected)
    fig = plt.figure(figsize=(12, 4.2 * rows))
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
    if dynamic:
        eta1, eta2 = result.column("controller.eta1"), result.column("controller.eta2")
        ax.plot(t, eta2, label="eta2 (speed along the path)")
        if speed_ref is not None:
            ax.plot(t, np.broadcast_to(speed_ref(t, eta1), t.shape), "k--", lw=1,
                    label="eta2 reference")
    elif path is not None:
        ax.plot(t, tangential_speed(path, t, px, py), label="speed along the path")
    ax.set_xlabel("t [s]")
    ax.set_title("speed")
    ax.legend(loc="best")

    if dynamic:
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
    try:
        return write_figure(fig, output, dpi=110)
    finally:
        plt.close(fig)
