"""The interface every control law offers to its FMU adapter.

A law declares the plant outputs it reads, the outputs it writes and its
parameters (name, type, default, description). It is built once from the
parameter values at the end of FMU initialization (symbolic setup happens
then) and afterwards only evaluated.
"""
from __future__ import annotations

import math
import string
from contextlib import contextmanager
from dataclasses import dataclass
from functools import cached_property
from typing import Any, Callable, ClassVar, Iterator, Literal, Mapping, Sequence

import sympy

from .compiled import lambdify_math
from .errors import ExpressionError, ParameterError, PathError, one_line

__all__ = ["Interval", "POSITIVE", "NONNEGATIVE", "LawParameter", "Relation", "LawOutput",
           "Evaluation", "ControlLaw", "symbolic_work"]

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
        message = one_line(str(error))[:200] or type(error).__name__
        raise ParameterError(f"{what}: the law is too complex to derive or compile "
                             f"({message})") from None


@dataclass(frozen=True)
class Interval:
    """An interval a Real parameter must lie in, open unless ``low_closed``.

    Attributes
    ----------
    low, high : float
        The bounds (excluded); ``math.inf`` for none.
    low_closed : bool
        Whether ``low`` itself is allowed (a gain that may be switched off).
    text : str, optional
        How the message writes the interval (``"(0, pi/2)"``); by default
        ``(low, high)``, or "positive" for ``(0, inf)``.
    """

    low: float = -math.inf
    high: float = math.inf
    text: str | None = None
    low_closed: bool = False

    def problem(self, value: float) -> str | None:
        """Return what is wrong with ``value`` (``"must be positive, got 0"``), or None."""
        if self.low < value < self.high or (self.low_closed and value == self.low):
            return None
        if self.text is None and self.low == 0.0 and self.high == math.inf:
            return f"must be {'>= 0' if self.low_closed else 'positive'}, got {value:g}"
        text = self.text or f"{'[' if self.low_closed else '('}{self.low:g}, {self.high:g})"
        return f"must lie in {text}, got {value:g}"


POSITIVE = Interval(0.0, math.inf)
"""The interval of a positive parameter (a limit, a length)."""

NONNEGATIVE = Interval(0.0, math.inf, low_closed=True)
"""The interval of a parameter that may be 0 (a gain that may be switched off)."""


@dataclass(frozen=True)
class LawParameter:
    """A parameter of a control law as the FMU exposes it.

    Attributes
    ----------
    name, type, default, description
        As in the model description (the description carries the unit).
    bounds : Interval, optional
        Where a Real value must lie; checked when the law is built.
    nonzero : str, optional
        If given, the value must not be 0; the text says why (for the message).
    choices : tuple of int, optional
        The values an Integer parameter may take (a direction: 1 or -1).
    """

    name: str
    type: ParameterType
    default: Any
    description: str
    bounds: Interval | None = None
    nonzero: str | None = None
    choices: tuple[int, ...] | None = None

    def problem(self, value: Any) -> str | None:
        """Return what is wrong with ``value`` for this parameter, or None."""
        if self.type == "Integer" and self.choices is not None:
            if isinstance(value, bool) or value not in self.choices:
                return f"must be {' or '.join(str(c) for c in self.choices)}, got {value!r}"
            return None
        if self.type != "Real":
            return None
        number = float(value)
        if not math.isfinite(number):
            return f"= {value} is not finite"
        if self.nonzero is not None and number == 0.0:
            return f"must be nonzero ({self.nonzero})"
        if self.bounds is not None:
            return self.bounds.problem(number)
        return None


