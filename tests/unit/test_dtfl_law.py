"""Dynamic transverse feedback linearization laws, used in-process.

``UnicycleDTFL`` (thesis 2.2, eqs. 2.13-2.24) and ``CarDTFL`` (3.2-3.4,
Algorithm 1). ``evaluate(t, y, z)`` returns ``(v, omega, xi1..xir,
eta1..etar, margin, tube_margin, zeta...)`` and holds ``u1``, the rate of
the last extension state.

What is checked, and how:

* exact linearization in the whole tube, not only on the path: the rates of
  ``xi`` and ``eta`` along the closed loop (plant + extension, inputs from the
  law) are taken by 5-point central differences of the law's own outputs at
  shifted states (each with its own projection), and compared with the
  chains of integrators driven by ``v_t = k . xi`` and the tangential law;
* the thesis's hand-derived forms on the path (2.16, 2.17, 2.20, 3.10, 3.11,
  3.21-3.25) against the law's symbolic model (``law.symbols``), each
  thesis typo pinned by a test that shows the printed form failing and the
  corrected one agreeing (``docs/errata.md``, "Dynamic TFL");
* the thesis's own derivation (3.21)-(3.25), independently of the code, by
  differentiating its formulas numerically in its own model;
* gains, singularity policy, warnings and speed references.
"""
from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.integrate
import sympy

from pathfollow.studies.closed_loop import sampled_loop
from pathfollow.controllers.dtfl import CarDTFL, UnicycleDTFL
from pathfollow.controllers.errors import ExpressionError, ParameterError
from pathfollow.controllers.lie import lie_derivative

CIRCLE: dict = {}  # the defaults: unit circle, closed, l in [0, 2 pi)
COS = {"path_x": "l", "path_y": "cos(l)", "path_implicit": "y - cos(x)",
       "path_l0": -10.0, "path_l1": 10.0, "path_closed": False}
# Example 3.4.1: a regular curve that is far from unit speed.
QUARTIC = {"path_x": "l**4 - l + 1", "path_y": "l**3 + l + 1",
           "path_implicit": "-y**4 + x**3 + 7*y**3 + 4*x*y**2 - 5*x**2 - 22*y**2 - 13*x*y "
                            "+ 18*x + 34*y - 23",
           "path_l0": -2.0, "path_l1": 2.0, "path_closed": False}
PATHS = {"circle": CIRCLE, "cos": COS, "quartic": QUARTIC}
# Parameter ranges sampled on each path (clear of the ends of the open ones).
LAMBDAS = {"circle": (-3.0, 3.0), "cos": (-3.0, 3.0), "quartic": (-1.2, 1.2)}
# |sigma'(l)|, written out here independently of controllers.paths.
SPEEDS = {"circle": lambda l: 1.0,
          "cos": lambda l: math.hypot(1.0, math.sin(l)),
          "quartic": lambda l: math.hypot(4 * l ** 3 - 1, 3 * l ** 2 + 1)}

SPEED_REF = "(1/5)*sin(eta1) + 2"  # (3.28)
SPEED_REF_327 = "-(1/5)*(exp(-0.1*t)*0.6*sin(t - pi/3) + 2)"  # (3.27)
SPEED_REF_STEP = "-0.5 - 0.5*step(t - 10)"  # (3.26)
SPEED_REF_MIXED = "0.5 + 0.1*sin(eta1)*exp(-0.1*t)"  # needs the cross derivative


def ref_327(t, e1):
    return -0.2 * (math.exp(-0.1 * t) * 0.6 * math.sin(t - math.pi / 3) + 2.0)


REFERENCES = {SPEED_REF: lambda t, e1: 0.2 * math.sin(e1) + 2.0,
              SPEED_REF_327: ref_327,
              SPEED_REF_STEP: lambda t, e1: -0.5 - 0.5 * (t >= 10.0),
              SPEED_REF_MIXED: lambda t, e1: 0.5 + 0.1 * math.sin(e1) * math.exp(-0.1 * t),
              "max(0.2, min(1, t/5))": lambda t, e1: max(0.2, min(1.0, t / 5)),
              "1": lambda t, e1: 1.0,
              "0.5": lambda t, e1: 0.5}


# ---------------------------------------------------------------------------
# laws: built once per module (symbolic set-up), reset before each use
# ---------------------------------------------------------------------------
WIDE = {"omega_max": 100.0, "u1_max": 100.0}  # the limits stay out of the way
# One law per plant and path serves every test that does not need its own
# parameters; each also checks a speed reference and a way to set gains.
CANONICAL = {
    (UnicycleDTFL, "circle"): ({"speed_ref": SPEED_REF, **WIDE}, 0.0),
    (UnicycleDTFL, "cos"): ({"speed_ref": SPEED_REF_STEP, **WIDE}, 12.0),
    (UnicycleDTFL, "quartic"): ({"speed_ref": "0.5", "transversal_lqr": "4, 1, 0.5", **WIDE},
                                0.0),
    (CarDTFL, "circle"): ({"speed_ref": SPEED_REF_327, **WIDE}, 1.3),
    (CarDTFL, "cos"): ({"speed_ref": SPEED_REF, "transversal_poles": "-2, -3, -4",
                        "tangential_poles": "-1, -4", **WIDE}, 0.0),
    (CarDTFL, "quartic"): ({"speed_ref": SPEED_REF_MIXED, **WIDE}, 2.0),
}


class Laws:
    """Laws built once, by plant, path and parameter overrides.

    ``laws(cls, path)`` is the canonical law of that plant and path
    (``CANONICAL``); every law is handed out with its projection reset.
    """

    def __init__(self) -> None:
        self._laws: dict = {}
        self._models: dict = {}

    def __call__(self, cls, path: str, **overrides):
        if not overrides:
            overrides = CANONICAL[cls, path][0]
        key = (cls, path, tuple(sorted(overrides.items())))
        if key not in self._laws:
            self._laws[key] = cls(dict(cls.defaults(), **PATHS[path], **overrides))
        law = self._laws[key]
        law._guess = None
        return law

    def model(self, law):
        """The law's symbolic model, compiled once (:func:`symbolic_model`)."""
        if law not in self._models:
            self._models[law] = symbolic_model(law)
        return self._models[law]


@pytest.fixture(scope="module")
def laws() -> Laws:
    return Laws()


def fresh(cls, path: str = "circle", **overrides):
    """A new law (own warning flags), for the tests of the policy."""
    return cls(dict(cls.defaults(), **PATHS[path], **overrides))


