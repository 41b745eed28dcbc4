"""Pure pursuit and Stanley for the car-like robot: the trackers robotics users reach for.

Beyond the thesis. Both compute a *steering angle* from the path frame:

* **Pure pursuit** (Coulter 1992; MATLAB's ``controllerPurePursuit``,
  PythonRobotics' ``pure_pursuit``): the goal point ``g`` lies a lookahead
  distance ``L_d = lookahead + lookahead_gain |v|`` of arc length ahead of
  the rear axle's closest point; the circle through the rear axle, tangent
  to the heading, through ``g`` has curvature ``2 sin(alpha) / |g - p|``
  (``alpha`` the bearing of ``g`` from the heading), so
  ``phi_ref = atan(l 2 sin(alpha) / |g - p|)``.
* **Stanley** (Thrun et al. 2006; MATLAB's ``lateralControllerStanley``,
  PythonRobotics' ``stanley_controller``): at the front axle, the heading
  error plus a cross-track term, ``phi_ref = psi - theta - atan(k e_f /
  (k_soft + |v|))`` (``e_f`` the front axle's offset, left positive).

Our car (3.1) is steered through the steering *rate*, so the angle is
servoed: ``omega = k_steer (phi_ref - phi)`` with ``|phi_ref| <= phi_max``,
then the shared limits (``omega_max``, the steering limit).

Speed. Both follow the same speed reference as the dynamic TFL laws,
``speed_ref`` = ``eta2_ref(t, eta1)``, the signed speed of the closest point
along the path (its sign the direction of travel; the car drives forward).
The loop is the reference fed forward with an integral correction on the
measured path speed,

    v = clip(|eta2_ref| + zeta, 0, speed_max),   zeta' = k_speed (|eta2_ref| - |eta2|),

``eta2 = v (t . heading) / (1 - kappa d)`` the closest point's speed, so
that off the path (heading error, offset on a bend) the path speed still
converges to the reference; the integral stops while ``v`` is at a bound.

The speed loop (:func:`speed_loop`) and each law's steering angle with the
servo (:func:`pure_pursuit_command`, :func:`stanley_command`) are SymPy
expressions, compiled for these laws and printed as C for the native ones;
the goal point search, the front axle's projection and the direction of
travel are not closed-form and stay code.

C twin: fmus/native/runtime/law_steering.c, the native FMUs' law (compared
with this one over whole runs by ``tests/integration/test_native_export.py``).
"""
from __future__ import annotations

import functools
import math
from typing import Any, Callable, Mapping, Sequence

import sympy

from ..plants.car import CAR
from .compiled import lambdify_math
from .errors import ParameterError, error_text
from .expressions import parse_expression
from .geometric import GeometricPathLaw, PathFrame, wrap_angle, wrapped_angle
from .law import NONNEGATIVE, POSITIVE, Evaluation, LawOutput, LawParameter, symbolic_work
from .path_law import STEERING_PARAMETERS, model_parameters
from .path_setup import CURVE_PARAMETERS

__all__ = ["SteeringAngleLaw", "CarPurePursuit", "CarStanley", "speed_loop",
           "pure_pursuit_command", "stanley_command"]

SPEED_PARAMETERS = (
    LawParameter("speed_ref", "String", "1", "eta2_ref(t, eta1): the signed speed of the "
                 "closest point along the path, as for the dynamic TFL laws; its sign is the "
                 "direction of travel (the car drives forward) [m/s]"),
    LawParameter("k_speed", "Real", 2.0, "Integral gain of the speed loop zeta' = k_speed "
                 "(|eta2_ref| - |eta2|); 0: the reference fed forward only [1/s]",
                 bounds=NONNEGATIVE),
    LawParameter("speed_max", "Real", 5.0, "Speed limit: 0 <= v <= speed_max [m/s]",
                 bounds=POSITIVE),
    LawParameter("zeta0", "Real", 0.0, "Initial state of the speed loop's integral [m/s]"),
)

SERVO_PARAMETERS = (
    *model_parameters(CAR),
    LawParameter("k_steer", "Real", 10.0, "Steering servo gain: omega = k_steer (phi_ref - "
                 "phi) [1/s]", bounds=POSITIVE),
    *STEERING_PARAMETERS,
    LawParameter("omega_max", "Real", 10.0, "Rate limit: |omega| <= omega_max [rad/s]",
                 bounds=POSITIVE),
)


