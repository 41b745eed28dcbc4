"""The singularity and saturation policy every path-following law shares.

A law's command is bounded and its trouble is reported, never silently and
never as NaN. The pieces here are the policy's parts; the base
:class:`~controllers.path_law.PathFollowingLaw` applies them in one place:

* :func:`saturate` clips a command to its limit (NaN becomes 0);
* :func:`limit_steering` keeps a steering angle clear of the car model's
  singularity at ``+-pi/2``;
* :func:`damped_solve` inverts a decoupling matrix, damped where it is
  nearly singular;
* :class:`CommandLimits` applies the rate limits, ``omega_max`` and the
  steering limit to a law's command and says when they acted;
* :class:`Alarm` logs a condition once when it starts and re-arms once it
  has clearly cleared (hysteresis); :class:`Episodes` logs a recurring one
  on its 1st, 10th, 100th... episode with totals.

C twins
-------
The native FMUs run the same in C, compared function by function by
``tests/integration/test_native_twins.py``:

* ``saturate``: fmus/native/runtime/policy.c ``saturate``
* ``limit_steering``: fmus/native/runtime/policy.c ``limit_steering``
* ``steering_time``: fmus/native/runtime/policy.c ``steering_time``
* ``damped_solve``: fmus/native/runtime/policy.c ``damped_solve``
* ``Alarm.update``: fmus/native/runtime/policy.c ``alarm_update``
* ``Episodes.update``: fmus/native/runtime/policy.c ``episodes_update``
* ``CommandLimits.acts``: fmus/native/runtime/policy.c ``limits_acts``
* ``CommandLimits.apply``: fmus/native/runtime/policy.c ``limits_apply``
"""
from __future__ import annotations

import math
from typing import Sequence

__all__ = ["Alarm", "Episodes", "CommandLimits", "STEERING_TIME", "STEERING_STEPS", "steering_time",
           "limit_steering", "saturate", "damped_solve"]


class Alarm:
    """A condition logged once when it starts, again only after it has cleared.

    ``cleared`` is a stricter test than ``not active`` (margin above twice its
    warning level, say), so a value hovering at the threshold logs once.
    """

    def __init__(self) -> None:
        self.raised = False

    def update(self, active: bool, cleared: bool) -> bool:
        """Record one evaluation; return whether to log it."""
        if active and not self.raised:
            self.raised = True
            return True
        if cleared and not active:
            self.raised = False
        return False


class Episodes:
    """Decide when a recurring condition (a command limit, say) is logged.

    The first episode is logged, then the 10th, 100th, ... with the totals:
    never silent, and a law that saturates at every joint of a path does not
    flood the log.
    """

    def __init__(self) -> None:
        self.active = False
        self.count = 0
        self.steps = 0

    def update(self, active: bool) -> bool:
        """Record one evaluation; return whether to log it."""
        report = False
        if active:
            self.steps += 1
            if not self.active:
                self.count += 1
                report = math.log10(self.count).is_integer()
        self.active = active
        return report

    def totals(self) -> str:
        """``"episode k, n evaluations so far"`` for the message."""
        return f"episode {self.count}, {self.steps} evaluations so far"


def saturate(value: float, limit: float) -> float:
    """Clip ``value`` to ``[-limit, limit]``; NaN (no command) becomes 0."""
    if math.isnan(value):
        return 0.0
    return min(max(value, -limit), limit)


STEERING_TIME = 0.02
"""Shortest time constant [s] with which the steering rate may approach phi_max."""

STEERING_STEPS = 4
"""The time constant in communication steps: ``T >= STEERING_STEPS h``."""


def steering_time(step: float | None) -> float:
    """The steering limit's time constant for a command held over ``step``.

    ``max(STEERING_TIME, STEERING_STEPS * step)``. The limited rate
    ``(phi_max - phi) / T`` is held over the step, so the distance left,
    ``e = phi_max - phi``, evolves in steps: ``e' = (1 - h / T) e`` when the
    command is computed from the state at the start of the step
    (Gauss-Seidel), ``e_{k+1} = e_k - (h / T) e_{k-1}`` when it is computed
    one step earlier (Jacobi: ecos, simulate_ssp). ``T < h`` overshoots
    ``phi_max`` in both (at h = 0.05 and T = 0.02 by 1.5 times the distance
    left, a growing oscillation: ``car_dtfl_sine`` under Jacobi at h = 0.05
    reached phi = pi/2); ``T = h`` is monotone without the delay but
    undamped with it (roots ``e^(+-i pi/3)``); ``T = 4 h`` is the critically
    damped double root ``1/2``, monotone in both modes. At ``h <= 0.005``
    the time constant is ``STEERING_TIME`` as before. Unknown step (the
    evaluation at initialization): ``STEERING_TIME``.
    """
    return STEERING_TIME if step is None else max(STEERING_TIME, STEERING_STEPS * step)


def limit_steering(phi: float, omega: float, phi_max: float,
                   time: float = STEERING_TIME) -> tuple[float, bool]:
    """Bound the steering rate so that ``|phi|`` stays below ``phi_max``.

    The car model (3.1) is singular at ``phi = +-pi/2``. Near the limit the
    rate towards it is cut to ``(phi_max - |phi|) / time`` (``time``:
    :func:`steering_time` of the step), so the steering angle approaches
    ``phi_max`` at most exponentially and, under a held command, never
    crosses it; away from the limit nothing changes.

    Returns
    -------
    omega : float
        The limited rate.
    active : bool
        Whether the limit changed the rate.
    """
    upper = (phi_max - phi) / time
    lower = (-phi_max - phi) / time
    limited = min(max(omega, lower), upper)
    return limited, limited != omega


