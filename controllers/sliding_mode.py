"""Sliding-mode path following of the unicycle (thesis 2.3.2, Dagci et al. [17]).

The comparison law of Fig. 2.10. The heading is driven to a reference
heading by a discontinuous turn rate,

    s_theta = theta - theta_ref,     omega = -M sgn(s_theta)     (2.31), (2.32)

which reaches the sliding surface ``s_theta = 0`` in finite time (at most
``|s_theta(0)| / (M - max |theta_ref'|)``) wherever ``M > |theta_ref'|``.
The thesis leaves ``theta_ref`` open; we use the usual guidance law of
line-of-sight path following,

    theta_ref = psi - atan(c e),

``psi`` the path's heading at the closest point in the direction of travel
and ``e`` the signed offset (left positive): on the surface the offset obeys
``e' = -v sin(atan(c e))``, so the robot approaches the path and, on it,
follows its tangent. Since ``atan`` is bounded by pi/2, the robot never
heads straight at the path, so the law is defined everywhere off the
centres of curvature.

Sampled under a zero-order hold, ``sgn`` chatters: ``omega`` flips sign at
each step and the heading zig-zags by ``M h``. The usual boundary layer
(``switching = sat`` or ``tanh``, width ``boundary``) replaces ``sgn(s)`` by
``sat(s / eps)`` or ``tanh(s / eps)``: continuous, but then the surface is
only reached to within the layer. Neither makes the path invariant: on a
curved path ``theta_ref`` keeps moving, and the law reacts to the error it
has already made (thesis 2.3.2, the comparison's point).

From the path frame on, the law is one SymPy expression,
:func:`sliding_mode_command`, compiled for this law and printed as C for the
native one.

C twin: fmus/native/runtime/law_sliding_mode.c, the native FMUs' law (compared
with this one over whole runs by ``tests/integration/test_native_export.py``).
"""
from __future__ import annotations

import functools
from typing import Any, Callable, Mapping, Sequence

import sympy

from ..plants.unicycle import UNICYCLE
from .compiled import lambdify_math
from .errors import ParameterError
from .geometric import GeometricPathLaw, wrapped_angle
from .law import POSITIVE, Evaluation, LawOutput, LawParameter, Relation
from .path_setup import CURVE_PARAMETERS
from .policy import Alarm

__all__ = ["UnicycleSlidingMode", "SWITCHING", "sliding_mode_command"]

SWITCHING = ("sign", "sat", "tanh")

_REACHING_CLEARS = 0.5
"""The reaching alarm's episode ends once |theta_ref'| is below this fraction of M."""
"""Values of ``switching``: the pure law, and its two boundary-layer variants."""


@functools.cache
def sliding_mode_command(switching: str) -> Callable[..., list[float]]:
    """The law (2.31), (2.32) from the path frame, as one compiled function.

    ``theta_ref = psi - atan(c e)``, ``s_theta = theta - theta_ref`` wrapped,
    the rate ``theta_ref' = psi' - c e' / (1 + (c e)^2)`` along the motion
    (``psi' = kappa`` times the closest point's speed ``v cos(theta - psi) /
    (1 - kappa d)``, ``e' = v sin(theta - psi)``) and ``omega = -M sw(s_theta)``.

    Parameters
    ----------
    switching : {"sign", "sat", "tanh"}
        ``sw``: ``sgn(s)``, ``sat(s / eps)`` or ``tanh(s / eps)``.

    Returns
    -------
    callable
        ``(theta, psi, offset, curvature, tube, v_nominal, M, c, boundary) ->
        [omega, s_theta, theta_ref, theta_ref_rate]`` (``omega`` before the rate
        limit; ``psi``, ``offset``, ``curvature``, ``tube`` the path frame's),
        its SymPy source kept: the native export prints the same expressions
        as C (fmus/native/runtime/law_sliding_mode.c calls them).
    """
    theta, psi, offset, kappa, tube, v, m, c, eps = sympy.symbols(
        "theta psi offset curvature tube v_nominal M c boundary", real=True)
    ce = c * offset
    theta_ref = psi - sympy.atan(ce)
    s = wrapped_angle(theta - theta_ref)
    relative = theta - psi
    rate = kappa * v * sympy.cos(relative) / tube - c * v * sympy.sin(relative) / (1 + ce ** 2)
    one = sympy.Float(1.0)
    sw = {"sign": sympy.Piecewise((one, s > 0), (-one, s < 0), (sympy.Float(0.0), True)),
          "sat": sympy.Min(sympy.Max(s / eps, -one), one),
          "tanh": sympy.tanh(s / eps)}[switching]
    return lambdify_math([theta, psi, offset, kappa, tube, v, m, c, eps],
                         [-m * sw, s, theta_ref, rate])