def named(law, values) -> dict:
    """The outputs by name."""
    names = [o.name for o in law.outputs]
    assert len(values) == len(names)
    return dict(zip(names, values))


def chain(out: dict, kind: str, r: int) -> np.ndarray:
    return np.array([out[f"{kind}{i + 1}"] for i in range(r)])


def plant_params(law) -> dict:
    return {p.name: float(law.params[p.name]) for p in law.plant.parameters}


def evaluate_fresh(law, t, y, z, guess=None):
    """Evaluate with a projection of its own (warm-started at ``guess``)."""
    law._guess = guess
    return law.evaluate(t, list(y), list(z))


def closed_loop_rates(law, t, y, z, eps=1e-4):
    """The outputs at (y, z) and the rates of xi, eta along the closed loop.

    The closed loop is plant + extension, ``x' = g_v v + g_omega omega``,
    ``zeta' = (zeta2.., u1)``, with ``(v, omega, u1)`` from the law at (y, z).
    The rates are 5-point central differences of the law's outputs along
    that vector field; every shifted point gets its own projection (warm
    started at the base point's, so that eta1 does not jump a lap).
    """
    r = law.relative_degree
    ev = evaluate_fresh(law, t, y, z)
    out = named(law, ev.values)
    guess = law._guess
    u1 = ev.hold[0]
    field = np.array([*law.plant.rhs(t, y, (out["v"], out["omega"]), plant_params(law)),
                      *z[1:], u1])
    base = np.array([*y, *z], dtype=float)
    n = len(y)
    shifted = []
    for c in (2.0, 1.0, -1.0, -2.0):
        s = base + c * eps * field
        o = named(law, evaluate_fresh(law, t, s[:n], s[n:], guess).values)
        shifted.append(np.concatenate([chain(o, "xi", r), chain(o, "eta", r)]))
    p2, p1, m1, m2 = shifted
    rate = (-p2 + 8.0 * p1 - 8.0 * m1 + m2) / (12.0 * eps)
    return out, ev, rate[:r], rate[r:]


def sample(law, path: str, rng, offset=0.3, heading_spread=0.6, steering_spread=0.2):
    """A random state near the path: (y, z) and the geometry it was built from.

    The output point is ``sigma(l) + d n`` (n the left unit normal) with
    ``|d| <= offset`` and ``|kappa d| <= 0.6`` (inside the tube); the heading is
    along ``+-sigma'`` turned by ``beta``; the car's steering angle matches the
    curvature of the path (signed for the direction of travel) up to a
    random error. ``offset = heading_spread = steering_spread = 0`` gives a
    point of the path-following manifold (xi = 0).
    """
    lam = rng.uniform(*LAMBDAS[path])
    sg, d1, d2, _ = law.path.derivatives(lam)
    speed = math.hypot(*d1)
    tangent = d1 / speed
    normal = np.array([-tangent[1], tangent[0]])
    kappa = (d1[0] * d2[1] - d1[1] * d2[0]) / speed ** 3
    d = rng.uniform(-offset, offset)
    if abs(kappa * d) > 0.6:
        d = math.copysign(0.6 / abs(kappa), d)
    sign = rng.choice([-1.0, 1.0])
    beta = rng.uniform(-heading_spread, heading_spread)
    point = sg + d * normal
    heading = math.atan2(sign * tangent[1], sign * tangent[0]) + beta
    y = [point[0], point[1], heading]
    z = [rng.uniform(-0.5, 0.5)]
    if law.relative_degree == 3:
        ell = float(law.params["wheelbase"])
        y.append(math.atan(ell * sign * kappa) + rng.uniform(-steering_spread, steering_spread))
        z.append(rng.uniform(-0.5, 0.5))
    return y, z, {"lam": lam, "d": d, "kappa": kappa, "sign": sign, "beta": beta,
                  "speed": speed}


def reference_derivatives(ref, t, e1, h=1e-4):
    """ref and its partial derivatives (t, e1, tt, te, ee) by central differences."""
    f = ref
    return (f(t, e1),
            (f(t + h, e1) - f(t - h, e1)) / (2 * h),
            (f(t, e1 + h) - f(t, e1 - h)) / (2 * h),
            (f(t + h, e1) - 2 * f(t, e1) + f(t - h, e1)) / h ** 2,
            (f(t + h, e1 + h) - f(t + h, e1 - h) - f(t - h, e1 + h) + f(t - h, e1 - h))
            / (4 * h * h),
            (f(t, e1 + h) - 2 * f(t, e1) + f(t, e1 - h)) / h ** 2)


def tangential_law(law, ref, t, eta, feedforward=True):
    """The thesis's tangential law (2.24) / (3.18, k4 = 0), with feedforward."""
    r, k = law.relative_degree, law.k_tangential
    e1, e2 = eta[0], eta[1]
    value, d_t, d_e, d_tt, d_te, d_ee = reference_derivatives(ref, t, e1)
    rate = d_t + d_e * e2
    if r == 2:
        return k[0] * (e2 - value) + (rate if feedforward else 0.0)
    e3 = eta[2]
    if not feedforward:
        return k[0] * (e2 - value) + k[1] * e3
    accel = d_tt + 2 * d_te * e2 + d_ee * e2 ** 2 + d_e * e3
    return k[0] * (e2 - value) + k[1] * (e3 - rate) + accel


def symbolic_model(law):
    """Compile, from ``law.symbols``, the decoupling matrix and friends.

    Returns a function of the augmented state ``(x, zeta, l)`` giving
    ``D = [[L_g1 eta_r, L_g2 eta_r], [L_g1 xi_r, L_g2 xi_r]]`` (row-major),
    ``L_f eta_r`` (= L_f^r pi), ``l'`` and the chains ``eta``, ``xi``.
    """
    s = law.symbols
    st, top_eta, top_xi = s["states"], s["eta"][-1], s["xi"][-1]
    # The law's chains hold s opaque, s(X_out, Y_out) with the output point
    # appended to the state; put the path's s(x, y) in.
    alpha = s["xi"][0]
    concrete = law.form.expr.subs(dict(zip(law.form.variables[:2], alpha.args[:2])))
    exprs = [lie_derivative(top_eta, s["g1"], st), lie_derivative(top_eta, s["g2"], st),
             lie_derivative(top_xi, s["g1"], st), lie_derivative(top_xi, s["g2"], st),
             lie_derivative(top_eta, s["f"], st), s["f"][len(st) - 3], *s["eta"], *s["xi"]]
    # ... and the path's sigma(l) for the opaque curve.
    curve = dict(zip(s["sigma"], law.path.sigma_expr))
    # The chain keeps v_nominal and the model's lengths as symbols (the native law's
    # parameters): their numbers here.
    numbers = {symbol: law.model_params[name] if name in law.model_params else
               getattr(law, name) for name, symbol in law.symbolic_chain().parameters.items()}
    exprs = [sympy.sympify(e).subs(alpha, concrete).subs(curve).subs(numbers).doit()
             for e in exprs]
    function = sympy.lambdify(st, exprs, modules="math", cse=True)
    r = law.relative_degree

    def model(x, zeta, lam):
        v = function(*x, *zeta, lam, x[0], x[1])  # the output point is (x, y)
        return {"D": np.array(v[:4]).reshape(2, 2), "Lf_r_pi": v[4], "lam_rate": v[5],
                "eta": np.array(v[6:5 + r]), "xi": np.array(v[5 + r:5 + 2 * r])}
    return model


