"""Paths from data: a planner's waypoints as a smooth curve sigma(l).

The transverse laws need the path's derivatives up to their relative
degree (the trailer's approximate laws take sigma^(5)), and path invariance
needs them continuous along the path, or the command jumps at every knot.
So the points are interpolated by a B-spline of degree :data:`DEGREE`
(seven: derivatives up to the sixth are continuous through the knots),
parameterized by chord length (``l`` is the distance along the polygon of
the points, close to arc length, so that unevenly spaced points give an
even curve and speeds in ``l`` are speeds in metres), periodic when the
path is closed. With ``path_smoothing = delta > 0`` the curve is a
smoothing spline (``scipy.interpolate.make_splprep``) whose largest distance
from the points is at most ``delta``.

The spline enters the symbolic machinery as two opaque functions of ``l``
(:func:`curve`): SymPy differentiates them into the next derivative's
function, :func:`sympy.lambdify` calls their numeric evaluation
(:meth:`Spline.value`), and the native export prints them as calls of its
own evaluation over the same tables (``spline_value`` of
``fmus/native/runtime/spline.c``, the C twin of :meth:`Spline.value`). Both
evaluate the same piecewise polynomial in the same order of operations:
Taylor coefficients per piece, found by bisection, Horner's rule, a closed
path's parameter wrapped by the remainder of the period.

C twins
-------
The native FMUs run the same in C, compared function by function by
``tests/integration/test_native_twins.py`` (and
``tests/integration/test_native_waypoints.py`` bit for bit):

* ``Spline.value``: fmus/native/runtime/spline.c ``spline_value``
"""
from __future__ import annotations

import bisect
import hashlib
import math
import re
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
import sympy

from .errors import PathError

__all__ = ["DEGREE", "MIN_POINTS", "MAX_POINTS", "Spline", "parse_points", "format_points",
           "parse_points_csv", "fit_spline", "curve", "spline_of"]

DEGREE = 7
"""Degree of the spline: every derivative a law takes (up to the fifth) is continuous."""
MIN_POINTS = DEGREE + 1
"""Fewest points the interpolating spline of :data:`DEGREE` is defined by."""
MAX_POINTS = 200_000
"""Most points of a path (the tables of a native FMU grow with them)."""
_SMOOTHING_ROUNDS = 40  # halvings of make_splprep's s before the bound is met or given up


@dataclass(slots=True)
class _LastPiece:
    """The piece :meth:`Spline.piece` found last, and for which ``l``."""

    l: float = math.nan
    index: int = 0
    offset: float = 0.0