@functools.cache
def speed_loop() -> Callable[..., list[float]]:
    """The speed loop of the steering-angle laws as one compiled function.

    ``v = clip(|eta2_ref| + zeta, 0, speed_max)``, the closest point's speed
    ``eta2 = direction v (t . heading) / (1 - kappa d)`` and the integral's
    rate ``zeta' = k_speed (|eta2_ref| - direction eta2)``, 0 while ``v`` is
    at a bound and the rate would push it further (anti-windup).

    Returns
    -------
    callable
        ``(eta2_ref, zeta, theta, psi, tube, direction, k_speed, speed_max) ->
        [v, eta2, rate]`` (``psi``, ``tube`` the rear axle's path frame), its
        SymPy source kept: the native export prints the same expressions as C
        (fmus/native/runtime/law_steering.c calls them).
    """
    ref, zeta, theta, psi, tube, direction, k_speed, speed_max = sympy.symbols(
        "eta2_ref zeta theta psi tube direction k_speed speed_max", real=True)
    zero = sympy.Float(0.0)
    raw = sympy.Abs(ref) + zeta
    v = sympy.Min(sympy.Max(raw, zero), speed_max)
    along = v * sympy.cos(theta) * sympy.cos(psi) + v * sympy.sin(theta) * sympy.sin(psi)
    # direction * eta2 = along / tube, the speed along the direction of travel (+-1 squared).
    rate = k_speed * (sympy.Abs(ref) - along / tube)
    # Nested, not one condition with |: SymPy prints a || b && c unparenthesized in C.
    held = sympy.Piecewise((zero, (raw <= 0) & (rate < 0)),
                           (sympy.Piecewise((zero, (raw >= speed_max) & (rate > 0)),
                                            (rate, True)), True))
    return lambdify_math([ref, zeta, theta, psi, tube, direction, k_speed, speed_max],
                         [v, direction * along / tube, held])


def _servo(phi_ref: sympy.Expr) -> tuple[list[sympy.Symbol], list[sympy.Expr]]:
    """The servo's arguments and ``[phi_ref, omega]``: ``phi_ref`` clipped to ``phi_max``.

    ``omega = k_steer (phi_ref - phi)`` before the shared limits.
    """
    phi, k_steer, phi_max = sympy.symbols("phi k_steer phi_max", real=True)
    clipped = sympy.Min(sympy.Max(phi_ref, -phi_max), phi_max)
    return [phi, k_steer, phi_max], [clipped, k_steer * (clipped - phi)]


@functools.cache
def pure_pursuit_command() -> Callable[..., list[float]]:
    """Pure pursuit's steering angle and the servo as one compiled function.

    ``phi_ref = atan(2 l sin(alpha) / |g - p|)``, ``alpha`` the bearing of
    the goal point ``g`` from the heading at the rear axle ``p``; 0 at the
    goal (the end of an open path: wheels straight).

    Returns
    -------
    callable
        ``(goal_x, goal_y, x, y, theta, wheelbase, phi, k_steer, phi_max) ->
        [phi_ref, omega]`` (``phi_ref`` clipped to ``phi_max``; ``omega``
        before the shared limits), its SymPy source kept: the native export
        prints the same expressions as C (fmus/native/runtime/law_steering.c
        calls them).
    """
    goal_x, goal_y, x, y, theta, wheelbase = sympy.symbols(
        "goal_x goal_y x y theta wheelbase", real=True)
    distance = sympy.sqrt((goal_x - x) ** 2 + (goal_y - y) ** 2)
    alpha = sympy.atan2(goal_y - y, goal_x - x) - theta
    phi_ref = sympy.Piecewise((sympy.atan(2 * wheelbase * sympy.sin(alpha) / distance),
                               distance > 0), (sympy.Float(0.0), True))
    servo, exprs = _servo(phi_ref)
    return lambdify_math([goal_x, goal_y, x, y, theta, wheelbase, *servo], exprs)


@functools.cache
def stanley_command() -> Callable[..., list[float]]:
    """Stanley's steering angle and the servo as one compiled function.

    ``phi_ref = psi - theta - atan(k e_f / (k_soft + |v|))`` with the
    heading difference wrapped, ``psi`` and ``e_f`` the front axle's path
    frame. The cross-track term is an ``atan2``, so that it is also defined
    where ``k_soft + |v| = 0``: ``+-pi/2`` off the path, 0 on it.

    Returns
    -------
    callable
        ``(psi, offset, theta, speed, k_stanley, k_soft, phi, k_steer, phi_max)
        -> [phi_ref, omega]`` (``phi_ref`` clipped to ``phi_max``; ``omega``
        before the shared limits), its SymPy source kept: the native export
        prints the same expressions as C (fmus/native/runtime/law_steering.c
        calls them).
    """
    psi, offset, theta, speed, k, soft = sympy.symbols(
        "psi offset theta speed k_stanley k_soft", real=True)
    phi_ref = wrapped_angle(psi - theta) - sympy.atan2(k * offset, soft + speed)
    servo, exprs = _servo(phi_ref)
    return lambdify_math([psi, offset, theta, speed, k, soft, *servo], exprs)