# ---------------------------------------------------------------------------
# 1. exact linearization, in the whole tube
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("cls, path", list(CANONICAL),
                         ids=[f"{c.__name__}-{p}" for c, p in CANONICAL])
def test_closed_loop_is_linear_off_the_path(laws, cls, path):
    """xi_r' = k . xi and eta_r' = v_tangential anywhere in the tube, chains below.

    Off the path this needs the exact rate of the closest point (the
    thesis's sigma'^T y' / |sigma'|^2 is exact only on it).
    """
    law = laws(cls, path)
    overrides, t = CANONICAL[cls, path]
    r = law.relative_degree
    k = np.array(law.k_transversal)
    ref = REFERENCES[overrides["speed_ref"]]
    rng = np.random.default_rng(7)
    off_path = 0
    for _ in range(8):
        y, z, geo = sample(law, path, rng)
        out, ev, d_xi, d_eta = closed_loop_rates(law, t, y, z)
        xi, eta = chain(out, "xi", r), chain(out, "eta", r)
        # Where none of the policy measures acts (checked, not assumed).
        assert out["margin"] > law.margin_warn and out["tube_margin"] > 2 * law.tube_min
        assert abs(out["omega"]) < law.omega_max and abs(ev.hold[0]) < law.u1_max
        assert ev.warning is None
        off_path += abs(geo["d"]) > 0.05
        scale = 1.0 + np.abs(xi).max() + np.abs(d_xi).max()
        np.testing.assert_allclose(d_xi[:-1], xi[1:], atol=1e-8 * scale)
        assert d_xi[-1] == pytest.approx(k @ xi, abs=1e-8 * scale)
        scale = 1.0 + np.abs(eta[1:]).max() + np.abs(d_eta).max()
        np.testing.assert_allclose(d_eta[:-1], eta[1:], atol=1e-8 * scale)  # eta1' = eta2 ...
        assert d_eta[-1] == pytest.approx(tangential_law(law, ref, t, eta), abs=1e-6 * scale)
    assert off_path >= 4  # most samples really are off the path


def test_gains_from_poles_set_the_closed_loop(laws):
    """The poles given are those of the linear chains (numpy.poly).

    ``test_closed_loop_is_linear_off_the_path[CarDTFL-cos]`` checks the
    closed loop of this law with these gains.
    """
    law = laws(CarDTFL, "cos")
    assert CANONICAL[CarDTFL, "cos"][0]["transversal_poles"] == "-2, -3, -4"
    # chain x^(r) = sum k_i x^(i-1): characteristic polynomial s^r - k_r s^(r-1) - ... - k_1
    np.testing.assert_allclose(law.k_transversal, -np.poly([-2, -3, -4])[1:][::-1])
    np.testing.assert_allclose(law.k_tangential, -np.poly([-1, -4])[1:][::-1])
    np.testing.assert_allclose(law.k_transversal, [-24.0, -26.0, -9.0])
    # the defaults are overridden, even where they are not Hurwitz
    law = UnicycleDTFL(dict(UnicycleDTFL.defaults(), k1=5.0, k3=2.0,
                            transversal_poles="-2, -5", tangential_poles="-2.5"))
    np.testing.assert_allclose(law.k_transversal, [-10.0, -7.0])
    np.testing.assert_allclose(law.k_tangential, [-2.5])


def test_gains_from_lqr_are_control_lqr(laws):
    law = laws(UnicycleDTFL, "quartic")
    assert CANONICAL[UnicycleDTFL, "quartic"][0]["transversal_lqr"] == "4, 1, 0.5"
    a, b = np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]])
    gain, _, _ = control.lqr(a, b, np.diag([4.0, 1.0]), np.array([[0.5]]))
    np.testing.assert_allclose(law.k_transversal, -np.asarray(gain).ravel(), rtol=1e-10)
    # the LQR chain is Hurwitz
    closed = a + b @ np.atleast_2d(law.k_transversal)
    assert np.all(np.linalg.eigvals(closed).real < 0)
    assert law.k_tangential == [-1.0]  # default k3 kept


# ---------------------------------------------------------------------------
# 2. against the thesis, on the path
# ---------------------------------------------------------------------------
def unicycle_thesis_entries(x1, x2, x3, x4, v):
    """(2.16) as printed, keyed by the thesis's labels."""
    c, s = math.cos(x3), math.sin(x3)
    return {"Lg1 Lf alpha": 2 * (v + x4) * (x2 * c - x1 * s),
            "Lg2 Lf alpha": 2 * x1 * c + 2 * x2 * s,
            "Lg1 Lf pi": (v + x4) * (x1 * c + x2 * s),
            "Lg2 Lf^2 pi": -(x2 * c - x1 * s)}  # printed L_f^2: a typo for L_f


