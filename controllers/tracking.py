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

The law (2.27-2.29) is one SymPy expression, :func:`kanayama_command`,
compiled for this law and printed as C for the native one.

C twin: fmus/native/runtime/law_tracking.c, the native FMUs' law (compared
with this one over whole runs by ``tests/integration/test_native_export.py``).
"""
from __future__ import annotations

import functools
from typing import Any, Callable, Mapping, Sequence

import sympy

from ..plants.unicycle import UNICYCLE
from .compiled import lambdify_math
from .errors import ParameterError, PathError, error_text
from .expressions import DerivativeBudget, differentiate, parse_expression
from .geometric import wrapped_angle
from .law import POSITIVE, ControlLaw, Evaluation, LawOutput, LawParameter, symbolic_work
from .policy import CommandLimits

__all__ = ["UnicycleTracking", "kanayama_command"]

_MIN_SPEED = 1e-9
"""Reference speed below which theta_r and omega_r are undefined [m/s]."""


@functools.cache
def kanayama_command() -> Callable[..., list[float]]:
    """Kanayama's law (2.27-2.29) as one compiled function.

    From the reference ``(x_r, y_r)`` and its first two derivatives, the
    reference heading, speed and turn rate (2.27), the error in the robot's
    frame (2.28) and the law. Where the reference does not move, ``omega_r``
    is 0 (the law refuses that reference: ``v_r`` is returned to be
    checked).

    Returns
    -------
    callable
        ``(x_r, dx_r, ddx_r, y_r, dy_r, ddy_r, x, y, theta, k_x, k_y, k_theta)
        -> [v, omega, x_e, y_e, theta_e, x_r, y_r, v_r]`` (``omega`` before the
        rate limit), its SymPy source kept: the native export prints the same
        expressions as C (fmus/native/runtime/law_tracking.c calls them).
    """
    x_r, dx, ddx, y_r, dy, ddy, x, y, theta, k_x, k_y, k_theta = sympy.symbols(
        "x_r dx_r ddx_r y_r dy_r ddy_r x y theta k_x k_y k_theta", real=True)
    speed2 = dx ** 2 + dy ** 2
    v_r = sympy.sqrt(speed2)
    theta_r = sympy.atan2(dy, dx)
    # Guarded for Python (no ZeroDivisionError): the law refuses v_r < _MIN_SPEED anyway.
    omega_r = sympy.Piecewise(((dx * ddy - ddx * dy) / speed2, speed2 > 0),
                              (sympy.Float(0.0), True))
    c, s = sympy.cos(theta), sympy.sin(theta)
    x_e = c * (x_r - x) + s * (y_r - y)
    y_e = -s * (x_r - x) + c * (y_r - y)
    # cos and sin of theta_r - theta, not of its wrapped value: the same numbers, and SymPy
    # would rewrite cos(atan2(a, b)) as b / sqrt(a^2 + b^2).
    theta_e = wrapped_angle(theta_r - theta)
    v = v_r * sympy.cos(theta_r - theta) + k_x * x_e
    omega = omega_r + v_r * (k_y * y_e + k_theta * sympy.sin(theta_r - theta))
    return lambdify_math([x_r, dx, ddx, y_r, dy, ddy, x, y, theta, k_x, k_y, k_theta],
                         [v, omega, x_e, y_e, theta_e, x_r, y_r, v_r])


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
        if self._command(0.0, (0.0, 0.0, 0.0))[7] < _MIN_SPEED:
            raise ParameterError(f"{self.model_name}: ref_x, ref_y: the reference trajectory "
                                 "does not move at t = 0 (zero speed: its heading theta_r and "
                                 "turn rate omega_r (2.27) are undefined)")

    def _command(self, t: float, y: Sequence[float]) -> list[float]:
        """:func:`kanayama_command` at time ``t``, state ``y``."""
        try:
            reference = [float(r) for r in self.reference(t)]  # complex: TypeError
        except (ArithmeticError, ValueError) as error:
            raise PathError(f"ref_x, ref_y: cannot evaluate at t = {t:.6g}: "
                            f"{error_text(error)}") from None
        except TypeError:
            raise PathError(f"ref_x, ref_y: not real at t = {t:.6g} (the reference or a "
                            "derivative has an imaginary part)") from None
        return kanayama_command()(*reference, *y, self.k_x, self.k_y, self.k_theta)

    def evaluate(self, t: float, y: Sequence[float], z: Sequence[float] = (), *,
                 step: float | None = None, previous: Sequence[float] = ()) -> Evaluation:
        """Return ``(v, omega, x_e, y_e, theta_e, x_r, y_r)`` at time ``t``, state ``y``.

        The law is :func:`kanayama_command` (its C twin:
        fmus/native/runtime/law_tracking.c); then the rate limit.
        """
        values = self._command(t, y)
        if values[7] < _MIN_SPEED:
            raise PathError(f"ref_x, ref_y: the reference stops at t = {t:.6g} (zero speed): "
                            "theta_r and omega_r (2.27) are undefined")
        notes: list[str] = []
        values[1], _ = self._limits.apply(y, values[1], (), notes)
        return Evaluation(tuple(values[:7]), "; ".join(notes) or None)