def steering_outputs(*own: LawOutput) -> tuple[LawOutput, ...]:
    """The outputs of a steering-angle law: the commands, its ``own``, then the shared ones."""
    return (
        LawOutput("v", "Speed command v = clip(|speed_ref| + zeta, 0, speed_max) [m/s]"),
        LawOutput("omega", "Steering-rate command omega = k_steer (phi_ref - phi) [rad/s]"),
        *own,
        LawOutput("phi_ref", "Steering angle the law asks for, |phi_ref| <= phi_max [rad]"),
        LawOutput("offset", "Signed distance of the law's reference point to the path, "
                  "positive to the left of the direction of travel [m]"),
        LawOutput("heading_error", "Path heading minus car heading at the reference "
                  "point's closest point, wrapped to (-pi, pi] [rad]"),
        LawOutput("eta1", "Arc length of the rear axle's closest point [m]"),
        LawOutput("eta2", "Speed of the rear axle's closest point along the path [m/s]"),
        LawOutput("zeta", "State of the speed loop's integral [m/s]"),
    )


class SteeringAngleLaw(GeometricPathLaw):
    """A car law that asks for a steering angle: speed loop and steering servo.

    Subclasses implement :meth:`_point` (the frame of the law's reference
    point) and :meth:`_command` (the steering angle and the servo).
    """

    plant = CAR

    def __init__(self, params: Mapping[str, Any]) -> None:
        super().__init__(params)
        p = self.params
        self.k_speed, self.speed_max, self.k_steer, self.phi_max = (
            float(p[k]) for k in ("k_speed", "speed_max", "k_steer", "phi_max"))
        self.wheelbase = self.model_params["wheelbase"]
        self.reference = self._compile_reference(str(p["speed_ref"]))
        """``(t, eta1) -> eta2_ref``, compiled with its SymPy source kept (the native
        export prints that)."""
        self._direction = 1

    def _compile_reference(self, text: str) -> Callable[[float, float], float]:
        with symbolic_work(self.model_name):
            expr = parse_expression(text, ["t", "eta1"], what="speed_ref")
            if not expr.free_symbols and not (expr.is_real and expr.is_finite):
                # A constant is checked now: bad input, not a failed first step.
                raise ParameterError(f"{self.model_name}: speed_ref = {text!r} is not a "
                                     "finite real number")
            return lambdify_math(sympy.symbols("t eta1", real=True), expr, cse=False)

    def _speed_ref(self, t: float, eta1: float) -> float:
        try:
            value = complex(self.reference(t, eta1))
        except (ArithmeticError, ValueError, TypeError) as error:
            raise ParameterError(f"speed_ref: cannot evaluate at t = {t:.6g}, eta1 = "
                                 f"{eta1:.6g}: {error_text(error)}") from None
        if value.imag != 0.0 or not math.isfinite(value.real):
            raise ParameterError(f"speed_ref is not a finite real number at t = {t:.6g}, "
                                 f"eta1 = {eta1:.6g}")
        return value.real

    @property
    def state_names(self) -> tuple[str, ...]:
        return ("zeta",)

    def initial_state(self) -> list[float]:
        return [float(self.params["zeta0"])]

    def advance(self, z: Sequence[float], hold: Sequence[float], h: float) -> list[float]:
        """The speed loop's integral over ``h`` with its rate held."""
        return [z[0] + h * hold[0]] if hold else list(z)

    def _point(self, y: Sequence[float], rear: PathFrame, speed: float,
               direction: int) -> tuple[PathFrame, tuple[float, ...]]:
        """The frame of the law's reference point, and the law's extra outputs."""
        raise NotImplementedError

    def _command(self, y: Sequence[float], point: PathFrame, extras: Sequence[float],
                 speed: float) -> list[float]:
        """``[phi_ref, omega]``: the law's compiled steering angle and servo."""
        raise NotImplementedError

    def evaluate(self, t: float, y: Sequence[float], z: Sequence[float] = (), *,
                 step: float | None = None, previous: Sequence[float] = ()) -> Evaluation:
        """Return the outputs in the order of :func:`steering_outputs`.

        The speed loop is :func:`speed_loop`, the steering angle and servo the
        law's :meth:`_command` (their C twin: fmus/native/runtime/law_steering.c);
        then the shared limits.
        """
        z = list(z) if len(z) else self.initial_state()
        x, yy, theta, phi = y
        # The direction is the reference's sign; a zero reference keeps the last one.
        rear = self.frame((x, yy), self._direction)
        ref = self._speed_ref(t, rear.eta1)
        if ref != 0.0 and int(math.copysign(1, ref)) != self._direction:
            self._direction = -self._direction
            rear = self.frame((x, yy), self._direction)
        direction = self._direction
        v, eta2, rate = speed_loop()(ref, z[0], theta, rear.heading, rear.tube, direction,
                                     self.k_speed, self.speed_max)
        point, extras = self._point(y, rear, v, direction)
        phi_ref, omega = self._command(y, point, extras, v)
        notes: list[str] = []
        omega, _ = self.limits.apply(y, omega, (), notes, step)
        heading_error = wrap_angle(point.heading - theta)
        return Evaluation((v, omega, *extras, phi_ref, point.offset, heading_error, rear.eta1,
                           eta2, z[0]), "; ".join(notes) or None, hold=(rate,))