def test_unicycle_decoupling_matrix_against_2_16_2_17(laws):
    """On the circle (any heading): (2.16) with L_g1 and L_g2 swapped.

    In (2.13) g1 = e4 is u1 = zeta1' and g2 = e3 is omega. The law's
    ``L_g1 L_f alpha`` is the thesis's ``L_g2 L_f alpha`` and so on, in all
    four entries; hence det D = -2 (v + x4), the negative of (2.17).
    """
    law = laws(UnicycleDTFL, "circle")
    model = laws.model(law)
    v = law.v_nominal
    rng = np.random.default_rng(11)
    for _ in range(6):
        lam = rng.uniform(0.0, 2 * math.pi)
        x1, x2, x3 = math.cos(lam), math.sin(lam), rng.uniform(-math.pi, math.pi)
        x4 = rng.uniform(-0.8, 0.8)
        d = model((x1, x2, x3), (x4,), lam)["D"]
        thesis = unicycle_thesis_entries(x1, x2, x3, x4, v)
        # the law's columns: (u1, omega) = (g1, g2) of (2.13)
        assert d[0, 0] == pytest.approx(thesis["Lg2 Lf^2 pi"], abs=1e-12)
        assert d[0, 1] == pytest.approx(thesis["Lg1 Lf pi"], abs=1e-12)
        assert d[1, 0] == pytest.approx(thesis["Lg2 Lf alpha"], abs=1e-12)
        assert d[1, 1] == pytest.approx(thesis["Lg1 Lf alpha"], abs=1e-12)
        # as printed (g1 column first) the entries do not match: a swap, not a rewrite
        printed = np.array([[thesis["Lg1 Lf pi"], thesis["Lg2 Lf^2 pi"]],
                            [thesis["Lg1 Lf alpha"], thesis["Lg2 Lf alpha"]]])
        assert np.abs(printed - d).max() > 0.1
        assert np.linalg.det(d) == pytest.approx(-2 * (v + x4), abs=1e-12)
        assert np.linalg.det(printed) == pytest.approx(2 * (v + x4), abs=1e-12)  # (2.17)
    # "nonsingular ... where x4 != 0": it is x4 != -v (2.17)
    d0 = model((1.0, 0.0, math.pi / 2), (0.0,), 0.0)["D"]
    assert abs(np.linalg.det(d0)) == pytest.approx(2 * v)
    d_stop = model((1.0, 0.0, math.pi / 2), (-v,), 0.0)["D"]
    assert np.linalg.det(d_stop) == pytest.approx(0.0, abs=1e-14)


def test_unicycle_jacobian_of_T_is_2_20(laws):
    """det dT (2.19) = 4 (v + x4): (2.20) prints it as det D."""
    law = laws(UnicycleDTFL, "circle")
    rng = np.random.default_rng(12)
    v = law.v_nominal
    for _ in range(4):
        lam = rng.uniform(0.5, 5.5)
        state = np.array([math.cos(lam), math.sin(lam), rng.uniform(-math.pi, math.pi),
                          rng.uniform(-0.8, 0.8)])

        def T(s):
            o = named(law, evaluate_fresh(law, 0.0, s[:3], s[3:], guess=lam).values)
            return np.array([o["eta1"], o["eta2"], o["xi1"], o["xi2"]])

        h = 1e-6
        jac = np.column_stack([(T(state + h * e) - T(state - h * e)) / (2 * h)
                               for e in np.eye(4)])
        assert np.linalg.det(jac) == pytest.approx(4 * (v + state[3]), rel=1e-6)


def car_thesis(path, lam, x, v, ell, printed=frozenset()):
    """The thesis's tangential quantities (3.21)-(3.25) at (x, lam), x in R^6.

    Corrected forms unless a label is in ``printed``: ``"3.22"`` (Omega'
    without the x6 term), ``"3.23"`` (sum sigma_i' sigma_i), ``"3.24"``
    (lambda' = eta2/|sigma'|^2), ``"Delta''"`` (the printed Delta''),
    ``"Omega2"`` (the printed sign of x3' x6 cos x3), ``"3.25"`` ((3.25) as
    printed instead of the derivative of eta3). The other pieces as printed
    are correct: Delta, Omega (3.21), and (3.25)'s structure.
    """
    sg, d1, d2, d3 = path.derivatives(lam)
    n = math.hypot(*d1)
    p, q = d1 @ d2, d2 @ d2 + d1 @ d3
    _, _, x3, x4, x5, x6 = x
    c, s, tn = math.cos(x3), math.sin(x3), math.tan(x4)
    w = v + x5
    along, across = np.array([c, s]), np.array([-s, c])
    delta = d1 / n
    delta1 = d2 / n - d1 * ((d1 @ sg) if "3.23" in printed else p) / n ** 3
    if "Delta''" in printed:
        delta2 = (n ** 3 * (d3 * n + d2 * p - d1 * q)) / n ** 6 \
            - 3 * (n ** 2 * p * (d2 * n - d1 * p)) / n ** 6
    else:
        delta2 = d3 / n - 2 * p * d2 / n ** 3 - q * d1 / n ** 3 + 3 * p ** 2 * d1 / n ** 5
    omega = w * along
    omega1 = (0.0 if "3.22" in printed else x6) * along + w ** 2 / ell * tn * across
    x3_rate = w / ell * tn
    omega2 = (x3_rate * x6 * np.array([-s, -c if "Omega2" in printed else c])
              - x3_rate * w ** 2 / ell * tn * along + 2 * x6 * w / ell * tn * across)
    eta2 = delta @ omega
    lam_rate = eta2 / (n ** 2 if "3.24" in printed else n)
    eta3 = (delta1 @ omega) * lam_rate + delta @ omega1
    if "3.25" in printed:
        lf3 = (eta2 / n * (delta1 @ omega1 + delta1 @ omega + (delta2 @ omega) * eta2 / n
                           + eta2 * (d1 @ sg) / n ** 3 * (delta1 @ omega))
               + lam_rate * (delta1 @ omega1) + delta @ omega2)
    else:
        lam_accel = eta3 / n - eta2 * p * lam_rate / n ** 3
        lf3 = ((delta2 @ omega) * lam_rate ** 2 + (delta1 @ omega) * lam_accel
               + 2 * lam_rate * (delta1 @ omega1) + delta @ omega2)
    return {"eta2": eta2, "eta3": eta3, "lam_rate": lam_rate, "Lf3_pi": lf3,
            "delta1": delta1, "delta2": delta2}


