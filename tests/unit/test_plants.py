"""Plant models and the held-input integrator against exact solutions.

Exact-solution triples in the style of SciPy's ``_ivp/tests/test_ivp.py``:
each case gives the plant, constant inputs, the closed-form solution and a
tolerance, and the error at every communication point is scaled by the
tolerance (``|y - y_true| / (atol + rtol |y_true|) < 1``). The state is
advanced with :func:`plants.integrate.step_held` on the integer grid
``t_k = k h`` over 10 s for h in {1e-3, 1e-2, 0.1}.
"""
from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import pytest
import sympy
from scipy.integrate import solve_ivp

from pathfollow.fmus.registry import plants
from pathfollow.plants import CAR, TRAILER, UNICYCLE, step_held
from pathfollow.plants import integrate

PLANTS = plants()

STOP = 10.0
STEPS = (1e-3, 1e-2, 0.1)
# 10 s at h = 1e-3 is 10^4 Runge-Kutta steps (~0.5 s per run for the car and
# the trailer): for those the finest step runs for one case of each kind only,
# so the module stays fast. The unicycle's arc flow is cheap at every step.
COARSE = STEPS[1:]


def scaled_error(y, y_true, rtol, atol):
    """Largest error scaled by the tolerance (< 1 passes)."""
    y, y_true = np.asarray(y, dtype=float), np.asarray(y_true, dtype=float)
    return float(np.max(np.abs(y - y_true) / (atol + rtol * np.abs(y_true))))


@functools.lru_cache(maxsize=None)
def _simulate(name, x0, u, params, h):
    """Communication-point states of ``step_held`` (cached: h = 1e-3 is slow)."""
    model = PLANTS[name]
    p = dict(params)
    n = round(STOP / h)
    x = list(x0)
    rows = [x]
    for k in range(n):
        x = step_held(model, k * h, x, u, p, h)  # t_k = k h, never t += h
        rows.append(x)
    return np.arange(n + 1) * h, np.array(rows)


def simulate(model, x0, u, params, h):
    return _simulate(model.name, tuple(x0), tuple(u), tuple(sorted(params.items())), h)


# ---------------------------------------------------------------------------
# closed-form solutions
# ---------------------------------------------------------------------------
def unicycle_circle(x0, u, params):
    """Constant (v, omega != 0): circle of radius v / omega."""
    v, omega = u
    r = v / omega

    def exact(t):
        theta = x0[2] + omega * t
        return np.column_stack([x0[0] + r * (np.sin(theta) - math.sin(x0[2])),
                                x0[1] - r * (np.cos(theta) - math.cos(x0[2])), theta])
    return exact


def unicycle_line(x0, u, params):
    """Constant (v, omega = 0): straight line along theta0."""
    v, _ = u

    def exact(t):
        return np.column_stack([x0[0] + v * t * math.cos(x0[2]),
                                x0[1] + v * t * math.sin(x0[2]), np.full_like(t, x0[2])])
    return exact


def car_circle(x0, u, params):
    """Constant steering angle (omega = 0): circle of radius l / tan(phi)."""
    v, _ = u
    l, phi = params["wheelbase"], x0[3]
    r = l / math.tan(phi)

    def exact(t):
        theta = x0[2] + v * t / r
        return np.column_stack([x0[0] + r * (np.sin(theta) - math.sin(x0[2])),
                                x0[1] - r * (np.cos(theta) - math.cos(x0[2])), theta,
                                np.full_like(t, phi)])
    return exact


def trailer_straight(x0, u, params):
    """phi = 0, omega = 0: tan(psi/2) = tan(psi0/2) exp(-v t / d1), psi = theta - x5."""
    v, _ = u
    d1 = params["hitch_length"]
    psi0 = x0[2] - x0[4]

    def exact(t):
        psi = 2.0 * np.arctan(math.tan(psi0 / 2.0) * np.exp(-v * t / d1))
        return np.column_stack([x0[0] + v * t * math.cos(x0[2]),
                                x0[1] + v * t * math.sin(x0[2]), np.full_like(t, x0[2]),
                                np.zeros_like(t), x0[2] - psi])
    return exact