_DAMPING = 1e-2
"""``damped_solve``'s ``mu^2`` at zero margin, relative to the product of ``D``'s row norms."""
_DAMPING_FLOOR = 1e-12
"""Smallest row-norm product ``mu^2`` scales with: a zero ``D`` is still damped."""


def damped_solve(d: Sequence[Sequence[float]], w: Sequence[float],
                 margin_warn: float) -> tuple[float, float, float]:
    """Solve ``D u = w`` for a 2x2 decoupling matrix, damped where nearly singular.

    Where the decoupling margin (``|det D|`` over the product of the row
    norms: 0 where ``D`` is singular) is at least ``margin_warn`` the
    inverse is exact (the law is exact near the path at speed). Below it,
    damped least squares ``u = D^T (D D^T + mu^2 I)^{-1} w`` with ``mu``
    growing as the margin falls keeps ``u`` bounded through the singularity.

    Parameters
    ----------
    d : 2x2 nested sequence of float
        ``D``, row-major.
    w : sequence of float, shape (2,)
        Right-hand side.
    margin_warn : float
        Margin below which the inverse is damped.

    Returns
    -------
    u1, u2 : float
        The solution.
    margin : float
        The decoupling margin of ``D``.

    References
    ----------
    Thesis eqs. (2.17), (3.11): ``D`` is singular at zero speed.
    """
    (a, b), (c, e) = d
    det = a * e - b * c
    norms = math.hypot(a, b) * math.hypot(c, e)
    margin = abs(det) / norms if norms > 0.0 else 0.0
    if margin >= margin_warn:
        return (e * w[0] - b * w[1]) / det, (a * w[1] - c * w[0]) / det, margin
    shortfall = 1.0 - margin / margin_warn
    # a product, not ** 2: the C library's pow is not always correctly rounded (the C twin's
    # square is the same product)
    mu2 = shortfall * shortfall * _DAMPING * max(norms, _DAMPING_FLOOR)
    m11, m12, m22 = a * a + b * b + mu2, a * c + b * e, c * c + e * e + mu2
    det_m = m11 * m22 - m12 * m12
    y1 = (m22 * w[0] - m12 * w[1]) / det_m
    y2 = (m11 * w[1] - m12 * w[0]) / det_m
    return a * y1 + c * y2, b * y1 + e * y2, margin


class CommandLimits:
    """The limits on every law's command, applied in one place, logged per episode.

    Parameters
    ----------
    omega_max : float
        ``|omega| <= omega_max`` (the plant's turn or steering rate).
    rate_limits : sequence of float
        Limits of the rates of the law's internal states (``u1``...).
    phi_max : float, optional
        The steering limit (:func:`limit_steering`), for a plant that steers.
    steering : int, optional
        Index of the steering angle in the plant state.
    """

    def __init__(self, omega_max: float, rate_limits: Sequence[float] = (),
                 phi_max: float | None = None, steering: int | None = None) -> None:
        self.omega_max = omega_max
        self.rate_limits = tuple(rate_limits)
        self.phi_max = phi_max if steering is not None else None
        self.steering = steering
        self._episodes = Episodes()
        self._steering_alarm = Alarm()

    def acts(self, y: Sequence[float], omega: float, rates: Sequence[float],
             step: float | None = None) -> bool:
        """Whether :meth:`apply` would change ``(omega, rates)`` at ``y`` (no state, no log)."""
        if saturate(omega, self.omega_max) != omega or \
                tuple(map(saturate, rates, self.rate_limits)) != tuple(rates):
            return True
        steering, phi_max = self.steering, self.phi_max
        if steering is not None and phi_max is not None and math.isfinite(y[steering]):
            return limit_steering(y[steering], omega, phi_max, steering_time(step))[1]
        return False

    def apply(self, y: Sequence[float], omega: float, rates: Sequence[float],
              notes: list[str], step: float | None = None) -> tuple[float, tuple[float, ...]]:
        """Return ``(omega, rates)`` limited at plant state ``y``; append log lines to ``notes``.

        The rates and ``omega`` are clipped to their limits (NaN becomes 0),
        then the steering rate is cut near ``phi_max`` with the time constant
        :func:`steering_time` of ``step``, the step the command is held over.
        """
        rates = tuple(rates)
        limited = saturate(omega, self.omega_max)
        limited_rates = tuple(map(saturate, rates, self.rate_limits))
        if self._episodes.update(limited != omega or limited_rates != rates):
            names = [*(f"u{i + 1}" for i in range(len(rates))), "omega"]
            raw = (*rates, omega)
            limits = (*self.rate_limits, self.omega_max)
            listing = ", ".join(f"{n} = {v:.3g} (|{n}| <= {m:g})"
                                for n, v, m in zip(names, raw, limits))
            notes.append(f"command limited: {listing} ({self._episodes.totals()})")
        steering, phi_max = self.steering, self.phi_max
        if steering is not None and phi_max is not None and math.isfinite(y[steering]):
            phi = y[steering]
            limited, active = limit_steering(phi, limited, phi_max, steering_time(step))
            if self._steering_alarm.update(active, not active):
                notes.append(f"steering rate limited at steering angle {phi:.3g} to keep "
                             f"|phi| below phi_max = {phi_max:g}")
        return limited, limited_rates
