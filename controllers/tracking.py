"""Trajectory tracking of the unicycle (thesis 2.3.1, Kanayama et al. [30]).

The comparison law of Fig. 2.9: the robot tracks a *virtual target*
``(x_r(t), y_r(t))`` that moves with time, instead of following a path. With
the reference heading and speeds of (2.27),

    theta_r = atan2(y_r', x_r'),  v_r = |(x_r', y_r')|,
    omega_r = (x_r' y_r'' - x_r'' y_r') / v_r^2,

the error in the robot's frame (2.28) and the published law of [30]

    v     = v_r cos(theta_e) + k_x x_e
    omega = omega_r + v_r (k_y y_e + k_theta sin(theta_e))

make the origin of the error dynamics (2.29) exponentially stable for
``k_x, k_y, k_theta > 0`` and a reference that keeps moving. The thesis's
(2.30) is garbled (it writes v-dot and omega-dot and a ``c3 omega_r y_e``
term): see docs/errata.md.

C twin: fmus/native/runtime/law_tracking.c, the native FMUs' law (compared
with this one over whole runs by ``tests/integration/test_native_export.py``).
"""
from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import sympy

from ..plants.unicycle import UNICYCLE
from .compiled import lambdify_math
from .errors import ParameterError, PathError, error_text
from .expressions import DerivativeBudget, differentiate, parse_expression
from .law import POSITIVE, ControlLaw, Evaluation, LawOutput, LawParameter, symbolic_work
from .policy import CommandLimits

__all__ = ["UnicycleTracking"]

_MIN_SPEED = 1e-9
"""Reference speed below which theta_r and omega_r are undefined [m/s]."""


class UnicycleTracking(ControlLaw):
    """Kanayama's trajectory-tracking law for the unicycle (thesis 2.3.1)."""

    model_name = "UnicycleTracking"
    description = ("Trajectory tracking of the unicycle (Kanayama et al., thesis section "
                   "2.3.1): the comparison law of Fig. 2.9")
    inputs = UNICYCLE.states
    input_descriptions = UNICYCLE.state_descriptions
    outputs = (
        LawOutput("v", "Translational speed v = v_r cos(theta_e) + k_x x_e [m/s]"),
        LawOutput("omega", "Turn rate omega = omega_r + v_r (k_y y_e + k_theta sin theta_e) "
                  "[rad/s]"),
        LawOutput("x_e", "Tracking error along the robot's heading (2.28) [m]"),
        LawOutput("y_e", "Tracking error across the robot's heading (2.28) [m]"),
        LawOutput("theta_e", "Heading error theta_r - theta, wrapped to (-pi, pi] (2.28) [rad]"),
        LawOutput("x_r", "Reference position x_r(t) [m]"),
        LawOutput("y_r", "Reference position y_r(t) [m]"),
    )
    parameters = (
        LawParameter("ref_x", "String", "cos(t)", "x_r(t): reference trajectory, an "
                     "expression in t [m]"),
        LawParameter("ref_y", "String", "sin(t)", "y_r(t): reference trajectory, an "
                     "expression in t [m]"),
        # Linearized at a reference moving at 1 m/s: (y_e, theta_e) poles -2, -2, x_e -2.
        LawParameter("k_x", "Real", 2.0, "Gain k_x > 0 on the along-track error [1/s]",
                     bounds=POSITIVE),
        LawParameter("k_y", "Real", 4.0, "Gain k_y > 0 on the cross-track error [1/m^2]",
                     bounds=POSITIVE),
        LawParameter("k_theta", "Real", 4.0, "Gain k_theta > 0 on the heading error [1/m]",
                     bounds=POSITIVE),
        LawParameter("omega_max", "Real", 10.0, "Rate limit: |omega| <= omega_max [rad/s]",
                     bounds=POSITIVE),
    )

    def __init__(self, params: Mapping[str, Any]) -> None:
        super().__init__(params)
        p = self.params
        t = sympy.Symbol("t", real=True)
        with symbolic_work(self.model_name):
            exprs = []
            for name in ("ref_x", "ref_y"):
                e = parse_expression(str(p[name]), ["t"], what=name)
                budget = DerivativeBudget(name)
                d1 = differentiate(e, t, budget=budget)
                exprs += [e, d1, differentiate(d1, t, budget=budget)]
            self.reference = lambdify_math([t], exprs)
            """``t -> (x_r, x_r', x_r'', y_r, y_r', y_r'')``, compiled with its SymPy source
            kept (the native export prints that)."""
        self.k_x, self.k_y, self.k_theta = (float(p[k]) for k in ("k_x", "k_y", "k_theta"))
        self.omega_max = float(p["omega_max"])
        self._limits = CommandLimits(self.omega_max)
        if self._targets(0.0)[2] < _MIN_SPEED:
            raise ParameterError(f"{self.model_name}: ref_x, ref_y: the reference trajectory "
                                 "does not move at t = 0 (zero speed: its heading theta_r and "
                                 "turn rate omega_r (2.27) are undefined)")

    def _targets(self, t: float) -> tuple[float, float, float, float, float]:
        """``(x_r, y_r, v_r, theta_r, omega_r)`` at ``t`` (2.27)."""
        try:
            x, dx, ddx, y, dy, ddy = map(float, self.reference(t))  # complex: TypeError
        except (ArithmeticError, ValueError) as error:
            raise PathError(f"ref_x, ref_y: cannot evaluate at t = {t:.6g}: "
                            f"{error_text(error)}") from None
        except TypeError:
            raise PathError(f"ref_x, ref_y: not real at t = {t:.6g} (the reference or a "
                            "derivative has an imaginary part)") from None
        speed2 = dx * dx + dy * dy
        v_r = math.sqrt(speed2)
        if v_r < _MIN_SPEED:
            return x, y, v_r, 0.0, 0.0
        return x, y, v_r, math.atan2(dy, dx), (dx * ddy - ddx * dy) / speed2

    def evaluate(self, t: float, y: Sequence[float], z: Sequence[float] = (), *,
                 step: float | None = None, previous: Sequence[float] = ()) -> Evaluation:
        """Return ``(v, omega, x_e, y_e, theta_e, x_r, y_r)`` at time ``t``, state ``y``."""
        x_r, y_r, v_r, theta_r, omega_r = self._targets(t)
        if v_r < _MIN_SPEED:
            raise PathError(f"ref_x, ref_y: the reference stops at t = {t:.6g} (zero speed): "
                            "theta_r and omega_r (2.27) are undefined")
        x, yy, theta = y
        dx, dy = x_r - x, y_r - yy
        c, s = math.cos(theta), math.sin(theta)
        x_e, y_e = c * dx + s * dy, -s * dx + c * dy
        theta_e = math.atan2(math.sin(theta_r - theta), math.cos(theta_r - theta))
        v = v_r * math.cos(theta_e) + self.k_x * x_e
        omega_raw = omega_r + v_r * (self.k_y * y_e + self.k_theta * math.sin(theta_e))
        notes: list[str] = []
        omega, _ = self._limits.apply(y, omega_raw, (), notes)
        return Evaluation((v, omega, x_e, y_e, theta_e, x_r, y_r), "; ".join(notes) or None)