@dataclass(frozen=True, eq=False)
class Spline:
    """A planar piecewise polynomial curve on ``[0, length]``.

    Attributes
    ----------
    breaks : tuple of float
        ``m + 1`` increasing break points of the ``m`` pieces, from 0.
    coefficients : tuple of two tuples of tuples
        ``coefficients[axis][i][j]``: the coefficient of ``(l - breaks[i])**j``
        of coordinate ``axis`` (0: x, 1: y) on piece ``i``.
    degree : int
    closed : bool
        Periodic with period ``breaks[-1]``.
    digest : str
        A hash of all of the above: the name of its functions.
    nodes : tuple of float
        The parameter of each point it was fitted to (its chord length).
    deviation : float
        Largest distance of the curve from the points it was fitted to.
    """

    breaks: tuple[float, ...]
    coefficients: tuple[tuple[tuple[float, ...], ...], tuple[tuple[float, ...], ...]]
    degree: int
    closed: bool
    digest: str
    nodes: tuple[float, ...] = ()
    deviation: float = 0.0
    _last: _LastPiece = field(init=False, repr=False)
    _factors: tuple[tuple[float, ...], ...] = field(init=False, repr=False)

    def nearest_point(self, l: float) -> int:
        """The 1-based number of the fitted point whose parameter is nearest ``l``."""
        nodes = np.asarray(self.nodes[:-1] if self.closed else self.nodes)
        if self.closed:
            gap = np.abs((nodes - l + 0.5 * self.length) % self.length - 0.5 * self.length)
        else:
            gap = np.abs(nodes - l)
        return int(np.argmin(gap)) + 1

    @property
    def length(self) -> float:
        """End of the parameter interval (its start is 0)."""
        return self.breaks[-1]

    @property
    def pieces(self) -> int:
        return len(self.breaks) - 1

    def __post_init__(self) -> None:
        # The last piece found: a jet asks for every derivative at one l in turn.
        object.__setattr__(self, "_last", _LastPiece())
        # Per order d, the factors j! / (j - d)! of the coefficients it uses, highest first.
        object.__setattr__(self, "_factors", tuple(
            tuple(_FACTORS[self.degree][d][j] for j in range(self.degree, d - 1, -1))
            for d in range(self.degree + 1)))

    @property
    def factors(self) -> tuple[tuple[float, ...], ...]:
        """``factors[order][j] = j! / (j - order)!``: what :meth:`value` multiplies ``a[j]`` by."""
        return _FACTORS[self.degree]

    def piece(self, l: float) -> tuple[int, float]:
        """The piece that holds ``l`` (the first or last beyond the ends) and ``l - break``."""
        last = self._last
        # Not for l = 0: -0.0 == 0.0, but an open curve's offset keeps the sign (what the C
        # twin, which keeps no cache, computes).
        if l == last.l and l != 0.0:
            return last.index, last.offset
        at = l % self.breaks[-1] if self.closed else l
        i = bisect.bisect_right(self.breaks, at, 0, len(self.breaks) - 1) - 1
        if i < 0:
            i = 0
        dl = at - self.breaks[i]
        last.l, last.index, last.offset = l, i, dl
        return i, dl

    def value(self, axis: int, order: int, l: float) -> float:
        """The ``order``-th derivative of coordinate ``axis`` at ``l`` (a float).

        An open curve continues beyond its ends as its end pieces do.
        Horner's rule from the highest power, each coefficient times its
        factor ``j! / (j - order)!`` as it is added.
        """
        k = self.degree
        if order > k:
            return 0.0
        i, dl = self.piece(l)
        a = self.coefficients[axis][i]
        factors = self._factors[order]  # the C twin: spline_value, fmus/native/runtime/spline.c
        acc = a[k] * factors[0]
        j = k
        for factor in factors[1:]:
            j -= 1
            acc = acc * dl + a[j] * factor
        return acc

    def values(self, axis: int, order: int, ls: np.ndarray) -> np.ndarray:
        """:meth:`value` at many parameters (the same operations, elementwise)."""
        ls = np.asarray(ls, dtype=float)
        k = self.degree
        if order > k:
            return np.zeros(ls.shape)
        if self.closed:
            ls = np.mod(ls, self.breaks[-1])
        breaks = np.asarray(self.breaks)
        i = np.clip(np.searchsorted(breaks, ls, side="right") - 1, 0, self.pieces - 1)
        dl = ls - breaks[i]
        a = self._table(axis)[i]
        factors = _FACTORS[k][order]
        acc = a[..., k] * factors[k]
        for j in range(k - 1, order - 1, -1):
            acc = acc * dl + a[..., j] * factors[j]
        return acc

    def _table(self, axis: int) -> np.ndarray:
        tables = self.__dict__.get("_tables")
        if tables is None:
            tables = (np.asarray(self.coefficients[0]), np.asarray(self.coefficients[1]))
            object.__setattr__(self, "_tables", tables)
        return tables[axis]

    def points_at_breaks(self) -> np.ndarray:
        """The curve at every break point, shape (m + 1, 2)."""
        ls = np.asarray(self.breaks)
        return np.stack([self.values(0, 0, ls), self.values(1, 0, ls)], axis=1)


def _factor_table(k: int) -> tuple[tuple[float, ...], ...]:
    """``table[d][j] = j! / (j - d)!`` (0 for ``j < d``): the d-th derivative of ``l**j``."""
    return tuple(tuple(float(math.perm(j, d)) if j >= d else 0.0 for j in range(k + 1))
                 for d in range(k + 1))


_FACTORS = {DEGREE: _factor_table(DEGREE)}


# ------------------------------------------------------------------ the points

_SEPARATOR = re.compile(r"[;\n]")


