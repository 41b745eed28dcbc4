"""The native runtime's hand-written C, function by function, against its Python twin.

Each C function of ``fmus/native/runtime`` that mirrors a Python function
is called through a compiled shim (:mod:`native_twins`: the export's own
tables and flags) on randomized inputs (numpy's default_rng, fixed seeds)
and on the edges of its domain and of each of its branches, and compared
with the Python. The bar is written per function: *bit for bit* (signed
zeros told apart, NaN with NaN) where the C does the Python's operations in
the Python's order; otherwise a stated tolerance and why. The whole-run
comparisons (test_native_export, 1e-9 over a scenario) stay the bar of the
FMUs; these tests say which function moved when a run moves. spline.c's
``spline_value`` is compared bit for bit in test_native_waypoints, through
the same shims; the law families' files (law_*.c, transversal.c) over whole
runs only, but for the hold and the report of path_law.c, reached here
through UnicycleTFL's export.
"""
from __future__ import annotations

import ast
import bisect
import importlib
import math
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import native_twins
from native_twins import TwinError, same_double
from pathfollow.controllers import policy
from pathfollow.controllers.errors import ParameterError, PathError
from pathfollow.controllers.gains import (MAX_POLE, chain_gains, chain_poles,
                                          chain_poles_within, chain_stable)
from pathfollow.controllers.geometric import wrap_angle
from pathfollow.controllers.path_law import _Point
from pathfollow.controllers.sliding_mode import UnicycleSlidingMode
from pathfollow.controllers.tfl import UnicycleTFL
from pathfollow.plants import integrate
from pathfollow.plants.car import CAR
from pathfollow.plants.trailer import TRAILER
from pathfollow.plants.unicycle import UNICYCLE, flow

pytestmark = pytest.mark.integration

TINY = 5e-324
"""The smallest subnormal double."""
HUGE = sys.float_info.max
EDGES = [0.0, -0.0, TINY, -TINY, 2.2250738585072014e-308, -2.2250738585072014e-308,
         1e-300, -1e-300, 1e-160, 1.0, -1.0, 0.5, 3.0, -7.25, 1e150, -1e154, 1e300, HUGE,
         -HUGE, math.inf, -math.inf, math.nan]
"""Zeros of both signs, subnormals, the smallest normal, squares that under- and overflow,
the largest double, infinities, NaN."""

CURVES = {
    # a closed ellipse (curvature 2 at the ends of its major axis, 1/4 at the minor's)
    "ellipse": {"path_x": "2*cos(l)", "path_y": "sin(l)", "path_l0": 0.0,
                "path_l1": 2.0 * math.pi, "path_closed": True},
    # an open sine: the projection clamps at its ends, the arc length integrates beyond them
    "sine": {"path_x": "l", "path_y": "sin(l)", "path_l0": -3.0, "path_l1": 5.0,
             "path_closed": False},
}
TFL = {"path_x": "2*cos(l)", "path_y": "sin(l)", "v_nominal": 0.8, "k1": -4.0, "k2": -4.0}
CENTRES = {
    # the centres of curvature of the vertices, where the distance is flat to fourth order
    # in l (the closest point is unique but ill-conditioned), the centre, and beside them
    "ellipse": [(1.5, 0.0), (-1.5, 0.0), (0.0, -3.0), (0.0, 3.0), (0.0, 0.0), (1.4999, 0.0),
                (1.5, 1e-7), (-1.5000001, -1e-9), (1e-12, 2.9999)],
    "sine": [(0.5 * math.pi, 0.0), (-0.5 * math.pi, 0.0), (1.5 * math.pi, 0.0),
             (0.5 * math.pi + 1e-6, 1e-4), (-3.5, 0.5), (5.5, -2.0)],
}
HOLDS = {
    # the implicit form given: the law does not project
    "average": {"path_implicit": "x**2/4 + y**2 - 1"},
    # the distance form (signed distance through the closest point): the law projects
    "midpoint-delayed": {"path_implicit": "", "path_implicit_method": "distance"},
}
"""A hold of UnicycleTFL on the ellipse, with the form it runs with."""


def _tfl_params(hold: str) -> dict[str, Any]:
    return {**TFL, **HOLDS[hold], "hold": hold}


class Twins:
    """The compiled shims and the Python objects whose tables they were printed from."""

    def __init__(self, folder) -> None:
        self.laws = {name: UnicycleSlidingMode(params) for name, params in CURVES.items()}
        self.tfl = {hold: UnicycleTFL(_tfl_params(hold)) for hold in HOLDS}
        sources = {"base": native_twins.base_source(),
                   **{name: native_twins.path_source(law) for name, law in self.laws.items()},
                   "Car": native_twins.plant_source(CAR),
                   "Trailer": native_twins.plant_source(TRAILER),
                   "Unicycle": native_twins.plant_source(UNICYCLE)}
        self.tfl_vr = {}
        for hold in HOLDS:
            sources[f"tfl-{hold}"], self.tfl_vr[hold] = native_twins.law_shim_source(
                UnicycleTFL, _tfl_params(hold))
        self.shims = native_twins.build(sources, folder)
        self.base = self.shims["base"]


@pytest.fixture(scope="session")
def twins(tmp_path_factory) -> Twins:
    """Every shim, built once per session: the laws, their tables printed, one compiler
    per shim side by side (about 5 s of CPU in all)."""
    return Twins(tmp_path_factory.mktemp("native-twins"))


def _differences(pairs: list[tuple[Any, Any, Any]]) -> list[tuple[Any, Any, Any]]:
    """The (input, C, Python) triples whose C and Python results are not the same double."""
    return [(x, c, p) for x, c, p in pairs if not same_double(c, p)]