class CarPurePursuit(SteeringAngleLaw):
    """Pure pursuit of a goal point a lookahead ahead on the path (Coulter 1992)."""

    model_name = "CarPurePursuit"
    description = ("Pure pursuit path tracking of the car-like robot (Coulter 1992), with a "
                   "speed loop on speed_ref: a comparison law beyond the thesis")
    outputs = steering_outputs(
        LawOutput("goal_x", "Goal point on the path, lookahead ahead of the closest point [m]"),
        LawOutput("goal_y", "Goal point on the path, lookahead ahead of the closest point [m]"))
    parameters = (
        *CURVE_PARAMETERS,
        *SPEED_PARAMETERS,
        LawParameter("lookahead", "Real", 0.5, "Lookahead distance at standstill: L_d = "
                     "lookahead + lookahead_gain |v| [m]", bounds=POSITIVE),
        LawParameter("lookahead_gain", "Real", 0.1, "Growth of the lookahead with speed "
                     "[s]", bounds=NONNEGATIVE),
        *SERVO_PARAMETERS,
    )

    def _point(self, y: Sequence[float], rear: PathFrame, speed: float,
               direction: int) -> tuple[PathFrame, tuple[float, ...]]:
        """The rear axle's frame, and the goal point a lookahead ahead of its closest point."""
        lookahead = float(self.params["lookahead"]) + float(self.params["lookahead_gain"]) * speed
        return rear, self.point_ahead(rear, lookahead, direction)

    def _command(self, y: Sequence[float], point: PathFrame, extras: Sequence[float],
                 speed: float) -> list[float]:
        """:func:`pure_pursuit_command` at the goal point ``extras``."""
        return pure_pursuit_command()(*extras, y[0], y[1], y[2], self.wheelbase, y[3],
                                      self.k_steer, self.phi_max)


class CarStanley(SteeringAngleLaw):
    """Stanley's front-axle law: heading error plus cross-track term (Thrun et al. 2006)."""

    model_name = "CarStanley"
    description = ("Stanley path tracking of the car-like robot (Thrun et al. 2006), with a "
                   "speed loop on speed_ref: a comparison law beyond the thesis")
    outputs = steering_outputs()
    parameters = (
        *CURVE_PARAMETERS,
        *SPEED_PARAMETERS,
        LawParameter("k_stanley", "Real", 1.0, "Cross-track gain k in phi_ref = psi - theta - "
                     "atan(k e_f / (k_soft + |v|)) [1/s]", bounds=POSITIVE),
        LawParameter("k_soft", "Real", 0.1, "Softening speed of the cross-track term (keeps "
                     "it bounded at low speed) [m/s]", bounds=NONNEGATIVE),
        *SERVO_PARAMETERS,
    )

    def _point(self, y: Sequence[float], rear: PathFrame, speed: float,
               direction: int) -> tuple[PathFrame, tuple[float, ...]]:
        """The front axle's frame; no extra outputs."""
        x, yy, theta = y[0], y[1], y[2]
        front = (x + self.wheelbase * math.cos(theta), yy + self.wheelbase * math.sin(theta))
        return self.frame(front, direction, key="front"), ()

    def _command(self, y: Sequence[float], point: PathFrame, extras: Sequence[float],
                 speed: float) -> list[float]:
        """:func:`stanley_command` on the front axle's frame ``point``."""
        return stanley_command()(point.heading, point.offset, y[2], speed,
                                 float(self.params["k_stanley"]),
                                 float(self.params["k_soft"]), y[3], self.k_steer, self.phi_max)