def parse_points(text: str, what: str = "path_points") -> np.ndarray:
    """The points of ``"x1 y1; x2 y2; ..."`` (``;`` or new lines between points).

    Raises
    ------
    PathError
        Naming the point (1-based) that is not two finite numbers.
    """
    points = []
    for index, item in enumerate(_SEPARATOR.split(text.strip()), 1):
        fields = item.replace(",", " ").split()
        if not fields and not item.strip():
            raise PathError(f"{what}: point {index} is empty")
        points.append(_point(fields, f"{what}: point {index}"))
        if len(points) > MAX_POINTS:
            raise PathError(f"{what}: more than {MAX_POINTS} points")
    return np.array(points, dtype=float).reshape(-1, 2)


def parse_points_csv(text: str, name: str) -> np.ndarray:
    """The points of a CSV file's text: a header ``x,y`` or none, ``#`` comments.

    Parameters
    ----------
    text : str
        The file's contents.
    name : str
        The file's name, for messages.

    Raises
    ------
    PathError
        Naming the file and line of a row that is not two finite numbers.
    """
    points = []
    header_seen = False
    for number, line in enumerate(text.splitlines(), 1):
        content = line.split("#", 1)[0].strip()
        if not content:
            continue
        fields = [f.strip() for f in content.split(",")] if "," in content else content.split()
        if not points and not header_seen and [f.lower() for f in fields] == ["x", "y"]:
            header_seen = True
            continue
        points.append(_point(fields, f"{name}:{number}"))
        if len(points) > MAX_POINTS:
            raise PathError(f"{name}:{number}: more than {MAX_POINTS} points")
    if not points:
        raise PathError(f"{name}: no points (a header x,y and one x,y pair per line)")
    return np.array(points, dtype=float)


def _point(fields: Sequence[str], where: str) -> tuple[float, float]:
    if len(fields) != 2:
        raise PathError(f"{where}: {len(fields)} values where a point has 2 (x and y)")
    out = []
    for field in fields:
        try:
            value = float(field)
        except ValueError:
            raise PathError(f"{where}: {field[:40]!r} is not a number") from None
        if not math.isfinite(value):
            raise PathError(f"{where}: {field!r} is not a finite number")
        out.append(value)
    return out[0], out[1]


def format_points(points: np.ndarray) -> str:
    """``"x1 y1; x2 y2; ..."`` with every double written exactly (``repr``)."""
    return "; ".join(f"{float(x)!r} {float(y)!r}" for x, y in np.asarray(points, dtype=float))


# ------------------------------------------------------------------ the fit