@pytest.mark.parametrize("path", ["circle", "cos", "quartic"])
def test_car_decoupling_matrix_against_3_10_3_11(laws, path):
    """On the path (any heading, steering, zeta): (3.10) with L_g1, L_g2 swapped.

    In (3.6) g1 = e6 is u1 = zeta2' and g2 = e4 the steering rate omega; the
    entries (3.10) labels L_g1 belong to g2 and vice versa. The pi row of
    (3.10) is for a unit-speed sigma; for pi = eta1 = arc length (3.20) of a
    general curve it is divided by |sigma'|. (3.11) is right with the
    correct labels (with those of (3.10) the determinant is -(3.11)).
    """
    law = laws(CarDTFL, path)
    model = laws.model(law)
    v, ell = law.v_nominal, float(law.params["wheelbase"])
    rng = np.random.default_rng(13)
    for _ in range(6):
        y, z, geo = sample(law, path, rng, offset=0.0, heading_spread=math.pi,
                           steering_spread=0.5)
        m = model(y, z, geo["lam"])
        d = m["D"]
        _, d1, _, _ = law.path.derivatives(geo["lam"])
        n = geo["speed"]
        _, grad, _ = law.path.implicit(y[0], y[1])
        c, s = math.cos(y[2]), math.sin(y[2])
        w = v + z[0]
        sec2 = 1.0 / math.cos(y[3]) ** 2
        thesis = {"Lg1 Lf2 alpha": w ** 2 / ell * (grad[1] * c - grad[0] * s) * sec2,
                  "Lg2 Lf2 alpha": grad[0] * c + grad[1] * s,
                  "Lg1 Lf2 pi": w ** 2 / ell * (1 + math.tan(y[3]) ** 2)
                  * (d1[1] * c - d1[0] * s),
                  "Lg2 Lf2 pi": d1[0] * c + d1[1] * s}
        scale = 1.0 + np.abs(d).max()
        assert d[0, 0] == pytest.approx(thesis["Lg2 Lf2 pi"] / n, abs=1e-12 * scale)
        assert d[0, 1] == pytest.approx(thesis["Lg1 Lf2 pi"] / n, abs=1e-12 * scale)
        assert d[1, 0] == pytest.approx(thesis["Lg2 Lf2 alpha"], abs=1e-12 * scale)
        assert d[1, 1] == pytest.approx(thesis["Lg1 Lf2 alpha"], abs=1e-12 * scale)
        det_311 = w ** 2 / (ell * math.cos(y[3]) ** 2) * (d1[0] * grad[1] - d1[1] * grad[0])
        assert np.linalg.det(d) == pytest.approx(det_311 / n, rel=1e-10)
        as_printed = np.array([[thesis["Lg1 Lf2 pi"], thesis["Lg2 Lf2 pi"]],
                               [thesis["Lg1 Lf2 alpha"], thesis["Lg2 Lf2 alpha"]]]) / [[n], [1]]
        assert np.linalg.det(as_printed) == pytest.approx(-det_311 / n, rel=1e-10)
        if path == "circle":  # unit speed: (3.11) exactly
            assert np.linalg.det(d) == pytest.approx(det_311, rel=1e-10)


@pytest.mark.parametrize("path", ["circle", "cos", "quartic"])
def test_car_tangential_states_against_3_21_3_25(laws, path):
    """On the path-following manifold, random zeta: eta2 = (3.21), eta3 and L_f^3 pi.

    With the corrected (3.22)-(3.25) the thesis's eta3 and L_f^3 pi equal the
    law's to rounding (L_f^3 pi = 0 on Gamma*: eta3 = +-zeta2 there). As
    printed: (3.22) drops x6 (cos x3, sin x3), so eta3 comes out 0 instead of
    +-zeta2; (3.23)'s sum sigma_i' sigma_i spoils eta3; (3.24)'s |sigma'|^2,
    the printed Delta'' and the sign in Omega2 each spoil L_f^3 pi (the
    curve-speed ones only where |sigma'| != 1). The terms of (3.25) that are
    wrong as printed carry Delta' . Omega = 0 here: see
    test_thesis_derivation_in_its_own_model.
    """
    law = laws(CarDTFL, path)
    model = laws.model(law)
    v, ell = law.v_nominal, float(law.params["wheelbase"])
    rng = np.random.default_rng(14)
    worst = {label: 0.0 for label in ("3.22", "3.23", "3.24", "Delta''", "Omega2")}
    for _ in range(6):
        y, z, geo = sample(law, path, rng, offset=0.0, heading_spread=0.0,
                           steering_spread=0.0)
        m = model(y, z, geo["lam"])
        np.testing.assert_allclose(m["xi"], 0.0, atol=1e-9)  # on Gamma*
        out = named(law, evaluate_fresh(law, 0.0, y, z).values)
        x = [*y, *z]
        thesis = car_thesis(law.path, geo["lam"], x, v, ell)
        w = v + z[0]
        assert out["eta2"] == pytest.approx(thesis["eta2"], abs=1e-12)
        assert out["eta2"] == pytest.approx(geo["sign"] * w, abs=1e-12)
        assert out["eta3"] == pytest.approx(thesis["eta3"], abs=1e-12)
        assert out["eta3"] == pytest.approx(geo["sign"] * z[1], abs=1e-12)
        assert m["eta"][1] == pytest.approx(out["eta3"], abs=1e-12)
        # eta3 = +-zeta2 on Gamma*, so eta3' = +-u1 there: no drift term
        assert m["Lf_r_pi"] == pytest.approx(0.0, abs=1e-12)
        # the corrected (3.25) cancels to the same 0 (its terms do not vanish)
        scale = 1.0 + abs(thesis["Lf3_pi"])
        assert m["Lf_r_pi"] == pytest.approx(thesis["Lf3_pi"], abs=1e-11 * scale)
        # (3.25) as printed: equal here, its faulty terms carry Delta' . Omega = 0
        printed = car_thesis(law.path, geo["lam"], x, v, ell, printed={"3.25"})
        assert m["Lf_r_pi"] == pytest.approx(printed["Lf3_pi"], abs=1e-11 * scale)
        for label in worst:
            bad = car_thesis(law.path, geo["lam"], x, v, ell, printed={label})
            worst[label] = max(worst[label], abs(bad["eta3"] - out["eta3"]),
                               abs(bad["Lf3_pi"] - m["Lf_r_pi"]))
    assert worst["3.22"] > 0.05 and worst["Omega2"] > 0.005
    if path == "circle":  # unit speed, sigma . sigma' = 0: those forms agree
        assert max(worst["3.23"], worst["3.24"], worst["Delta''"]) < 1e-12
    else:
        assert min(worst["3.23"], worst["3.24"], worst["Delta''"]) > 1e-5


@pytest.mark.parametrize("path", ["cos", "quartic"])
def test_exact_projection_rate_on_the_path_is_eta2_over_speed(laws, path):
    """lambda' = eta2 / |sigma'| on the path (any heading): (3.24) has |sigma'|^2."""
    law = laws(CarDTFL, path)
    model = laws.model(law)
    rng = np.random.default_rng(15)
    for _ in range(5):
        y, z, geo = sample(law, path, rng, offset=0.0, heading_spread=1.2,
                           steering_spread=0.5)
        m = model(y, z, geo["lam"])
        eta2 = m["eta"][0]
        assert m["lam_rate"] == pytest.approx(eta2 / geo["speed"], rel=1e-12)
        if abs(eta2) > 0.05 and abs(geo["speed"] - 1) > 0.05:
            assert m["lam_rate"] != pytest.approx(eta2 / geo["speed"] ** 2, rel=1e-3)