@dataclass(frozen=True)
class Relation:
    """A condition among a law's Real parameters that no single declaration can say.

    It is SymPy, so that the Python law evaluates it and the native export
    prints it as C (``fmus/native/export.py``): the same operations, the
    same verdict, the same message.

    Attributes
    ----------
    holds : sympy.Boolean
        The condition, in symbols named as the parameters (``M <= omega_max``).
    message : str
        What is wrong when it fails, after the law's name. ``{name}`` shows
        the value of a parameter or of a term, formatted as ``%g``.
    terms : tuple of (str, sympy.Expr)
        Named expressions the message shows (a ratio the condition bounds).
    """

    holds: Any
    message: str
    terms: tuple[tuple[str, Any], ...] = ()

    @cached_property
    def fields(self) -> tuple[str, ...]:
        """The names the message shows, in order."""
        return tuple(name for _, name, _, _ in string.Formatter().parse(self.message)
                     if name is not None)

    @cached_property
    def symbolic(self) -> tuple[tuple[sympy.Symbol, ...], tuple[Any, ...]]:
        """``(args, exprs)``: the parameters it reads (by name), then the condition and the fields."""
        terms = dict(self.terms)
        shown = [terms.get(name, sympy.Symbol(name)) for name in self.fields]
        exprs = (self.holds, *shown)
        used = set().union(*(sympy.sympify(e).free_symbols for e in exprs))
        return tuple(sorted(used, key=str)), exprs

    @cached_property
    def _compiled(self) -> Callable[..., list[Any]]:
        args, exprs = self.symbolic
        return lambdify_math(args, list(exprs), cse=False)

    def problem(self, values: Mapping[str, Any]) -> str | None:
        """Return the message for the parameter ``values`` if the condition fails, or None."""
        args, _ = self.symbolic
        holds, *shown = self._compiled(*(float(values[str(a)]) for a in args))
        if holds:
            return None
        return self.message.format(**{name: format(value, "g")
                                      for name, value in zip(self.fields, shown)})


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
    Every parameter is checked against its declaration (finite, bounds,
    nonzero, choices), then the :attr:`relations` among them, when the law
    is built; a law checks only what neither can say.
    """

    model_name: ClassVar[str]
    description: ClassVar[str]
    inputs: ClassVar[tuple[str, ...]]
    input_descriptions: ClassVar[tuple[str, ...]]
    outputs: ClassVar[tuple[LawOutput, ...]]
    parameters: ClassVar[tuple[LawParameter, ...]]
    relations: ClassVar[tuple[Relation, ...]] = ()
    """Conditions among the Real parameters, checked after the declarations."""

    def __init_subclass__(cls, **kwargs: Any) -> None:
        # A law for a plant reads the plant's states unless it says otherwise.
        super().__init_subclass__(**kwargs)
        plant = cls.__dict__.get("plant")
        if plant is not None and "inputs" not in cls.__dict__:
            cls.inputs = plant.states
            cls.input_descriptions = plant.state_descriptions
        real = {p.name for p in getattr(cls, "parameters", ()) if p.type == "Real"}
        for relation in cls.__dict__.get("relations", ()):
            unknown = sorted(str(a) for a in relation.symbolic[0] if str(a) not in real)
            if unknown:
                raise TypeError(f"{cls.__name__}: a relation reads {', '.join(unknown)}, "
                                "which is not a Real parameter")

    def __init__(self, params: Mapping[str, Any]) -> None:
        known = {p.name: p for p in self.parameters}
        unknown = sorted(set(params) - set(known))
        if unknown:
            raise ParameterError(f"{self.model_name}: unknown parameter '{unknown[0]}'")
        self.params = {name: params.get(name, p.default) for name, p in known.items()}
        for p in self.parameters:
            problem = p.problem(self.params[p.name])
            if problem is not None:
                # "parameter k1 = nan is not finite", "omega_max must be positive, got 0"
                subject = f"parameter {p.name} " if problem.startswith("=") else f"{p.name} "
                raise ParameterError(f"{self.model_name}: {subject}{problem}")
        for relation in self.relations:
            problem = relation.problem(self.params)
            if problem is not None:
                raise ParameterError(f"{self.model_name}: {problem}")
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

    def evaluate(self, t: float, y: Sequence[float], z: Sequence[float] = (), *,
                 step: float | None = None, previous: Sequence[float] = ()) -> Evaluation:
        """Return the outputs for time ``t``, plant outputs ``y``, states ``z``.

        ``step`` is the communication step the outputs will be held over
        (None: unknown, at initialization), ``previous`` the outputs of the
        last communication point (what the plant holds until ``t`` under a
        master with one step of delay). A law that does not look ahead
        ignores both (see :data:`controllers.path_law.HOLDS`).
        """
        raise NotImplementedError
