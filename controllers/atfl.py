"""Approximate (dynamic) TFL of the car with one trailer (thesis chapter 4).

The standard 1-trailer (4.1) with the trailer axle as output (4.2) has no
well-defined relative degree on the path: the coefficient of the input in
``alpha^(3)``, ``L_g L_f^2 alpha`` (4.6), vanishes there. Following the
thesis (after [24]) the laws neglect it and differentiate once more:

* :class:`TrailerATFL` (4.3): fixed speed, approximate relative degree 4,
  ``xi = (alpha, L_f alpha, L_f^2 alpha, L_f^3 alpha)`` (4.10) and
  ``u = (v_t - L_f^4 alpha) / L_g L_f^3 alpha`` (4.12), ``v_t = k . xi`` with
  ``k_i < 0`` (4.14). That is :class:`~controllers.tfl.TransverseFeedbackLaw`
  with ``r = 4``: the chain engine assumes ``L_g L_f^k alpha = 0`` below the
  top, which is exactly the approximation.
* :class:`TrailerADTFL` (4.4): the dynamic extension (4.15) of two
  integrators, virtual output ``(pi, alpha)`` (4.16) with the approximate
  decoupling matrix (4.19), rows ``L_g L_f^2 pi`` and ``L_g L_f^3 alpha``;
  tangential and transversal laws as for the car (chapter 3).

Both output what was neglected, so a run shows how large it is: the
fixed-speed law ``neglected = L_g L_f^2 alpha``; the dynamic law the
entries of the exact decoupling matrix (4.18), its determinant, and the
determinant of the approximate one it inverts (Figures 4.4, 4.5).

``mode`` (fixed-speed law, beyond the thesis, its reference [57]):
``approximate`` (default), ``exact`` (relative degree 3, ``u = (v_t -
L_f^3 alpha) / L_g L_f^2 alpha``; singular on the path) or ``switching``:
the exact law where the neglected term is large (``|L_g L_f^2 alpha|``
above ``switch_on`` of its scale), the approximate one near the path (below
``switch_off``), with that hysteresis so the law does not chatter.

C twin: fmus/native/runtime/law_atfl.c, the native FMUs' law (compared with
this one over whole runs by ``tests/integration/test_native_export.py``).
"""
from __future__ import annotations

import math
from typing import Sequence

import sympy

from ..plants.trailer import TRAILER
from .errors import ParameterError
from .gains import chain_gains, design_parameters
from .law import Interval, LawOutput, LawParameter, Relation
from .lie import Linearization, lie_derivative
from .path_law import (POLICY_PARAMETERS, STEERING_PARAMETERS, Command, SymbolicModel,
                       model_parameters)
from .path_setup import PATH_PARAMETERS
from .dtfl import DynamicTransverseLaw, dynamic_outputs, dynamic_parameters
from .tfl import APPROACH, TransverseFeedbackLaw, fixed_speed_outputs

__all__ = ["TrailerATFL", "TrailerADTFL", "MODES"]

MODES = ("approximate", "exact", "switching")

_SPEED, _WHEELBASE, _HITCH = sympy.symbols("v_nominal wheelbase hitch_length")
SWITCH_SCALE = _SPEED * _SPEED / (_WHEELBASE * _HITCH)
"""v^2 / (l d1): the size of L_g L_f^2 alpha away from the path, which the switch measures against."""

_GRADIENT_FLOOR = 1e-300
"""|grad s| below which the switch divides by this instead (a degenerate implicit form)."""
"""Values of TrailerATFL's ``mode``."""


