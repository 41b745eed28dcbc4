"""Lemma 3.6.1 and the wheelbase perturbation (thesis 3.6), without FMUs.

The Lyapunov constants from python-control, the symbolic perturbation (3.34)
against the laws' own chains and against the true rate of ``xi``, the tube
inversion, the lemma's verdicts, and the closed-form steady circle against a
direct numeric solve with the built ``CarTFL`` law.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
import sympy

from pathfollow.studies import robustness as rb
from pathfollow.controllers.tfl import CarTFL

GAINS = (8.0, 12.0, 6.0)  # CarTFL's defaults: poles -2, -2, -2
CIRCLE = "x**2 + y**2 - 1"
SINE = "y - cos(x)"
SINE_PATH = {"path_x": "l", "path_y": "cos(l)", "path_implicit": SINE, "path_l0": -10.0,
             "path_l1": 60.0, "path_closed": False}


def _zero(expr: sympy.Expr) -> bool:
    """Whether a rational function of the states (and their sines) is identically 0."""
    return sympy.cancel(sympy.expand(expr)) == 0


@pytest.fixture(scope="module")
def constants() -> rb.LemmaConstants:
    return rb.lemma_constants(GAINS)


@pytest.fixture(scope="module", params=[CIRCLE, SINE])
def compiled(request) -> rb.CompiledPerturbation:
    return rb.compile_perturbation(rb.derive_perturbation(request.param))


# ------------------------------------------------------------ the constants

def test_lyap_solves_the_thesis_equation(constants):
    """control.lyap(A, Q) solves A X + X A^T + Q = 0: P = lyap(A^T, I) is P A + A^T P = -I."""
    import control
    from scipy.linalg import solve_continuous_lyapunov

    a, p = constants.A, constants.P
    np.testing.assert_array_equal(a, [[0, 1, 0], [0, 0, 1], [-8, -12, -6]])
    assert constants.residual < 1e-12
    np.testing.assert_allclose(p @ a + a.T @ p, -np.eye(3), atol=1e-12)
    np.testing.assert_allclose(p, p.T, atol=0)
    np.testing.assert_allclose(p, solve_continuous_lyapunov(a.T, -np.eye(3)), atol=1e-12)
    wrong = control.lyap(a, np.eye(3))  # the other argument order solves A X + X A^T = -I
    assert np.max(np.abs(wrong @ a + a.T @ wrong + np.eye(3))) > 0.1


def test_the_constants_satisfy_3_36(constants):
    c = constants
    assert (c.c1, c.c3) == (pytest.approx(0.0962773244, rel=1e-8), 1.0)
    assert c.c2 == pytest.approx(3.2449596852, rel=1e-9) and c.c4 == 2 * c.c2
    rng = np.random.default_rng(361)
    top = np.linalg.eigh(c.P)[1][:, -1]
    for xi in [*rng.normal(size=(200, 3)), top]:
        v = xi @ c.P @ xi
        norm2 = xi @ xi
        assert c.c1 * norm2 * (1 - 1e-12) <= v <= c.c2 * norm2 * (1 + 1e-12)
        gradient = 2 * c.P @ xi
        assert gradient @ (c.A @ xi) == pytest.approx(-c.c3 * norm2, rel=1e-10)
        assert np.linalg.norm(gradient) <= c.c4 * math.sqrt(norm2) * (1 + 1e-12)
    # c4 is attained: |dV/dxi| = 2 lambda_max |xi| along the top eigenvector
    assert np.linalg.norm(2 * c.P @ top) == pytest.approx(c.c4, rel=1e-12)


def test_the_bounds_3_37_and_3_40(constants):
    c = constants
    factor = math.sqrt(c.c1 / c.c2)
    assert c.admissible(0.5, 0.9) == pytest.approx(1 / c.c4 * factor * 0.9 * 0.5)
    assert c.ultimate_bound(0.01, 0.9) == pytest.approx(c.c4 / factor * 0.01 / 0.9)
    assert c.initial_radius(2.0) == pytest.approx(2 * factor)
    assert c.overshoot == pytest.approx(1 / factor) and c.rate(0.9) == pytest.approx(
        0.1 / (2 * c.c2))
    # whenever (3.37) holds, the ultimate bound lies inside D: b < r
    for r in (0.1, 1.0):
        delta_tilde = 0.999 * c.admissible(r, 0.9)
        assert c.ultimate_bound(delta_tilde, 0.9) < r


def test_gains_that_are_not_hurwitz_are_refused():
    with pytest.raises(ValueError, match="not Hurwitz"):
        rb.lemma_constants((8.0, 1.0, 1.0))  # k1 > k2 k3


# --------------------------------------------------------- the perturbation

@pytest.mark.parametrize("dynamic", [False, True], ids=["TFL", "DTFL"])
def test_the_perturbation_is_epsilon_times_d_xi_d_theta(dynamic):
    pt = rb.derive_perturbation(CIRCLE, dynamic)
    theta = pt.states[2]
    assert pt.first == 0  # xi1' = xi2 exactly: the position's rate has no wheelbase
    assert _zero(pt.psi - pt.epsilon * sympy.diff(pt.xi[1], theta))
    assert _zero(pt.varsigma - pt.epsilon * sympy.diff(pt.xi[2], theta))
    assert pt.psi.subs(pt.delta, 0) == 0 and pt.varsigma.subs(pt.delta, 0) == 0


def test_the_sine_perturbation_has_the_same_structure():
    pt = rb.derive_perturbation(SINE)
    theta = pt.states[2]
    assert pt.first == 0
    assert _zero(pt.psi - pt.epsilon * sympy.diff(pt.xi[1], theta))
    assert _zero(pt.varsigma - pt.epsilon * sympy.diff(pt.xi[2], theta))


def _random_states(rng, n, implicit):
    x = rng.uniform(-1.5, 1.5, n) if implicit == CIRCLE else rng.uniform(-3, 3, n)
    y = rng.uniform(0.5, 1.5, n) * np.sign(rng.normal(size=n)) if implicit == CIRCLE \
        else np.cos(x) + rng.uniform(-0.5, 0.5, n)
    return np.column_stack([x, y, rng.uniform(-math.pi, math.pi, n), rng.uniform(-1, 1, n)])


def test_the_chain_is_the_one_the_law_computes(compiled):
    implicit = str(compiled.perturbation.s)
    path = {} if "x**2" in implicit else SINE_PATH
    law = CarTFL({**path, "v_nominal": 0.7, "wheelbase": 0.8})
    states = _random_states(np.random.default_rng(7), 20, CIRCLE if not path else SINE)
    for state in states:
        outputs = law.evaluate(0.0, list(state)).values
        ours = compiled.xi(*state, 0.7, 0.8)
        np.testing.assert_allclose(outputs[2:5], ours, rtol=1e-10, atol=1e-12)


def test_the_perturbed_transversal_dynamics_are_3_34(compiled):
    """xi' along the robot's own field (wheelbase l + delta) under the plain law (3.32) is
    A xi + (0, psi, varsigma): finite differences of xi(x) times the true field."""
    pt = compiled.perturbation
    v, l, delta = 0.9, 1.0, 0.4
    omega = rb.plain_law_omega(pt, GAINS, v, l)
    a = rb.transversal_matrix(GAINS)
    states = _random_states(np.random.default_rng(11), 20, CIRCLE if "x**2" in str(pt.s)
                            else SINE)
    for state in states:
        rate = np.array([v * math.cos(state[2]), v * math.sin(state[2]),
                         v * math.tan(state[3]) / (l + delta), omega(state)])
        h = 1e-6
        xi_rate = (np.array(compiled.xi(*(state + h * rate), v, l))
                   - np.array(compiled.xi(*(state - h * rate), v, l))) / (2 * h)
        xi = np.array(compiled.xi(*state, v, l))
        psi, varsigma = compiled.p(*state, v, l, delta)
        np.testing.assert_allclose(xi_rate, a @ xi + [0.0, psi, varsigma], rtol=1e-6,
                                   atol=1e-6 * (1 + np.abs(xi_rate).max()))


def test_on_the_circle_psi_does_not_vanish_on_the_manifold_but_varsigma_does():
    compiled = rb.compile_perturbation(rb.derive_perturbation(CIRCLE))
    for angle in np.linspace(0, 2 * math.pi, 7):
        # on the circle, heading counterclockwise, the nominal steering atan(l kappa)
        state = (math.cos(angle), math.sin(angle), angle + math.pi / 2, math.atan(1.0))
        np.testing.assert_allclose(compiled.xi(*state, 1.0, 1.0), 0.0, atol=1e-14)
        for delta in (0.1, 1.0):
            psi, varsigma = compiled.p(*state, 1.0, 1.0, delta)
            assert psi == pytest.approx(2 * delta / (1 + delta), rel=1e-12)
            assert abs(varsigma) < 1e-14


def test_on_the_sine_neither_vanishes_on_the_manifold():
    compiled = rb.compile_perturbation(rb.derive_perturbation(SINE))
    points = np.column_stack([np.linspace(0.1, 3, 30), np.cos(np.linspace(0.1, 3, 30))])
    tube = rb.tube_states(compiled, points, 0.0, 1.0, 1.0, -1)
    assert tube.regular
    psi, varsigma = compiled.p(*tube.states.T, 1.0, 1.0, 0.1)
    assert np.max(np.abs(psi)) > 0.05 and np.max(np.abs(varsigma)) > 0.01


def test_the_tube_maps_back_to_the_ball(compiled):
    circle = "x**2" in str(compiled.perturbation.s)
    ls = np.linspace(0, 2 * math.pi, 9)
    points = np.column_stack([np.cos(ls), np.sin(ls)]) if circle else np.column_stack(
        [ls, np.cos(ls)])
    travel = 1 if circle else -1
    tube = rb.tube_states(compiled, points, 0.4, 1.0, 1.0, travel,
                          directions=rb.sphere_directions(30))
    assert tube.regular and tube.reason is None
    back = np.column_stack(compiled.xi(*tube.states.T, 1.0, 1.0))
    np.testing.assert_allclose(back, tube.xi, atol=1e-9)
    assert np.max(np.linalg.norm(tube.xi, axis=1)) == pytest.approx(0.4)
    # the heading is the one the robot travels with where xi2 = 0
    assert rb.travel_direction(compiled, *points[0], math.pi / 2 if circle else 0.0) == travel


def test_the_tube_stops_where_xi_is_no_coordinate():
    compiled = rb.compile_perturbation(rb.derive_perturbation(SINE))
    points = np.array([[0.0, 1.0]])
    assert not rb.tube_states(compiled, points, 1.2, 1.0, 1.0, -1,
                              curvature_radius=1.0).regular  # past the radius of curvature
    heading = rb.tube_states(compiled, points, 1.2, 1.0, 1.0, -1)  # |xi2| >= v |grad s| = 1
    assert not heading.regular and "normal to the level set" in heading.reason
    assert rb.regular_radius(lambda r: rb.tube_states(compiled, points, r, 1.0, 1.0, -1)) \
        == pytest.approx(1.0, abs=1e-6)


# ------------------------------------------------------------ the verdicts

def test_the_lemma_applies_only_to_small_errors(constants):
    compiled = rb.compile_perturbation(rb.derive_perturbation(CIRCLE))
    points = np.array([[1.0, 0.0]])
    radii = np.geomspace(0.01, 0.99, 12)
    tubes = {r: rb.tube_states(compiled, points, r, 1.0, 1.0, 1,
                               directions=rb.sphere_directions(60)) for r in (0.0, *radii)}

    def verdict(delta):
        sup = {r: rb.tube_supremum(compiled, tubes[r], 1.0, 1.0, delta) for r in radii}
        return rb.lemma_verdict(constants, delta, sup,
                                rb.tube_supremum(compiled, tubes[0.0], 1.0, 1.0, delta), 0.99)

    small, thesis = verdict(0.001), verdict(0.1)
    assert small.applicable and small.b is not None and small.b < small.r
    assert small.delta_tilde < small.admissible
    assert small.on_path == pytest.approx(2 * 0.001 / 1.001)
    assert small.b == pytest.approx(constants.ultimate_bound(small.delta_tilde, 0.9))
    assert not thesis.applicable and thesis.b is None and thesis.ratio > 10
    assert "fails for every r" in thesis.reason
    zero = verdict(0.0)
    assert zero.applicable and zero.b == 0.0
    unit = {r: rb.tube_supremum(compiled, tubes[r], 1.0, 1.0, 1.0) * 2.0 for r in radii}
    critical = rb.critical_delta(constants, unit, 1.0, 0.99)
    assert 0.001 < critical < 0.1
    assert verdict(0.9 * critical).applicable and not verdict(1.1 * critical).applicable


# ---------------------------------------------------------- the steady circle

def test_the_steady_circle_derived_symbolically():
    out = rb.derive_circle_steady_state()
    r, v, l, delta, k1, k3 = sympy.symbols("R v l delta k1 k3", positive=True)
    assert sympy.simplify(out["xi1"] - (r ** 2 - 1)) == 0
    assert out["xi2"] == 0 and out["lf3"] == 0 and out["lf3_clockwise"] == 0
    assert sympy.simplify(out["xi3"] + 2 * v ** 2 * delta / l) == 0
    assert sympy.simplify(out["xi3_clockwise"] - out["xi3"]) == 0
    closed = sympy.sqrt(1 + 2 * k3 * v ** 2 * delta / (k1 * l))
    assert sympy.simplify(out["R"] - closed) == 0
    assert sympy.Symbol("k2", positive=True) not in out["R"].free_symbols


@pytest.mark.parametrize("params, v", [({}, 1.0),
                                       ({"transversal_poles": "-1, -2, -3",
                                         "v_nominal": 0.7, "wheelbase": 0.8}, 0.7)],
                         ids=["defaults", "poles-1-2-3"])
def test_the_closed_form_against_a_numeric_steady_state_solve(params, v):
    law = CarTFL(params)
    gains = [-k for k in law.k_transversal]
    l = float(law.params["wheelbase"])
    omega = rb.law_omega(law)
    for delta in (-0.3, 0.0, 0.01, 0.1, 0.5, 1.0, 2.0, 5.0, 10.0, 50.0):
        steady = rb.circle_steady_state(*gains, v, l, delta, law.max_approach)
        radius = rb.circle_steady_state_numeric(omega, l + delta)
        assert radius == pytest.approx(steady.radius, rel=1e-12, abs=1e-12), delta
        xi = law.evaluate(0.0, [radius, 0.0, math.pi / 2, steady.phi]).values[2:5]
        np.testing.assert_allclose(xi, steady.xi, atol=1e-11 * max(1.0, radius ** 2))
    assert rb.circle_steady_state(*gains, v, l, 50.0, law.max_approach).saturated


def test_the_steady_circle_of_the_plain_law_and_its_stability():
    """Without the bounded approach R = sqrt(1 + 2 k3 v^2 delta / (k1 l)) for every delta;
    that circle loses stability near delta = 15.7, the implemented law's does not."""
    plain = rb.plain_law_omega(rb.derive_perturbation(CIRCLE), GAINS, 1.0, 1.0)
    implemented = rb.law_omega(CarTFL({}))
    for delta in (0.1, 1.0, 50.0):
        closed = rb.circle_steady_state(*GAINS, 1.0, 1.0, delta, None).radius
        assert rb.circle_steady_state_numeric(plain, 1 + delta) == pytest.approx(closed,
                                                                                 rel=1e-12)
    assert rb.circle_steady_state(*GAINS, 1.0, 1.0, 50.0, None).radius == pytest.approx(
        math.sqrt(76))
    stable = rb.circle_linearization(plain, 11.0, rb.circle_steady_state(*GAINS, 1, 1, 10.0,
                                                                         None).radius)
    unstable = rb.circle_linearization(plain, 51.0, math.sqrt(76))
    assert max(stable.real) < 0 < max(unstable.real)
    assert rb.stability_limit(plain, 1.0, 10.0, 50.0, iterations=20) == pytest.approx(
        15.68, abs=0.01)
    for delta in (0.0, 1.0, 50.0):
        radius = rb.circle_steady_state(*GAINS, 1.0, 1.0, delta).radius
        assert max(rb.circle_linearization(implemented, 1 + delta, radius).real) < 0
    # nominal: the triple pole -2 of A
    np.testing.assert_allclose(rb.circle_linearization(implemented, 1.0, 1.0), -2, atol=5e-3)


