"""The comparison metrics on synthetic trajectories with known answers."""
from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.optimize

from pathfollow import metrics
from pathfollow.controllers.paths import Path, PathSpec
from pathfollow.results import path_distance, tangential_speed

TWO_PI = 2 * math.pi
H = 0.01


@pytest.fixture(scope="module")
def circle() -> Path:
    return Path(PathSpec("cos(l)", "sin(l)", "x**2 + y**2 - 1", 0.0, TWO_PI, True))


@pytest.fixture(scope="module")
def axis() -> Path:
    """The x axis on [-10, 30] (open)."""
    return Path(PathSpec("l", "0", "", -10.0, 30.0))


@pytest.fixture(scope="module")
def parabola() -> Path:
    return Path(PathSpec("l", "l**2", "", -2.0, 2.0))


def grid(stop: float, h: float = H) -> np.ndarray:
    return np.arange(round(stop / h) + 1) * h


def spiral(t: np.ndarray, a: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """A point at radius 1 + a exp(-t), angle t: error a exp(-t), eta1 = t."""
    r = 1.0 + a * np.exp(-t)
    return r * np.cos(t), r * np.sin(t)


# ------------------------------------------------------------- closest points

def test_spiral_onto_the_circle_error_and_laps(circle):
    t = grid(20.0)
    px, py = spiral(t)
    found = metrics.closest_points(circle, px, py)
    np.testing.assert_allclose(found.distance, 0.1 * np.exp(-t), rtol=1e-9, atol=1e-14)
    # three laps and more: eta1 continues over the seam
    np.testing.assert_allclose(found.eta1, t, atol=1e-9)
    np.testing.assert_allclose(found.l, t, atol=1e-9)
    np.testing.assert_allclose(metrics.path_speed(t, found.eta1), 1.0, atol=1e-6)


def test_point_to_set_distance_beyond_an_open_end(axis):
    px = np.array([35.0, 31.0, -12.0])
    py = np.array([0.0, 4.0, 0.0])
    d = metrics.path_error(axis, px, py)
    np.testing.assert_allclose(d, [5.0, math.hypot(1.0, 4.0), 2.0], rtol=1e-12)


def test_global_search_leaves_a_followed_local_minimum(parabola):
    """A point sliding at height 2 from beside the right branch of y = x^2 to
    beside the left: the followed closest point stays on the right branch
    (a local minimum, at x = 1 at the end), the point-to-set distance jumps
    to the left branch."""
    a = np.linspace(1.6, -1.0, 261)
    y = np.full_like(a, 2.0)
    exact = metrics.closest_points(parabola, a, y)
    followed = metrics.closest_points(parabola, a, y, exact=False)
    dense = np.linspace(-2.0, 2.0, 40_001)
    brute = []
    for p in a:
        k = int(np.argmin(np.hypot(dense - p, dense ** 2 - 2.0)))
        best = scipy.optimize.minimize_scalar(
            lambda x: math.hypot(x - p, x * x - 2.0), method="bounded",
            bounds=(dense[max(k - 1, 0)], dense[min(k + 1, len(dense) - 1)]),
            options={"xatol": 1e-12})
        brute.append(best.fun)
    np.testing.assert_allclose(exact.distance, brute, atol=1e-8)
    assert followed.l[-1] == pytest.approx(1.0, abs=1e-9)          # the local minimum
    assert followed.distance[-1] == pytest.approx(math.sqrt(5.0), abs=1e-9)
    assert exact.l[-1] == pytest.approx((-2 - math.sqrt(12)) / 4, abs=1e-9)
    assert np.all(exact.distance <= followed.distance + 1e-12)
    # results.path_distance is the followed (controller's) distance, same code
    np.testing.assert_array_equal(path_distance(parabola, a, y), followed.distance)


def test_non_finite_points_have_no_distance(circle):
    found = metrics.closest_points(circle, [1.1, math.nan, 1.2], [0.0, 0.0, 0.0])
    assert found.distance[0] == pytest.approx(0.1) and math.isnan(found.distance[1])
    assert found.distance[2] == pytest.approx(0.2)


def test_tangential_speed_is_the_path_speed_of_the_followed_point(circle):
    t = grid(8.0)
    px, py = spiral(t)
    np.testing.assert_allclose(tangential_speed(circle, t, px, py), 1.0, atol=1e-6)


# ------------------------------------------------------------ signal figures

def test_rms_is_time_weighted():
    t = grid(TWO_PI * 3, h=TWO_PI / 600)
    assert metrics.rms(t, np.sin(t)) == pytest.approx(1 / math.sqrt(2), rel=1e-9)
    assert metrics.rms(t, np.full_like(t, -0.3)) == pytest.approx(0.3, rel=1e-12)
    assert metrics.rms([2.0], [-0.5]) == 0.5
    assert math.isnan(metrics.rms([], []))


def test_time_to_stay_below_piecewise_log_linear():
    """log10 e falls from 0 (slope -1) to -2.5 at t = 2.5, rises to -1 at
    3.5, falls with slope -2: it stays below 1e-2 from t = 4 and below 1e-3
    from t = 4.5, though it first dips below 1e-2 just after t = 2."""
    t = grid(6.0)
    log_e = np.where(t < 2.5, -t, np.where(t < 3.5, -2.5 + 1.5 * (t - 2.5),
                                           -1.0 - 2.0 * (t - 3.5)))
    e = 10.0 ** log_e
    assert metrics.time_to_stay_below(t, e, 1e-2) == pytest.approx(4.0, abs=1e-9)
    assert metrics.time_to_stay_below(t, e, 1e-3) == pytest.approx(4.5, abs=1e-9)
    assert metrics.first_time_below(t, e, 1e-2) == pytest.approx(2.01, abs=1e-9)


def test_time_to_stay_below_between_samples_is_exact_for_exponential_decay():
    t = grid(10.0, h=0.1)
    e = 0.1 * np.exp(-t)
    assert metrics.time_to_stay_below(t, e, 1e-2) == pytest.approx(math.log(10), abs=1e-12)
    assert metrics.time_to_stay_below(t, e, 1e-3) == pytest.approx(math.log(100), abs=1e-12)


def test_time_to_stay_below_never_always_and_zero():
    t = grid(2.0)
    assert math.isnan(metrics.time_to_stay_below(t, np.full_like(t, 0.3), 1e-2))
    assert math.isnan(metrics.first_time_below(t, np.full_like(t, 0.3), 1e-2))
    assert metrics.time_to_stay_below(t, np.full_like(t, 1e-4), 1e-2) == 0.0
    # rises above at the last sample: never
    e = np.full_like(t, 1e-4)
    e[-1] = 1.0
    assert math.isnan(metrics.time_to_stay_below(t, e, 1e-2))
    # exactly zero after a sample above: linear between them
    e = np.zeros_like(t)
    e[:101] = 0.04                       # up to t = 1.00
    assert metrics.time_to_stay_below(t, e, 1e-2) == pytest.approx(1.0075, abs=1e-12)
    # a NaN sample counts as not below
    e = np.full_like(t, 1e-4)
    e[150] = math.nan
    assert metrics.time_to_stay_below(t, e, 1e-2) == pytest.approx(t[151])


def test_total_variation_of_a_square_wave_and_a_sine():
    t = grid(10.0)
    amplitude, frequency = 0.5, 1.0
    # switches at t = 0.375 + 0.5 m, never on a sample
    square = amplitude * (-1.0) ** np.floor(2 * frequency * t + 0.25)
    window = metrics.settled(t, 5.0)
    rate = metrics.total_variation_rate(t[window], square[window])
    assert rate == pytest.approx(4 * amplitude * frequency, rel=1e-9)   # 10 jumps of 1 in 5 s
    ts = grid(TWO_PI * 4, h=TWO_PI / 4000)
    w = 1.0
    assert metrics.total_variation_rate(ts, np.sin(w * ts)) == pytest.approx(2 * w / math.pi,
                                                                           rel=1e-6)
    assert math.isnan(metrics.total_variation_rate([1.0], [2.0]))


def test_settled_window_includes_the_sample_at_the_settle_time():
    t = np.arange(101) * 0.03           # t[11] is 0.32999999999999996
    window = metrics.settled(t, 0.33)
    assert t[11] < 0.33 and window.sum() == 90 and window[11] and not window[10]
    assert metrics.default_settle_time(t) == pytest.approx(1.5)


# ------------------------------------------------------------- all together

def test_metrics_of_the_spiral(circle):
    t = grid(20.0)
    px, py = spiral(t)
    omega = np.where(t < 10.0, 2.0, -1.0 + 0.1 * np.sin(t))
    v = np.full_like(t, 1.0)
    v[3] = -1.5
    m = metrics.compute_metrics(t, px, py, v, omega, circle,
                                speed_ref=lambda tt, eta1: 0.5 + 0.0 * tt)
    ts, tn = 10.0, 20.0
    assert m.settle_time == pytest.approx(ts) and m.end_time == pytest.approx(tn)
    expected_rms = math.sqrt(0.01 * (math.exp(-2 * ts) - math.exp(-2 * tn)) / (2 * (tn - ts)))
    assert m.path_error_rms == pytest.approx(expected_rms, rel=1e-4)
    assert m.path_error_max == pytest.approx(0.1 * math.exp(-ts), rel=1e-9)
    assert m.time_below(1e-2) == pytest.approx(math.log(10), abs=1e-6)
    assert m.time_below(1e-3) == pytest.approx(math.log(100), abs=1e-6)
    assert m.speed_error_rms == pytest.approx(0.5, abs=1e-6)
    assert m.speed_error_max == pytest.approx(0.5, abs=1e-6)
    # 0.1 sin(t) on [10, 20]: down to -0.1 (t ~ 11.0), up to 0.1 (14.1), down to -0.1
    # (17.3), up to 0.1 sin(20)
    exact_tv = 0.1 * ((math.sin(10.0) + 1.0) + 2.0 + 2.0 + (math.sin(20.0) + 1.0))
    assert m.omega_variation == pytest.approx(exact_tv / 10.0, rel=1e-3)
    assert m.max_abs_v == 1.5 and m.max_abs_omega == 2.0


def test_speed_error_against_a_reference_in_arc_length(circle):
    t = grid(12.0)
    px, py = spiral(t)
    m = metrics.compute_metrics(t, px, py, np.ones_like(t), np.zeros_like(t), circle,
                                speed_ref=lambda tt, eta1: eta1 / 10.0, settle_time=2.0)
    # error 1 - t/10 on [2, 12]: from 0.8 down to -0.2
    assert m.speed_error_max == pytest.approx(0.8, abs=1e-6)
    exact = math.sqrt(((0.8 ** 3) + 0.2 ** 3) / 3 * 10 / 10.0)   # sqrt(int (1-t/10)^2 dt / 10)
    assert m.speed_error_rms == pytest.approx(exact, rel=1e-5)
    assert m.omega_variation == 0.0


def test_metrics_of_a_constant_offset_from_a_line(axis):
    t = grid(10.0)
    px, py = t - 5.0, np.full_like(t, -0.3)
    m = metrics.compute_metrics(t, px, py, np.ones_like(t), np.zeros_like(t), axis)
    assert m.path_error_rms == pytest.approx(0.3, rel=1e-12)
    assert m.path_error_max == pytest.approx(0.3, rel=1e-12)
    assert all(math.isnan(x) for x in m.times_below)
    assert m.speed_error_rms is None and m.speed_error_max is None
    assert m.settle_time == pytest.approx(5.0)
