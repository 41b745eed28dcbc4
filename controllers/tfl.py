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

The rest of the policy (escape outside the tube, command and steering
limits, logging) is every path-following law's: :mod:`controllers.path_law`.

C twin: fmus/native/runtime/law_tfl.c and fmus/native/runtime/transversal.c,
the native FMUs' law (compared with this one over whole runs by
``tests/integration/test_native_export.py``).
"""
from __future__ import annotations

import functools
from typing import Callable, Sequence

import sympy

from ..plants.car import CAR
from ..plants.unicycle import UNICYCLE
from .compiled import lambdify_math
from .gains import chain_gains, design_parameters
from .law import Interval, LawOutput, LawParameter
from .lie import linearize
from .path_law import (POLICY_PARAMETERS, STEERING_PARAMETERS, Command, PathFollowingLaw,
                       model_parameters)
from .path_setup import PATH_PARAMETERS

__all__ = ["TransverseFeedbackLaw", "UnicycleTFL", "CarTFL", "fixed_speed_outputs", "APPROACH",
           "transversal_command"]

APPROACH = LawParameter("max_approach", "Real", 0.8,
                         "Bounded approach: largest |L_f alpha| / (|v| |grad s|) the "
                         "transversal law asks for, in (0, 1) [-]", bounds=Interval(0.0, 1.0))


def _speed(reason: str) -> LawParameter:
    return LawParameter("v_nominal", "Real", 1.0, "Fixed translational speed v [m/s]",
                        nonzero=reason)


@functools.cache
def transversal_command(r: int) -> Callable[..., tuple[float, float]]:
    """The feedback (2.10) / (3.32) of a chain of ``r`` as one compiled function.

    ``u = (v_t - L_f^r alpha) / L_g L_f^{r-1} alpha`` with ``v_t = k . xi``
    and ``xi1`` saturated (the bounded approach); where ``L_g L_f^{r-1}
    alpha = 0`` exactly, ``omega_max`` with the sign of the numerator. The
    margin is ``|sin|`` of the angle between the heading ``theta`` of the
    output point and ``grad s``.

    Parameters
    ----------
    r : int
        The chain's length.

    Returns
    -------
    callable
        ``(xi_1..xi_r, L_f^r alpha, L_g L_f^{r-1} alpha, ds/dX, ds/dY, theta,
        k_1..k_r, v_nominal, max_approach, omega_max) -> (omega, margin)``,
        its SymPy source kept: the native export prints the same expressions
        as C (fmus/native/runtime/transversal.c calls them).
    """
    xi = sympy.symbols(f"xi1:{r + 1}", real=True)
    k = sympy.symbols(f"k1:{r + 1}", real=True)
    lf_r, lg_lf, sx, sy, theta, v_nominal, max_approach, omega_max = sympy.symbols(
        "lf_r lg_lf sx sy theta v_nominal max_approach omega_max", real=True)
    grad_norm = sympy.sqrt(sx ** 2 + sy ** 2)
    margin = sympy.Piecewise(
        (sympy.Abs(sy * sympy.cos(theta) - sx * sympy.sin(theta)) / grad_norm, grad_norm > 0),
        (sympy.Float(0.0), True))
    limit = max_approach * sympy.Abs(v_nominal) * grad_norm * (k[1] / k[0])
    v_t = k[0] * sympy.Min(sympy.Max(xi[0], -limit), limit) + sum(
        (ki * xii for ki, xii in zip(k[1:], xi[1:])), sympy.S.Zero)
    numerator = v_t - lf_r
    # Exactly singular: the largest turn, towards reducing the error.
    omega = sympy.Piecewise((numerator / lg_lf, sympy.Ne(lg_lf, 0)),
                            (omega_max, numerator >= 0), (-omega_max, True))
    return lambdify_math([*xi, lf_r, lg_lf, sx, sy, theta, *k, v_nominal, max_approach,
                          omega_max], [omega, margin])


class TransverseFeedbackLaw(PathFollowingLaw):
    """Fixed-speed TFL: one transversal chain of the plant's relative degree.

    Subclasses set the plant, the relative degree and the gain convention
    of the thesis section they implement.
    """

    gain_sign: int
    """+1: ``v_t = sum k_i xi_i`` with ``k_i < 0`` (2.12); -1: ``v_t = -sum
    k_i xi_i`` with ``k_i > 0`` (3.32)."""

    def _configure(self) -> None:
        r = self.relative_degree
        self.v_nominal = float(self.params["v_nominal"])
        self.k_transversal = chain_gains(self.params, [f"k{i + 1}" for i in range(r)],
                                         "transversal", self.model_name, self.gain_sign)
        self.max_approach = float(self.params["max_approach"])

    @property
    def diagnostic_count(self) -> int:
        return self.relative_degree + len(self.diagnostic_outputs)

    def _derive(self) -> Callable[..., Sequence[float]]:
        """``xi, diagnostics, L_f^r alpha, L_g L_f^{r-1} alpha, ds/dX, ds/dY`` (2.8-2.10, 3.31)."""
        model = self._symbolic_model(self.v_nominal)
        x_out, y_out = model.alpha.args[:2]
        terms = linearize([model.alpha], [self.relative_degree], model.drift, model.inputs,
                          model.states)
        grad = [model.alpha.diff(x_out), model.alpha.diff(y_out)]
        return self._compile([*terms.chains[0], *self._diagnostic_terms(model, terms),
                              terms.drift[0], terms.decoupling[0][0], *grad], model)

    def _control(self, t: float, y: Sequence[float], z: Sequence[float],
                 values: Sequence[float], eta1: float) -> Command:
        """The feedback (2.10) / (3.32) with the bounded approach (policy 1)."""
        r = self.relative_degree
        xi = values[:r]
        lf_r, lg_lf, sx, sy = values[self.diagnostic_count:self.diagnostic_count + 4]
        return self._transversal_command(xi, self.k_transversal, lf_r, lg_lf, sx, sy, y)

    def _transversal_command(self, xi: Sequence[float], k: Sequence[float], lf_r: float,
                             lg_lf: float, sx: float, sy: float, y: Sequence[float]) -> Command:
        """``u = (v_t - L_f^r alpha) / L_g L_f^{r-1} alpha`` with ``v_t = k . xi``.

        ``r = len(xi)``; the bounded approach saturates ``xi1`` (policy 1).
        """
        r = len(xi)
        heading = self.plant.heading if self.plant.output_heading is None \
            else self.plant.output_heading  # the direction the output point moves in
        omega, margin = transversal_command(r)(*xi, lf_r, lg_lf, sx, sy, y[heading], *k,
                                               self.v_nominal, self.max_approach,
                                               self.omega_max)
        return Command(omega, margin, lambda: (
            f"heading nearly normal to the path (margin {margin:.3g} < margin_warn "
            f"{self.margin_warn:g}, L_g L_f^{r - 1} alpha = {lg_lf:.3g}); omega limited to "
            f"+-{self.omega_max:g}"))

    def _plant_speed(self, z: Sequence[float]) -> float:
        return self.v_nominal

    def _outputs(self, y: Sequence[float], z: Sequence[float], diagnostics: Sequence[float],
                 eta1: float, command: Command, tube: float) -> tuple[float, ...]:
        r = self.relative_degree
        return (self.v_nominal, command.omega, *diagnostics[:r], command.margin,
                *diagnostics[r:])


def fixed_speed_outputs(r: int, omega_text: str) -> tuple[LawOutput, ...]:
    """The outputs of a fixed-speed law with ``r`` transversal states."""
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
    outputs = fixed_speed_outputs(2, "Turn rate command omega, eq. 2.10 [rad/s]")
    parameters = (
        *PATH_PARAMETERS,
        _speed("the relative degree is defined only for v != 0"),
        # Default poles -3, -3: fast enough that the sampling error on a
        # curving path stays small at h = 0.01 even with Jacobi's extra delay.
        LawParameter("k1", "Real", -9.0, "Transversal gain k1 < 0 in v_t = k1 xi1 + k2 xi2 "
                     "(eq. 2.12) [1/s^2]"),
        LawParameter("k2", "Real", -6.0, "Transversal gain k2 < 0 in v_t = k1 xi1 + k2 xi2 "
                     "(eq. 2.12) [1/s]"),
        *design_parameters("transversal"),
        APPROACH,
        *POLICY_PARAMETERS,
    )


class CarTFL(TransverseFeedbackLaw):
    """TFL of the car-like robot at fixed speed (thesis 3.6, eqs. 3.29-3.33)."""

    model_name = "CarTFL"
    description = ("Transverse feedback linearization of the car-like robot at fixed speed "
                   "(thesis section 3.6, eqs. 3.29-3.33)")
    plant = CAR
    relative_degree = 3
    gain_sign = -1
    outputs = fixed_speed_outputs(3, "Steering-rate command omega, eq. 3.32 [rad/s]")
    parameters = (
        *PATH_PARAMETERS,
        _speed("the relative degree is defined only for v != 0"),
        *model_parameters(CAR),
        *STEERING_PARAMETERS,
        LawParameter("k1", "Real", 8.0, "Transversal gain k1 > 0 in u = (-L_f^3 alpha - k1 "
                     "xi1 - k2 xi2 - k3 xi3) / L_g L_f^2 alpha (eq. 3.32) [1/s^3]"),
        LawParameter("k2", "Real", 12.0, "Transversal gain k2 > 0 (eq. 3.32) [1/s^2]"),
        LawParameter("k3", "Real", 6.0, "Transversal gain k3 > 0 (eq. 3.32) [1/s]"),
        *design_parameters("transversal"),
        APPROACH,
        *POLICY_PARAMETERS,
    )
