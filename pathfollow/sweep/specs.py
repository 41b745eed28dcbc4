"""What a sweep varies: ``--vary NAME=SPEC``, and the runs it makes.

``NAME`` is ``component.variable`` as ``--set`` takes it, or
``master.step_size`` (the communication step). ``SPEC`` is one of:

``a,b,c``
    A list of values, in this order (numbers, or text for a String, Boolean
    or Enumeration parameter: ``sign,tanh``). Values may not contain commas.
``lin:START:STOP:NUM``
    ``NUM`` evenly spaced numbers from ``START`` to ``STOP``, both included
    (:func:`numpy.linspace`); ``NUM = 1`` is ``START`` alone.
``log:START:STOP:NUM``
    ``NUM`` numbers evenly spaced in logarithm from ``START`` to ``STOP``,
    both included and of one sign (:func:`numpy.geomspace`):
    ``log:0.01:1:3`` is 0.01, 0.1, 1.
``uniform:LOW:HIGH``, ``loguniform:LOW:HIGH``
    A continuous range, for sampling only (``--samples``): uniform in the
    value, or in its logarithm (``LOW`` and ``HIGH`` positive).

Numbers are written in ASCII digits (``1``, ``-0.5``, ``2e-3``), as
``--set`` takes them. Without ``--samples`` a sweep runs the full grid,
the cartesian product of every dimension's values (the first ``--vary``
varies slowest). With ``--samples N`` it draws ``N`` points: ``lhs``
(default) a Latin hypercube (:class:`scipy.stats.qmc.LatinHypercube`),
``random`` independent uniform draws, both from ``--seed`` (default 0), so
the same command draws the same points. A point ``u`` in ``[0, 1)`` of one
dimension is its value ``LOW + u (HIGH - LOW)`` (``loguniform``: in
``log``), and for a list or a ``lin``/``log`` range its ``floor(u K)``-th
of ``K`` values.

Everything wrong is a :class:`SpecError` (bad input), with the offending
argument first in its one-line message.
"""
from __future__ import annotations

import itertools
import math
import re
from dataclasses import dataclass
from typing import Any, Literal, Sequence

import numpy as np

__all__ = ["SpecError", "Dimension", "Plan", "parse_vary", "parse_spec", "grid_plan",
           "sample_plan", "make_plan", "format_value", "MASTER", "MASTER_VARIABLES",
           "MAX_RUNS", "MAX_SEED", "SAMPLINGS"]

MASTER = "master"
"""The pseudo-component of the run's own settings."""
MASTER_VARIABLES = ("step_size",)
"""What ``master.NAME`` may vary."""
MAX_RUNS = 1_000_000
"""Most runs one sweep may have (each is a full co-simulation)."""
SAMPLINGS = ("lhs", "random")
MAX_SEED = 2**63 - 1
"""Largest ``--seed``: the table stores it in a 64-bit integer column."""

Kind = Literal["list", "lin", "log", "uniform", "loguniform"]
_NUMBER = re.compile(r"[+-]?([0-9]+(\.[0-9]*)?|\.[0-9]+)([eE][+-]?[0-9]+)?", re.ASCII)
_INTEGER = re.compile(r"[+-]?[0-9]+", re.ASCII)


class SpecError(ValueError):
    """A ``--vary``, ``--samples`` or ``--seed`` that cannot be used (exit status 2)."""


@dataclass(frozen=True)
class Dimension:
    """One varied name and its values.

    Attributes
    ----------
    name : str
        ``component.variable``.
    spec : str
        The SPEC as given.
    kind : {"list", "lin", "log", "uniform", "loguniform"}
    values : tuple
        The values of a list or ``lin``/``log`` range, in order (floats when
        every item is a number, else the texts); empty for a continuous range.
    low, high : float or None
        Bounds of a continuous range.
    """

    name: str
    spec: str
    kind: Kind
    values: tuple[Any, ...] = ()
    low: float | None = None
    high: float | None = None

    @property
    def component(self) -> str:
        return self.name.partition(".")[0]

    @property
    def variable(self) -> str:
        return self.name.partition(".")[2]

    @property
    def continuous(self) -> bool:
        """A range to sample from (``uniform``, ``loguniform``), not a list of values."""
        return self.kind in ("uniform", "loguniform")

    @property
    def numeric(self) -> bool:
        """Whether the values are numbers (a table column of floats)."""
        return self.continuous or all(isinstance(v, float) for v in self.values)

    @property
    def bounds(self) -> tuple[float, float]:
        """``(low, high)`` of a continuous range.

        Raises
        ------
        ValueError
            For a dimension without both bounds (a list or ``lin``/``log`` range).
        """
        if self.low is None or self.high is None:
            raise ValueError(f"{self.name}: a {self.kind} range has no low and high bounds")
        return self.low, self.high

    def at(self, u: float) -> Any:
        """The value at ``u`` in ``[0, 1)``: the dimension's quantile of a sample point."""
        if self.continuous:
            low, high = self.bounds
            if self.kind == "uniform":
                return float(low + u * (high - low))
            a, b = math.log(low), math.log(high)
            return float(math.exp(a + u * (b - a)))
        k = len(self.values)
        return self.values[min(int(u * k), k - 1)]

    def to_json(self) -> dict[str, str]:
        return {"name": self.name, "spec": self.spec}