EXACT_CASES = {
    # name: (model, params, x0, (v, omega), exact solution factory, rtol, atol, steps)
    "unicycle-circle": (UNICYCLE, {}, (0.5, -1.0, 0.3), (0.8, 0.7), unicycle_circle,
                        1e-10, 1e-10, STEPS),
    "unicycle-circle-reverse": (UNICYCLE, {}, (0.0, 0.0, -2.0), (-1.3, 0.4), unicycle_circle,
                                1e-10, 1e-10, STEPS),
    "unicycle-line": (UNICYCLE, {}, (1.0, 2.0, 2.5), (0.9, 0.0), unicycle_line, 1e-10, 1e-10,
                      STEPS),
    "car-circle-l1": (CAR, {"wheelbase": 1.0}, (0.2, -0.4, 0.7, 0.4), (1.1, 0.0), car_circle,
                      1e-10, 1e-10, COARSE),
    "car-circle-l0.5": (CAR, {"wheelbase": 0.5}, (0.0, 1.0, -1.0, -0.3), (0.9, 0.0),
                        car_circle, 1e-10, 1e-10, COARSE),
    "trailer-straight": (TRAILER, {"wheelbase": 1.0, "hitch_length": 0.7},
                         (0.3, 0.1, 0.4, 0.0, 2.0), (1.2, 0.0), trailer_straight, 1e-10, 1e-10,
                         STEPS),
}


@pytest.mark.parametrize("case, h", [(case, h) for case in sorted(EXACT_CASES)
                                     for h in EXACT_CASES[case][-1]])
def test_exact_solution(case, h):
    model, params, x0, u, factory, rtol, atol, _ = EXACT_CASES[case]
    t, states = simulate(model, x0, u, params, h)
    assert t[-1] == pytest.approx(STOP, abs=1e-12)
    y_true = factory(x0, u, params)(t)
    assert scaled_error(states, y_true, rtol, atol) < 1.0


@pytest.mark.parametrize("l", [1.0, 0.5])
def test_car_circle_radius(l):
    """The car with a constant steering angle stays at l / tan(phi) from the centre."""
    x0, u = (0.2, -0.4, 0.7, 0.4), (1.1, 0.0)
    _, states = simulate(CAR, x0, u, {"wheelbase": l}, 0.1)
    r = l / math.tan(x0[3])
    centre = (x0[0] - r * math.sin(x0[2]), x0[1] + r * math.cos(x0[2]))
    radius = np.hypot(states[:, 0] - centre[0], states[:, 1] - centre[1])
    assert np.max(np.abs(radius - abs(r))) < 1e-10
    # The heading turns by more than pi in 10 s: a real arc, not a short chord.
    assert abs(states[-1, 2] - x0[2]) > math.pi


# Car with a constant steering rate: phi = phi0 + omega t and
# theta = theta0 + v / (l omega) ln(cos(phi0) / cos(phi0 + omega t)).
CAR_TURNING = {"x0": (0.1, 0.2, 0.3, -0.5), "u": (1.2, 0.1)}


def _car_turning_exact(t, l):
    x0, (v, omega) = CAR_TURNING["x0"], CAR_TURNING["u"]
    phi = x0[3] + omega * t
    theta = x0[2] + v / (l * omega) * np.log(math.cos(x0[3]) / np.cos(phi))
    return theta, phi


@functools.lru_cache(maxsize=None)
def _reference(name, x0, u, params, times):
    model = PLANTS[name]
    p = dict(params)
    sol = solve_ivp(lambda t, x: model.rhs_array(t, x, u, p), (0.0, STOP), np.array(x0),
                    method="DOP853", rtol=1e-12, atol=1e-12, t_eval=np.array(times))
    assert sol.success
    return sol.y.T


def reference(model, x0, u, params, times):
    return _reference(model.name, tuple(x0), tuple(u), tuple(sorted(params.items())),
                      tuple(times))


