"""Dynamic transverse feedback linearization (thesis 2.2, 3.2-3.5, Algorithm 1).

The speed becomes a controller state, ``v = v_nominal + zeta1`` (dynamic
extension: one integrator for the unicycle, 2.13; two for the car, 3.5),
so that the virtual output ``(pi, alpha)`` (2.14, 3.8) has the vector
relative degree ``{r, r}`` and the feedback

    u = D^{-1} (-(L_f^r pi, L_f^r alpha) + (v_tangential, v_transversal))   (2.22, 3.15)

decouples the tangential chain ``eta`` (motion along the path) from the
transversal chain ``xi`` (distance to it), both chains of integrators.

``pi`` is the arc length (3.20) of the closest point ``lambda*`` (3.19), for
any regular curve, unit-speed or not. Its derivatives need
``d lambda*/dt``; the thesis uses ``sigma'^T y' / |sigma'|^2``, exact only on
the path. Here ``lambda`` joins the state with the exact rate from the
implicit function theorem applied to ``(sigma(lambda) - y) . sigma'(lambda) = 0``:

    lambda' = sigma' . y' / (|sigma'|^2 + (sigma - y) . sigma'')

so the Lie derivatives, derived symbolically once per instance, are exact
in the whole tubular neighbourhood, and ``(3.21)-(3.25)`` follow from them
(the tests compare both on the path).

Singularity policy
------------------
* ``det D -> 0`` (the speed ``v_nominal + zeta1`` near 0, 2.17, 3.11): the
  inverse is replaced by damped least squares, ``u = D^T (D D^T +
  mu^2 I)^{-1} w`` with ``mu`` growing as the decoupling margin (``|det D|``
  over the product of the row norms) falls below ``margin_warn``; then
  ``|u1| <= u1_max`` and ``|omega| <= omega_max``. Near the path at speed
  ``mu = 0``: the law is exact there.
* The closest point leaving the tubular neighbourhood (the robot near a
  centre of curvature, where ``|sigma'|^2 + (sigma - y) . sigma''`` vanishes;
  ``tube_margin`` below ``tube_min``) or a non-finite law: the robot drives
  on with wheels straightening and the speed returning to ``v_nominal``
  (``u1`` a stable speed loop, ``omega`` 0 or straightening the steering),
  which carries it out of the singular region.
* Either case is logged once per episode, and the outputs ``margin`` and
  ``tube_margin`` are always available.

The controller integrates its extension states over each communication
step with the rate ``u1`` held, and holds the physical commands ``v`` and
``omega`` (the plant's inputs); holding the extended input in the plant
instead would change the speed within the step and lose path invariance
at speed changes.
"""
from __future__ import annotations

import math
from typing import Any, ClassVar, Mapping, Sequence

import numpy as np
import sympy

from ..plants.car import CAR
from ..plants.model import PlantModel
from ..plants.unicycle import UNICYCLE

from .errors import ParameterError, PathError
from .expressions import differentiate, parse_expression
from .gains import chain_poles, gains_from_lqr, gains_from_poles, parse_numbers
from .law import (ControlLaw, Episodes, Evaluation, LawOutput, LawParameter, limit_steering,
                  symbolic_work)
from .lie import (closest_point_rate, compile_with_jet, lie_derivative, opaque_curve,
                  opaque_output)
from .implicit_forms import law_jet
from .path_setup import PATH_PARAMETERS, form_messages, path_from_params

__all__ = ["DynamicTransverseLaw", "UnicycleDTFL", "CarDTFL"]


