"""Fixed-speed transverse feedback linearization (thesis 2.1 and 3.6).

With the speed held at ``v_nominal`` the transversal output
``alpha = s(h(x))`` has relative degree ``r`` (2 for the unicycle, 3 for
the car) and the feedback

    u = (v_t - L_f^r alpha) / (L_g L_f^{r-1} alpha)            (2.10), (3.32)

turns the transversal dynamics into a chain of integrators driven by the
linear transversal law ``v_t`` (2.12), (3.32).

Singularity policy
------------------
``L_g L_f^{r-1} alpha`` vanishes where the heading is normal to the level
set of ``s`` (the thesis shows this cannot happen *on* the path, but it does
happen off it: a unicycle aiming straight at a line). Three measures keep
the law bounded, and none of them acts near the path, so path invariance
is untouched:

1. *Bounded approach.* In ``v_t`` the state ``xi1`` is saturated so that
   the steady approach rate the chain asks for, ``xi2 = L_f alpha``, is at
   most ``max_approach * |v| * |grad s|``. Since ``|L_f alpha| <= |v| |grad
   s|`` with equality exactly at the singularity, ``max_approach < 1``
   keeps the robot from being steered head-on into the path.
2. *Rate limit.* The command ``omega`` is clipped to ``+-omega_max``; where
   ``L_g L_f^{r-1} alpha = 0`` exactly, it is ``omega_max`` with the sign of
   the numerator.
3. *Report.* The output ``margin`` = |sin| of the angle between heading and
   the gradient of ``s`` (1: along the path, 0: singular) is always
   available, and a warning is logged once when it falls below
   ``margin_warn`` (and again after it has recovered above twice that).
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
from .law import (ControlLaw, Episodes, Evaluation, LawOutput, LawParameter, limit_steering,
                  symbolic_work)
from .implicit_forms import law_jet
from .lie import (closest_point_rate, lie_derivative, opaque_curve, opaque_output,
                  transversal_chain)
from .path_setup import PATH_PARAMETERS, form_messages, path_from_params

__all__ = ["TransverseFeedbackLaw", "UnicycleTFL", "CarTFL"]

_POLICY_PARAMETERS = (
    LawParameter("omega_max", "Real", 10.0, "Rate limit: |omega| <= omega_max [rad/s]"),
    LawParameter("max_approach", "Real", 0.8,
                 "Bounded approach: largest |L_f alpha| / (|v| |grad s|) the transversal "
                 "law asks for, in (0, 1) [-]"),
    LawParameter("margin_warn", "Real", 0.05,
                 "Log a warning when the singularity margin falls below this [-]"),
    LawParameter("tube_min", "Real", 0.05,
                 "Forms built on the closest point: tube margin 1 - kappa d below which "
                 "it is not trusted and the robot drives straight on [-]"),
)


class TransverseFeedbackLaw(ControlLaw):
    """Fixed-speed TFL for a plant with heading state ``theta`` (index 2).

    Subclasses set the plant, the relative degree and the gain convention
    of the thesis section they implement.
    """

    plant: ClassVar[PlantModel]
    relative_degree: ClassVar[int]
    gain_sign: ClassVar[int]
    """+1: ``v_t = sum k_i xi_i`` with ``k_i < 0`` (2.12); -1: ``v_t = -sum
    k_i xi_i`` with ``k_i > 0`` (3.32)."""

    def __init__(self, params: Mapping[str, Any]) -> None:
        super().__init__(params)
        p = self.params
        name = self.model_name
        self.path, self.form = path_from_params(p, name)
        self.setup_messages += form_messages(self.form)
        self.v = float(p["v_nominal"])
        if self.v == 0.0:
            raise ParameterError(f"{name}: v_nominal must be nonzero (the relative degree "
                                 "is defined only for v != 0)")
        r = self.relative_degree
        gains = [float(p[f"k{i + 1}"]) for i in range(r)]
        self.effective_gains = [self.gain_sign * k for k in gains]
        # Closed-loop chain xi_r' = sum K_i xi_i: Hurwitz iff the roots of
        # s^r - K_r s^{r-1} - ... - K_1 have negative real parts.
        poles = np.roots([1.0, *(-k for k in reversed(self.effective_gains))])
        if not np.all(poles.real < 0.0):
            sign = "negative" if self.gain_sign > 0 else "positive"
            listing = ", ".join(f"k{i + 1} = {k:g}" for i, k in enumerate(gains))
            raise ParameterError(f"{name}: gains {listing} do not stabilize the transversal "
                                 f"chain (poles {np.round(poles, 4).tolist()}); the thesis "
                                 f"convention needs k_i {sign}")
        self.omega_max = float(p["omega_max"])
        if "phi_max" in p and not 0.0 < float(p["phi_max"]) < math.pi / 2:
            raise ParameterError(f"{name}: phi_max must lie in (0, pi/2), got {p['phi_max']}")
        self.max_approach = float(p["max_approach"])
        self.margin_warn = float(p["margin_warn"])
        self.tube_min = float(p["tube_min"])
        if not 0.0 < self.tube_min < 1.0:
            raise ParameterError(f"{name}: tube_min must lie in (0, 1), got {self.tube_min:g}")
        if self.omega_max <= 0.0:
            raise ParameterError(f"{name}: omega_max must be positive, got {self.omega_max:g}")
        if not 0.0 < self.max_approach < 1.0:
            raise ParameterError(f"{name}: max_approach must lie in (0, 1), "
                                 f"got {self.max_approach:g}")
        self._approach_ratio = self.effective_gains[1] / self.effective_gains[0]
        with symbolic_work(self.model_name):
            self._chain = self._derive()
        self._warned = False
        self._tube_warned = False
        self._limits = Episodes()
        self._guess: float | None = None
        self._last_xi: tuple[float, ...] = (0.0,) * self.relative_degree

    def _model_params(self) -> dict[str, float]:
        return {q.name: float(self.params[q.name]) for q in self.plant.parameters}

    def _derive(self):
        states = sympy.symbols(self.plant.states, real=True)
        model_params = self._model_params()
        g_v, g_omega = self.plant.columns(states, model_params, sympy)
        f = [self.v * c for c in g_v]
        output = self.plant.output(states, model_params, sympy)
        args, lam, sigma = list(states), None, ()
        states, g = list(states), list(g_omega)
        if self.form.uses_projection:
            # The form reads the closest point: lambda joins the state.
            lam = self.path.l_symbol
            sigma = opaque_curve(lam)
            rates = [[lie_derivative(h, field, states) for h in output] for field in (f, g)]
            f.append(closest_point_rate(sigma, lam, output, rates[0])[0])
            g.append(closest_point_rate(sigma, lam, output, rates[1])[0])
            states.append(lam)
            args.append(lam)
        opaque = opaque_output(output, states, (f, g), lam)
        x_out, y_out = opaque.alpha.args[:2]
        grad = [sympy.diff(opaque.alpha, x_out), sympy.diff(opaque.alpha, y_out)]
        f, g = opaque.fields
        chain = transversal_chain(opaque.alpha, f, g, opaque.states, self.relative_degree,
                                  extra=grad, args=args, curve=sigma)
        self._jet = law_jet(self.form, chain.jet, self.path)
        return chain

    def evaluate(self, t: float, y: Sequence[float], z: Sequence[float] = ()) -> Evaluation:
        """Return ``(v, omega, xi1..xir, margin)`` at the plant state ``y``.

        Parameters
        ----------
        t : float
            Time (the law is time invariant).
        y : sequence of float
            Plant state in the order of :attr:`inputs`.
        z : sequence of float
            Internal states: none for this static law.

        Returns
        -------
        Evaluation
        """
        r = self.relative_degree
        point = self.plant.output(y, self._model_params())
        lam: tuple[float, ...] = ()
        if self.form.uses_projection:
            projection = self.path.project(point, self._guess)
            self._guess = projection.l
            lam = (projection.l,)
            tube = self.path.tube_margin(projection.l, point)
            if tube < self.tube_min:
                return self._escape(y, tube)
            self._tube_warned = False
        try:
            jet = self._jet(point[0], point[1], lam[0] if lam else 0.0)
            curve = self.path.curve_jet(lam[0]) if lam else ()
            values = self._chain.function(*y, *lam, *jet, *curve)
        except (ArithmeticError, ValueError) as error:
            raise PathError(f"{self.form.name}: cannot evaluate s and its derivatives at the "
                            f"output of state {tuple(round(v, 6) for v in y)}: {error}") from None
        xi = values[:r]
        self._last_xi = tuple(xi)
        lf_r, lg_lf, sx, sy = values[r:r + 4]
        grad_norm = math.hypot(sx, sy)
        theta = y[2]
        margin = abs(sy * math.cos(theta) - sx * math.sin(theta)) / grad_norm \
            if grad_norm > 0.0 else 0.0
        # Bounded approach (policy 1): saturate xi1 inside the linear law.
        limit = self.max_approach * abs(self.v) * grad_norm * self._approach_ratio
        xi1 = min(max(xi[0], -limit), limit)
        k = self.effective_gains
        v_t = k[0] * xi1 + sum(ki * xii for ki, xii in zip(k[1:], xi[1:]))
        numerator = v_t - lf_r
        if lg_lf != 0.0:
            omega = numerator / lg_lf
        else:
            omega = math.copysign(self.omega_max, numerator)
        clipped = abs(omega) > self.omega_max
        omega = min(max(omega, -self.omega_max), self.omega_max)  # policy 2
        if "phi_max" in self.params:  # the car: keep clear of phi = +-pi/2
            omega, _ = limit_steering(y[3], omega, float(self.params["phi_max"]))
        warning = None
        if margin < self.margin_warn and not self._warned:
            self._warned = True
            warning = (f"heading nearly normal to the path (margin {margin:.3g} < "
                       f"margin_warn {self.margin_warn:g}, L_g L_f^{r - 1} alpha = "
                       f"{lg_lf:.3g}); omega limited to +-{self.omega_max:g}")
        elif margin > 2.0 * self.margin_warn:
            self._warned = False
        if self._limits.update(clipped) and warning is None:
            warning = (f"turn command limited to +-{self.omega_max:g} (omega_max) "
                       f"({self._limits.totals()})")
        return Evaluation((self.v, omega, *xi, margin), warning)


    def _escape(self, y: Sequence[float], tube: float) -> Evaluation:
        """Near a centre of curvature the closest point is not unique: drive on."""
        omega = -y[3] if len(y) > 3 else 0.0  # car: straighten the wheels
        omega = min(max(omega, -self.omega_max), self.omega_max)
        warning = None
        if not self._tube_warned:
            self._tube_warned = True
            warning = (f"closest point leaves the tubular neighbourhood (tube margin "
                       f"{tube:.3g} < tube_min {self.tube_min:g}); driving straight on")
        return Evaluation((self.v, omega, *self._last_xi, 0.0), warning)


def _outputs(r: int, omega_text: str) -> tuple[LawOutput, ...]:
    return (LawOutput("v", "Translational speed command v = v_nominal [m/s]"),
            LawOutput("omega", omega_text),
            *(LawOutput(f"xi{i + 1}", f"Transversal state xi{i + 1} = L_f^{i} alpha")
              for i in range(r)),
            LawOutput("margin", "Singularity margin |sin(heading, grad s)|: 1 along the "
                      "path, 0 where L_g L_f^{r-1} alpha = 0 [-]"))


class UnicycleTFL(TransverseFeedbackLaw):
    """TFL of the unicycle at fixed speed (thesis 2.1, eqs. 2.4-2.12)."""

    model_name = "UnicycleTFL"
    description = ("Transverse feedback linearization of the unicycle at fixed speed "
                   "(thesis section 2.1, eqs. 2.4-2.12)")
    plant = UNICYCLE
    relative_degree = 2
    gain_sign = +1
    inputs = UNICYCLE.states
    input_descriptions = UNICYCLE.state_descriptions
    outputs = _outputs(2, "Turn rate command omega, eq. 2.10 [rad/s]")
    parameters = (
        *PATH_PARAMETERS,
        LawParameter("v_nominal", "Real", 1.0, "Fixed translational speed v [m/s]"),
        # Default poles -3, -3: fast enough that the sampling error on a
        # curving path stays small at h = 0.01 even with Jacobi's extra delay.
        LawParameter("k1", "Real", -9.0, "Transversal gain k1 < 0 in v_t = k1 xi1 + k2 xi2 "
                     "(eq. 2.12) [1/s^2]"),
        LawParameter("k2", "Real", -6.0, "Transversal gain k2 < 0 in v_t = k1 xi1 + k2 xi2 "
                     "(eq. 2.12) [1/s]"),
        *_POLICY_PARAMETERS,
    )


class CarTFL(TransverseFeedbackLaw):
    """TFL of the car-like robot at fixed speed (thesis 3.6, eqs. 3.29-3.33)."""

    model_name = "CarTFL"
    description = ("Transverse feedback linearization of the car-like robot at fixed speed "
                   "(thesis section 3.6, eqs. 3.29-3.33)")
    plant = CAR
    relative_degree = 3
    gain_sign = -1
    inputs = CAR.states
    input_descriptions = CAR.state_descriptions
    outputs = _outputs(3, "Steering-rate command omega, eq. 3.32 [rad/s]")
    parameters = (
        *PATH_PARAMETERS,
        LawParameter("v_nominal", "Real", 1.0, "Fixed translational speed v [m/s]"),
        LawParameter("wheelbase", "Real", 1.0, "Wheelbase l of the controller's car "
                     "model [m]"),
        LawParameter("phi_max", "Real", 1.2, "Steering limit: the law keeps |phi| below "
                     "phi_max < pi/2, where the car model is singular [rad]"),
        LawParameter("k1", "Real", 8.0, "Transversal gain k1 > 0 in u = (-L_f^3 alpha - k1 "
                     "xi1 - k2 xi2 - k3 xi3) / L_g L_f^2 alpha (eq. 3.32) [1/s^3]"),
        LawParameter("k2", "Real", 12.0, "Transversal gain k2 > 0 (eq. 3.32) [1/s^2]"),
        LawParameter("k3", "Real", 6.0, "Transversal gain k3 > 0 (eq. 3.32) [1/s]"),
        *_POLICY_PARAMETERS,
    )