def test_thesis_delta_derivatives(laws):
    """Delta = sigma'/|sigma'|: (3.23) and Delta'' against finite differences."""
    law = laws(CarDTFL, "quartic")
    path = law.path

    def delta(l):
        d1 = path.derivatives(l)[1]
        return d1 / math.hypot(*d1)

    x = [0.0] * 6
    h = 1e-4
    for lam in (-1.1, -0.4, 0.3, 0.9):
        fd1 = (-delta(lam + 2 * h) + 8 * delta(lam + h) - 8 * delta(lam - h)
               + delta(lam - 2 * h)) / (12 * h)
        fd2 = (-delta(lam + 2 * h) + 16 * delta(lam + h) - 30 * delta(lam)
               + 16 * delta(lam - h) - delta(lam - 2 * h)) / (12 * h * h)
        good = car_thesis(path, lam, x, 1.0, 1.0)
        np.testing.assert_allclose(good["delta1"], fd1, atol=1e-8)
        np.testing.assert_allclose(good["delta2"], fd2, atol=1e-5)
        assert np.abs(car_thesis(path, lam, x, 1.0, 1.0, {"3.23"})["delta1"] - fd1).max() > 0.01
        assert np.abs(car_thesis(path, lam, x, 1.0, 1.0, {"Delta''"})["delta2"] - fd2).max() > 0.01


def test_thesis_derivation_in_its_own_model(laws):
    """(3.21)-(3.25) differentiated numerically in the thesis's own model.

    In the thesis's model lambda' = Delta . Omega / |sigma'| (exact on the
    path) and eta2 = Delta . Omega (3.21); then eta3 must be L_F eta2 and
    L_f^3 pi = L_F eta3 with u = 0, at every state, not only on the path.
    The corrected (3.22)-(3.25) pass; as printed, each fails where its
    terms do not vanish: (3.25) and the eta3' line before it write
    (eta2/|sigma'|) Delta' Omega for (eta3/|sigma'|) Delta' Omega and
    +eta2 sum sigma_i' sigma_i for -eta2 sum sigma_i' sigma_i''.
    """
    path = laws(CarDTFL, "quartic").path
    v, ell = 1.0, 1.0
    rng = np.random.default_rng(16)

    def drift(state):
        x1, x2, x3, x4, x5, x6, lam = state
        w = v + x5
        d1 = path.derivatives(lam)[1]
        omega = w * np.array([math.cos(x3), math.sin(x3)])
        return np.array([w * math.cos(x3), w * math.sin(x3), w / ell * math.tan(x4), 0.0,
                         x6, 0.0, d1 @ omega / (d1 @ d1)])

    def along(fun, state, h=1e-4):
        f = drift(state)
        return (-fun(state + 2 * h * f) + 8 * fun(state + h * f) - 8 * fun(state - h * f)
                + fun(state - 2 * h * f)) / (12 * h)

    def q(name, printed=frozenset()):
        return lambda st: car_thesis(path, st[6], st[:6], v, ell, printed)[name]

    failures = {label: 0.0 for label in ("3.22", "3.23", "3.24", "3.25")}
    for _ in range(5):
        lam = rng.uniform(-1.1, 1.1)
        state = np.array([*rng.uniform(-2, 2, 2), rng.uniform(-math.pi, math.pi),
                          rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5),
                          rng.uniform(-0.5, 0.5), lam])
        eta3, lf3 = q("eta3")(state), q("Lf3_pi")(state)
        assert along(q("eta2"), state) == pytest.approx(eta3, abs=1e-8)
        assert along(q("eta3"), state) == pytest.approx(lf3, abs=1e-7 * (1 + abs(lf3)))
        for label in ("3.22", "3.23", "3.24"):
            failures[label] = max(failures[label], abs(q("eta3", {label})(state) - eta3))
        failures["3.25"] = max(failures["3.25"], abs(q("Lf3_pi", {"3.25"})(state) - lf3))
    assert min(failures.values()) > 1e-3, failures


# ---------------------------------------------------------------------------
# 3. eta1 is the arc length of the closest point, eta2 the speed along the path
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("cls", [UnicycleDTFL, CarDTFL])
@pytest.mark.parametrize("path", ["circle", "cos", "quartic"])
def test_eta1_is_arc_length_eta2_speed_along_path(laws, cls, path):
    """eta1 = int_l0^l* |sigma'| (3.20); eta2 = w cos(beta) / (1 - kappa d).

    On the path (d = 0) that is the speed along it, w cos(beta), for a
    non-unit-speed curve too (the point of 3.20); off the path the
    closest point moves faster by 1/(1 - kappa d) (= tube_margin).
    """
    law = laws(cls, path)
    l0 = float(law.params["path_l0"])
    rng = np.random.default_rng(17)
    for i in range(6):
        y, z, geo = sample(law, path, rng, offset=0.0 if i % 2 else 0.3, heading_spread=1.0)
        if path == "circle":
            geo["lam"] %= 2 * math.pi
        out = named(law, evaluate_fresh(law, 0.0, y, z).values)
        assert law._guess == pytest.approx(geo["lam"], abs=1e-9)  # the closest point
        arc, _ = scipy.integrate.quad(SPEEDS[path], l0, geo["lam"], epsabs=1e-13,
                                      epsrel=1e-13)
        assert out["eta1"] == pytest.approx(arc, rel=1e-11, abs=1e-11)
        tube = 1.0 - geo["kappa"] * geo["d"]
        assert out["tube_margin"] == pytest.approx(tube, rel=1e-9)
        w = law.v_nominal + z[0]
        assert out["eta2"] == pytest.approx(geo["sign"] * w * math.cos(geo["beta"]) / tube,
                                            rel=1e-9, abs=1e-12)


# ---------------------------------------------------------------------------
# 4. gain parameters
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("cls, params, match", [
    (UnicycleDTFL, {"transversal_poles": "a, b"}, r"transversal_poles: expected 2"),
    (UnicycleDTFL, {"transversal_poles": "-1"}, r"transversal_poles: expected 2"),
    (UnicycleDTFL, {"transversal_poles": "-1, -2, -3"}, r"transversal_poles: expected 2"),
    (UnicycleDTFL, {"transversal_poles": "-1, nan"}, r"transversal_poles: expected 2"),
    (UnicycleDTFL, {"transversal_poles": "1, -2"}, r"transversal_poles must be negative"),
    (UnicycleDTFL, {"transversal_poles": "0, -2"}, r"transversal_poles must be negative"),
    (UnicycleDTFL, {"tangential_poles": "-1, -2"}, r"tangential_poles: expected 1"),
    (CarDTFL, {"tangential_poles": "-1"}, r"tangential_poles: expected 2"),
    (CarDTFL, {"tangential_poles": "-1, 3"}, r"tangential_poles must be negative"),
    (CarDTFL, {"transversal_lqr": "1, 1, 1"}, r"transversal_lqr: expected 4"),
    (CarDTFL, {"transversal_lqr": "1, 0, 1, 1"}, r"transversal_lqr weights must be positive"),
    (UnicycleDTFL, {"tangential_lqr": "1, -1"}, r"tangential_lqr weights must be positive"),
    (UnicycleDTFL, {"tangential_lqr": "x"}, r"tangential_lqr: expected 2"),
])
def test_malformed_gain_strings(cls, params, match):
    with pytest.raises(ParameterError, match=match) as info:
        cls(dict(cls.defaults(), **params))
    assert str(info.value).startswith(cls.model_name)