class DynamicTransverseLaw(ControlLaw):
    """DTFL for a plant with heading ``theta`` at state index 2.

    Subclasses set the plant, the relative degree ``r`` (= the number of
    extension states + 1) and the names of the gains.
    """

    plant: ClassVar[PlantModel]
    relative_degree: ClassVar[int]
    transversal_gains: ClassVar[tuple[str, ...]]
    tangential_gains: ClassVar[tuple[str, ...]]

    def __init__(self, params: Mapping[str, Any]) -> None:
        super().__init__(params)
        p = self.params
        name = self.model_name
        r = self.relative_degree
        self.path, self.form = path_from_params(p, name)
        self.setup_messages += form_messages(self.form)
        self.v_nominal = float(p["v_nominal"])
        if self.v_nominal == 0.0:
            raise ParameterError(f"{name}: v_nominal must be nonzero (D is singular at "
                                 "zero speed, eq. 2.17 / 3.11)")
        self.k_transversal = self._gains("transversal", self.transversal_gains, r)
        self.k_tangential = self._gains("tangential", self.tangential_gains, r - 1)
        for what, value in (("omega_max", p["omega_max"]), ("u1_max", p["u1_max"])):
            if not float(value) > 0.0:
                raise ParameterError(f"{name}: {what} must be positive, got {value}")
        if not 0.0 < float(p["tube_min"]) < 1.0:
            raise ParameterError(f"{name}: tube_min must lie in (0, 1), got {p['tube_min']}")
        self.omega_max = float(p["omega_max"])
        if "phi_max" in p and not 0.0 < float(p["phi_max"]) < math.pi / 2:
            raise ParameterError(f"{name}: phi_max must lie in (0, pi/2), got {p['phi_max']}")
        self.u1_max = float(p["u1_max"])
        self.margin_warn = float(p["margin_warn"])
        self.tube_min = float(p["tube_min"])
        self.feedforward = bool(p["feedforward"])
        self._reference = self._speed_reference(str(p["speed_ref"]))
        self._model_params = {q.name: float(p[q.name]) for q in self.plant.parameters}
        with symbolic_work(self.model_name):
            self._law = self._derive()
        self._warned = {"decoupling": False, "tube": False, "state": False,
                        "steering": False}
        self._limits = Episodes()
        self._guess: float | None = None
        # Last finite diagnostics (xi, eta2..), reported while the law
        # cannot be evaluated; NaN never leaves the law.
        self._diagnostics: Sequence[float] = (0.0,) * (2 * self.relative_degree - 1)
        self._eta1 = 0.0

    # -- set-up ---------------------------------------------------------------
    def _gains(self, kind: str, names: tuple[str, ...], order: int) -> list[float]:
        p = self.params
        name = self.model_name
        if str(p[f"{kind}_poles"]).strip():
            poles = parse_numbers(str(p[f"{kind}_poles"]), order, f"{name}: {kind}_poles")
            if any(q >= 0.0 for q in poles):
                raise ParameterError(f"{name}: {kind}_poles must be negative, got {poles}")
            return gains_from_poles(poles)
        if str(p[f"{kind}_lqr"]).strip():
            weights = parse_numbers(str(p[f"{kind}_lqr"]), order + 1, f"{name}: {kind}_lqr")
            if any(w <= 0.0 for w in weights):
                raise ParameterError(f"{name}: {kind}_lqr weights must be positive, "
                                     f"got {weights}")
            return gains_from_lqr(weights)
        gains = [float(p[g]) for g in names]
        poles = chain_poles(gains)
        if not np.all(poles.real < 0.0):
            listing = ", ".join(f"{g} = {k:g}" for g, k in zip(names, gains))
            raise ParameterError(f"{name}: gains {listing} do not stabilize the {kind} chain "
                                 f"(poles {np.round(poles, 4).tolist()}); the thesis "
                                 "convention needs k_i < 0")
        return gains

    def _speed_reference(self, text: str):
        """Compile eta2_ref(t, eta1) and the derivatives the feedforward needs."""
        t, e1 = sympy.Symbol("t", real=True), sympy.Symbol("eta1", real=True)
        ref = parse_expression(text, ["t", "eta1"], what="speed_ref")
        d_t, d_e = differentiate(ref, t), differentiate(ref, e1)
        exprs = [ref, d_t, d_e, differentiate(d_t, t), differentiate(d_t, e1),
                 differentiate(d_e, e1)]
        return sympy.lambdify([t, e1], exprs, modules="math", cse=True)

    def _derive(self):
        """Derive the virtual-output chains symbolically; compile them once."""
        r = self.relative_degree
        path = self.path
        x = sympy.symbols(self.plant.states, real=True)
        zeta = sympy.symbols([f"zeta{i + 1}" for i in range(r - 1)], real=True)
        lam = path.l_symbol
        g_v, g_omega = self.plant.columns(x, self._model_params, sympy)
        output = self.plant.output(x, self._model_params, sympy)
        speed = self.v_nominal + zeta[0]
        drift_x = [speed * c for c in g_v]
        # Extension (2.13, 3.5): zeta1' = zeta2, ..., zeta_{r-1}' = u1.
        drift_zeta = [*zeta[1:], 0]
        y_rate = [lie_derivative(h, drift_x, x) for h in output]
        sigma = opaque_curve(lam)
        lam_rate, _ = closest_point_rate(sigma, lam, output, y_rate)
        states = [*x, *zeta, lam]
        f = [*drift_x, *drift_zeta, lam_rate]
        g1 = [0] * len(x) + [0] * (r - 2) + [1, 0]
        g2 = [*g_omega, *([0] * (r - 1)), 0]
        opaque = opaque_output(output, states, (f, g1, g2),
                               lam if self.form.uses_projection else None)
        f, g1, g2 = opaque.fields
        states = opaque.states
        d1 = [sympy.diff(c, lam) for c in sigma]
        arc_speed = sympy.sqrt(d1[0] ** 2 + d1[1] ** 2)
        eta = [arc_speed * lam_rate]                      # eta2 = d(eta1)/dt, cf. (3.21)
        for _ in range(r - 2):
            eta.append(lie_derivative(eta[-1], f, states))
        xi = [opaque.alpha]
        for _ in range(r - 1):
            xi.append(lie_derivative(xi[-1], f, states))
        top_eta, top_xi = (eta[-1], xi[-1])
        exprs = [*xi, *eta,
                 lie_derivative(top_eta, f, states), lie_derivative(top_xi, f, states),
                 lie_derivative(top_eta, g1, states), lie_derivative(top_eta, g2, states),
                 lie_derivative(top_xi, g1, states), lie_derivative(top_xi, g2, states)]
        self.symbols = {"states": states, "f": f, "g1": g1, "g2": g2, "xi": xi, "eta": eta,
                        "sigma": sigma}
        function, jet, _ = compile_with_jet(exprs, [*x, *zeta, lam], opaque.alpha, sigma)
        self._jet = law_jet(self.form, jet, path)
        return function

    # -- interface --------------------------------------------------------------
    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(f"zeta{i + 1}" for i in range(self.relative_degree - 1))

    def initial_state(self) -> list[float]:
        """Return the extension states at t0 (parameters ``zeta1_0``...)."""
        return [float(self.params[f"{n}_0"]) for n in self.state_names]

    def advance(self, z: Sequence[float], hold: Sequence[float], h: float) -> list[float]:
        """Integrate the extension chain exactly over ``h`` with ``u1`` held."""
        u1 = hold[0]
        if len(z) == 1:
            return [z[0] + h * u1]
        return [z[0] + h * z[1] + 0.5 * h * h * u1, z[1] + h * u1]

    def evaluate(self, t: float, y: Sequence[float], z: Sequence[float] = ()) -> Evaluation:
        """Return the outputs at plant state ``y``, extension state ``z``.

        Outputs: ``v, omega, xi1..xir, eta1..etar, margin, tube_margin,
        zeta...``; ``hold`` is ``(u1,)``, the rate of the last extension
        state, held by :meth:`advance` over the next step.
        """
        r = self.relative_degree
        z = list(z) if len(z) else self.initial_state()
        v = self.v_nominal + z[0]
        point = self.plant.output(y, self._model_params)
        warning = None
        values: Sequence[float] = ()
        ok = all(math.isfinite(w) for w in (*y, *z))
        tube = 0.0
        if ok:
            projection = self.path.project(point, self._guess)
            self._guess = projection.l
            self._eta1 = self.path.arc_length(projection.l)
            tube = self.path.tube_margin(projection.l, point)
            if tube >= self.tube_min:
                try:
                    jet = self._jet(point[0], point[1], projection.l)
                    values = self._law(*y, *z, projection.l, *jet,
                                       *self.path.curve_jet(projection.l))
                    ok = all(math.isfinite(w) for w in values)
                except (ArithmeticError, ValueError, PathError):
                    ok = False
                if not ok and not self._warned["state"]:
                    self._warned["state"] = True
                    warning = ("the law cannot be evaluated here (s or its derivatives "
                               "undefined or infinite); driving straight on at v_nominal")
        elif not self._warned["state"]:
            self._warned["state"] = True
            warning = "non-finite plant or extension state; driving straight on at v_nominal"
        if ok and values:
            self._diagnostics = values[:2 * r - 1]  # xi, eta2.. for when it fails
            self._warned["state"] = False
        xi = self._diagnostics[:r]
        eta_rest = self._diagnostics[r:]
        eta1 = self._eta1
        if not ok:
            tube = min(tube, 0.0)
        if tube < self.tube_min or not ok:
            u1, omega, margin = self._escape(y, z)
            if tube < self.tube_min and not self._warned["tube"] and warning is None:
                self._warned["tube"] = True
                warning = (f"closest point leaves the tubular neighbourhood (tube margin "
                           f"{tube:.3g} < tube_min {self.tube_min:g}: the robot is near a "
                           "centre of curvature of the path); driving straight on at "
                           "v_nominal until it recovers")
        else:
            if tube > 2.0 * self.tube_min:
                self._warned["tube"] = False
            b_pi, b_alpha, d11, d12, d21, d22 = values[2 * r - 1:2 * r + 5]
            w = (self._tangential(t, eta1, eta_rest) - b_pi,
                 sum(k * e for k, e in zip(self.k_transversal, xi)) - b_alpha)
            u1, omega, margin = self._solve(((d11, d12), (d21, d22)), w)
            if margin < self.margin_warn and not self._warned["decoupling"]:
                self._warned["decoupling"] = True
                warning = (f"decoupling matrix nearly singular (margin {margin:.3g} < "
                           f"margin_warn {self.margin_warn:g}, speed v = {v:.3g}); damped "
                           f"inverse, |u1| <= {self.u1_max:g}, |omega| <= {self.omega_max:g}")
            elif margin > 2.0 * self.margin_warn:
                self._warned["decoupling"] = False
        u1_raw, omega_raw = u1, omega
        u1 = min(max(u1 if math.isfinite(u1) else 0.0, -self.u1_max), self.u1_max)
        omega = min(max(omega if math.isfinite(omega) else 0.0, -self.omega_max),
                    self.omega_max)
        clipped = u1 != u1_raw or omega != omega_raw
        if self._limits.update(clipped) and warning is None:
            warning = (f"command limited: u1 = {u1_raw:.3g} (|u1| <= {self.u1_max:g}), omega = "
                       f"{omega_raw:.3g} (|omega| <= {self.omega_max:g}) "
                       f"({self._limits.totals()})")
        if "phi_max" in self.params and math.isfinite(y[3]):
            omega, active = limit_steering(y[3], omega, float(self.params["phi_max"]))
            if active and not self._warned["steering"] and warning is None:
                warning = (f"steering rate limited at steering angle {y[3]:.3g} to keep "
                           f"|phi| below phi_max = {float(self.params['phi_max']):g}")
            self._warned["steering"] = active
        finite = [w if math.isfinite(w) else 0.0 for w in (v, *z)]
        outputs = (finite[0], omega, *xi, eta1, *eta_rest, margin, tube, *finite[1:])
        return Evaluation(tuple(float(o) for o in outputs), warning, hold=(u1,))

    # -- pieces -------------------------------------------------------------------
    def _tangential(self, t: float, eta1: float, eta_rest: Sequence[float]) -> float:
        """Tangential law (2.24, 3.18 with k4 = 0), with optional feedforward."""
        try:
            ref, d_t, d_e, d_tt, d_te, d_ee = self._reference(t, eta1)
        except (ArithmeticError, ValueError) as error:
            raise ParameterError(f"speed_ref: cannot evaluate at t = {t:.6g}, eta1 = "
                                 f"{eta1:.6g}: {error}") from None
        eta2 = eta_rest[0]
        ref_rate = d_t + d_e * eta2                        # d/dt eta2_ref(t, eta1(t))
        k = self.k_tangential
        if len(eta_rest) == 1:                              # unicycle: eta2' = v_tan
            return (ref_rate if self.feedforward else 0.0) + k[0] * (eta2 - ref)
        eta3 = eta_rest[1]                                 # car: eta2' = eta3, eta3' = v_tan
        if not self.feedforward:
            return k[0] * (eta2 - ref) + k[1] * eta3
        ref_accel = d_tt + 2.0 * d_te * eta2 + d_ee * eta2 * eta2 + d_e * eta3
        return ref_accel + k[0] * (eta2 - ref) + k[1] * (eta3 - ref_rate)

    def _solve(self, d: tuple[tuple[float, float], tuple[float, float]],
               w: tuple[float, float]) -> tuple[float, float, float]:
        """Solve ``D u = w``, damped where D is nearly singular; return margin."""
        (a, b), (c, e) = d
        det = a * e - b * c
        norms = math.hypot(a, b) * math.hypot(c, e)
        margin = abs(det) / norms if norms > 0.0 else 0.0
        if margin >= self.margin_warn:
            return (e * w[0] - b * w[1]) / det, (a * w[1] - c * w[0]) / det, margin
        # Damped least squares: u = D^T (D D^T + mu^2 I)^{-1} w.
        mu2 = (1.0 - margin / self.margin_warn) ** 2 * 1e-2 * max(norms, 1e-12)
        m11, m12, m22 = a * a + b * b + mu2, a * c + b * e, c * c + e * e + mu2
        det_m = m11 * m22 - m12 * m12
        y1 = (m22 * w[0] - m12 * w[1]) / det_m
        y2 = (m11 * w[1] - m12 * w[0]) / det_m
        return a * y1 + c * y2, b * y1 + e * y2, margin

    def _escape(self, y: Sequence[float], z: Sequence[float]) -> tuple[float, float, float]:
        """Outside the tube: speed back to v_nominal, wheels straight, go on."""
        if self.relative_degree == 2:
            return -z[0], 0.0, 0.0
        return -z[0] - 2.0 * z[1], -y[3] if math.isfinite(y[3]) else 0.0, 0.0


