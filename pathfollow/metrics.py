"""Controller-independent metrics of a run: path error, speed, commands.

Every figure here is computed from what any controller and plant of the
project record, the output point ``(plant.px, plant.py)``, the commands
``controller.v`` and ``controller.omega`` and ``time``, and from the path
itself, never from a controller's own diagnostics (``xi``, ``eta``, ...),
so laws of different families (transverse feedback, sliding mode, pure
pursuit, a trajectory tracker) are measured by one and the same yardstick.

Definitions (``t_0 .. t_N`` the recorded times, ``T_s`` the settling time,
``W = {k : t_k >= T_s}`` the settled window, ``[t_a, t_b]`` its first and
last time):

- **path error** ``e_k = dist((px_k, py_k), {sigma(l) : l in [l0, l1]})``,
  the point-to-set distance (:func:`closest_points`);
- **RMS** of a sampled signal ``x`` over ``W``:
  ``sqrt(trapz(x^2, t) / (t_b - t_a))``, the time average of the
  trapezoidal interpolant (``|x|`` of the one sample if ``W`` has one);
  **max** ``max_{k in W} |x_k|``;
- **time to stay below** ``c``: ``inf {t : e(s) < c for all s in [t, t_N]}``
  for the interpolant ``e(s)`` of the samples that is linear in ``log e``
  (exact for exponential convergence, linear where a sample is 0); NaN if
  ``e_N >= c`` (never), ``t_0`` if every sample is below;
- **speed along the path** ``eta2 = d eta1 / dt``, ``eta1`` the arc length
  of the closest point (continuous over the laps of a closed path),
  differentiated by second-order central differences (:func:`numpy.gradient`);
  the **speed error** is ``eta2 - speed_ref(t, eta1)``;
- **total variation of omega per second**
  ``sum_{k, k+1 in W} |omega_{k+1} - omega_k| / (t_b - t_a)``: a
  discontinuous (chattering) command scores about its switching amplitude
  times twice its switching frequency, a smooth one its mean ``|d omega/dt|``;
- **peak commands** ``max_k |v_k|`` and ``max_k |omega_k|`` over the whole run.

The settling time defaults to the middle of the run (:func:`default_settle_time`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike

from .controllers.paths import Path

__all__ = ["ClosestPoints", "Metrics", "closest_points", "path_error", "path_speed",
           "default_settle_time", "settled", "rms", "peak", "time_to_stay_below",
           "first_time_below", "total_variation_rate", "compute_metrics", "THRESHOLDS"]

THRESHOLDS = (1e-2, 1e-3)
"""Path-error levels [m] whose time to stay below is reported."""

SpeedReference = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""``speed_ref(t, eta1)`` for arrays (:func:`pathfollow.scenarios.speed_reference`)."""

_SAME_DISTANCE = 1e-12
"""Relative margin within which the followed closest point is kept over the
global search's (two projections on the same local minimum agree to
rounding; the followed one keeps the parameter continuous)."""


# eq=False: ndarray fields make a generated __eq__ ambiguous.
@dataclass(frozen=True, eq=False)
class ClosestPoints:
    """The closest points of a trajectory on a path.

    Attributes
    ----------
    distance : ndarray, shape (n,)
        Distance of each point to the path (NaN for a non-finite point).
    l : ndarray, shape (n,)
        Curve parameter of the closest point; continuous (unwrapped) over
        the laps of a closed path.
    eta1 : ndarray, shape (n,)
        Arc length of the closest point from ``sigma(l0)`` (eq. 3.20),
        continuous likewise.
    """

    distance: np.ndarray
    l: np.ndarray
    eta1: np.ndarray


def _unwrap_near(path: Path, l: float, near: float | None) -> float:
    """``l`` shifted by whole periods of a closed path to lie nearest ``near``."""
    if path.period is None or near is None:
        return l
    return l + path.period * round((near - l) / path.period)


def closest_points(path: Path, px: ArrayLike, py: ArrayLike, *,
                   exact: bool = True) -> ClosestPoints:
    """Project every point of a trajectory on the path.

    Parameters
    ----------
    path : controllers.paths.Path
        The path.
    px, py : array_like, shape (n,)
        Output-point trajectory.
    exact : bool
        True (default): the distance is the point-to-set distance, the
        global minimum over the curve, found by :meth:`Path.project_global`
        at every point; the closest point followed from the previous one
        (warm-started, as a controller follows it) is kept when it is as
        close, so the parameter stays continuous, and the global one is
        taken (a jump) when it is closer. False: the followed closest point
        only, a controller's view (a local minimum once the robot leaves the
        tubular neighbourhood), about three times cheaper.

    Returns
    -------
    ClosestPoints

    Notes
    -----
    The first point is always projected globally. A global minimum on a
    closed path is shifted by whole periods next to the previous parameter,
    so ``eta1`` counts laps.
    """
    px = np.asarray(px, dtype=float)
    py = np.asarray(py, dtype=float)
    n = len(px)
    distance = np.full(n, np.nan)
    ls = np.full(n, np.nan)
    eta1 = np.full(n, np.nan)
    guess: float | None = None
    for k, point in enumerate(zip(px, py)):
        p = np.asarray(point, dtype=float)
        if not np.all(np.isfinite(p)):
            continue
        best = path.project(p, guess)
        if exact and guess is not None:
            found = path.project_global(p)
            if found.distance < best.distance * (1.0 - _SAME_DISTANCE) - _SAME_DISTANCE:
                best = found
        l = _unwrap_near(path, best.l, guess)
        distance[k], ls[k] = best.distance, l
        eta1[k] = path.arc_length(l)
        guess = l
    return ClosestPoints(distance, ls, eta1)


