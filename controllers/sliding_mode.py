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

C twin: fmus/native/runtime/law_sliding_mode.c, the native FMUs' law (compared
with this one over whole runs by ``tests/integration/test_native_export.py``).
"""
from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

from ..plants.unicycle import UNICYCLE
from .errors import ParameterError
from .geometric import GeometricPathLaw, wrap_angle
from .law import POSITIVE, Evaluation, LawOutput, LawParameter
from .path_setup import CURVE_PARAMETERS
from .policy import Alarm

__all__ = ["UnicycleSlidingMode", "SWITCHING"]

SWITCHING = ("sign", "sat", "tanh")
"""Values of ``switching``: the pure law, and its two boundary-layer variants."""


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
                     "along increasing l, -1 against it"),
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

    def __init__(self, params: Mapping[str, Any]) -> None:
        super().__init__(params)
        p = self.params
        direction = p["path_direction"]
        if isinstance(direction, bool) or direction not in (1, -1):
            raise ParameterError(f"{self.model_name}: path_direction must be 1 or -1, got "
                                 f"{direction!r}")
        self.direction = int(direction)
        self.switching = str(p["switching"]).strip()
        if self.switching not in SWITCHING:
            raise ParameterError(f"{self.model_name}: switching must be one of "
                                 f"{', '.join(SWITCHING)}, got {p['switching']!r}")
        self.v_nominal, self.M, self.c, self.boundary = (
            float(p[k]) for k in ("v_nominal", "M", "c", "boundary"))
        if self.M > self.omega_max:
            raise ParameterError(f"{self.model_name}: M = {self.M:g} exceeds omega_max = "
                                 f"{self.omega_max:g} (the limit would cut the switching law)")
        self._reaching = Alarm()

    def _switch(self, s: float) -> float:
        """``sgn(s)``, ``sat(s / eps)`` or ``tanh(s / eps)``."""
        if self.switching == "sign":
            return math.copysign(1.0, s) if s != 0.0 else 0.0
        if self.switching == "sat":
            return min(max(s / self.boundary, -1.0), 1.0)
        return math.tanh(s / self.boundary)

    def evaluate(self, t: float, y: Sequence[float], z: Sequence[float] = (), *,
                 step: float | None = None, previous: Sequence[float] = ()) -> Evaluation:
        """Return ``(v, omega, s_theta, theta_ref, theta_ref_rate, offset, eta1)``."""
        x, yy, theta = y
        frame = self.frame((x, yy), self.direction)
        ce = self.c * frame.offset
        theta_ref = frame.heading - math.atan(ce)
        s = wrap_angle(theta - theta_ref)
        # theta_ref' = psi' - c e' / (1 + (c e)^2), psi' = kappa * (speed of the closest point)
        relative = theta - frame.heading
        v = self.v_nominal
        rate = (frame.curvature * v * math.cos(relative) / frame.tube
                - self.c * v * math.sin(relative) / (1.0 + ce * ce))
        notes: list[str] = []
        if self._reaching.update(abs(rate) >= self.M, abs(rate) < 0.5 * self.M):
            notes.append(f"reaching condition lost: |theta_ref'| = {abs(rate):.3g} >= M = "
                         f"{self.M:g}; the sliding surface is not attractive here")
        omega, _ = self.limits.apply(y, -self.M * self._switch(s), (), notes)
        return Evaluation((v, omega, s, theta_ref, rate, frame.offset, frame.eta1),
                          "; ".join(notes) or None)