def test_no_steady_circle_far_inside():
    with pytest.raises(ValueError, match="no steady circle"):
        rb.circle_steady_state(*GAINS, 1.0, 1.0, -0.9)  # bounded approach: none below -0.58
    with pytest.raises(ValueError, match="no steady circle"):
        rb.circle_steady_state(*GAINS, 1.0, 1.0, -0.9, None)  # R^2 = 1 - 1.35 < 0


def test_the_plain_law_run_stops_at_the_steering_singularity():
    plain = rb.plain_law_omega(rb.derive_perturbation(CIRCLE), GAINS, 1.0, 1.0)
    start = (1.0, 0.0, math.pi / 2, math.pi / 4)  # car_tfl_circle's start, xi = 0
    nominal = rb.run_plain_law(plain, 1.0, 1.0, start, 5.0)
    assert nominal.stopped is None and nominal.t[-1] == 5.0
    np.testing.assert_allclose(np.hypot(*nominal.states[:, :2].T), 1.0, atol=1e-7)
    wrong = rb.run_plain_law(plain, 51.0, 1.0, start, 60.0)
    assert wrong.stopped and "pi/2" in wrong.stopped and wrong.t[-1] < 60.0


def test_delta_overrides():
    assert rb.delta_overrides(0.5, 1.0) == {("plant", "wheelbase"): 1.5}
    with pytest.raises(ValueError, match="must be positive"):
        rb.delta_overrides(-1.0, 1.0)
