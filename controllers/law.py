"""The interface every control law offers to its FMU adapter.

A law declares the plant outputs it reads, the outputs it writes and its
parameters (name, type, default, description). It is built once from the
parameter values at the end of FMU initialization (symbolic setup happens
then) and afterwards only evaluated.
"""
from __future__ import annotations

import math
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, ClassVar, Iterator, Literal, Mapping, Sequence

from .errors import ExpressionError, ParameterError, PathError

__all__ = ["LawParameter", "LawOutput", "Evaluation", "ControlLaw", "symbolic_work",
           "STEERING_TIME", "limit_steering", "Episodes"]

ParameterType = Literal["Real", "Integer", "Boolean", "String"]


@contextmanager
def symbolic_work(what: str) -> Iterator[None]:
    """Turn SymPy's failures on huge expressions into a ParameterError.

    Printing or differentiating a pathological (but whitelisted) expression
    can exhaust the recursion limit or Python's integer-string limit; that
    is bad input, not a crash.
    """
    try:
        yield
    except (ParameterError, ExpressionError, PathError):
        raise
    except (RecursionError, ValueError, OverflowError, MemoryError) as error:
        message = " ".join(str(error).split())[:200] or type(error).__name__
        raise ParameterError(f"{what}: the law is too complex to derive or compile "
                             f"({message})") from None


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


STEERING_TIME = 0.02
"""Time constant [s] with which the steering rate may approach phi_max."""


def limit_steering(phi: float, omega: float, phi_max: float) -> tuple[float, bool]:
    """Bound the steering rate so that ``|phi|`` stays below ``phi_max``.

    The car model (3.1) is singular at ``phi = +-pi/2``. Near the limit the
    rate towards it is cut to ``(phi_max - |phi|) / STEERING_TIME``, so the
    steering angle approaches ``phi_max`` at most exponentially and never
    crosses it; away from the limit nothing changes.

    Returns
    -------
    omega : float
        The limited rate.
    active : bool
        Whether the limit changed the rate.
    """
    upper = (phi_max - phi) / STEERING_TIME
    lower = (-phi_max - phi) / STEERING_TIME
    limited = min(max(omega, lower), upper)
    return limited, limited != omega


@dataclass(frozen=True)
class LawParameter:
    """A parameter of a control law as the FMU exposes it."""

    name: str
    type: ParameterType
    default: Any
    description: str


@dataclass(frozen=True)
class LawOutput:
    """An output of a control law: a command or a diagnostic."""

    name: str
    description: str


@dataclass(frozen=True)
class Evaluation:
    """Result of one evaluation of a law.

    Attributes
    ----------
    values : tuple of float
        One value per declared output, all finite.
    warning : str or None
        A condition worth a log line (near a singularity, a limit active),
        reported once per episode by the law itself.
    hold : tuple of float
        Rates of the law's internal states, held over the next step (see
        :meth:`ControlLaw.advance`); empty for static laws.
    """

    values: tuple[float, ...]
    warning: str | None = None
    hold: tuple[float, ...] = ()


class ControlLaw:
    """Base class of the control laws: parameter handling and checks.

    Subclasses set the class attributes and implement :meth:`evaluate`.
    """

    model_name: ClassVar[str]
    description: ClassVar[str]
    inputs: ClassVar[tuple[str, ...]]
    input_descriptions: ClassVar[tuple[str, ...]]
    outputs: ClassVar[tuple[LawOutput, ...]]
    parameters: ClassVar[tuple[LawParameter, ...]]

    def __init__(self, params: Mapping[str, Any]) -> None:
        known = {p.name: p for p in self.parameters}
        unknown = sorted(set(params) - set(known))
        if unknown:
            raise ParameterError(f"{self.model_name}: unknown parameter '{unknown[0]}'")
        self.params = {name: params.get(name, p.default) for name, p in known.items()}
        for p in self.parameters:
            value = self.params[p.name]
            if p.type == "Real" and not math.isfinite(float(value)):
                raise ParameterError(f"{self.model_name}: parameter {p.name} = {value} is not finite")
        self.setup_messages: list[tuple[bool, str]] = []
        """What set-up found, for the log: ``(is_warning, text)``."""

    @classmethod
    def defaults(cls) -> dict[str, Any]:
        """Return the default parameter values."""
        return {p.name: p.default for p in cls.parameters}

    @property
    def state_names(self) -> tuple[str, ...]:
        """Names of the law's internal states (none for static laws)."""
        return ()

    def initial_state(self) -> list[float]:
        """Return the internal states at the start time."""
        return []

    def advance(self, z: Sequence[float], hold: Sequence[float], h: float) -> list[float]:
        """Integrate the internal states over ``h`` with ``hold`` held."""
        return list(z)

    def evaluate(self, t: float, y: Sequence[float], z: Sequence[float] = ()) -> Evaluation:
        """Return the outputs for time ``t``, plant outputs ``y``, states ``z``."""
        raise NotImplementedError