def _common_parameters(gains: tuple[tuple[str, float, str], ...],
                       transversal_poles: str, tangential_poles: str) -> tuple:
    return (
        *PATH_PARAMETERS,
        LawParameter("v_nominal", "Real", 1.0, "Nominal speed: v = v_nominal + zeta1 [m/s]"),
        LawParameter("speed_ref", "String", "1",
                     "eta2_ref(t, eta1): the speed along the path to track [m/s]"),
        LawParameter("feedforward", "Boolean", True,
                     "Feed the reference's derivatives forward (exact tracking of a "
                     "time-varying reference; the thesis's 2.24/3.18 omit it)"),
        *(LawParameter(n, "Real", d, text) for n, d, text in gains),
        LawParameter("transversal_poles", "String", transversal_poles,
                     "If not empty: comma-separated poles of the transversal chain; "
                     "overrides the transversal gains (Ackermann, closed form)"),
        LawParameter("tangential_poles", "String", tangential_poles,
                     "If not empty: comma-separated poles of the tangential chain; "
                     "overrides the tangential gains (Ackermann, closed form)"),
        LawParameter("transversal_lqr", "String", "",
                     "If not empty (and no poles given): LQR weights q1, ..., qr, r of "
                     "the transversal chain (control.lqr)"),
        LawParameter("tangential_lqr", "String", "",
                     "If not empty (and no poles given): LQR weights of the tangential "
                     "chain (control.lqr)"),
        LawParameter("omega_max", "Real", 10.0, "Limit |omega| <= omega_max [rad/s]"),
        LawParameter("u1_max", "Real", 20.0, "Limit |u1| <= u1_max on the rate of the last "
                     "extension state [m/s^r]"),
        LawParameter("margin_warn", "Real", 0.05,
                     "Decoupling margin (|det D| over the row norms) below which the "
                     "inverse is damped and a warning logged [-]"),
        LawParameter("tube_min", "Real", 0.05,
                     "Tube margin 1 - kappa d below which the closest point is not "
                     "trusted [-]"),
    )