def path_error(path: Path, px: ArrayLike, py: ArrayLike) -> np.ndarray:
    """Return the point-to-set distance of each output point to the path.

    ``closest_points(path, px, py).distance``; see :func:`closest_points`.
    """
    return closest_points(path, px, py).distance


def path_speed(time: ArrayLike, eta1: ArrayLike) -> np.ndarray:
    """Return the speed along the path ``eta2 = d eta1 / dt``.

    Second-order central differences inside, one-sided at the ends
    (:func:`numpy.gradient`); a single sample has speed NaN.
    """
    time = np.asarray(time, dtype=float)
    eta1 = np.asarray(eta1, dtype=float)
    if len(time) < 2:
        return np.full(len(time), np.nan)
    return np.gradient(eta1, time)


def default_settle_time(time: ArrayLike) -> float:
    """Return the default settling time: the middle of the run.

    The thesis's runs converge within their first quarter (the scenario
    table's times below 1e-3 are 3-5 s of 20-40 s), and a comparison
    asks for a steady-state window the same for every controller and long
    enough to average chattering over many periods: half the run is both,
    for any stop time, without knowing the laws. ``--settle-time`` sets it.
    """
    time = np.asarray(time, dtype=float)
    if len(time) == 0:
        return math.nan
    return float(time[0] + 0.5 * (time[-1] - time[0]))


def settled(time: ArrayLike, settle_time: float) -> np.ndarray:
    """Return the mask of the settled window, ``t_k >= settle_time``.

    A sample within 1e-9 relative of the settling time belongs to the
    window (``t_k = t0 + k h`` is rarely the decimal it prints as).
    """
    time = np.asarray(time, dtype=float)
    return time >= settle_time - 1e-9 * max(1.0, abs(settle_time))


def rms(time: ArrayLike, values: ArrayLike) -> float:
    """Return the RMS of a sampled signal, time-weighted (trapezoidal).

    ``sqrt(trapz(x^2, t) / (t_b - t_a))``; ``|x|`` for one sample (or a
    window of zero duration); NaN for none.
    """
    time = np.asarray(time, dtype=float)
    values = np.asarray(values, dtype=float)
    if len(values) == 0:
        return math.nan
    duration = float(time[-1] - time[0]) if len(time) > 1 else 0.0
    if duration <= 0.0:
        return float(np.sqrt(np.mean(values ** 2)))
    squares = values ** 2
    area = float(np.sum(0.5 * (squares[1:] + squares[:-1]) * np.diff(time)))
    return math.sqrt(area / duration)


def peak(values: ArrayLike) -> float:
    """Return ``max |x_k|`` (NaN for no samples or a NaN among them)."""
    values = np.asarray(values, dtype=float)
    return float(np.max(np.abs(values))) if len(values) else math.nan


def time_to_stay_below(time: ArrayLike, error: ArrayLike, threshold: float) -> float:
    """Return the first time after which the error stays below a threshold.

    Parameters
    ----------
    time, error : array_like, shape (n,)
        Sampled error (non-negative).
    threshold : float
        The level ``c > 0``.

    Returns
    -------
    float
        ``inf {t : e(s) < c for all s in [t, t_N]}`` for the interpolant
        of the samples linear in ``log e`` (so exact for ``e = a exp(-b t)``);
        linear between a sample and a zero. ``t_0`` if every sample is below
        ``c``; NaN if the last one is not (it never settles below ``c`` in
        the run) or there are no samples. A NaN sample counts as not below.
    """
    time = np.asarray(time, dtype=float)
    error = np.asarray(error, dtype=float)
    if len(error) == 0:
        return math.nan
    above = np.flatnonzero(~(error < threshold))
    if above.size == 0:
        return float(time[0])
    j = int(above[-1])
    if j == len(error) - 1:
        return math.nan
    e0, e1 = float(error[j]), float(error[j + 1])
    t0, t1 = float(time[j]), float(time[j + 1])
    if not math.isfinite(e0):
        return t1
    if e1 > 0.0:
        fraction = math.log(e0 / threshold) / math.log(e0 / e1)
    else:
        fraction = (e0 - threshold) / e0
    return t0 + min(max(fraction, 0.0), 1.0) * (t1 - t0)