@pytest.mark.parametrize("l, h", [(1.0, h) for h in STEPS] + [(0.5, h) for h in COARSE])
def test_car_turning(l, h):
    x0, u = CAR_TURNING["x0"], CAR_TURNING["u"]
    params = {"wheelbase": l}
    t, states = simulate(CAR, x0, u, params, h)
    theta, phi = _car_turning_exact(t, l)
    # phi sweeps from -0.5 to 0.5 rad: the turn changes direction.
    assert phi[0] < 0 < phi[-1]
    assert scaled_error(states[:, 2], theta, 1e-10, 1e-10) < 1.0
    assert scaled_error(states[:, 3], phi, 1e-10, 1e-10) < 1.0
    ref = reference(CAR, x0, u, params, tuple(t[:: max(1, round(0.1 / h))]))
    assert scaled_error(states[:: max(1, round(0.1 / h)), :2], ref[:, :2], 1e-9, 1e-9) < 1.0


def test_trailer_output_point():
    """Eq. (4.2): the trailer axle is d1 behind the hitch along x5."""
    rng = np.random.default_rng(42)
    for _ in range(20):
        x = rng.uniform(-3, 3, 5)
        d1 = rng.uniform(0.1, 2.0)
        px, py = TRAILER.output(x, {"wheelbase": 1.0, "hitch_length": d1})
        assert px == pytest.approx(x[0] - d1 * math.cos(x[4]), abs=1e-15)
        assert py == pytest.approx(x[1] - d1 * math.sin(x[4]), abs=1e-15)
        assert math.hypot(x[0] - px, x[1] - py) == pytest.approx(d1, rel=1e-14)


def test_trailer_axle_rolls_without_slipping():
    """The trailer axle (4.2) moves along the trailer heading under (4.1)."""
    states = sympy.symbols(TRAILER.states, real=True)
    v, omega, l, d1 = sympy.symbols("v omega l d1", real=True)
    params = {"wheelbase": l, "hitch_length": d1}
    g_v, g_omega = TRAILER.columns(states, params, sympy)
    xdot = [v * a + omega * b for a, b in zip(g_v, g_omega)]
    p = TRAILER.output(states, params, sympy)
    pdot = [sum(sympy.diff(pi, s) * f for s, f in zip(states, xdot)) for pi in p]
    x5 = states[4]
    lateral = pdot[0] * sympy.sin(x5) - pdot[1] * sympy.cos(x5)
    assert sympy.simplify(lateral) == 0


# ---------------------------------------------------------------------------
# every plant against solve_ivp under constant inputs
# ---------------------------------------------------------------------------
GENERAL_CASES = {
    "Unicycle": (UNICYCLE, {}, (0.5, -1.0, 0.3), (0.8, 0.7)),
    "Car": (CAR, {"wheelbase": 1.0}, CAR_TURNING["x0"], CAR_TURNING["u"]),
    "Trailer": (TRAILER, {"wheelbase": 0.8, "hitch_length": 0.6}, (0.0, 0.5, 0.2, -0.3, 1.0),
                (1.1, 0.06)),
}


def test_general_cases_cover_every_plant():
    assert set(GENERAL_CASES) == set(PLANTS)


@pytest.mark.parametrize("h", STEPS)
@pytest.mark.parametrize("name", sorted(GENERAL_CASES))
def test_against_solve_ivp(name, h):
    model, params, x0, u = GENERAL_CASES[name]
    _, states = simulate(model, x0, u, params, h)
    ref = reference(model, x0, u, params, (STOP,))
    assert np.max(np.abs(states[-1] - ref[-1])) < 1e-8
    # The case moves: the check is not a trivially constant state.
    assert np.max(np.abs(states[-1] - np.array(x0))) > 1.0


# ---------------------------------------------------------------------------
# substeps follow the turn rate
# ---------------------------------------------------------------------------
def _counting(model, **changes):
    calls = [0]

    def columns(x, params, lib=math):
        calls[0] += 1
        return model.columns(x, params, lib)
    return dataclasses.replace(model, columns=columns, **changes), calls


# The unicycle's exact arc flow bypasses Runge-Kutta; without it the unicycle
# is the simplest model to check the substep policy on.
UNICYCLE_RK = dataclasses.replace(UNICYCLE, name="UnicycleRK", flow=None)


@pytest.mark.parametrize("model, state", [(UNICYCLE_RK, [0.0, 0.0, 0.0]),
                                          (CAR, [0.0, 0.0, 0.0, 0.0])],
                         ids=["unicycle-rk", "car"])