def _magnitudes(rng: np.random.Generator, n: int, low: float = -320.0,
                high: float = 308.0) -> np.ndarray:
    """Signed numbers spread over the exponent range 10**low .. 10**high."""
    return rng.choice([-1.0, 1.0], n) * 10.0 ** rng.uniform(low, high, n)


# -- base.h ----------------------------------------------------------------------------------

def test_py_hypot_is_math_hypot_bit_for_bit(twins):
    """py_hypot is CPython 3.11's vector_norm for two coordinates, operation for operation:
    bit for bit, at every scale (also where the C library's hypot differs by an ulp)."""
    rng = np.random.default_rng(1)
    a, b = _magnitudes(rng, 3000), _magnitudes(rng, 3000)
    near = rng.normal(size=(3000, 2)) * 10.0 ** rng.uniform(-5, 5, (3000, 1))  # similar sizes
    pairs = [*zip(a, b), *map(tuple, near), *((x, y) for x in EDGES for y in EDGES)]
    got = [((x, y), twins.base.twin_py_hypot(x, y), math.hypot(x, y)) for x, y in pairs]
    assert not _differences(got)


def test_py_mod_is_python_float_modulo_bit_for_bit(twins):
    """py_mod is CPython's float_rem (fmod, then the sign of b and +0.0 for b > 0): bit for
    bit. b = 0 is left out: Python raises, and the runtime divides only by a period or a
    spline's length, both positive."""
    rng = np.random.default_rng(2)
    a = [*_magnitudes(rng, 2000, -320, 20), *rng.uniform(-50.0, 50.0, 2000)]
    b = [*_magnitudes(rng, 2000, -10, 10), *rng.choice([2.0 * math.pi, 8.0, -3.5, 0.1], 2000)]
    pairs = [*zip(a, b), *((x, y) for x in EDGES for y in EDGES if y != 0.0),
             *((k * 2.0 * math.pi, 2.0 * math.pi) for k in range(-4, 5)),
             *((-k * 0.1, 0.1) for k in range(10))]
    got = [((x, y), twins.base.twin_py_mod(x, y), x % y) for x, y in pairs]
    assert not _differences(got)


def test_bisect_right_is_bisect(twins):
    """bisect_right is bisect.bisect_right: the same index (exact), duplicates, both zeros,
    NaN (every comparison false: the end) and the ends included."""
    rng = np.random.default_rng(3)
    for size in (0, 1, 2, 7, 64, 257):
        a = np.sort(rng.choice([-0.0, 0.0, 1.0, 2.5, *rng.normal(size=8)], size)).tolist()
        xs = [*a, *(np.nextafter(v, math.inf) for v in a),
              *(np.nextafter(v, -math.inf) for v in a), *rng.normal(size=50), -0.0, 0.0,
              math.inf, -math.inf, math.nan]
        for x in xs:
            assert twins.base.bisect_right(a, float(x)) == bisect.bisect_right(a, float(x)), \
                (a, x)


# -- policy.c ----------------------------------------------------------------------------------

def test_saturate_and_clamp_bit_for_bit(twins):
    """saturate (fmin/fmax, NaN to 0) and clamp (Python's min(max(...)), NaN passed on) give
    the Python's doubles, signed zeros included."""
    rng = np.random.default_rng(4)
    values = [*EDGES, *rng.normal(size=200) * 10.0 ** rng.uniform(-3, 3, 200)]
    limits = [*EDGES, *np.abs(rng.normal(size=20))]
    got = [((v, m), twins.base.twin_saturate(v, m), policy.saturate(v, m))
           for v in values for m in limits]
    assert not _differences(got)
    bounds = [(-1.0, 1.0), (-0.0, 0.0), (0.0, -0.0), (0.0, 0.0), (-math.inf, 2.0), (3.0, -3.0),
              (math.nan, 1.0), (-1.0, math.nan), *rng.normal(size=(20, 2)).tolist()]
    got = [((v, low, high), twins.base.twin_clamp(v, low, high), min(max(v, low), high))
           for v in values for low, high in bounds]
    assert not _differences(got)


def test_steering_time_bit_for_bit(twins):
    """steering_time is max(STEERING_TIME, STEERING_STEPS * h) (the first where they tie or
    h is NaN), STEERING_TIME with no step: bit for bit, at the switch h = 0.005 and beyond."""
    steps = [0.005, np.nextafter(0.005, 0.0), np.nextafter(0.005, 1.0), 0.0, -0.0, -1.0, 1e-3,
             0.01, 0.05, 1.0, 1e300, math.inf, math.nan, TINY]
    got = [(h, twins.base.twin_steering_time(1, h), policy.steering_time(h)) for h in steps]
    got.append((None, twins.base.twin_steering_time(0, 0.3), policy.steering_time(None)))
    assert not _differences(got)


def test_limit_steering_bit_for_bit(twins):
    """limit_steering: the same limited rate and the same verdict, at, inside and beyond
    +-phi_max, for held-step time constants and the edges of omega."""
    rng = np.random.default_rng(5)
    phi_max = 1.2
    phis = [*rng.uniform(-1.3, 1.3, 60), phi_max, -phi_max, np.nextafter(phi_max, 0.0), 0.0,
            -0.0, 1.5]
    omegas = [*rng.normal(size=30) * 10.0 ** rng.uniform(-2, 3, 30), 0.0, -0.0, math.inf,
              -math.inf, math.nan, 1e300]
    times = [0.02, 0.08, 0.2]
    for phi in phis:
        for omega in omegas:
            for time in times:
                c = twins.base.limit_steering(phi, omega, phi_max, time)
                p = policy.limit_steering(phi, omega, phi_max, time)
                assert same_double(c[0], p[0]) and c[1] == p[1], (phi, omega, time, c, p)