@dataclass(frozen=True)
class Plan:
    """The runs of a sweep, in order.

    Attributes
    ----------
    dimensions : tuple of Dimension
    points : tuple of tuple
        One tuple of values (one per dimension) per run; the run index is
        the position.
    samples : int or None
        ``--samples`` (None: the full grid).
    sampling : str or None
        ``lhs`` or ``random`` when sampled.
    seed : int
        The seed of the draw (recorded for a grid too).
    """

    dimensions: tuple[Dimension, ...]
    points: tuple[tuple[Any, ...], ...]
    samples: int | None
    sampling: str | None
    seed: int

    def __len__(self) -> int:
        return len(self.points)

    @property
    def names(self) -> list[str]:
        return [d.name for d in self.dimensions]

    def assignment(self, index: int) -> dict[str, Any]:
        """``name -> value`` of run ``index``."""
        return dict(zip(self.names, self.points[index]))


def _number(text: str, where: str) -> float:
    text = text.strip()
    if not _NUMBER.fullmatch(text):
        raise SpecError(f"{where}: '{text}' is not a number (ASCII digits, e.g. -0.5 or 2e-3)")
    value = float(text)
    if not math.isfinite(value):
        raise SpecError(f"{where}: '{text}' is not a finite number")
    return value


def _count(text: str, where: str) -> int:
    text = text.strip()
    if not _INTEGER.fullmatch(text):
        raise SpecError(f"{where}: the number of values '{text}' is not an integer")
    count = int(text)
    if count < 1:
        raise SpecError(f"{where}: empty range ({count} values)")
    if count > MAX_RUNS:
        raise SpecError(f"{where}: {count} values (at most {MAX_RUNS})")
    return count


def _distinct(values: Sequence[Any], where: str) -> None:
    seen: set[Any] = set()
    for value in values:
        if value in seen:
            raise SpecError(f"{where}: the value {value!r} appears twice")
        seen.add(value)


def parse_spec(name: str, spec: str) -> Dimension:
    """Parse the SPEC of ``--vary NAME=SPEC`` (module docstring).

    Raises
    ------
    SpecError
        For a malformed SPEC, an empty range or list, a repeated value,
        bounds in the wrong order or of the wrong sign.
    """
    where = f"--vary {name}={spec}"
    head, colon, rest = spec.partition(":")
    kind = head.strip().lower() if colon else "list"
    if kind in ("lin", "log"):
        fields = rest.split(":")
        if len(fields) != 3:
            raise SpecError(f"{where}: expected {kind}:START:STOP:NUM")
        start, stop = _number(fields[0], where), _number(fields[1], where)
        count = _count(fields[2], where)
        if count > 1 and start == stop:
            raise SpecError(f"{where}: START equals STOP, so the {count} values are one")
        if kind == "lin":
            grid = np.linspace(start, stop, count)
        else:
            if start == 0.0 or stop == 0.0 or (start < 0.0) != (stop < 0.0):
                raise SpecError(f"{where}: a log range needs START and STOP of one sign, "
                                "neither 0")
            grid = np.geomspace(start, stop, count)
            grid[0], grid[-1] = start, stop  # exactly the bounds given
        floats = tuple(float(v) for v in grid)
        _distinct(floats, where)
        return Dimension(name, spec, kind, floats)
    if kind in ("uniform", "loguniform"):
        fields = rest.split(":")
        if len(fields) != 2:
            raise SpecError(f"{where}: expected {kind}:LOW:HIGH")
        low, high = _number(fields[0], where), _number(fields[1], where)
        if not low < high:
            raise SpecError(f"{where}: empty range (LOW must be below HIGH)")
        if kind == "loguniform" and low <= 0.0:
            raise SpecError(f"{where}: a loguniform range needs LOW > 0")
        return Dimension(name, spec, kind, (), low, high)
    if colon:
        raise SpecError(f"{where}: unknown range '{head}:' (lin:, log:, uniform:, "
                        "loguniform:, or a list a,b,c)")
    items = [item.strip() for item in spec.split(",")]
    if items == [""]:
        raise SpecError(f"{where}: empty list")
    if any(item == "" for item in items):
        raise SpecError(f"{where}: an empty item in the list")
    values: tuple[Any, ...]
    if all(_NUMBER.fullmatch(item) for item in items):
        values = tuple(_number(item, where) for item in items)
    else:
        values = tuple(items)
    _distinct(values, where)
    return Dimension(name, spec, "list", values)