def test_substeps_grow_with_turn_rate(model, state):
    model, calls = _counting(model)
    h = 0.1
    counts = []
    # omega * h stays below 1 rad: the car's steering angle must not reach
    # pi/2 within the step (see test_singular_steering_is_reported).
    for omega in (0.0, 1.0, 5.0, 9.0):
        calls[0] = 0
        step_held(model, 0.0, state, [1.0, omega], model.default_params(), h)
        counts.append(calls[0])
    assert counts == sorted(counts) and counts[-1] > counts[0]
    stages = integrate._STAGES
    assert all(c % stages == 0 for c in counts)
    assert h * 9.0 / (counts[-1] // stages) <= integrate.MAX_TURN
    assert h / (counts[0] // stages) <= integrate.MAX_SUBSTEP


@pytest.mark.parametrize("model", [UNICYCLE, UNICYCLE_RK], ids=["flow", "rk"])
def test_fast_turn_is_accurate(model):
    """omega = 20 rad/s at h = 0.1: 2 rad per communication step."""
    x0, u = (0.5, -1.0, 0.3), (1.0, 20.0)
    t, states = _simulate_model(model, x0, u, 0.1)
    exact = unicycle_circle(x0, u, {})(t)
    assert np.max(np.abs(states - exact)) < 1e-8


def _simulate_model(model, x0, u, h):
    x, rows = list(x0), [list(x0)]
    n = round(STOP / h)
    for k in range(n):
        x = step_held(model, k * h, x, u, model.default_params(), h)
        rows.append(x)
    return np.arange(n + 1) * h, np.array(rows)


def test_unicycle_flow_matches_runge_kutta():
    rng = np.random.default_rng(13)
    for _ in range(20):
        x = list(rng.uniform(-2, 2, 3))
        u = list(rng.uniform(-3, 3, 2))
        h = float(rng.choice([1e-3, 1e-2, 0.1, 0.5]))
        np.testing.assert_allclose(step_held(UNICYCLE, 0.0, x, u, {}, h),
                                   step_held(UNICYCLE_RK, 0.0, x, u, {}, h),
                                   rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("a", [0.0, 1e-12, 1e-8, 9.9e-5, 1e-4, 1.01e-4, 1e-3, -5e-5, -2e-4])
def test_unicycle_flow_small_turn(a):
    """The arc flow near omega h = 0 (series and closed form) against 50 digits."""
    import mpmath
    x0, v, h = (0.3, -0.7, 1.2), 1.7, 0.1
    omega = a / h
    got = UNICYCLE.flow(list(x0), [v, omega], {}, h)
    with mpmath.workdps(50):
        th0 = mpmath.mpf(x0[2])
        if a == 0.0:
            want = [x0[0] + v * h * mpmath.cos(th0), x0[1] + v * h * mpmath.sin(th0)]
        else:
            w = mpmath.mpf(omega)
            th = th0 + w * mpmath.mpf(h)
            r = mpmath.mpf(v) / w
            want = [x0[0] + r * (mpmath.sin(th) - mpmath.sin(th0)),
                    x0[1] - r * (mpmath.cos(th) - mpmath.cos(th0))]
        want = [float(w_) for w_ in want]
    assert abs(got[0] - want[0]) < 1e-15
    assert abs(got[1] - want[1]) < 1e-15
    assert got[2] == x0[2] + omega * h


def test_fast_steering_is_accurate():
    """A car near full lock turns at v tan(phi) / l = 14 rad/s."""
    x0, u, params = (0.0, 0.0, 0.0, 1.5), (1.0, 0.0), {"wheelbase": 1.0}
    t, states = simulate(CAR, x0, u, params, 0.1)
    exact = car_circle(x0, u, params)(t)
    assert np.max(np.abs(states - exact)) < 1e-8


def test_turn_bound_holds_over_the_whole_step():
    """The turn bound must hold for rates reached *during* the step.

    With a constant steering rate the heading rate v tan(phi) / l grows within
    the step; here phi goes 1.1 -> 1.55 in one step of 0.1 s and theta turns by
    ln(cos 1.1 / cos 1.55) / 4.5 = 0.68 rad, which needs at least
    0.68 / MAX_TURN substeps if no substep turns more than MAX_TURN.
    """
    model, calls = _counting(CAR)
    phi0, omega, h = 1.1, 4.5, 0.1
    x = step_held(model, 0.0, [0.0, 0.0, 0.0, phi0], [1.0, omega], {"wheelbase": 1.0}, h)
    turn = math.log(math.cos(phi0) / math.cos(phi0 + omega * h)) / omega
    assert x[3] == pytest.approx(phi0 + omega * h, abs=1e-14)
    assert abs(x[2] - turn) < 1e-8
    assert calls[0] // integrate._STAGES >= turn / integrate.MAX_TURN


def test_zero_step_returns_state():
    assert step_held(UNICYCLE, 0.0, [1, 2, 3], [1.0, 1.0], {}, 0.0) == [1.0, 2.0, 3.0]


# ---------------------------------------------------------------------------
# one model for plant and controllers
# ---------------------------------------------------------------------------
def _random_params(model, rng):
    return {p.name: float(rng.uniform(0.3, 2.0)) for p in model.parameters}


@pytest.mark.parametrize("name", sorted(PLANTS))
def test_rhs_is_control_affine(name):
    model = PLANTS[name]
    rng = np.random.default_rng(7)
    for _ in range(20):
        x = rng.uniform(-1.4, 1.4, len(model.states))
        u = rng.uniform(-2, 2, 2)
        params = _random_params(model, rng)
        g_v, g_omega = model.columns(x, params)
        expected = u[0] * np.array(g_v, dtype=float) + u[1] * np.array(g_omega, dtype=float)
        np.testing.assert_allclose(model.rhs(0.0, x, u, params), expected, rtol=1e-15,
                                   atol=1e-15)
        np.testing.assert_allclose(model.rhs_array(0.0, x, u, params), expected, rtol=1e-15,
                                   atol=1e-15)
    # The two columns differ: neither input is ignored.
    assert not np.allclose(g_v, g_omega)


@pytest.mark.parametrize("name", sorted(PLANTS))
def test_symbolic_model_is_numeric_model(name):
    """``columns(..., lib=sympy)`` and ``output`` agree with the math form."""
    model = PLANTS[name]
    states = sympy.symbols(model.states, real=True)
    psyms = {p.name: sympy.Symbol(p.name, positive=True) for p in model.parameters}
    g_v, g_omega = model.columns(states, psyms, sympy)
    out = model.output(states, psyms, sympy)
    args = [*states, *psyms.values()]
    f_cols = sympy.lambdify(args, [*g_v, *g_omega], modules="math")
    f_out = sympy.lambdify(args, list(out), modules="math")
    rng = np.random.default_rng(11)
    n = len(model.states)
    for _ in range(20):
        x = rng.uniform(-1.4, 1.4, n)
        params = _random_params(model, rng)
        values = [*x, *(params[k] for k in psyms)]
        num_v, num_omega = model.columns(list(x), params)
        np.testing.assert_allclose(f_cols(*values), [*num_v, *num_omega], rtol=1e-14,
                                   atol=1e-14)
        np.testing.assert_allclose(f_out(*values), model.output(list(x), params),
                                   rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize("name", sorted(PLANTS))
def test_model_description_is_consistent(name):
    model = PLANTS[name]
    n = len(model.states)
    assert len(model.state_descriptions) == n
    assert model.inputs == ("v", "omega")
    g_v, g_omega = model.columns([0.1] * n, model.default_params())
    assert len(g_v) == len(g_omega) == n
    assert all(0 <= i < n for i in model.angle_states)
    assert [model.states[i] for i in model.angle_states] == \
        [s for s in model.states if s in ("theta", "phi", "theta_trailer")]


def test_singular_steering_is_reported():
    """A steering angle driven through pi/2 within a step: an error, not garbage."""
    with pytest.raises(ArithmeticError, match="grow without bound"):
        step_held(CAR, 0.0, [0.0, 0.0, 0.0, 1.5], [1.0, 20.0], CAR.default_params(), 0.1)