class UnicycleSlidingMode(GeometricPathLaw):
    """Sliding-mode path following of the unicycle at fixed speed (thesis 2.3.2)."""

    model_name = "UnicycleSlidingMode"
    description = ("Sliding-mode path following of the unicycle (Dagci et al., thesis section "
                   "2.3.2): the comparison law of Fig. 2.10")
    plant = UNICYCLE
    outputs = (
        LawOutput("v", "Translational speed command v = v_nominal [m/s]"),
        LawOutput("omega", "Turn rate omega = -M sgn(s_theta) (2.32), or its boundary-layer "
                  "variant [rad/s]"),
        LawOutput("s_theta", "Sliding variable s_theta = theta - theta_ref, wrapped to "
                  "(-pi, pi] (2.31) [rad]"),
        LawOutput("theta_ref", "Reference heading theta_ref = psi - atan(c e) [rad]"),
        LawOutput("theta_ref_rate", "theta_ref' along the motion: the surface is reached only "
                  "where M > |theta_ref'| [rad/s]"),
        LawOutput("offset", "Signed distance e to the path, positive to the left of the "
                  "direction of travel [m]"),
        LawOutput("eta1", "Arc length of the closest point [m]"),
    )
    parameters = (
        *CURVE_PARAMETERS,
        LawParameter("v_nominal", "Real", 1.0, "Fixed translational speed v > 0 (forward: "
                     "the guidance heading assumes it) [m/s]", bounds=POSITIVE),
        LawParameter("path_direction", "Integer", 1, "Direction of travel along the path: 1 "
                     "along increasing l, -1 against it", choices=(1, -1)),
        LawParameter("M", "Real", 3.0, "Switching gain M > max |theta_ref'| in omega = -M "
                     "sgn(s_theta) (2.32) [rad/s]", bounds=POSITIVE),
        LawParameter("c", "Real", 1.0, "Guidance gain c > 0 in theta_ref = psi - atan(c e) "
                     "[1/m]", bounds=POSITIVE),
        LawParameter("switching", "String", "sign", "sign: the discontinuous law of the "
                     "thesis; sat or tanh: boundary layer of width boundary"),
        LawParameter("boundary", "Real", 0.05, "Boundary-layer width eps in sat(s/eps) or "
                     "tanh(s/eps) (switching = sat, tanh) [rad]", bounds=POSITIVE),
        LawParameter("omega_max", "Real", 10.0, "Rate limit: |omega| <= omega_max; M must not "
                     "exceed it [rad/s]", bounds=POSITIVE),
    )
    relations = (
        Relation(sympy.Symbol("M") <= sympy.Symbol("omega_max"),
                 "M = {M} exceeds omega_max = {omega_max} (the limit would cut the switching "
                 "law)"),
    )

    def __init__(self, params: Mapping[str, Any]) -> None:
        super().__init__(params)
        p = self.params
        self.direction = int(p["path_direction"])
        self.switching = str(p["switching"]).strip()
        if self.switching not in SWITCHING:
            raise ParameterError(f"{self.model_name}: switching must be one of "
                                 f"{', '.join(SWITCHING)}, got {p['switching']!r}")
        self.v_nominal, self.M, self.c, self.boundary = (
            float(p[k]) for k in ("v_nominal", "M", "c", "boundary"))
        self._reaching = Alarm()

    def evaluate(self, t: float, y: Sequence[float], z: Sequence[float] = (), *,
                 step: float | None = None, previous: Sequence[float] = ()) -> Evaluation:
        """Return ``(v, omega, s_theta, theta_ref, theta_ref_rate, offset, eta1)``.

        The law from the path frame is :func:`sliding_mode_command` (its C
        twin: fmus/native/runtime/law_sliding_mode.c); then the reaching
        alarm and the rate limit.
        """
        x, yy, theta = y
        frame = self.frame((x, yy), self.direction)
        v = self.v_nominal
        omega, s, theta_ref, rate = sliding_mode_command(self.switching)(
            theta, frame.heading, frame.offset, frame.curvature, frame.tube, v, self.M,
            self.c, self.boundary)
        notes: list[str] = []
        if self._reaching.update(abs(rate) >= self.M, abs(rate) < _REACHING_CLEARS * self.M):
            notes.append(f"reaching condition lost: |theta_ref'| = {abs(rate):.3g} >= M = "
                         f"{self.M:g}; the sliding surface is not attractive here")
        omega, _ = self.limits.apply(y, omega, (), notes)
        return Evaluation((v, omega, s, theta_ref, rate, frame.offset, frame.eta1),
                          "; ".join(notes) or None)