def _outputs(r: int, omega_text: str) -> tuple[LawOutput, ...]:
    return (LawOutput("v", "Translational speed command v = v_nominal + zeta1 [m/s]"),
            LawOutput("omega", omega_text),
            *(LawOutput(f"xi{i + 1}", f"Transversal state xi{i + 1} = L_f^{i} alpha")
              for i in range(r)),
            LawOutput("eta1", "Tangential state eta1: arc length of the closest point [m]"),
            LawOutput("eta2", "Tangential state eta2: speed along the path [m/s]"),
            *(LawOutput(f"eta{i + 1}", f"Tangential state eta{i + 1} = L_f^{i} pi")
              for i in range(2, r)),
            LawOutput("margin", "Decoupling margin |det D| / (|row 1| |row 2|): 0 where D "
                      "is singular [-]"),
            LawOutput("tube_margin", "(|sigma'|^2 + (sigma - y).sigma'') / |sigma'|^2: 1 on "
                      "the path, 0 at a centre of curvature [-]"),
            *(LawOutput(f"zeta{i + 1}", f"Extension state zeta{i + 1}") for i in range(r - 1)))


class UnicycleDTFL(DynamicTransverseLaw):
    """DTFL of the unicycle (thesis 2.2, eqs. 2.13-2.24)."""

    model_name = "UnicycleDTFL"
    description = ("Dynamic transverse feedback linearization of the unicycle: path "
                   "following with a speed profile (thesis section 2.2)")
    plant = UNICYCLE
    relative_degree = 2
    transversal_gains = ("k1", "k2")
    tangential_gains = ("k3",)
    inputs = UNICYCLE.states
    input_descriptions = UNICYCLE.state_descriptions
    outputs = _outputs(2, "Turn rate command omega = u2, eq. 2.22 [rad/s]")
    parameters = (
        *_common_parameters((
            ("k1", -9.0, "Transversal gain k1 < 0 in v_t = k1 xi1 + k2 xi2 (2.12) [1/s^2]"),
            ("k2", -6.0, "Transversal gain k2 < 0 (2.12) [1/s]"),
            ("k3", -1.0, "Tangential gain k3 < 0 in v_| = k3 (eta2 - eta2_ref) (2.24) [1/s]"),
        ), "", ""),
        LawParameter("zeta1_0", "Real", 0.0, "Initial extension state zeta1 [m/s]"),
    )