def test_damped_solve_as_damped_solve(twins):
    """damped_solve: the exact inverse above margin_warn, damped least squares below it,
    both branches and the switch between them, singular and zero matrices.

    Bit for bit: the same operations, py_hypot as math.hypot, the damping's square a
    product on both sides."""
    rng = np.random.default_rng(6)
    margin_warn = 0.05
    cases = []
    for _ in range(3000):
        d = rng.normal(size=(2, 2)) * 10.0 ** rng.uniform(-6, 6)
        if rng.random() < 0.5:  # nearly singular: rows nearly parallel
            d[1] = d[0] * rng.normal() + rng.normal(size=2) * 10.0 ** rng.uniform(-12, -1)
        cases.append((d.tolist(), rng.normal(size=2).tolist()))
    theta = math.asin(margin_warn)  # margin = |sin(angle between the rows)|
    cases += [([[1.0, 0.0], [math.cos(a), math.sin(a)]], [1.0, -2.0])
              for a in (theta, np.nextafter(theta, 0.0), np.nextafter(theta, 1.0), 0.0, math.pi)]
    cases += [([[0.0, 0.0], [0.0, 0.0]], [1.0, 1.0]), ([[1.0, 2.0], [2.0, 4.0]], [1.0, 0.5]),
              ([[0.0, 0.0], [0.0, 3.0]], [0.0, -0.0]),
              ([[1e-300, 0.0], [0.0, 1e-300]], [1.0, 1.0])]
    branches = {True: 0, False: 0}
    for d, w in cases:
        c = twins.base.damped_solve(d, w, margin_warn)
        p = policy.damped_solve(d, w, margin_warn)
        branches[p[2] >= margin_warn] += 1
        assert all(map(same_double, c, p)), (d, w, c, p)
    assert min(branches.values()) > 500, branches


def _python_accepts(gains: list[float]) -> bool:
    """What chain_gains accepts as named gains."""
    names = [f"k{i + 1}" for i in range(len(gains))]
    try:
        chain_gains(dict(zip(names, gains)), names, "transversal", "Twin")
    except ParameterError:
        return False
    return True


def _c_accepts(twins: Twins, gains: list[float]) -> bool:
    """What transversal.c's check accepts: finite, Routh-Hurwitz stable, Schur-Cohn within."""
    return (all(map(math.isfinite, gains)) and twins.base.chain_stable(gains)
            and twins.base.chain_poles_within(gains, MAX_POLE))


def _gains(poles: np.ndarray) -> list[float]:
    """k with s^r - k_r s^(r-1) - ... - k_1 = prod (s - p)."""
    return [float(-c) for c in np.real(np.poly(poles))[:0:-1]]