def first_time_below(time: ArrayLike, error: ArrayLike, threshold: float) -> float:
    """Return the first sample time at which the error is below a threshold.

    The *reaching* time (the error may leave again); NaN if it never is.
    Compare :func:`time_to_stay_below`.
    """
    time = np.asarray(time, dtype=float)
    below = np.flatnonzero(np.asarray(error, dtype=float) < threshold)
    return float(time[below[0]]) if below.size else math.nan


def total_variation_rate(time: ArrayLike, values: ArrayLike) -> float:
    """Return the total variation of a sampled signal per unit time.

    ``sum |x_{k+1} - x_k| / (t_b - t_a)``; NaN for fewer than two samples.
    A square wave of amplitude ``A`` (between ``-A`` and ``A``) and
    frequency ``f`` scores ``4 A f``; ``sin(w t)`` scores ``2 w / pi``.
    """
    time = np.asarray(time, dtype=float)
    values = np.asarray(values, dtype=float)
    if len(values) < 2 or not time[-1] > time[0]:
        return math.nan
    return float(np.sum(np.abs(np.diff(values))) / (time[-1] - time[0]))


@dataclass(frozen=True)
class Metrics:
    """The common figures of one run (definitions: module docstring).

    Attributes
    ----------
    settle_time : float
        Start of the settled window [s].
    end_time : float
        Last recorded time [s] (the stop time unless the run stopped early).
    path_error_rms, path_error_max : float
        Path error after settling [m].
    thresholds : tuple of float
        Error levels [m] of ``times_below``.
    times_below : tuple of float
        Time to stay below each threshold [s]; NaN: never.
    speed_error_rms, speed_error_max : float or None
        ``eta2 - speed_ref`` after settling [m/s]; None without a reference.
    omega_variation : float
        Total variation of omega per second after settling (omega's unit per s).
    max_abs_v, max_abs_omega : float
        Peak commands over the whole run.
    """

    settle_time: float
    end_time: float
    path_error_rms: float
    path_error_max: float
    thresholds: tuple[float, ...]
    times_below: tuple[float, ...]
    speed_error_rms: float | None
    speed_error_max: float | None
    omega_variation: float
    max_abs_v: float
    max_abs_omega: float

    def time_below(self, threshold: float) -> float:
        """Return the time to stay below ``threshold`` (one of ``thresholds``)."""
        return self.times_below[self.thresholds.index(threshold)]


def compute_metrics(time: ArrayLike, px: ArrayLike, py: ArrayLike,
                    v: ArrayLike, omega: ArrayLike, path: Path,
                    speed_ref: SpeedReference | None = None,
                    settle_time: float | None = None,
                    thresholds: Sequence[float] = THRESHOLDS,
                    closest: ClosestPoints | None = None) -> Metrics:
    """Compute the common metrics of one run.

    Parameters
    ----------
    time : array_like, shape (n,)
        Recorded times, increasing.
    px, py : array_like, shape (n,)
        The plant's output point.
    v, omega : array_like, shape (n,)
        The controller's commands.
    path : controllers.paths.Path
        The path the error is measured to.
    speed_ref : callable, optional
        ``speed_ref(t, eta1)``; the speed error is None without it.
    settle_time : float, optional
        Start of the settled window; :func:`default_settle_time` when None.
    thresholds : sequence of float
        Levels for the time to stay below (default 1e-2 and 1e-3 m).
    closest : ClosestPoints, optional
        ``closest_points(path, px, py)`` if already computed.

    Returns
    -------
    Metrics
    """
    time = np.asarray(time, dtype=float)
    v = np.asarray(v, dtype=float)
    omega = np.asarray(omega, dtype=float)
    if closest is None:
        closest = closest_points(path, px, py)
    if settle_time is None:
        settle_time = default_settle_time(time)
    window = settled(time, settle_time)
    tw = time[window]
    error = closest.distance
    speed_rms = speed_max = None
    if speed_ref is not None:
        eta2 = path_speed(time, closest.eta1)
        speed_error = eta2 - np.broadcast_to(speed_ref(time, closest.eta1), time.shape)
        speed_rms = rms(tw, speed_error[window])
        speed_max = peak(speed_error[window])
    return Metrics(
        settle_time=float(settle_time),
        end_time=float(time[-1]) if len(time) else math.nan,
        path_error_rms=rms(tw, error[window]),
        path_error_max=peak(error[window]),
        thresholds=tuple(float(c) for c in thresholds),
        times_below=tuple(time_to_stay_below(time, error, c) for c in thresholds),
        speed_error_rms=speed_rms,
        speed_error_max=speed_max,
        omega_variation=total_variation_rate(tw, omega[window]),
        max_abs_v=peak(v),
        max_abs_omega=peak(omega),
    )
