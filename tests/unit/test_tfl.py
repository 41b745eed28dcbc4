"""Fixed-speed transverse feedback linearization laws, used in-process.

``UnicycleTFL`` (thesis 2.1, eqs. 2.10, 2.12) and ``CarTFL`` (3.29-3.33).
``evaluate(t, y)`` returns ``(v, omega, xi1..xir, margin)``.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
import sympy

from pathfollow.controllers.errors import ExpressionError, ParameterError
from pathfollow.controllers.gains import chain_poles
from pathfollow.controllers.tfl import CarTFL, UnicycleTFL
from pathfollow.plants import CAR, UNICYCLE

SINE = {"path_x": "l", "path_y": "sin(l)", "path_implicit": "y - sin(x)", "path_l0": -10.0,
        "path_l1": 10.0, "path_closed": False}
LINE = {"path_x": "l", "path_y": "l", "path_implicit": "y - x", "path_l0": -10.0,
        "path_l1": 40.0, "path_closed": False}


def split(law, values):
    """(v, omega, xi, margin) of an evaluation."""
    r = law.relative_degree
    assert len(values) == 3 + r
    return values[0], values[1], np.array(values[2:2 + r], dtype=float), values[2 + r]


def closed_loop_rate(law, plant, params, state, eps=1e-6):
    """d xi_r / dt along x' = f + g u, u the law's command, by central differences."""
    v, omega, xi, _ = split(law, law.evaluate(0.0, state).values)
    direction = np.array(plant.rhs(0.0, state, (v, omega), params))
    r = law.relative_degree
    up = law.evaluate(0.0, list(np.asarray(state) + eps * direction)).values[1 + r]
    down = law.evaluate(0.0, list(np.asarray(state) - eps * direction)).values[1 + r]
    return (up - down) / (2 * eps), omega, xi


# ---------------------------------------------------------------------------
# states near a path
# ---------------------------------------------------------------------------
def circle_state(rng):
    a = rng.uniform(-math.pi, math.pi)
    rho = 1.0 + rng.uniform(-0.1, 0.1)
    heading = a + math.pi / 2 + rng.uniform(-0.5, 0.5)
    return [rho * math.cos(a), rho * math.sin(a), heading], 2.0 * rho, 1.0


def sine_state(rng):
    x = rng.uniform(-3, 3)
    y = math.sin(x) + rng.uniform(-0.1, 0.1)
    heading = math.atan(math.cos(x)) + rng.uniform(-0.5, 0.5)
    return [x, y, heading], math.hypot(math.cos(x), 1.0), sine_curvature(x)


def sine_curvature(x):
    return -math.sin(x) / (1.0 + math.cos(x) ** 2) ** 1.5


def unsaturated(law, xi, omega, grad_norm):
    """The state is one where neither policy measure acts (checked, not assumed)."""
    k = law.k_transversal
    limit = law.max_approach * abs(law.v_nominal) * grad_norm * k[1] / k[0]
    return abs(xi[0]) < limit and abs(omega) < law.omega_max


# ---------------------------------------------------------------------------
# exact linearization
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("path, make_state", [({}, circle_state), (SINE, sine_state)],
                         ids=["circle", "sine"])
@pytest.mark.parametrize("speed, k1, k2", [(1.0, -4.0, -4.0), (-0.7, -2.0, -3.0)])
def test_unicycle_linearizes(path, make_state, speed, k1, k2):
    law = UnicycleTFL({**path, "v_nominal": speed, "k1": k1, "k2": k2})
    rng = np.random.default_rng(1)
    for _ in range(20):
        state, grad_norm, _ = make_state(rng)
        rate, omega, xi = closed_loop_rate(law, UNICYCLE, {}, state)
        assert unsaturated(law, xi, omega, grad_norm)
        assert rate == pytest.approx(k1 * xi[0] + k2 * xi[1], rel=1e-6, abs=1e-6)


@pytest.mark.parametrize("path, make_state", [({}, circle_state), (SINE, sine_state)],
                         ids=["circle", "sine"])
@pytest.mark.parametrize("speed, wheelbase", [(1.0, 1.0), (0.6, 0.5)])
def test_car_linearizes(path, make_state, speed, wheelbase):
    k = (8.0, 12.0, 6.0)
    law = CarTFL({**path, "v_nominal": speed, "wheelbase": wheelbase,
                  "k1": k[0], "k2": k[1], "k3": k[2]})
    rng = np.random.default_rng(2)
    params = {"wheelbase": wheelbase}
    for _ in range(20):
        position, grad_norm, kappa = make_state(rng)
        # steering near the steady value atan(l kappa) of the nearby path point
        state = [*position, math.atan(wheelbase * kappa) + rng.uniform(-0.15, 0.15)]
        rate, omega, xi = closed_loop_rate(law, CAR, params, state)
        assert unsaturated(law, xi, omega, grad_norm)
        assert rate == pytest.approx(-(k[0] * xi[0] + k[1] * xi[1] + k[2] * xi[2]),
                                     rel=1e-6, abs=1e-6)


def test_lower_chain_is_integrators():
    """xi1' = xi2 (and xi2' = xi3 for the car) whatever the command."""
    rng = np.random.default_rng(4)
    law = CarTFL({"wheelbase": 0.8})
    for _ in range(10):
        state = [*circle_state(rng)[0], rng.uniform(-1.0, 1.0)]
        for omega in (-3.0, 0.0, 2.0):
            direction = np.array(CAR.rhs(0.0, state, (law.v_nominal, omega), {"wheelbase": 0.8}))
            eps = 1e-6
            up = split(law, law.evaluate(0.0, list(np.add(state, eps * direction))).values)[2]
            down = split(law, law.evaluate(0.0, list(np.subtract(state, eps * direction)))
                         .values)[2]
            xi = split(law, law.evaluate(0.0, state).values)[2]
            np.testing.assert_allclose((up - down)[:2] / (2 * eps), xi[1:], rtol=1e-6,
                                       atol=1e-6)


# ---------------------------------------------------------------------------
# on the path
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("direction", [+1, -1])
def test_unicycle_on_circle(direction):
    law = UnicycleTFL({})
    for a in np.linspace(-3, 3, 7):
        state = [math.cos(a), math.sin(a), a + direction * math.pi / 2]
        v, omega, xi, margin = split(law, law.evaluate(0.0, state).values)
        assert v == 1.0
        np.testing.assert_allclose(xi, 0.0, atol=1e-12)
        assert omega == pytest.approx(direction * 1.0, abs=1e-12)
        assert margin == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("wheelbase", [1.0, 0.5])
@pytest.mark.parametrize("direction", [+1, -1])
def test_car_on_circle(direction, wheelbase):
    law = CarTFL({"wheelbase": wheelbase, "v_nominal": 0.8})
    phi = direction * math.atan(wheelbase * 1.0)
    for a in np.linspace(-3, 3, 7):
        state = [math.cos(a), math.sin(a), a + direction * math.pi / 2, phi]
        v, omega, xi, margin = split(law, law.evaluate(0.0, state).values)
        assert v == 0.8
        np.testing.assert_allclose(xi, 0.0, atol=1e-12)
        assert omega == pytest.approx(0.0, abs=1e-12)
    # a wrong steering angle is not on the path following manifold
    state = [1.0, 0.0, direction * math.pi / 2, 0.0]
    assert abs(split(law, law.evaluate(0.0, state).values)[2][2]) > 0.1


@pytest.mark.parametrize("speed", [1.0, -0.5])
def test_unicycle_on_sine(speed):
    """Tangent heading on y = sin(x): omega = v * curvature, xi = 0."""
    law = UnicycleTFL({**SINE, "v_nominal": speed})
    for x in np.linspace(-3, 3, 9):
        state = [x, math.sin(x), math.atan(math.cos(x))]
        _, omega, xi, _ = split(law, law.evaluate(0.0, state).values)
        np.testing.assert_allclose(xi, 0.0, atol=1e-12)
        assert omega == pytest.approx(speed * sine_curvature(x), rel=1e-10, abs=1e-12)


def test_car_on_sine():
    """Tangent heading, phi = atan(l kappa): omega = d/dt atan(l kappa), xi = 0."""
    speed, wheelbase = 0.9, 0.6
    law = CarTFL({**SINE, "v_nominal": speed, "wheelbase": wheelbase})
    xs = sympy.Symbol("x", real=True)
    kappa = -sympy.sin(xs) / (1 + sympy.cos(xs) ** 2) ** sympy.Rational(3, 2)
    dkappa = sympy.lambdify(xs, sympy.diff(kappa, xs), modules="math")
    for x in np.linspace(-3, 3, 9):
        theta = math.atan(math.cos(x))
        k = sine_curvature(x)
        state = [x, math.sin(x), theta, math.atan(wheelbase * k)]
        _, omega, xi, _ = split(law, law.evaluate(0.0, state).values)
        np.testing.assert_allclose(xi, 0.0, atol=1e-12)
        expected = wheelbase * dkappa(x) * speed * math.cos(theta) / (1 + (wheelbase * k) ** 2)
        assert omega == pytest.approx(expected, rel=1e-9, abs=1e-12)


DERIVED = {"distance": {**SINE, "path_implicit": ""},
           "chebyshev": {**SINE, "path_implicit": "", "path_implicit_method": "chebyshev"}}


@pytest.mark.parametrize("method", list(DERIVED))
@pytest.mark.parametrize("law_class", [UnicycleTFL, CarTFL])
def test_derived_implicit_forms_linearize(method, law_class):
    """With s derived from sigma alone (lambda joins the law's state), the
    chain is still exactly linear off the path: xi_r' = v_t(xi)."""
    law = law_class({**DERIVED[method], "v_nominal": 0.8})
    assert law.form.uses_projection
    plant, params = (UNICYCLE, {}) if law_class is UnicycleTFL else (CAR, {"wheelbase": 1.0})
    k = law.k_transversal
    rng = np.random.default_rng(5)
    for _ in range(10):
        position, _, kappa = sine_state(rng)
        state = position if plant is UNICYCLE else [*position, math.atan(kappa)
                                                    + rng.uniform(-0.1, 0.1)]
        law._guess = None
        rate, omega, xi = closed_loop_rate(law, plant, params, state)
        assert abs(omega) < law.omega_max
        assert rate == pytest.approx(sum(ki * x for ki, x in zip(k, xi)), rel=1e-5, abs=1e-5)


@pytest.mark.parametrize("method, atol", [("distance", 1e-12), ("chebyshev", 2e-3)])
def test_derived_forms_on_the_path(method, atol):
    """On the path with tangent heading: xi = 0 (distance: exactly; chebyshev:
    within the approximation tolerance 1e-3, |grad s| <= ~1) and omega = v kappa."""
    law = UnicycleTFL({**DERIVED[method], "v_nominal": 1.0})
    for x in np.linspace(-3, 3, 7):
        law._guess = None
        state = [x, math.sin(x), math.atan(math.cos(x))]
        _, omega, xi, _ = split(law, law.evaluate(0.0, state).values)
        np.testing.assert_allclose(xi, 0.0, atol=atol)
        if method == "distance":
            assert omega == pytest.approx(sine_curvature(x), rel=1e-9, abs=1e-12)


# ---------------------------------------------------------------------------
# singularity policy
# ---------------------------------------------------------------------------
def test_singular_heading_is_bounded_and_reported():
    law = UnicycleTFL(LINE)
    singular = [2.0, -1.0, 3 * math.pi / 4]  # heading along grad s = (-1, 1)
    result = law.evaluate(0.0, singular)
    _, omega, xi, margin = split(law, result.values)
    assert math.isfinite(omega) and abs(omega) == law.omega_max
    assert margin < 1e-12
    assert xi[0] == pytest.approx(-3.0)
    assert result.warning is not None and "margin" in result.warning
    # once per episode ...
    assert law.evaluate(0.0, singular).warning is None
    # ... a recovery to between margin_warn and 2 margin_warn does not end it ...
    theta = 3 * math.pi / 4 - math.asin(1.5 * law.margin_warn)
    between = law.evaluate(0.0, [2.0, -1.0, theta])
    assert law.margin_warn < split(law, between.values)[3] < 2 * law.margin_warn
    assert between.warning is None
    assert law.evaluate(0.0, singular).warning is None
    # ... a recovery above 2 margin_warn does.
    along = law.evaluate(0.0, [2.0, -1.0, math.pi / 4])
    assert along.warning is None
    assert split(law, along.values)[3] == pytest.approx(1.0)
    again = law.evaluate(0.0, singular)
    assert again.warning is not None
    assert again.values == result.values


VERTICAL = {"path_x": "0", "path_y": "l", "path_implicit": "x", "path_l0": -10.0,
            "path_l1": 10.0, "path_closed": False}


@pytest.mark.parametrize("speed, position, sign", [(1.0, -2.0, -1.0), (-1.0, 2.0, 1.0)])
def test_exactly_singular_decoupling_term(speed, position, sign):
    """L_g L_f alpha == 0.0 exactly: omega_max with the sign of v_t - L_f^2 alpha."""
    law = UnicycleTFL({**VERTICAL, "v_nominal": speed})
    result = law.evaluate(0.0, [position, 0.0, 0.0])  # heading along grad s = (1, 0)
    _, omega, xi, margin = split(law, result.values)
    # xi1 saturates at 0.8 |v| |grad s| = 0.8 and v_t = -4 (+-0.8) - 4 xi2.
    v_t = -4.0 * math.copysign(0.8, xi[0]) - 4.0 * xi[1]
    assert math.copysign(1.0, v_t) == sign
    assert omega == sign * law.omega_max
    assert margin == 0.0
    assert result.warning is not None


@pytest.mark.parametrize("speed", [1.0, -0.5])
@pytest.mark.parametrize("radius", [3.0, 10.0])
def test_bounded_approach(speed, radius):
    """Far from the unit circle the law steers towards |L_f alpha| = M |v| |grad s|.

    At (R, 0) with heading theta: xi1 = R^2 - 1 (large), xi2 = 2 v R cos(theta),
    |grad s| = 2 R. Along the closed loop xi2' = L_f^2 alpha + L_g L_f alpha omega
    = 2 v^2 + 2 v (y cos theta - x sin theta) omega (thesis 2.1). The linear law
    without saturation would keep pushing (xi2' < 0) at any approach rate; with
    the bound, xi2' = 0 exactly at xi2 = -M |v| |grad s|, and xi2 returns towards
    that value from either side.
    """
    law = UnicycleTFL({"v_nominal": speed})
    bound = law.max_approach * abs(speed) * 2 * radius

    def rate(xi2_target):
        theta = math.acos(xi2_target / (2 * speed * radius))
        state = [radius, 0.0, theta]
        _, omega, xi, _ = split(law, law.evaluate(0.0, state).values)
        assert xi[0] == pytest.approx(radius ** 2 - 1)
        assert xi[1] == pytest.approx(xi2_target)
        assert abs(omega) < law.omega_max  # the rate limit is not what acts here
        return 2 * speed ** 2 + 2 * speed * (0.0 * math.cos(theta)
                                             - radius * math.sin(theta)) * omega

    scale = 2 * speed ** 2
    assert rate(-bound) == pytest.approx(0.0, abs=1e-9 * scale)
    steep = rate(-bound - 0.1 * abs(speed) * 2 * radius)
    shallow = rate(-bound + 0.1 * abs(speed) * 2 * radius)
    assert steep > 0.01 * scale  # approaching faster than the bound: slowed down
    assert shallow < -0.01 * scale  # slower than the bound: sped up


def test_bounded_approach_car():
    """The car's steady demand xi2 = -k1 xi1 / k2 is bounded the same way."""
    law = CarTFL({"v_nominal": 1.0, "k1": 8.0, "k2": 12.0, "k3": 6.0})
    radius = 5.0
    bound = law.max_approach * 2 * radius
    theta = math.acos(-bound / (2 * radius))
    # at xi2 = -bound, k1 sat(xi1) = -k2 xi2, so v_t = -(k1 sat(xi1) + k2 xi2 + k3 xi3)
    # reduces to -k3 xi3 for every steering angle (xi3 varies with phi)
    for phi in np.linspace(-0.3, 0.3, 5):
        state = [radius, 0.0, theta, phi]
        _, omega, xi, _ = split(law, law.evaluate(0.0, state).values)
        assert xi[1] == pytest.approx(-bound)
        assert abs(omega) < law.omega_max
        rate, _, _ = closed_loop_rate(law, CAR, {"wheelbase": 1.0}, state)
        # the saturated xi1 cancels k2 xi2 exactly: only k3 xi3 is left
        assert rate == pytest.approx(-6.0 * xi[2], rel=1e-6, abs=1e-6)


# ---------------------------------------------------------------------------
# parameter errors
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("law, params, error, match", [
    (UnicycleTFL, {"k1": 4.0, "k2": 4.0}, ParameterError, r"k1 = 4, k2 = 4 .*k_i < 0"),
    (UnicycleTFL, {"k1": -4.0, "k2": 1.0}, ParameterError, r"k2 = 1 .*k_i < 0"),
    (CarTFL, {"k1": -8.0}, ParameterError, r"k1 = -8.*k_i > 0"),
    (CarTFL, {"k1": 8.0, "k2": 1.0, "k3": 1.0}, ParameterError, r"do not stabilize"),
    (UnicycleTFL, {"v_nominal": 0.0}, ParameterError, r"UnicycleTFL: v_nominal must be nonzero"),
    (CarTFL, {"v_nominal": 0.0}, ParameterError, r"CarTFL: v_nominal must be nonzero"),
    (UnicycleTFL, {"max_approach": 1.0}, ParameterError, r"max_approach must lie in \(0, 1\)"),
    (UnicycleTFL, {"max_approach": 0.0}, ParameterError, r"max_approach .* got 0"),
    (CarTFL, {"max_approach": 1.5}, ParameterError, r"max_approach .* got 1.5"),
    (UnicycleTFL, {"omega_max": 0.0}, ParameterError, r"omega_max must be positive, got 0"),
    (CarTFL, {"omega_max": -1.0}, ParameterError, r"omega_max must be positive, got -1"),
    (UnicycleTFL, {"path_implicit": "", "path_implicit_method": "taylor"}, ParameterError,
     r"UnicycleTFL: path_implicit_method must be one of distance, .*got 'taylor'"),
    (CarTFL, {"path_implicit": "   ", "path_implicit_pieces": -1}, ParameterError,
     r"path_implicit_pieces must be an integer in \[0, 256\], got -1"),
    (CarTFL, {"path_implicit": "", "path_implicit_tol": 0.0}, ParameterError,
     r"path_implicit_tol must be positive"),
    (UnicycleTFL, {"tube_min": 1.0}, ParameterError, r"tube_min must lie in \(0, 1\)"),
    (UnicycleTFL, {"gain": 1.0}, ParameterError, r"UnicycleTFL: unknown parameter 'gain'"),
    (CarTFL, {"K1": 1.0}, ParameterError, r"CarTFL: unknown parameter 'K1'"),
    (UnicycleTFL, {"k1": math.nan}, ParameterError, r"k1 = nan is not finite"),
    (UnicycleTFL, {"path_x": "__import__('os')"}, ExpressionError, r"^path_x: "),
    (CarTFL, {"path_y": "__import__('os').system('true')"}, ExpressionError, r"^path_y: "),
    (UnicycleTFL, {"path_implicit": "x**2 + y**2 - 4"}, ValueError, r"path_implicit"),
], ids=lambda v: v if isinstance(v, str) else None)
def test_parameter_errors(law, params, error, match):
    with pytest.raises(error, match=match):
        law(params)


def test_bad_parameters_are_value_errors_naming_the_law():
    """Code that only wants "bad parameter" catches ValueError; the message names the law."""
    for params in ({"k1": 1.0}, {"path_x": "cos("}, {"omega_max": -1.0}):
        with pytest.raises(ValueError) as info:
            UnicycleTFL(params)
        assert isinstance(info.value, (ParameterError, ExpressionError))
        assert str(info.value).startswith(("UnicycleTFL: ", "path_x: "))


def test_hostile_expression_executes_nothing(tmp_path):
    marker = tmp_path / "executed"
    hostile = f"__import__('pathlib').Path({str(marker)!r}).touch()"
    for name in ("path_x", "path_y", "path_implicit"):
        with pytest.raises(ExpressionError, match=f"^{name}: "):
            UnicycleTFL({name: hostile})
    assert not marker.exists()


def test_defaults_follow_the_thesis_conventions():
    unicycle, car = UnicycleTFL.defaults(), CarTFL.defaults()
    assert unicycle["k1"] < 0 and unicycle["k2"] < 0
    assert car["k1"] > 0 and car["k2"] > 0 and car["k3"] > 0
    # The default gains place the transversal poles at -3, -3 (2.12) and -2 x 3 (3.32) ...
    np.testing.assert_allclose(chain_poles(UnicycleTFL({}).k_transversal), [-3, -3], atol=1e-6)
    np.testing.assert_allclose(chain_poles(CarTFL({}).k_transversal), [-2, -2, -2], atol=1e-4)
    # ... and on the default unit circle, heading along it, the command is the
    # turn rate that keeps the robot there (path invariance): v kappa = 1.
    values = UnicycleTFL({}).evaluate(0.0, [math.cos(0.4), math.sin(0.4), 0.4 + math.pi / 2]).values
    assert values[1] == pytest.approx(1.0, abs=1e-12)
    assert values[2] == pytest.approx(0.0, abs=1e-12) and values[3] == pytest.approx(0.0, abs=1e-12)
    assert [o.name for o in UnicycleTFL.outputs] == ["v", "omega", "xi1", "xi2", "margin"]
    assert [o.name for o in CarTFL.outputs] == ["v", "omega", "xi1", "xi2", "xi3", "margin"]
    assert UnicycleTFL.inputs == ("x", "y", "theta")
    assert CarTFL.inputs == ("x", "y", "theta", "phi")


def test_instances_do_not_share_state():
    a = UnicycleTFL(LINE)
    b = UnicycleTFL(LINE)
    singular = [2.0, -1.0, 3 * math.pi / 4]
    assert a.evaluate(0.0, singular).warning is not None
    assert a.evaluate(0.0, singular).warning is None      # a's episode goes on ...
    assert b.evaluate(0.0, singular).warning is not None  # ... b has its own
    c = UnicycleTFL({"v_nominal": 2.0})
    assert UnicycleTFL({}).evaluate(0.0, [1.0, 0.0, math.pi / 2]).values[0] == 1.0
    assert c.evaluate(0.0, [1.0, 0.0, math.pi / 2]).values[0] == 2.0


@pytest.mark.parametrize("law, poles", [(UnicycleTFL, [-1.0, -4.0]), (CarTFL, [-1.0, -2.0, -3.0])])
def test_transversal_poles_and_lqr_design_the_gains(law, poles):
    """The fixed-speed laws take the same gain design as the dynamic ones."""
    designed = law({"transversal_poles": ", ".join(map(str, poles))})
    np.testing.assert_allclose(np.sort(chain_poles(designed.k_transversal).real), np.sort(poles),
                               atol=1e-9)
    weights = ", ".join(["1"] * (len(poles) + 1))
    lqr = law({"transversal_lqr": weights})
    assert np.all(chain_poles(lqr.k_transversal).real < 0)
    with pytest.raises(ParameterError, match="transversal_poles must be negative"):
        law({"transversal_poles": ", ".join(["1"] * len(poles))})