def parse_vary(items: Sequence[str]) -> tuple[Dimension, ...]:
    """Parse every ``--vary NAME=SPEC``.

    Raises
    ------
    SpecError
        For no item, a NAME that is not ``component.variable`` (or
        ``master.step_size``), a NAME given twice, or a bad SPEC.
    """
    if not items:
        raise SpecError("--vary: give at least one NAME=SPEC")
    dimensions: list[Dimension] = []
    for item in items:
        name, sep, spec = item.partition("=")
        name = name.strip()
        component, dot, variable = name.partition(".")
        if not sep or not dot or not component or not variable or not spec.strip():
            raise SpecError(f"--vary {item!r}: expected COMPONENT.VARIABLE=SPEC")
        if component == MASTER and variable not in MASTER_VARIABLES:
            raise SpecError(f"--vary {item!r}: the master varies only "
                            f"{', '.join(f'{MASTER}.{v}' for v in MASTER_VARIABLES)}")
        if any(d.name == name for d in dimensions):
            raise SpecError(f"--vary {name}: given twice")
        dimensions.append(parse_spec(name, spec.strip()))
    return tuple(dimensions)


def _check_count(count: int) -> None:
    if count > MAX_RUNS:
        raise SpecError(f"the sweep has {count} runs (at most {MAX_RUNS}); use --samples")


def _check_seed(seed: Any) -> None:
    # Refused before any run: a seed the table's int64 column cannot hold would fail
    # only once every run is done, and again on every resume.
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
        raise SpecError(f"--seed {seed}: expected an integer from 0 to {MAX_SEED} (2**63 - 1)")


def grid_plan(dimensions: Sequence[Dimension], seed: int = 0) -> Plan:
    """Every combination of the dimensions' values (first dimension slowest).

    Raises
    ------
    SpecError
        For a continuous range (it has no grid) or more than :data:`MAX_RUNS` runs.
    """
    for d in dimensions:
        if d.continuous:
            raise SpecError(f"--vary {d.name}={d.spec}: a {d.kind} range is sampled, not a "
                            "grid: give --samples N (or a lin:/log: range)")
    _check_count(math.prod(len(d.values) for d in dimensions))
    points = tuple(itertools.product(*(d.values for d in dimensions)))
    return Plan(tuple(dimensions), points, None, None, int(seed))


def sample_plan(dimensions: Sequence[Dimension], samples: int, sampling: str = "lhs",
                seed: int = 0) -> Plan:
    """``samples`` points drawn from the dimensions (Latin hypercube or random).

    Raises
    ------
    SpecError
        For fewer than one sample, an unknown sampling, a seed outside
        ``[0, MAX_SEED]``.
    """
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise SpecError(f"--samples {samples}: needs at least 1 sample")
    _check_count(samples)
    if sampling not in SAMPLINGS:
        raise SpecError(f"--sampling {sampling}: expected one of {', '.join(SAMPLINGS)}")
    _check_seed(seed)
    rng = np.random.default_rng(seed)
    if sampling == "lhs":
        from scipy.stats import qmc
        unit = qmc.LatinHypercube(d=len(dimensions), rng=rng).random(samples)
    else:
        unit = rng.random((samples, len(dimensions)))
    points = tuple(tuple(d.at(float(u)) for d, u in zip(dimensions, row)) for row in unit)
    return Plan(tuple(dimensions), points, samples, sampling, seed)


def make_plan(dimensions: Sequence[Dimension], samples: int | None = None,
              sampling: str = "lhs", seed: int = 0) -> Plan:
    """:func:`grid_plan` without ``samples``, else :func:`sample_plan`."""
    if samples is None:
        _check_seed(seed)  # recorded with every row of a grid too
        return grid_plan(dimensions, seed)
    return sample_plan(dimensions, samples, sampling, seed)


def format_value(value: Any, type_name: str) -> str:
    """The ``--set`` text of a value for a variable of FMI type ``type_name``.

    Floats as Python's shortest round-trip ``repr``; an integral float of an
    Integer or Enumeration variable as an integer (``lin:1:4:4`` on a piece
    count); text as is.

    Raises
    ------
    SpecError
        For a non-integral number of an Integer variable.
    """
    if isinstance(value, float):
        if type_name in ("Integer", "Enumeration"):
            if not value.is_integer():
                raise SpecError(f"{value!r} is not an integer")
            return str(int(value))
        return repr(value)
    return str(value)