def _chain_samples() -> list[list[float]]:
    """Random gains of every order and scale, gains built from poles near the imaginary
    axis and near |p| = MAX_POLE (within rounding of it too), and edge cases."""
    rng = np.random.default_rng(8)
    samples = []
    for r in (1, 2, 3, 4):
        for _ in range(300):  # unstructured gains, any sign, any scale
            samples.append((rng.normal(size=r) * 10.0 ** rng.uniform(-3, 6 * r / 2, r)).tolist())
        for _ in range(300):  # poles near a boundary, by construction
            n_pairs = int(rng.integers(0, r // 2 + 1))
            moduli = 10.0 ** rng.uniform(-2, 5.5, r - n_pairs)
            if rng.random() < 0.5:  # the fastest near MAX_POLE
                moduli[0] = MAX_POLE * (1.0 + rng.choice([-1, 1]) * 10.0 ** rng.uniform(-16, -2))
            tilt = rng.choice([-1.0, 1.0], r - n_pairs) * 10.0 ** rng.uniform(-6, 0, r - n_pairs)
            poles = []
            for k, (m, s) in enumerate(zip(moduli, tilt)):
                if k < n_pairs:  # a complex pair at angle just left or right of +-pi/2
                    angle = 0.5 * math.pi + s
                    poles += [m * complex(math.cos(angle), math.sin(angle)),
                              m * complex(math.cos(angle), -math.sin(angle))]
                else:
                    poles.append(-m if s < 0.5 or rng.random() < 0.8 else m)
            samples.append(_gains(np.array(poles[:r])))
        for e in 10.0 ** np.arange(-12.0, -1.0):  # a pole repeated r times at (1 - e) MAX_POLE
            samples.append(_gains(np.full(r, -(1.0 - e) * MAX_POLE)))
    samples += [[0.0], [-0.0], [-MAX_POLE], [-2.0 * MAX_POLE], [math.nan, -1.0], [-math.inf],
                [-1.0, 0.0], [0.0, -1.0], [-1.0, -2.0, -0.5], [-6.0, -11.0, -6.0],
                [-1.0, -1.0, -1.0, -1.0]]
    return samples


def test_chain_checks_are_chain_gains_verdict_bit_for_bit(twins):
    """chain_stable and chain_poles_within (tests on the coefficients) give the verdicts of
    their Python twins, and so of chain_gains, on every sample: near the boundaries too,
    where rounding decides, since it rounds the same operations."""
    verdicts = {True: 0, False: 0}
    for gains in _chain_samples():
        assert twins.base.chain_stable(gains) == chain_stable(gains), gains
        assert (twins.base.chain_poles_within(gains, MAX_POLE)
                == chain_poles_within(gains, MAX_POLE)), gains
        accepted = _c_accepts(twins, gains)
        assert accepted == _python_accepts(gains), gains
        verdicts[accepted] += 1
    assert min(verdicts.values()) > 500, verdicts
    # On the imaginary axis exactly (integer coefficients, no rounding): not Hurwitz.
    # s^2 + 1, (s + 1)(s^2 + 1), (s + 1)(s^2 + 4), (s^2 + 1)(s^2 + s + 1),
    # (s^2 + 1)(s^2 + s + 2)
    for gains in ([-1.0, 0.0], [-1.0, -1.0, -1.0], [-4.0, -4.0, -1.0],
                  [-1.0, -1.0, -2.0, -1.0], [-2.0, -1.0, -3.0, -1.0]):
        assert not twins.base.chain_stable(gains), gains


def test_chain_checks_agree_with_the_poles_away_from_the_boundaries():
    """The coefficient tests mean what numpy's poles say, wherever those are farther than
    1e-12 (real part, relative to the fastest pole) or 1e-3 (the fastest, relative to
    MAX_POLE) from a boundary; closer, rounding decides (the eigenvalue solver's, or the
    Schur-Cohn test's for a repeated pole: see controllers/gains.py MAX_POLE)."""
    compared = 0
    for gains in _chain_samples():
        if not all(map(math.isfinite, gains)):
            continue
        with np.errstate(all="ignore"):
            poles = chain_poles(gains)
        if not np.all(np.isfinite(poles)):
            continue
        fastest = float(np.max(np.abs(poles)))
        if (abs(float(np.max(poles.real))) <= 1e-12 * fastest
                or abs(fastest - MAX_POLE) <= 1e-3 * MAX_POLE):
            continue
        assert chain_stable(gains) == bool(np.all(poles.real < 0.0)), gains
        if chain_stable(gains):
            assert chain_poles_within(gains, MAX_POLE) == (fastest < MAX_POLE), gains
        compared += 1
    assert compared > 1500, compared


def test_alarm_and_episodes_sequences(twins):
    """alarm_update and episodes_update carried through long random sequences log when
    Alarm.update and Episodes.update do, with the same state after every update (the
    episode counts past 1000: the 1st, 10th, 100th and 1000th are logged)."""
    rng = np.random.default_rng(9)
    n = 4000
    active, cleared = rng.random(n) < 0.4, rng.random(n) < 0.5
    logged, raised = twins.base.alarm_run(active.tolist(), cleared.tolist())
    alarm = policy.Alarm()
    for k in range(n):
        assert (logged[k], raised[k]) == (alarm.update(bool(active[k]), bool(cleared[k])),
                                          alarm.raised), k
    runs = rng.integers(1, 4, 9000)  # alternating runs: an episode every two runs
    pattern = np.repeat(np.arange(runs.size) % 2 == 0, runs).tolist()
    logged, count, steps = twins.base.episodes_run(pattern)
    episodes = policy.Episodes()
    for k, on in enumerate(pattern):
        assert logged[k] == episodes.update(on), k
        assert (count[k], steps[k]) == (episodes.count, episodes.steps), k
    assert episodes.count > 1000 and sum(logged) == 4


def test_command_limits_bit_for_bit(twins):
    """limits_acts and limits_apply (carried through a sequence) give what
    CommandLimits.acts and .apply give: the same limited doubles, the same verdicts, a log
    line at the same calls (not its text)."""
    rng = np.random.default_rng(10)
    omega_max, rate_limits, phi_max, steering = 2.0, (1.5, 0.5), 1.2, 3
    n = 600
    ys = [[0.0, 0.0, 0.0, float(phi)] for phi in rng.uniform(-1.25, 1.25, n)]
    ys[::37] = [[0.0, 0.0, 0.0, math.nan]] * len(ys[::37])  # a non-finite steering angle
    omegas = (rng.normal(size=n) * 3.0).tolist()
    omegas[::41] = [math.nan] * len(omegas[::41])
    rates = (rng.normal(size=(n, 2)) * (1.0, 0.6)).tolist()
    rates[5] = [math.nan, 0.0]
    steps = [None if k % 13 == 0 else float(h) for k, h in enumerate(rng.uniform(0.001, 0.1, n))]
    times = [twins.base.twin_steering_time(h is not None, h or 0.0) for h in steps]
    limits = policy.CommandLimits(omega_max, rate_limits, phi_max, steering)
    for k in range(n):
        c = twins.base.limits_acts(ys[k], omega_max, rate_limits, phi_max, steering, omegas[k],
                                   rates[k], times[k])
        assert c == limits.acts(ys[k], omegas[k], rates[k], steps[k]), k
    c_omega, c_rates, c_noted = twins.base.limits_run(ys, omega_max, rate_limits, phi_max,
                                                      steering, omegas, rates, times)
    for k in range(n):
        notes: list[str] = []
        omega, limited = limits.apply(ys[k], omegas[k], rates[k], notes, steps[k])
        assert same_double(c_omega[k], omega) and all(map(same_double, c_rates[k], limited)), k
        assert c_noted[k] == bool(notes), k
    assert 1 < sum(c_noted) < n


# -- path.c -----------------------------------------------------------------------------------

def _points(rng: np.random.Generator, path, n: int) -> list[tuple[float, float]]:
    """Points near the path (offsets up to 0.3), far from it (up to 50), near the centres
    of curvature of its points (the evolute) and, for an open path, beyond its ends."""
    ls = rng.uniform(path.l0, path.l1, 3 * n)
    out = []
    for k, l in enumerate(ls):
        sx, sy, dx, dy, ddx, ddy = path.curve_jet(float(l), 2)
        speed = math.hypot(dx, dy)
        nx, ny = -dy / speed, dx / speed
        kind = k % 3
        if kind == 0:
            d = rng.normal() * 0.3
        elif kind == 1:
            d = rng.choice([-1.0, 1.0]) * 10.0 ** rng.uniform(0.3, 1.7)
        else:
            curvature = (dx * ddy - ddx * dy) / speed ** 3
            near = rng.choice([0.0, 1e-9, 1e-6, 1e-3, 0.05])  # on the evolute, or near it
            d = (1.0 / curvature if curvature else 10.0) * (1.0 + rng.normal() * near)
        out.append((sx + d * nx, sy + d * ny))
    if not path.closed:  # beyond the ends: the closest point is an end
        for end, outward in ((path.l0, -1.0), (path.l1, 1.0)):
            sx, sy, dx, dy = path.curve_jet(end, 1)
            for _ in range(n // 4):
                along, across = rng.uniform(0.0, 3.0), rng.normal() * 0.5
                out.append((sx + outward * along * dx - across * dy,
                            sy + outward * along * dy + across * dx))
    return out


def _agree(c, p, bar: float) -> bool:
    return all(same_double(a, b) or abs(a - b) <= bar * max(1.0, abs(b)) for a, b in zip(c, p))


@pytest.mark.parametrize("curve", sorted(CURVES))
def test_path_project_as_path_project(twins, curve):
    """path_project and path_global give Path.project's and its global search's closest
    point (l, point, distance, converged).

    Warm-started Newton, the end points of an open path and the bracketed Newton of the
    global search are the Python's operations: bit for bit where they are taken. Where the
    global search's cell has no sign change of phi, the C minimizes by golden section and
    the Python by SciPy's bounded Brent: both then polish by Newton on phi, and agree to
    1e-12 (relative to max(1, |value|)); the distance to 1e-12 as well. Near a centre of
    curvature the distance is nearly flat in l: there the bar is on the distance only
    (the same minimum distance, whichever of two nearly equal minima is taken)."""
    rng = np.random.default_rng(11)
    path, shim = twins.laws[curve].path, twins.shims[curve]
    exact = loose = 0
    for px, py in [*_points(rng, path, 80), *CENTRES[curve]]:
        expected = path.project((px, py))
        cold = shim.project(px, py)
        assert shim.project(px, py, global_only=True) == cold
        warm_guess = expected.l + rng.normal() * 0.5 * path._h  # within a grid cell
        laps = 2.0 * math.pi * rng.integers(-3, 4) if path.closed else 0.0
        guesses = [warm_guess + laps, warm_guess + 3.0 * path._h, path.l0 - 2.0 * path._h]
        for given, c in [(None, cold), *((g, shim.project(px, py, g)) for g in guesses)]:
            p = path.project((px, py), given)
            python = (p.l, float(p.point[0]), float(p.point[1]), p.distance)
            if c[4] == p.converged and all(map(same_double, c[:4], python)):
                exact += 1
                continue
            loose += 1
            assert math.isclose(c[3], p.distance, rel_tol=1e-12, abs_tol=1e-12), (
                curve, (px, py), given, c, python)
            tube = path.tube_margin(p.l, (px, py))
            if abs(tube) > 1e-3:  # away from a centre of curvature: the same point
                assert _agree(c[:3], python[:3], 1e-12), (curve, (px, py), given, c, python)
    assert exact > 10 * loose, (exact, loose)


@pytest.mark.parametrize("curve", sorted(CURVES))
def test_path_arc_length_as_path_arc_length(twins, curve):
    """path_arc_length: inside the table (the same Gauss-Legendre from the nearer end of
    the same piece) and over several laps of a closed path: bit for bit. Beyond the ends
    of an open path the C integrates by adaptive Gauss-Legendre to 1e-13, the Python by
    scipy.integrate.quad (epsrel 1e-13): 1e-12 relative."""
    rng = np.random.default_rng(12)
    path, shim = twins.laws[curve].path, twins.shims[curve]
    inside = [*rng.uniform(path.l0, path.l1, 300), path.l0, path.l1,
              np.nextafter(path.l1, 0.0), *path._tab_list[::37],
              *(np.nextafter(v, math.inf) for v in path._tab_list[1::53])]
    if path.closed:
        period = path.l1 - path.l0
        inside += [l + k * period for l in inside[:40] for k in (-3, -1, 1, 2, 5)]
        inside += [k * period for k in range(-3, 4)] + [-1e-300, -0.0]
    got = [(l, shim.arc_length(float(l)), path.arc_length(float(l))) for l in inside]
    assert not _differences(got)
    if not path.closed:
        beyond = [path.l0 - 0.5, path.l0 - 4.0, path.l1 + 1e-9, path.l1 + 0.25, path.l1 + 7.0,
                  *rng.uniform(path.l0 - 10.0, path.l0, 10),
                  *rng.uniform(path.l1, path.l1 + 10.0, 10)]
        for l in beyond:
            c, p = shim.arc_length(l), path.arc_length(l)
            assert math.isclose(c, p, rel_tol=1e-12, abs_tol=1e-14), (l, c, p)


@pytest.mark.parametrize("curve", sorted(CURVES))
def test_path_tube_margin_bit_for_bit(twins, curve):
    """path_tube_margin is Path.tube_margin's expression on the same 8 numbers: bit for bit,
    on the path (1), at and beyond the centres of curvature (0, negative), far off."""
    rng = np.random.default_rng(13)
    path, shim = twins.laws[curve].path, twins.shims[curve]
    got = []
    for px, py in _points(rng, path, 60):
        l = path.project((px, py)).l
        for at in (l, l + 0.1, l + 2.0 * math.pi):
            got.append(((at, px, py), shim.tube_margin(at, px, py),
                        path.tube_margin(at, (px, py))))
    assert not _differences(got)


def test_non_finite_points_refused_as_python(twins):
    """A non-finite point: path_project fails with a message, Path.project raises PathError."""
    path, shim = twins.laws["ellipse"].path, twins.shims["ellipse"]
    for point in ((math.nan, 0.0), (0.0, math.inf), (-math.inf, math.nan)):
        with pytest.raises(TwinError, match="non-finite"):
            shim.project(*point, guess=0.5)
        with pytest.raises(PathError):
            path.project(point, 0.5)


# -- geometric.c -----------------------------------------------------------------------------

@pytest.mark.parametrize("curve", sorted(CURVES))
def test_geometric_frame_and_point_ahead_bit_for_bit(twins, curve):
    """geo_frame along a drive near the path (each frame warm-started by the last, in both
    directions of travel), then geo_point_ahead at each frame: GeometricPathLaw.frame and
    .point_ahead bit for bit (the
    same projection, the same jet, py_hypot, pow(speed, 3) as speed ** 3)."""
    rng = np.random.default_rng(14)
    law, shim = twins.laws[curve], twins.shims[curve]
    path = law.path
    span = path.l1 - path.l0
    for direction in (1, -1):
        law._guesses.clear()
        guess = None
        ls = path.l0 + span * 0.5 + direction * np.linspace(-0.45, 1.2 if path.closed else 0.55,
                                                            120) * span
        for l in ls:
            sx, sy = (float(v) for v in path.point(float(l)))
            px, py = sx + rng.normal() * 0.2, sy + rng.normal() * 0.2
            c, guess = shim.frame(px, py, direction, guess)
            p = law.frame((px, py), direction)
            assert all(map(same_double, c, p)), (curve, direction, (px, py), c, p)
            assert same_double(guess, law._guesses["output"])
            for distance in (0.0, 0.3, 1.7, 0.5 * span):
                try:
                    expected = law.point_ahead(p, distance, direction)
                except PathError:
                    with pytest.raises(TwinError):
                        shim.point_ahead(c, distance, direction)
                    continue
                got = shim.point_ahead(c, distance, direction)
                assert all(map(same_double, got, expected)), (curve, l, distance, got, expected)


def test_wrap_angle_bit_for_bit(twins):
    """wrap_angle is atan2(sin, cos) of the same C library: bit for bit on finite angles,
    +-pi and its neighbours included. (sin(inf) is NaN in C where math.sin raises: the
    runtime wraps differences of finite angles only, its inputs being refused otherwise.)"""
    rng = np.random.default_rng(15)
    angles = [*rng.uniform(-20.0, 20.0, 2000), *_magnitudes(rng, 300, -320, 300), math.pi,
              -math.pi, np.nextafter(math.pi, 4.0), np.nextafter(-math.pi, -4.0), 0.0, -0.0,
              TINY, 3.0 * math.pi, -3.0 * math.pi, HUGE]
    shim = twins.shims["ellipse"]  # geometric.c is in the path shims
    got = [(a, shim.twin_wrap_angle(a), wrap_angle(float(a))) for a in angles]
    assert not _differences(got)
    assert math.isnan(shim.twin_wrap_angle(math.inf))
    with pytest.raises(ValueError):
        wrap_angle(math.inf)


# -- integrate.c, unicycle_flow.c ---------------------------------------------------------------

@pytest.mark.parametrize("plant", [CAR, TRAILER], ids=lambda p: p.name)
def test_plant_step_held_as_step_held(twins, plant):
    """plant_step_held of DOP853 on equal substeps is step_held's loop operation for
    operation, over a vector field printed from the same SymPy expressions: bit for bit
    for steps from 0 to several seconds (one substep and hundreds), near the steering
    limit where the substeps split by turn; the same refusals (a step beyond MAX_STEP, the
    rates growing without bound as phi passes pi/2)."""
    rng = np.random.default_rng(16)
    shim = twins.shims[plant.name]
    n = len(plant.states)
    lengths = {"wheelbase": 1.3, "hitch_length": 0.7}
    params = {q.name: lengths[q.name] for q in plant.parameters}
    values = [params[q.name] for q in plant.parameters]
    steps = [0.0, -0.1, 1e-9, 0.01, 0.02, np.nextafter(0.02, 1.0), 0.05, 0.1, 0.37, 1.0, 4.0]
    for k in range(150):
        h = steps[k % len(steps)] if k < 2 * len(steps) else float(10.0 ** rng.uniform(-3, 0.5))
        phi = float(rng.uniform(-1.2, 1.2)) if k % 5 else float(rng.choice([-1.45, 1.45]))
        # a steering rate that keeps |phi| <= 1.45 over the step (as the steering limit
        # does in a loop): up to a turn rate of 2 tan(1.45) / 1.3 = 12.6 rad/s
        reach = 1.45 - abs(phi) if h <= 0.0 else (1.45 - abs(phi)) / h
        omega = float(np.clip(rng.normal() * 3.0, -reach, reach)) if k % 7 else 0.0
        x = [*rng.normal(size=3) * 3.0, phi, *rng.normal(size=n - 4)]
        u = [float(rng.normal() * 2.0), omega]
        expected = integrate.step_held(plant, 0.3, x, u, params, h)
        got = shim.step_held(values, 0.3, x, u, h)
        assert all(map(same_double, got, expected)), (plant.name, x, u, h, got, expected)
    for h in (integrate.MAX_STEP * 1.01, 1e9):  # too long a step
        with pytest.raises(ArithmeticError):
            integrate.step_held(plant, 0.0, [0.0] * n, [1.0, 0.0], params, h)
        with pytest.raises(TwinError, match="too large"):
            shim.step_held(values, 0.0, [0.0] * n, [1.0, 0.0], h)
    # steering from 1.5 rad through pi/2: the rates grow until the substeps run out (the
    # Python's 20000 substeps take a second: one case)
    x = [0.0, 0.0, 0.0, 1.5, *([0.0] * (n - 4))]
    with pytest.raises(ArithmeticError, match="without bound"):
        integrate.step_held(plant, 0.0, x, [1.0, 5.0], params, 1.0)
    with pytest.raises(TwinError, match="without bound"):
        shim.step_held(values, 0.0, x, [1.0, 5.0], 1.0)


def test_unicycle_flow_bit_for_bit(twins):
    """plant_flow (unicycle_flow.c) is the unicycle's exact flow, both its series branch
    (|omega h| < 1e-4) and its closed form, and at the switch: bit for bit; plant_step_held
    of the unicycle takes it for every step."""
    rng = np.random.default_rng(17)
    shim = twins.shims["Unicycle"]
    cases = []
    for _ in range(1500):
        x = (rng.normal(size=3) * (5.0, 5.0, 4.0)).tolist()
        h = float(10.0 ** rng.uniform(-4, 1))
        omega = float(rng.normal() * 10.0 ** rng.uniform(-8, 1))
        cases.append((x, [float(rng.normal() * 2.0), omega], h))
    for a in (1e-4, np.nextafter(1e-4, 0.0), -1e-4, 0.0, -0.0, TINY, 2.0 * math.pi, 1e-12):
        cases.append(([0.3, -0.2, 1.1], [1.5, float(a)], 1.0))
    for x, u, h in cases:
        expected = flow(x, u, {}, h)
        assert all(map(same_double, shim.flow(x, u, h), expected)), (x, u, h)
        held = integrate.step_held(UNICYCLE, 0.0, x, u, {}, h)
        assert all(map(same_double, shim.step_held([], 0.0, x, u, h), held)), (x, u, h)


# -- path_law.c -------------------------------------------------------------------------------

def _r(law, vr: dict[str, int]) -> list[float]:
    """The law's Real parameter values where its shim reads them (value reference order)."""
    r = [0.0] * len(vr)
    for p in law.parameters:
        if p.type == "Real":
            r[vr[p.name]] = float(law.params[p.name])
    return r


def test_law_report_as_report(twins):
    """law_report logs, and raises and clears its alarms, as PathFollowingLaw._report does,
    over a long random sequence of findings with tube margins around tube_min and twice it
    (the alarm's thresholds), non-finite states and chains."""
    rng = np.random.default_rng(18)
    hold = "midpoint-delayed"  # a law that projects: the tube alarm is armed
    law = UnicycleTFL(_tfl_params(hold))
    tube_min = law.tube_min
    n = 3000
    tubes = (tube_min * rng.choice([0.5, 1.0, 1.5, 2.0, 2.5, 10.0], n)
             * (1.0 + rng.choice([0.0, 1e-12, -1e-12, 0.1], n))).tolist()
    troubles = []
    for tube in tubes:
        if tube < tube_min:
            troubles.append("tube")
        else:
            troubles.append(rng.choice([None, None, None, "chain", "state"]))
    tubes = [0.0 if t == "state" else v for t, v in zip(troubles, tubes)]
    codes = {None: 0, "state": 1, "tube": 2, "chain": 3}
    noted, raised = twins.shims[f"tfl-{hold}"].law_report_run(
        _r(law, twins.tfl_vr[hold]), [codes[t] for t in troubles], tubes)
    for k, (trouble, tube) in enumerate(zip(troubles, tubes)):
        notes: list[str] = []
        law._report(_Point(None if trouble else (0.0,), 0.0, tube, trouble), notes)
        assert noted[k] == bool(notes), (k, trouble, tube)
        assert raised[k] == (law._alarms["state"].raised, law._alarms["tube"].raised), k
    assert 20 < sum(noted) < n


@pytest.mark.parametrize("hold", HOLDS)
def test_law_look_ahead_as_look_ahead(twins, hold):
    """law_look_ahead (the hold: the stages predicted by the unicycle's exact flow, the law
    at each, "first + sum b_i (u_i - first)") against PathFollowingLaw._look_ahead, on
    UnicycleTFL on the ellipse near the path, with steps from 1 ms to 0.2 s.

    The same verdict at every state (the mean; the fallback to the law at the sample, or
    for the delayed hold at the predicted state), states near the path and far off it,
    turned away (where omega_max would act at a stage); the held speed and turn rate and
    the state they are limited at to 1e-12 (relative to max(1, |value|); measured: a few
    ulps): the chain is printed by SymPy's C printer where the Python lambdifies it, and
    GCC compiles its pow(x, 2) as x * x where Python's x ** 2 calls pow."""
    rng = np.random.default_rng(19)
    law = twins.tfl[hold]
    shim = twins.shims[f"tfl-{hold}"]
    r = _r(law, twins.tfl_vr[hold])
    iv, iw = law._command_indices
    kinds = {"mean": 0, "fallback": 0}
    for k in range(150):
        l = float(rng.uniform(0.0, 2.0 * math.pi))
        sx, sy, dx, dy = law.path.curve_jet(l, 1)
        off, turn = (0.1, 0.3) if k % 3 else (0.6, 2.0)  # a third far off, turned away
        y = [sx + rng.normal() * off, sy + rng.normal() * off,
             math.atan2(dy, dx) + rng.normal() * turn]
        h = float(10.0 ** rng.uniform(-3, math.log10(0.2)))
        previous = [0.0] * len(law.outputs)
        previous[iv], previous[iw] = 0.8, float(rng.normal())
        previous = previous if law.hold_delayed else []
        guess = l + rng.normal() * 0.01
        point = law._measure_at(y, [], guess)
        found, held, at = shim.law_look_ahead(r, y, guess, h, previous)
        if point.values is None:
            assert not found
            continue
        eta1 = law.path.arc_length(point.lam) if point.lam is not None else law._eta1
        command = law._control(0.0, y, [], point.values, eta1)
        expected = law._look_ahead(0.0, y, [], command, point.lam, h, previous)
        assert found == (expected is not None), (k, y, h)
        kinds["mean" if expected is not None and expected[0].speed is not None
              else "fallback"] += 1
        if expected is None:
            continue
        held_command, held_at = expected
        assert (held[0] is None) == (held_command.speed is None), k
        if held[0] is not None:
            assert math.isclose(held[0], held_command.speed, rel_tol=1e-12, abs_tol=1e-12)
        assert math.isclose(held[1], held_command.omega, rel_tol=1e-12, abs_tol=1e-12), (
            k, y, h, held, held_command)
        assert _agree(at, held_at, 1e-12), (k, at, held_at)
    assert min(kinds.values()) > 10, kinds


# -- the names -------------------------------------------------------------------------------

RUNTIME = Path(native_twins.RUNTIME_DIR)
REPOSITORY = RUNTIME.parents[2]
TWINNED = ("base.h", "policy.c", "integrate.c", "unicycle_flow.c", "path.c", "geometric.c",
           "spline.c", "path_law.c")
"""The runtime files whose every function names its Python twin, or has none."""
NO_TWIN = {"note", "failure", "all_finite", "dl_fast_sum", "dl_mul", "say", "clamp",
           "law_param", "law_reset"}
"""Their functions with no Python function to mirror (helpers; Python's min(max(...)))."""


def _c_functions(text: str) -> dict[str, str]:
    """Function name -> its leading comment (one line, ' * ' margins removed), for every
    static function defined (not only declared) in ``text``."""
    comments = [(m.end(), " ".join(line.strip().lstrip("*").strip()
                                   for line in m.group(1).splitlines()))
                for m in re.finditer(r"/\*(.*?)\*/", text, re.S)]
    out = {}
    for m in re.finditer(r"^static\b[^;{(]*?\b(\w+)\s*\(", text, re.M):
        rest = text[m.end():]
        if rest[:rest.index(")") + 1].count("(") == 0 and re.match(r"[^;{]*\{", rest):
            last_function = max((f.start() for f in re.finditer(r"^static\b", text[:m.start()],
                                                                  re.M)), default=-1)
            leading = [c for end, c in comments if last_function < end <= m.start()]
            out[m.group(1)] = leading[-1] if leading else ""
    return out


def _resolve(where: str, name: str) -> Any:
    module = ("pathfollow." + where[:-3].replace("/", ".")) if where.endswith(".py") else where
    found: Any = importlib.import_module(module)
    for part in name.split("."):
        found = getattr(found, part)
    return found


def _python_listings() -> dict[str, list[tuple[str, str, str]]]:
    """Python file -> the (Python name, C file, C function) its module docstring lists."""
    out = {}
    for path in sorted([*REPOSITORY.glob("controllers/*.py"), *REPOSITORY.glob("plants/*.py")]):
        doc = ast.get_docstring(ast.parse(path.read_text())) or ""
        for runtime_file in re.findall(r"fmus/native/runtime/([\w.]+)", doc):
            assert (RUNTIME / runtime_file).is_file(), (path.name, runtime_file)
        out[path.relative_to(REPOSITORY).as_posix()] = re.findall(
            r"^\* ``([\w.]+)``: fmus/native/runtime/([\w.]+) ``(\w+)``$", doc, re.M)
    return out


def test_twins_name_each_other():
    """Each function of the twinned runtime files names its Python twin in its leading
    comment ("Python twin: controllers/paths.py Path.project"), or is a helper without one;
    the twin exists, and a twin in the project lists the C function back in its module
    docstring ("* ``Path.project``: fmus/native/runtime/path.c ``path_project``"); every
    listing names a C function that names it back."""
    listings = _python_listings()
    named = {}
    for runtime_file in TWINNED:
        for function, comment in _c_functions((RUNTIME / runtime_file).read_text()).items():
            found = re.search(r"Python twin: (\S+) ([\w.]+)", comment)
            if function in NO_TWIN:
                assert found is None, (runtime_file, function)
                continue
            assert found, f"{runtime_file} {function}: no 'Python twin:' in its comment"
            where, name = found.groups()
            assert _resolve(where, name) is not None
            named[(runtime_file, function)] = (where, name)
            if where.endswith(".py"):
                assert (name, runtime_file, function) in listings[where], (
                    f"{where} does not list {name}: {runtime_file} {function}")
    for where, rows in listings.items():
        for name, runtime_file, function in rows:
            assert named.get((runtime_file, function)) == (where, name), (
                where, name, runtime_file, function)