class TrailerATFL(TransverseFeedbackLaw):
    """Approximate TFL of the 1-trailer at fixed speed (thesis 4.3, eqs. 4.4-4.14)."""

    model_name = "TrailerATFL"
    description = ("Approximate transverse feedback linearization of the car with one trailer "
                   "at fixed speed (thesis section 4.3, eqs. 4.4-4.14)")
    plant = TRAILER
    relative_degree = 4
    gain_sign = +1
    diagnostic_outputs = (
        LawOutput("neglected", "L_g L_f^2 alpha, the coefficient of u in xi3' that the "
                  "approximation neglects (4.6, 4.11); 0 on the path"),
    )
    outputs = (*fixed_speed_outputs(4, "Steering-rate command omega, eq. 4.12 [rad/s]"),
               *diagnostic_outputs,
               LawOutput("exact_law", "Law in use: 0 approximate (relative degree 4), 1 exact "
                         "(relative degree 3) [-]"))
    parameters = (
        *PATH_PARAMETERS,
        LawParameter("v_nominal", "Real", 0.2, "Fixed translational speed v of the car [m/s]",
                     nonzero="the approximate relative degree is defined only for v != 0"),
        *model_parameters(TRAILER),
        *STEERING_PARAMETERS,
        # Default poles -2 (four times): (s + 2)^4 = s^4 + 8 s^3 + 24 s^2 + 32 s + 16.
        LawParameter("k1", "Real", -16.0, "Transversal gain k1 < 0 in v_t = k1 xi1 + k2 xi2 "
                     "+ k3 xi3 + k4 xi4 (eq. 4.14) [1/s^4]"),
        LawParameter("k2", "Real", -32.0, "Transversal gain k2 < 0 (eq. 4.14) [1/s^3]"),
        LawParameter("k3", "Real", -24.0, "Transversal gain k3 < 0 (eq. 4.14) [1/s^2]"),
        LawParameter("k4", "Real", -8.0, "Transversal gain k4 < 0 (eq. 4.14) [1/s]"),
        *design_parameters("transversal"),
        LawParameter("mode", "String", "approximate",
                     "approximate (4.12), exact (relative degree 3, singular on the path) or "
                     "switching (exact away from the path, approximate near it)"),
        LawParameter("exact_poles", "String", "-2, -2, -2",
                     "Poles of the exact law's chain xi1..xi3 (modes exact and switching)"),
        LawParameter("switch_on", "Real", 0.5,
                     "Switching: use the exact law once |L_g L_f^2 alpha| exceeds this fraction "
                     "of |v|^2 |grad s| / (l d1) [-]", bounds=Interval(0.0, float("inf"))),
        LawParameter("switch_off", "Real", 0.25,
                     "Switching: back to the approximate law below this fraction [-]",
                     bounds=Interval(0.0, float("inf"))),
        APPROACH,
        *POLICY_PARAMETERS,
    )
    relations = (
        Relation(sympy.Symbol("switch_off") < sympy.Symbol("switch_on"),
                 "switch_off ({switch_off}) must be below switch_on ({switch_on})"),
        # Float products: inf or 0 for extreme lengths, never an exception.
        Relation(sympy.And(SWITCH_SCALE > 0, SWITCH_SCALE < sympy.oo),
                 "v_nominal^2 / (wheelbase hitch_length) = {scale} is out of range (v_nominal "
                 "= {v_nominal}, wheelbase = {wheelbase}, hitch_length = {hitch_length})",
                 terms=(("scale", SWITCH_SCALE),)),
    )

    def _configure(self) -> None:
        super()._configure()
        p = self.params
        self.mode = str(p["mode"]).strip()
        if self.mode not in MODES:
            raise ParameterError(f"{self.model_name}: mode must be one of {', '.join(MODES)}, "
                                 f"got {p['mode']!r}")
        self.k_exact = chain_gains({"exact_poles": p["exact_poles"]}, ("k1", "k2", "k3"),
                                   "exact", self.model_name)
        self.switch_on, self.switch_off = float(p["switch_on"]), float(p["switch_off"])
        # The relations have checked it: positive and finite. Its C twin: law_atfl.c atfl_scale.
        self._scale = (self.v_nominal * self.v_nominal
                       / (self.model_params["wheelbase"] * self.model_params["hitch_length"]))
        self._exact = self.mode == "exact"

    def _diagnostic_terms(self, model: SymbolicModel, terms: Linearization) -> list[sympy.Expr]:
        xi = terms.chains[0]
        (g,) = model.inputs
        return [lie_derivative(xi[2], g, model.states)]

    def _control(self, t: float, y: Sequence[float], z: Sequence[float],
                 values: Sequence[float], eta1: float) -> Command:
        r, n = self.relative_degree, self.diagnostic_count
        xi = values[:r]
        neglected = values[r]
        lf_r, lg_lf, sx, sy = values[n:n + 4]
        exact = self._exact  # the switch as the last sample left it; committed by _remember
        if self.mode == "switching":
            level = abs(neglected) / (self._scale * max(math.hypot(sx, sy), _GRADIENT_FLOOR))
            if exact and level < self.switch_off:
                exact = False
            elif not exact and level > self.switch_on:
                exact = True
        if exact:  # relative degree 3: xi3' = L_f^3 alpha + L_g L_f^2 alpha u
            command = self._transversal_command(xi[:3], self.k_exact, xi[3], neglected, sx, sy,
                                                y)
        else:
            command = self._transversal_command(xi, self.k_transversal, lf_r, lg_lf, sx, sy, y)
        return command._replace(memory=exact)

    def _remember(self, memory: bool) -> None:
        self._exact = memory

    def _outputs(self, y: Sequence[float], z: Sequence[float], diagnostics: Sequence[float],
                 eta1: float, command: Command, tube: float) -> tuple[float, ...]:
        return (*super()._outputs(y, z, diagnostics, eta1, command, tube),
                1.0 if self._exact else 0.0)