@pytest.mark.parametrize("cls, params, names", [
    (UnicycleDTFL, {"k1": 9.0}, "k1 = 9"),
    (UnicycleDTFL, {"k2": 1.0}, "k2 = 1"),
    (UnicycleDTFL, {"k3": 1.0}, "k3 = 1"),
    (CarDTFL, {"k2": 12.0}, "k2 = 12"),
    (CarDTFL, {"k6": 0.0}, "k6 = 0"),
])
def test_non_hurwitz_gains_name_the_thesis_convention(cls, params, names):
    with pytest.raises(ParameterError, match="the thesis convention needs k_i < 0") as info:
        cls(dict(cls.defaults(), **params))
    assert names in str(info.value)


# ---------------------------------------------------------------------------
# 5. singularities
# ---------------------------------------------------------------------------
def on_circle(cls, lam=0.3, zeta=None):
    """On the unit circle, heading along sigma', car steering for curvature 1."""
    y = [math.cos(lam), math.sin(lam), lam + math.pi / 2]
    if cls is CarDTFL:
        y.append(math.atan(1.0))
    return y, (zeta if zeta is not None else [0.0] * (cls.relative_degree - 1))


@pytest.mark.parametrize("cls", [UnicycleDTFL, CarDTFL])
@pytest.mark.parametrize("ref", [1.0, -0.5])
def test_standstill_on_the_path(cls, ref):
    """v = 0 (zeta1 = -v_nominal): D singular (2.17, 3.11); damped, bounded, restarts."""
    law = fresh(cls, speed_ref=str(ref))
    y, z = on_circle(cls, zeta=[-law.v_nominal] + [0.0] * (cls.relative_degree - 2))
    ev = law.evaluate(0.0, y, z)
    out = named(law, ev.values)
    assert all(math.isfinite(v) for v in ev.values) and math.isfinite(ev.hold[0])
    assert abs(ev.hold[0]) <= law.u1_max and abs(out["omega"]) <= law.omega_max
    assert out["v"] == 0.0 and out["margin"] < 1e-9
    assert "decoupling matrix" in ev.warning and "margin" in ev.warning
    # u1 accelerates towards the reference speed, away from standstill
    assert ev.hold[0] * ref > 0.1
    # and the closed loop restarts from standstill, staying on the path (path invariance)
    standing = fresh(cls, speed_ref=str(ref), zeta1_0=-law.v_nominal)
    run = sampled_loop(cls.plant, plant_params(law), y, standing, 0.01, 1.0)
    z, y = run.law_states[-1], run.states[-1]
    assert run.failure is None
    assert law.v_nominal + z[0] == pytest.approx(ref, abs=0.9 * abs(ref))
    assert (law.v_nominal + z[0]) * ref > 0.05
    assert math.hypot(y[0], y[1]) == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize("cls", [UnicycleDTFL, CarDTFL])
def test_near_standstill_off_the_path_is_bounded(cls):
    """Almost singular D off the path: the damped inverse keeps the limits."""
    law = fresh(cls, u1_max=3.0, omega_max=2.0)
    y, z = on_circle(cls, zeta=[-law.v_nominal + 1e-4] + [0.0] * (cls.relative_degree - 2))
    y[0], y[1], y[2] = 1.2 * y[0], 1.2 * y[1], y[2] + 0.7
    ev = law.evaluate(0.0, y, z)
    out = named(law, ev.values)
    assert all(math.isfinite(v) for v in ev.values)
    assert abs(ev.hold[0]) <= 3.0 and abs(out["omega"]) <= 2.0
    assert out["margin"] < law.margin_warn and "decoupling matrix" in ev.warning


@pytest.mark.parametrize("cls", [UnicycleDTFL, CarDTFL])
def test_centre_of_the_circle_leaves_the_tube(cls):
    """At the centre every point of the circle is closest: straighten, back to v_nominal."""
    law = fresh(cls)
    zeta = [0.3, 0.1][:cls.relative_degree - 1]
    y = [0.0, 0.0, 0.4] + ([0.2] if cls is CarDTFL else [])
    ev = law.evaluate(0.0, y, zeta)
    out = named(law, ev.values)
    assert all(math.isfinite(v) for v in ev.values)
    assert out["tube_margin"] == pytest.approx(0.0, abs=1e-9)
    assert "tubular neighbourhood" in ev.warning
    assert out["v"] == pytest.approx(law.v_nominal + 0.3)
    if cls is UnicycleDTFL:
        assert out["omega"] == 0.0
        assert ev.hold[0] == pytest.approx(-0.3)  # zeta1' = -zeta1: speed back to v_nominal
    else:
        assert out["omega"] == pytest.approx(-0.2)  # steering straightens
        assert ev.hold[0] == pytest.approx(-0.3 - 2 * 0.1)  # zeta1'' + 2 zeta1' + zeta1 = 0


@pytest.mark.parametrize("cls, y", [
    (UnicycleDTFL, [1.0, 0.0, math.nan]),
    (CarDTFL, [1.0, 0.0, 1.5, math.inf]),
    (CarDTFL, [1.0, 0.0, 1.5, math.nan]),
    (UnicycleDTFL, [math.nan, 0.0, 0.0]),
    (CarDTFL, [1.0, math.inf, 0.0, 0.0]),
], ids=["theta-nan", "phi-inf", "phi-nan", "x-nan", "y-inf"])
def test_non_finite_state_gives_finite_outputs(cls, y):
    """A non-finite plant state never leaks out: the law escapes, says so, and
    repeats its last finite diagnostics."""
    law = fresh(cls, omega_max=10.0)
    z = [0.3, 0.1][:cls.relative_degree - 1]
    before = named(law, law.evaluate(0.0, *on_circle(cls, zeta=z)).values)
    ev = law.evaluate(0.0, y, z)
    assert all(math.isfinite(v) for v in ev.values), ev.values
    assert "non-finite" in ev.warning
    out = named(law, ev.values)
    for name in ("xi1", "xi2", "eta2"):
        assert out[name] == before[name]
    assert out["v"] == pytest.approx(law.v_nominal + z[0])
    # The escape: the speed loop back to v_nominal, wheels straightened where phi is known.
    assert ev.hold[0] == pytest.approx(-z[0] - (2 * z[1] if len(z) > 1 else 0.0))
    phi = y[3] if len(y) > 3 else math.nan
    assert out["omega"] == pytest.approx(-phi if math.isfinite(phi) else 0.0)
    assert out["margin"] == 0.0