class CarDTFL(DynamicTransverseLaw):
    """DTFL of the car-like robot (thesis 3.2-3.5, Algorithm 1)."""

    model_name = "CarDTFL"
    description = ("Dynamic transverse feedback linearization of the car-like robot: path "
                   "following with a speed profile (thesis 3.2-3.5, Algorithm 1)")
    plant = CAR
    relative_degree = 3
    transversal_gains = ("k1", "k2", "k3")
    tangential_gains = ("k5", "k6")
    inputs = CAR.states
    input_descriptions = CAR.state_descriptions
    outputs = _outputs(3, "Steering-rate command omega = u2, eq. 3.15 [rad/s]")
    parameters = (
        *_common_parameters((
            ("k1", -8.0, "Transversal gain k1 < 0 in v_t = k1 xi1 + k2 xi2 + k3 xi3 (3.17) "
             "[1/s^3]"),
            ("k2", -12.0, "Transversal gain k2 < 0 (3.17) [1/s^2]"),
            ("k3", -6.0, "Transversal gain k3 < 0 (3.17) [1/s]"),
            ("k5", -1.0, "Tangential gain k5 < 0 in v_| = k5 (eta2 - eta2_ref) + k6 eta3 "
             "(3.18, k4 = 0) [1/s^2]"),
            ("k6", -2.0, "Tangential gain k6 < 0 (3.18) [1/s]"),
        ), "", ""),
        LawParameter("wheelbase", "Real", 1.0, "Wheelbase l of the controller's car "
                     "model [m]"),
        LawParameter("phi_max", "Real", 1.2, "Steering limit: the law keeps |phi| below "
                     "phi_max < pi/2, where the car model is singular [rad]"),
        LawParameter("zeta1_0", "Real", 0.0, "Initial extension state zeta1 [m/s]"),
        LawParameter("zeta2_0", "Real", 0.0, "Initial extension state zeta2 [m/s^2]"),
    )
