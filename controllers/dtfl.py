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

The escape, the limits and the logging are every path-following law's
(:mod:`controllers.path_law`); the damped inverse is
:func:`controllers.policy.damped_solve`.

The controller integrates its extension states over each communication
step with the rate ``u1`` held, and holds the physical commands ``v`` and
``omega`` (the plant's inputs); holding the extended input in the plant
instead would change the speed within the step and lose path invariance
at speed changes.

C twin: fmus/native/runtime/law_dtfl.c, the native FMUs' law (compared with
this one over whole runs by ``tests/integration/test_native_export.py``).
"""
from __future__ import annotations

import cmath
import functools
import math
from typing import Callable, ClassVar, Sequence

import sympy

from ..plants.car import CAR
from ..plants.unicycle import UNICYCLE
from .compiled import lambdify_math
from .errors import ParameterError, error_text
from .expressions import DerivativeBudget, differentiate, parse_expression
from .gains import chain_gains, design_parameters
from .law import POSITIVE, LawOutput, LawParameter, symbolic_work
from .lie import linearize
from .path_law import (POLICY_PARAMETERS, STEERING_PARAMETERS, Command, PathFollowingLaw,
                       model_parameters)
from .path_setup import PATH_PARAMETERS
from .policy import damped_solve

__all__ = ["DynamicTransverseLaw", "UnicycleDTFL", "CarDTFL", "dynamic_outputs", "dynamic_parameters",
           "extension_flow", "escape_rate", "decoupled_targets"]


@functools.cache
def extension_flow(n: int) -> Callable[..., Sequence[float]]:
    """The extension chain of ``n`` integrators over ``h`` with its rate ``u1`` held, exactly.

    ``zeta_i(h) = sum_{j >= i} zeta_j h^(j-i) / (j-i)! + u1 h^(n-i+1) / (n-i+1)!``.

    Returns
    -------
    callable
        ``(zeta_1..zeta_n, u1, h) -> (zeta_1(h)..zeta_n(h))``, its SymPy
        source kept: the native law's ``family_advance`` is printed from it.
    """
    zeta = sympy.symbols(f"zeta1:{n + 1}", real=True)
    u1, h = sympy.symbols("u1 h", real=True)
    flow = [sum((zeta[j] * h ** (j - i) / sympy.factorial(j - i) for j in range(i, n)),
                sympy.S.Zero) + u1 * h ** (n - i) / sympy.factorial(n - i) for i in range(n)]
    return lambdify_math([*zeta, u1, h], flow)


@functools.cache
def escape_rate(n: int) -> Callable[..., Sequence[float]]:
    """The rate that brings the speed back to ``v_nominal``: the chain with poles at -1.

    ``u1 = -sum_i C(n, i) zeta_{i+1}``, the coefficients of ``(s + 1)^n``.

    Returns
    -------
    callable
        ``(zeta_1..zeta_n) -> (u1,)``, its SymPy source kept (the native
        law prints it).
    """
    zeta = sympy.symbols(f"zeta1:{n + 1}", real=True)
    return lambdify_math(zeta, [-sum((sympy.binomial(n, i) * zeta[i] for i in range(n)),
                                     sympy.S.Zero)])


@functools.cache
def decoupled_targets(r: int, k: int) -> Callable[..., Sequence[float]]:
    """``w = (v_tangential - L_f^r pi, v_transversal - L_f^r alpha)`` of (2.22, 3.15).

    The tangential law (2.24, 3.18 with k4 = 0) with optional feedforward:
    ``v_| = ref^(k) + sum_j k_j (eta_{j+2} - ref^(j))``, where without it
    the reference is a set point (its derivatives taken as 0); the
    transversal law ``v_t = sum_i k_i xi_i``.

    Parameters
    ----------
    r, k : int
        The transversal chain's length and the extension's order.

    Returns
    -------
    callable
        ``(ref_0..ref_k, eta_2..eta_{k+1}, tangential gains, xi_1..xi_r,
        transversal gains, L_f^r pi, L_f^r alpha, feedforward) -> w``
        (feedforward 1.0 or 0.0), its SymPy source kept (the native law
        prints it).
    """
    ref = sympy.symbols(f"ref0:{k + 1}", real=True)
    eta = sympy.symbols(f"eta2:{k + 2}", real=True)
    k_tan = sympy.symbols(f"k_tan1:{k + 1}", real=True)
    xi = sympy.symbols(f"xi1:{r + 1}", real=True)
    k_tr = sympy.symbols(f"k_tr1:{r + 1}", real=True)
    b_pi, b_alpha, feedforward = sympy.symbols("b_pi b_alpha feedforward", real=True)
    target = [ref[0], *(feedforward * e for e in ref[1:])]
    tangential = target[k] + sum((g * (e - t) for g, e, t in zip(k_tan, eta, target)),
                                 sympy.S.Zero)
    transversal = sum((g * x for g, x in zip(k_tr, xi)), sympy.S.Zero)
    return lambdify_math([*ref, *eta, *k_tan, *xi, *k_tr, b_pi, b_alpha, feedforward],
                         [tangential - b_pi, transversal - b_alpha])


class DynamicTransverseLaw(PathFollowingLaw):
    """DTFL: tangential and transversal chains decoupled by a dynamic extension.

    Subclasses set the plant, the relative degree ``r`` (= the number of
    extension states + 1) and the names of the gains.
    """

    transversal_gains: tuple[str, ...]
    tangential_gains: tuple[str, ...]
    tracks_arc_length = True
    extension_order: ClassVar[int | None] = None
    """Integrators of the dynamic extension (2.13, 3.5, 4.15); default ``r - 1``,
    so that ``pi`` and ``alpha`` have the vector relative degree ``{r, r}``. The
    tangential chain is ``eta2 .. eta_{k+1}``."""

    @property
    def order(self) -> int:
        """``k``, the number of extension states (and of tangential states after eta1)."""
        return self.extension_order or self.relative_degree - 1

    def _configure(self) -> None:
        p = self.params
        self.v_nominal = float(p["v_nominal"])
        self.k_transversal = chain_gains(p, self.transversal_gains, "transversal",
                                         self.model_name)
        self.k_tangential = chain_gains(p, self.tangential_gains, "tangential",
                                        self.model_name)
        self.u1_max = float(p["u1_max"])
        self.rate_limits = (self.u1_max,)
        self.feedforward = bool(p["feedforward"])
        self.reference = self._speed_reference(str(p["speed_ref"]))
        """``(t, eta1, ..., eta_{k+1}) -> eta2_ref`` and its derivatives along the chain,
        compiled with its SymPy source kept (the native export prints that)."""

    @property
    def diagnostic_count(self) -> int:
        # xi, then eta2..eta_{k+1}, then the law's diagnostics
        return self.relative_degree + self.order + len(self.diagnostic_outputs)

    def _speed_reference(self, text: str) -> Callable[..., Sequence[float]]:
        """Compile eta2_ref(t, eta1) and its time derivatives along the tangential chain.

        ``d/dt`` of a function of ``(t, eta1, ..., eta_r)`` is taken along
        ``eta1' = eta2, ..., eta_{r-1}' = eta_r``; the feedforward needs
        ``eta2_ref`` up to its ``(r-1)``-th derivative (the car's is
        ``d_tt + 2 d_te eta2 + d_ee eta2^2 + d_e eta3``).

        A reference that is not real where the run starts (a constant such
        as ``sqrt(-1)``, or not real at ``t = 0``, ``eta1 = 0``: every
        scenario starts at t = 0, at the arc length of the path's start) is
        refused here, a bad parameter rather than a failed first step.
        """
        n = self.order + 1
        t = sympy.Symbol("t", real=True)
        eta = sympy.symbols([f"eta{i + 1}" for i in range(n)], real=True)
        ref = parse_expression(text, ["t", "eta1"], what="speed_ref")
        budget = DerivativeBudget("speed_ref")  # all the chain's derivatives together
        derivatives = [ref]
        for _ in range(n - 1):
            e = derivatives[-1]
            derivatives.append(differentiate(e, t, budget=budget) + sum(
                (differentiate(e, eta[i], budget=budget) * eta[i + 1] for i in range(n - 1)),
                sympy.S.Zero))
        if not ref.free_symbols and not (ref.is_real and ref.is_finite):
            raise ParameterError(f"{self.model_name}: speed_ref = {text!r} is not real")
        with symbolic_work(self.model_name):
            # Exactly, as a complex number: lambdify's math functions raise
            # "math domain error" where the value is merely not real.
            start = ref.subs({t: 0, eta[0]: 0}).evalf(15)
            try:
                value = complex(start)
            except (TypeError, ValueError):
                value = None  # not finite (1/t): reported when evaluated
            if value is not None and cmath.isfinite(value) and value.imag != 0.0:
                raise ParameterError(f"{self.model_name}: speed_ref = {text!r} is not real at "
                                     f"t = 0, eta1 = 0 (value {value:.6g})")
            return lambdify_math([t, *eta], derivatives)

    def _derive(self) -> Callable[..., Sequence[float]]:
        """The virtual-output chains (2.14-2.22, 3.8-3.15), compiled once.

        ``pi`` enters through its rate ``eta2 = |sigma'| lambda'`` (cf. 3.21):
        its chain starts there, ``k`` long; the transversal one is ``r`` long.
        """
        r, k = self.relative_degree, self.order
        zeta = sympy.symbols([f"zeta{i + 1}" for i in range(k)], real=True)
        model = self._symbolic_model(self.v_nominal + zeta[0], zeta)
        d1 = [sympy.diff(c, model.lam) for c in model.sigma]
        eta2 = sympy.sqrt(d1[0] ** 2 + d1[1] ** 2) * model.lam_rate
        terms = linearize([eta2, model.alpha], [k, r], model.drift, model.inputs,
                          model.states)
        eta, xi = terms.chains
        (d11, d12), (d21, d22) = terms.decoupling
        g1, g2 = model.inputs
        self.symbols = {"states": model.states, "f": model.drift, "g1": g1, "g2": g2,
                        "xi": list(xi), "eta": list(eta), "sigma": model.sigma}
        return self._compile([*xi, *eta, *self._diagnostic_terms(model, terms), *terms.drift,
                              d11, d12, d21, d22], model)

    def initial_state(self) -> list[float]:
        """Return the extension states at t0 (parameters ``zeta1_0``...)."""
        return [float(self.params[f"zeta{i + 1}_0"]) for i in range(self.order)]

    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(f"zeta{i + 1}" for i in range(self.order))

    def advance(self, z: Sequence[float], hold: Sequence[float], h: float) -> list[float]:
        """Integrate the extension chain exactly over ``h`` with ``u1`` held.

        ``zeta_i(h) = sum_{j >= i} zeta_j h^(j-i) / (j-i)! + u1 h^(n-i+1) / (n-i+1)!``.
        """
        return list(extension_flow(len(z))(*z, hold[0], h))

    def _control(self, t: float, y: Sequence[float], z: Sequence[float],
                 values: Sequence[float], eta1: float) -> Command:
        """``u = D^{-1} (v - b)`` (2.22, 3.15) with the tangential and transversal laws."""
        r, n = self.relative_degree, self.diagnostic_count
        xi, eta_rest = values[:r], values[r:r + self.order]
        b_pi, b_alpha, d11, d12, d21, d22 = values[n:n + 6]
        w = decoupled_targets(r, self.order)(
            *self._speed_ref(t, eta1, eta_rest), *eta_rest, *self.k_tangential, *xi,
            *self.k_transversal, b_pi, b_alpha, 1.0 if self.feedforward else 0.0)
        u1, omega, margin = damped_solve(((d11, d12), (d21, d22)), (w[0], w[1]),
                                         self.margin_warn)
        return Command(omega, margin, lambda: (
            f"decoupling matrix nearly singular (margin {margin:.3g} < margin_warn "
            f"{self.margin_warn:g}, speed v = {self.v_nominal + z[0]:.3g}); damped inverse, "
            f"|u1| <= {self.u1_max:g}, |omega| <= {self.omega_max:g}"), (u1,))

    def _outputs(self, y: Sequence[float], z: Sequence[float], diagnostics: Sequence[float],
                 eta1: float, command: Command, tube: float) -> tuple[float, ...]:
        r, k = self.relative_degree, self.order
        speed = self._plant_speed(z) if command.speed is None else command.speed
        finite = [w if math.isfinite(w) else 0.0 for w in (speed, *z)]
        return (finite[0], command.omega, *diagnostics[:r], eta1, *diagnostics[r:r + k],
                command.margin, tube, *finite[1:], *diagnostics[r + k:])

    def _plant_speed(self, z: Sequence[float]) -> float:
        """``v = v_nominal + zeta1`` (2.13, 3.5)."""
        return self.v_nominal + z[0]

    def _speed_ref(self, t: float, eta1: float, eta_rest: Sequence[float]) -> list[float]:
        """``eta2_ref`` and its derivatives along the chain: ``(ref, ref', ..., ref^(k))``.

        With feedforward the tangential law (:func:`decoupled_targets`) tracks
        them all: the chain's error to the reference and its derivatives
        decays with the tangential poles, so a time-varying reference is
        tracked exactly.

        Raises
        ------
        ParameterError
            If they cannot be evaluated, or are not finite and real.
        """
        try:
            raw = self.reference(t, eta1, *eta_rest)
            ref = [float(v) for v in raw]  # complex -> TypeError
        except (ArithmeticError, ValueError) as error:
            raise ParameterError(f"speed_ref: cannot evaluate at t = {t:.6g}, eta1 = "
                                 f"{eta1:.6g}: {error_text(error)}") from None
        except TypeError:
            raise ParameterError(f"speed_ref is not real at t = {t:.6g}, eta1 = {eta1:.6g} "
                                 "(it or a derivative the feedforward needs has an imaginary "
                                 "part)") from None
        if not all(map(math.isfinite, ref)):
            raise ParameterError(f"speed_ref is not finite at t = {t:.6g}, eta1 = {eta1:.6g} "
                                 "(it or a derivative the feedforward needs)")
        return ref

    def _escape_rates(self, z: Sequence[float]) -> tuple[float, ...]:
        """The speed back to v_nominal: the extension chain with poles at -1.

        ``u1 = -sum_i C(n, i) zeta_{i+1}``, the coefficients of ``(s + 1)^n``.
        """
        return tuple(escape_rate(len(z))(*z))


def dynamic_parameters(gains: tuple[tuple[str, float, str], ...], order: int) -> tuple:
    """The parameters of a dynamic law: path, speed, gains, design, limits, extension starts.

    ``gains`` are ``(name, default, description)`` of the named gains; ``order``
    the number of extension states (``zeta1_0 .. zeta<order>_0``).
    """
    units = ("m/s", "m/s^2", "m/s^3", "m/s^4")
    return (
        *PATH_PARAMETERS,
        LawParameter("v_nominal", "Real", 1.0, "Nominal speed: v = v_nominal + zeta1 [m/s]",
                     nonzero="D is singular at zero speed, eq. 2.17 / 3.11"),
        LawParameter("speed_ref", "String", "1",
                     "eta2_ref(t, eta1): the speed along the path to track [m/s]"),
        LawParameter("feedforward", "Boolean", True,
                     "Feed the reference's derivatives forward (exact tracking of a "
                     "time-varying reference; the thesis's 2.24/3.18 omit it)"),
        *(LawParameter(n, "Real", d, text) for n, d, text in gains),
        *design_parameters("transversal"),
        *design_parameters("tangential"),
        LawParameter("u1_max", "Real", 20.0, "Limit |u1| <= u1_max on the rate of the last "
                     "extension state [m/s^r]", bounds=POSITIVE),
        *POLICY_PARAMETERS,
        *(LawParameter(f"zeta{i + 1}_0", "Real", 0.0,
                       f"Initial extension state zeta{i + 1} [{units[i]}]") for i in range(order)),
    )


def dynamic_outputs(r: int, omega_text: str, k: int | None = None) -> tuple[LawOutput, ...]:
    """The outputs of a dynamic law: ``r`` transversal states, extension of order ``k``.

    ``k`` defaults to ``r - 1``; the tangential states are ``eta1 .. eta_{k+1}``.
    """
    k = r - 1 if k is None else k
    return (LawOutput("v", "Translational speed command v = v_nominal + zeta1 [m/s]"),
            LawOutput("omega", omega_text),
            *(LawOutput(f"xi{i + 1}", f"Transversal state xi{i + 1} = L_f^{i} alpha")
              for i in range(r)),
            LawOutput("eta1", "Tangential state eta1: arc length of the closest point [m]"),
            LawOutput("eta2", "Tangential state eta2: speed along the path [m/s]"),
            *(LawOutput(f"eta{i + 1}", f"Tangential state eta{i + 1} = L_f^{i} pi")
              for i in range(2, k + 1)),
            LawOutput("margin", "Decoupling margin |det D| / (|row 1| |row 2|): 0 where D "
                      "is singular [-]"),
            LawOutput("tube_margin", "(|sigma'|^2 + (sigma - y).sigma'') / |sigma'|^2: 1 on "
                      "the path, 0 at a centre of curvature [-]"),
            *(LawOutput(f"zeta{i + 1}", f"Extension state zeta{i + 1}") for i in range(k)))


class UnicycleDTFL(DynamicTransverseLaw):
    """DTFL of the unicycle (thesis 2.2, eqs. 2.13-2.24)."""

    model_name = "UnicycleDTFL"
    description = ("Dynamic transverse feedback linearization of the unicycle: path "
                   "following with a speed profile (thesis section 2.2)")
    plant = UNICYCLE
    relative_degree = 2
    transversal_gains = ("k1", "k2")
    tangential_gains = ("k3",)
    outputs = dynamic_outputs(2, "Turn rate command omega = u2, eq. 2.22 [rad/s]")
    parameters = (
        *dynamic_parameters((
            ("k1", -9.0, "Transversal gain k1 < 0 in v_t = k1 xi1 + k2 xi2 (2.12) [1/s^2]"),
            ("k2", -6.0, "Transversal gain k2 < 0 (2.12) [1/s]"),
            ("k3", -1.0, "Tangential gain k3 < 0 in v_| = k3 (eta2 - eta2_ref) (2.24) [1/s]"),
        ), 1),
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
    outputs = dynamic_outputs(3, "Steering-rate command omega = u2, eq. 3.15 [rad/s]")
    parameters = (
        *dynamic_parameters((
            ("k1", -8.0, "Transversal gain k1 < 0 in v_t = k1 xi1 + k2 xi2 + k3 xi3 (3.17) "
             "[1/s^3]"),
            ("k2", -12.0, "Transversal gain k2 < 0 (3.17) [1/s^2]"),
            ("k3", -6.0, "Transversal gain k3 < 0 (3.17) [1/s]"),
            ("k5", -1.0, "Tangential gain k5 < 0 in v_| = k5 (eta2 - eta2_ref) + k6 eta3 "
             "(3.18, k4 = 0) [1/s^2]"),
            ("k6", -2.0, "Tangential gain k6 < 0 (3.18) [1/s]"),
        ), 2),
        *model_parameters(CAR),
        *STEERING_PARAMETERS,
    )