@pytest.mark.parametrize("cls", [UnicycleDTFL, CarDTFL])
def test_warnings_once_per_episode(cls):
    """A warning when a singular region is entered, none while in it, again after recovery."""
    law = fresh(cls)
    r = cls.relative_degree
    stop = on_circle(cls, zeta=[-law.v_nominal] + [0.0] * (r - 2))
    moving = on_circle(cls)
    centre = ([0.0, 0.0, 0.4] + [0.0] * (r - 2), [0.0] * (r - 1))

    def warning(state):
        law._guess = None
        return law.evaluate(0.0, *state).warning

    assert "decoupling" in warning(stop)
    assert warning(stop) is None and warning(stop) is None
    assert warning(moving) is None  # recovered: margin 1 > 2 margin_warn
    assert "decoupling" in warning(stop)
    assert "tubular" in warning(centre)
    assert warning(centre) is None
    assert warning(moving) is None
    assert "tubular" in warning(centre)


# ---------------------------------------------------------------------------
# 6. speed references
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("text", [SPEED_REF, SPEED_REF_STEP, SPEED_REF_327, SPEED_REF_MIXED,
                                  "max(0.2, min(1, t/5))", "1"])
def test_speed_ref_accepted(laws, text):
    """Accepted, and used: on the manifold u1 = eta2' is the tangential law itself."""
    law = laws(UnicycleDTFL, "circle", speed_ref=text)
    t = 3.0
    ev = law.evaluate(t, *on_circle(UnicycleDTFL, lam=0.7, zeta=[0.2]))
    assert all(math.isfinite(v) for v in ev.values)
    eta = chain(named(law, ev.values), "eta", 2)
    assert eta[1] == pytest.approx(1.2)
    # D = diag(1, 2 v) and L_f^2 pi = 0 there, so u1 = v_tangential
    assert ev.hold[0] == pytest.approx(tangential_law(law, REFERENCES[text], t, eta), abs=1e-6)


@pytest.mark.parametrize("text, message", [
    ("__import__('os')", "unexpected character '_'"),
    ("x + 1", "unknown name 'x'"),
    ("l + 1", "unknown name 'l'"),
    ("9**9**9", "exponent .* too large"),
    ("eta1(2)", "'eta1' is not a function"),
    ("", "empty"),
])
def test_speed_ref_hostile_rejected(text, message):
    with pytest.raises(ExpressionError, match=message) as info:
        UnicycleDTFL(dict(UnicycleDTFL.defaults(), speed_ref=text))
    assert info.value.what == "speed_ref"
    assert str(info.value).startswith("speed_ref")


@pytest.mark.parametrize("cls", [UnicycleDTFL, CarDTFL])
def test_without_feedforward_the_tangential_law_is_the_thesis(laws, cls):
    """feedforward = False: v_| = k3 (eta2 - ref) (2.24), k5 (eta2 - ref) + k6 eta3 (3.18)."""
    law = laws(cls, "cos", speed_ref=SPEED_REF_MIXED, feedforward=False)
    ref = REFERENCES[SPEED_REF_MIXED]
    r = cls.relative_degree
    rng = np.random.default_rng(18)
    t = 1.0
    for _ in range(3):
        y, z, _ = sample(law, "cos", rng)
        out, _, _, d_eta = closed_loop_rates(law, t, y, z)
        eta = chain(out, "eta", r)
        plain = tangential_law(law, ref, t, eta, feedforward=False)
        assert d_eta[-1] == pytest.approx(plain, abs=1e-6 * (1 + abs(plain)))
        # and that is not what the feedforward law would ask for
        assert abs(tangential_law(law, ref, t, eta) - plain) > 1e-3


@pytest.mark.parametrize("poles", [[-3, -3], [-2, -2, -2], [-1, -4, -7], [-1 + 2j, -1 - 2j, -5]])
def test_gains_from_poles_equal_control_acker(poles):
    """The closed form for the integrator chain is Ackermann's formula."""
    import control

    from pathfollow.controllers.gains import gains_from_poles, integrator_chain

    a, b = integrator_chain(len(poles))
    expected = [-float(k) for k in np.asarray(control.acker(a, b, poles)).ravel()]
    assert gains_from_poles(poles) == pytest.approx(expected, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_extension_chain_is_integrated_exactly_for_any_length(laws, n):
    """advance() is the exact flow of zeta_1' = zeta_2, ..., zeta_n' = u1 (u1 held),
    and the escape's speed loop puts the chain's poles at -1: the chain a
    relative degree n + 1 needs (the trailer's dynamic law)."""
    from scipy.linalg import expm

    law = laws(CarDTFL, "circle")
    z, u1, h = [0.3, -0.2, 0.5, 0.1][:n], 0.7, 0.37
    a = np.zeros((n + 1, n + 1))
    a[np.arange(n), np.arange(1, n + 1)] = 1.0          # state (zeta, u1), u1' = 0
    exact = expm(a * h) @ np.array([*z, u1])
    np.testing.assert_allclose(law.advance(z, [u1], h), exact[:n], rtol=1e-13, atol=1e-15)
    closed = np.zeros((n, n))
    closed[np.arange(n - 1), np.arange(1, n)] = 1.0
    for j in range(n):                                   # u1 = -sum C(n, j) zeta_j
        e = np.zeros(n)
        e[j] = 1.0
        closed[n - 1, j] = law._escape_rates(list(e))[0]
    # All n poles at -1 is (closed + I)^n = 0 with (closed + I)^(n-1) != 0 (one
    # Jordan block): exact in integers. eigvals would be off by ~eps^(1/n) at a
    # defective eigenvalue (1e-4 for n = 4), rounding the test should not rest on.
    shifted = closed + np.eye(n)
    assert not np.any(np.linalg.matrix_power(shifted, n))
    assert np.any(np.linalg.matrix_power(shifted, n - 1))