class TrailerADTFL(DynamicTransverseLaw):
    """Approximate dynamic TFL of the 1-trailer (thesis 4.4, eqs. 4.15-4.19)."""

    model_name = "TrailerADTFL"
    description = ("Approximate dynamic transverse feedback linearization of the car with one "
                   "trailer: path following with a speed profile (thesis section 4.4)")
    plant = TRAILER
    relative_degree = 4
    extension_order = 2
    transversal_gains = ("k1", "k2", "k3", "k4")
    tangential_gains = ("k5", "k6")
    diagnostic_outputs = (
        LawOutput("d11", "Exact decoupling matrix (4.18): L_g1 L_f^2 pi (u1 on pi''') "
                  "(Fig. 4.4a)"),
        LawOutput("d12", "Exact decoupling matrix (4.18): L_g2 L_f^2 pi (Fig. 4.4b)"),
        LawOutput("d21", "Exact decoupling matrix (4.18): L_g1 L_f^2 alpha, neglected "
                  "(Fig. 4.4c); 0 on the path"),
        LawOutput("d22", "Exact decoupling matrix (4.18): L_g2 L_f^2 alpha, neglected "
                  "(Fig. 4.4d); 0 on the path"),
        LawOutput("det_exact", "Determinant of the exact decoupling matrix (4.18) (Fig. 4.5)"),
        LawOutput("det", "Determinant of the approximate decoupling matrix (4.19) the law "
                  "inverts"),
    )
    outputs = (*dynamic_outputs(4, "Steering-rate command omega = u2, eq. 4.15 [rad/s]", 2),
               *diagnostic_outputs)
    parameters = (
        *dynamic_parameters((
            # Transversal poles -2 (four times), tangential as CarDTFL's.
            ("k1", -16.0, "Transversal gain k1 < 0 in v_t = k1 xi1 + ... + k4 xi4 [1/s^4]"),
            ("k2", -32.0, "Transversal gain k2 < 0 [1/s^3]"),
            ("k3", -24.0, "Transversal gain k3 < 0 [1/s^2]"),
            ("k4", -8.0, "Transversal gain k4 < 0 [1/s]"),
            ("k5", -1.0, "Tangential gain k5 < 0 in v_| = k5 (eta2 - eta2_ref) + k6 eta3 "
             "(as 3.18) [1/s^2]"),
            ("k6", -2.0, "Tangential gain k6 < 0 [1/s]"),
        ), 2),  # zeta1, zeta2 are the thesis's x6, x7 (4.15)
        *model_parameters(TRAILER),
        *STEERING_PARAMETERS,
    )

    def _diagnostic_terms(self, model: SymbolicModel, terms: Linearization) -> list[sympy.Expr]:
        xi = terms.chains[1]
        # The pi row of (4.18) is the one the law inverts (eta3 = L_f^2 pi tops its
        # chain); the alpha row is the neglected L_g L_f^2 alpha.
        (d11, d12), (a21, a22) = terms.decoupling
        d21, d22 = (lie_derivative(xi[2], g, model.states) for g in model.inputs)
        return [d11, d12, d21, d22, d11 * d22 - d12 * d21, d11 * a22 - d12 * a21]