def fit_spline(points: np.ndarray, closed: bool, smoothing: float = 0.0,
               what: str = "path_points") -> Spline:
    """The spline of :data:`DEGREE` through (or near) ``points``.

    Parameters
    ----------
    points : numpy.ndarray, shape (n, 2)
    closed : bool
        A periodic curve through the points and back to the first (a last
        point equal to the first is the same point).
    smoothing : float
        0: through every point. Else the largest distance allowed from a
        point [m] (a smoothing spline, :func:`scipy.interpolate.make_splprep`).
    what : str
        The parameter's name, for messages.

    Raises
    ------
    PathError
        Too few points, or two consecutive points equal (naming them).
    """
    from scipy.interpolate import BSpline, PPoly, make_interp_spline, make_splprep

    points = np.asarray(points, dtype=float).reshape(-1, 2)
    if not (math.isfinite(smoothing) and smoothing >= 0.0):
        raise PathError(f"path_smoothing must be a distance >= 0, got {smoothing!r}")
    if closed and len(points) > 1 and np.array_equal(points[0], points[-1]):
        points = points[:-1]
    if len(points) < MIN_POINTS:
        raise PathError(f"{what}: {len(points)} points; the spline of degree {DEGREE} needs at "
                        f"least {MIN_POINTS}")
    loop = np.vstack([points, points[:1]]) if closed else points
    chords = np.hypot(*np.diff(loop, axis=0).T)
    scale = max(1.0, float(np.max(np.abs(points))))
    repeated = np.flatnonzero(chords <= 1e-12 * scale)
    if repeated.size:
        i = int(repeated[0])
        j = (i + 1) % len(points)
        raise PathError(f"{what}: points {i + 1} and {j + 1} are the same point "
                        f"({points[i][0]:g}, {points[i][1]:g}); remove one")
    l = np.concatenate(([0.0], np.cumsum(chords)))
    bc = "periodic" if closed else None
    deviation = 0.0
    if smoothing == 0.0:
        spline = make_interp_spline(l, loop, k=DEGREE, bc_type=bc)
    else:
        s = len(loop) * smoothing ** 2
        for _ in range(_SMOOTHING_ROUNDS):
            spline, _u = make_splprep(
                loop.T, u=l, k=DEGREE, bc_type=bc,
                s=s)  # pyright: ignore[reportArgumentType]  # scipy: s=0 unannotated; a float
            spline = BSpline(spline.t, np.asarray(spline.c).reshape(len(spline.t) - DEGREE - 1,
                                                                     2), DEGREE)
            deviation = float(np.max(np.hypot(*(spline(l) - loop).T)))
            if deviation <= smoothing:
                break
            s /= 4.0
        else:
            spline = make_interp_spline(l, loop, k=DEGREE, bc_type=bc)
            deviation = 0.0
    t, c, k = spline.t, np.asarray(spline.c), spline.k
    lo, hi = t[k], t[len(t) - k - 1]
    tables = []
    for axis in range(2):
        pp = PPoly.from_spline(BSpline(t, c[:, axis], k))
        keep = [i for i in range(len(pp.x) - 1)
                if pp.x[i + 1] > pp.x[i] and pp.x[i] >= lo and pp.x[i + 1] <= hi]
        tables.append((pp.x[keep + [keep[-1] + 1]], pp.c[::-1, keep].T))  # ascending powers
    breaks = np.asarray(tables[0][0], dtype=float) - lo
    x_table, y_table = (tuple(tuple(float(v) for v in row) for row in table[1])
                        for table in tables)
    digest = hashlib.sha256(np.ascontiguousarray(breaks).tobytes()
                            + np.ascontiguousarray(tables[0][1]).tobytes()
                            + np.ascontiguousarray(tables[1][1]).tobytes()
                            + bytes([int(closed), DEGREE])).hexdigest()[:12]
    return Spline(tuple(float(b) for b in breaks), (x_table, y_table), DEGREE, bool(closed),
                  digest, tuple(float(v) for v in l), deviation)


# ------------------------------------------------------------------ as SymPy functions

_FUNCTIONS: dict[tuple[str, int, int], type] = {}
_SPLINES: dict[str, Spline] = {}


def curve(spline: Spline, l: sympy.Symbol) -> tuple[sympy.Expr, sympy.Expr]:
    """``(x(l), y(l))``: the spline's coordinates as opaque SymPy functions of ``l``."""
    _SPLINES[spline.digest] = spline
    return _function(spline, 0, 0)(l), _function(spline, 1, 0)(l)


def spline_of(function: Any) -> tuple[Spline, int, int] | None:
    """``(spline, axis, order)`` of a function of :func:`curve`, else None."""
    key = getattr(function, "spline_key", None)
    if key is None:
        return None
    return _SPLINES[key[0]], key[1], key[2]


def _function(spline: Spline, axis: int, order: int) -> type:
    key = (spline.digest, axis, order)
    found = _FUNCTIONS.get(key)
    if found is not None:
        return found

    def evaluate(l: Any) -> Any:  # math module: a float; numpy module: an array
        if isinstance(l, np.ndarray):
            return spline.values(axis, order, l)
        return spline.value(axis, order, l)

    def fdiff(self: sympy.Function, argindex: int = 1) -> sympy.Expr:
        if order >= spline.degree:
            return sympy.S.Zero
        return _function(spline, axis, order + 1)(self.args[0])

    def _eval_evalf(self: sympy.Function, prec: int) -> sympy.Expr | None:
        argument = self.args[0]
        if isinstance(argument, sympy.Expr) and argument.is_number:
            return sympy.Float(spline.value(axis, order, float(argument)), prec)
        return None

    name = f"waypoints_{spline.digest}_{'xy'[axis]}_d{order}"
    function = type(name, (sympy.Function,), {
        "nargs": 1, "is_real": True, "_imp_": staticmethod(evaluate), "fdiff": fdiff,
        "_eval_evalf": _eval_evalf, "spline_key": key, "__module__": __name__,
    })
    _FUNCTIONS[key] = function
    return function
