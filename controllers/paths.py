"""Geometry of user-defined planar paths.

A path is a regular parameterised curve sigma(l) = (sigma1(l), sigma2(l))
on [l0, l1], optionally closed (periodic with period l1 - l0) and
optionally described implicitly as the zero set of s(x, y). This module
parses the expressions (see :mod:`controllers.expressions`), derives
sigma', sigma'', sigma''' and the gradient / Hessian of s symbolically
once, compiles them to fast scalar functions, and provides the
closest-point projection (thesis eqs. 3.7, 3.19) and the arc length
(eq. 3.20) needed at every control step.

All state lives on the :class:`Path` instance; there are no module
caches, so several FMU instances can share one interpreter.

References
----------
.. [1] The thesis: eq. (3.7) projection
   operator, eq. (3.19) projection for non unit-speed curves, eq. (3.20)
   arc length eta1 = g(lambda*), Example 3.4.1 (quartic with implicit
   form).

C twins
-------
The native FMUs run the same in C, compared function by function by
``tests/integration/test_native_twins.py`` (the global search's minimization
where phi keeps its sign in a cell is a golden section in C, SciPy's bounded
Brent here; the arc length beyond an open path's ends adaptive Gauss-Legendre
in C, SciPy's quad here):

* ``Path.project``: fmus/native/runtime/path.c ``path_project``
* ``Path._newton``: fmus/native/runtime/path.c ``path_newton``
* ``Path._end_point``: fmus/native/runtime/path.c ``path_end_point``
* ``Path._global``: fmus/native/runtime/path.c ``path_global``
* ``Path._refine``: fmus/native/runtime/path.c ``path_refine``
* ``Path._polish``: fmus/native/runtime/path.c ``path_minimize``
* ``_bracketed_newton``: fmus/native/runtime/path.c ``path_bracketed``
* ``Path._phi``: fmus/native/runtime/path.c ``path_phi``
* ``Path._result``: fmus/native/runtime/path.c ``path_result``
* ``Path._dist2``: fmus/native/runtime/path.c ``path_dist2``
* ``Path.arc_length``: fmus/native/runtime/path.c ``path_arc_length``
* ``Path._table_integral``: fmus/native/runtime/path.c ``path_table_integral``
* ``Path._gl8``: fmus/native/runtime/path.c ``path_gl8``
* ``Path._quad``: fmus/native/runtime/path.c ``path_quad``
* ``Path._checked_speed``: fmus/native/runtime/path.c ``path_checked_speed``
* ``Path.tube_margin``: fmus/native/runtime/path.c ``path_tube_margin``
* ``Path._eval``: fmus/native/runtime/path.c ``path_eval``
* ``Path._wrap``: fmus/native/runtime/path.c ``path_wrap``
* ``Path.curve_jet``: fmus/native/runtime/geometric.c ``geo_jet``
* ``Path.arc_speed``: fmus/native/runtime/geometric.c ``geo_arc_speed``
"""

from __future__ import annotations

import bisect
import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy

from .compiled import lambdify_math
from .errors import PathError, error_text
from .expressions import DerivativeBudget, differentiate, parse_expression
from .waypoints import Spline, fit_spline, parse_points
from .waypoints import curve as waypoint_curve

__all__ = ["PathSpec", "Projection", "PathTables", "Path", "MAX_PARAMETER"]

# Sample grid: enough cells to resolve the curve for the global search,
# the regularity check and the arc-length table.
_CELLS_PER_UNIT = 64
_MIN_CELLS = 256
_MAX_CELLS = 16384
_CLOSE_TOL = 1e-6  # closure of closed curves (relative to max(1, size))
_GRADIENT_TOL = 1e-6  # smallest |grad s| on the curve relative to its largest
_IMPLICIT_TOL = 1e-6  # |s(sigma(l))| relative to the scale of s
_REGULAR_TOL = 1e-9  # smallest |sigma'| relative to |sigma'| two cells away
_NEWTON_ITERS = 12
_NEWTON_STEP_TOL = 1e-8  # warm-started Newton converged: a step below this part of a cell
_L_ROUNDING = 4e-16  # ... or below ~2 ulps of l: no further step moves it
_BRACKET_ITERS = 200  # iteration limit of the safeguarded Newton in a sign-changing bracket
_REFINE_TOL = 1e-14  # the closest point's l in a cell, relative to max(1, |l|)
_POLISH_SLACK = 1e-15  # Newton's polish of Brent's point is kept unless farther by this
_QUAD_EPSABS = 1e-14  # arc length beyond an open path's ends: absolute ...
_QUAD_EPSREL = 1e-13  # ... and relative tolerance of the integral
_GLOBAL_CANDIDATES = 3  # sample minima refined by the global search
_QUAD_ORDER = 8  # Gauss-Legendre points for arc-length queries
_MAX_LEVELS = 30  # refinement levels of the arc-length table (4**-30 of a cell)
_MAX_PIECES = 1 << 17  # size limit of the arc-length table
_EVAL_ERRORS = (ValueError, ZeroDivisionError, OverflowError, TypeError)
MAX_PARAMETER = 1e12
"""Largest |l| of an interval: beyond it doubles resolve the parameter more coarsely than
1e-4, so no projection could place the robot on the path (and the sample grid's span
overflows near 1e308)."""


@dataclass(frozen=True)
class PathSpec:
    """User description of a path (the FMU parameters).

    Attributes
    ----------
    x, y : str
        Expressions of ``l`` for sigma1(l) and sigma2(l).
    implicit : str
        Expression of ``x`` and ``y`` whose zero set is the path;
        ``""`` when not given.
    l0, l1 : float
        Parameter interval [l0, l1].
    closed : bool
        Whether the curve is closed with period ``l1 - l0``.
    points : str
        Waypoints ``"x1 y1; x2 y2; ..."`` instead of expressions: the curve
        is their spline (:mod:`controllers.waypoints`), ``l`` its chord
        length from the first point, and ``x``, ``y``, ``implicit``, ``l0``
        and ``l1`` are not used (the expressions must be empty).
    smoothing : float
        For points: 0 interpolates them, else the largest distance [m] the
        curve may keep from them.
    """

    x: str
    y: str
    implicit: str = ""
    l0: float = 0.0
    l1: float = 1.0
    closed: bool = False
    points: str = ""
    smoothing: float = 0.0


# eq=False: the ndarray field makes the generated __eq__ ambiguous.
@dataclass(frozen=True, eq=False)
class Projection:
    """Result of a closest-point projection (eq. 3.19).

    Attributes
    ----------
    l : float
        Parameter of the closest point; unwrapped (any real) for closed
        curves when a guess was given, else in [l0, l1].
    point : numpy.ndarray, shape (2,)
        sigma(l).
    distance : float
        |p - sigma(l)|.
    converged : bool
        Whether Newton or the fallback met its tolerance.
    """

    l: float
    point: np.ndarray
    distance: float
    converged: bool


@dataclass(frozen=True, eq=False)
class PathTables:
    """What a path's run-time queries read: its sample grid, arc-length table and functions.

    :meth:`Path.project`, :meth:`Path.arc_length`, :meth:`Path.tube_margin`
    and the evaluations run on these; the native export prints them into
    the C of ``fmus/native/runtime/path.c``, which runs the same algorithms
    on the same numbers.

    Attributes
    ----------
    cells : int
        Sample cells of the grid over ``[l0, l1]``.
    cell : float
        Their width, ``(l1 - l0) / cells``.
    nodes : numpy.ndarray, shape (cells + 1,)
        The grid's parameters.
    grid : numpy.ndarray, shape (cells + 1, 2)
        sigma at the nodes.
    arc_l, arc_s : numpy.ndarray
        The arc-length table: the arc length from ``l0`` to ``arc_l[j]`` is
        ``arc_s[j]``.
    length : float
        Arc length over ``[l0, l1]`` (``arc_s[-1]``).
    quadrature : (numpy.ndarray, numpy.ndarray)
        Gauss-Legendre nodes and weights on ``[0, 1]`` of the arc-length queries.
    curve : callable
        ``l -> (x, y, x', y', x'', y'', x''', y''')``, its SymPy source kept
        (:func:`controllers.compiled.symbolic_source`).
    speed : callable
        ``l -> |sigma'(l)|``, its SymPy source kept (compiled without common
        subexpressions).
    """

    cells: int
    cell: float
    nodes: np.ndarray
    grid: np.ndarray
    arc_l: np.ndarray
    arc_s: np.ndarray
    length: float
    quadrature: tuple[np.ndarray, np.ndarray]
    curve: Callable[[float], tuple]
    speed: Callable[[float], Any]


def _real_tuple(values: Sequence[Any]) -> tuple[float, ...] | None:
    """Return floats if all values are finite reals, else None.

    ``values`` are what a compiled expression returned, of any type: this is
    where they are checked.
    """
    try:
        out = tuple(float(v) for v in values)  # complex -> TypeError
    except TypeError:
        return None
    # One sum catches nan/inf cheaply; re-check only if it overflowed.
    return out if math.isfinite(sum(out)) or all(map(math.isfinite, out)) else None


def _quadrature_rules() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Nodes and weights on [0, 1] of the arc-length rules."""
    leg = np.polynomial.legendre
    g8, w8 = leg.leggauss(_QUAD_ORDER)
    g16, w16 = leg.leggauss(2 * _QUAD_ORDER)
    t8, v8 = 0.5 * (g8 + 1.0), 0.5 * w8
    inner = np.sort(leg.Legendre.basis(_QUAD_ORDER - 1).deriv().roots().real)
    xl = np.concatenate(([-1.0], inner, [1.0]))
    n = _QUAD_ORDER
    wl = 2.0 / (n * (n - 1) * leg.legval(xl, [0] * (n - 1) + [1]) ** 2)
    return {
        "g8": (t8, v8),
        "g16": (0.5 * (g16 + 1.0), 0.5 * w16),
        "thirds": (np.concatenate((t8 / 3, (1 + 2 * t8) / 3)),
                   np.concatenate((v8 / 3, 2 * v8 / 3))),
        "lobatto": (0.5 * (xl + 1.0), 0.5 * wl),
    }


class Path:
    """A regular planar curve with projection and arc length.

    Parameters
    ----------
    spec : PathSpec
        Expressions and interval. ``x``/``y`` use the variable ``l``;
        ``implicit`` uses ``x`` and ``y``.

    Raises
    ------
    ExpressionError
        If an expression does not parse (the message names
        ``path_x``, ``path_y`` or ``path_implicit``).
    PathError
        If the interval is empty or not finite, the curve is not
        regular, a closed curve does not close, the implicit form does
        not vanish on the curve, or an expression cannot be evaluated
        on the interval.

    Notes
    -----
    Symbols are ``sympy.Symbol(name, real=True)`` for ``l``, ``x`` and
    ``y``; use the same symbols (``l_symbol`` ...) to differentiate
    ``sigma_expr`` / ``implicit_expr`` further.
    """

    def __init__(self, spec: PathSpec) -> None:
        self.spec = spec
        self.closed = bool(spec.closed)
        l = self.l_symbol = sympy.Symbol("l", real=True)
        x = self.x_symbol = sympy.Symbol("x", real=True)
        y = self.y_symbol = sympy.Symbol("y", real=True)
        self.spline: Spline | None = None
        """The waypoints' spline (:mod:`controllers.waypoints`), or None for expressions."""
        if spec.points.strip():
            given = [name for name, text in (("path_x", spec.x), ("path_y", spec.y),
                                             ("path_implicit", spec.implicit)) if text.strip()]
            if given:
                raise PathError(f"path_points and {', '.join(given)} together: a path is "
                                "points or expressions; set the expressions to ''")
            self.spline = fit_spline(parse_points(spec.points), self.closed,
                                     float(spec.smoothing))
            self.l0, self.l1 = 0.0, self.spline.length
            sx, sy = waypoint_curve(self.spline, l)
        else:
            self.l0, self.l1 = self._check_interval(spec.l0, spec.l1)
            sx = parse_expression(spec.x, ["l"], what="path_x")
            sy = parse_expression(spec.y, ["l"], what="path_y")
        self.period: float | None = self.l1 - self.l0 if self.closed else None
        self.sigma_expr: tuple[sympy.Expr, sympy.Expr] = (sx, sy)
        # One budget per expression for all its derivatives (curve_jet's too).
        self._budgets = {name: DerivativeBudget(name)
                         for name in ("path_x", "path_y", "path_implicit")}
        # Derivatives in the order (sigma, sigma', sigma'', sigma'''); higher
        # ones in _higher, derived when a jet needs them.
        self._dx, self._dy = [sx], [sy]
        for _ in range(3):
            self._dx.append(differentiate(self._dx[-1], l, budget=self._budgets["path_x"]))
            self._dy.append(differentiate(self._dy[-1], l, budget=self._budgets["path_y"]))
        self._higher: list[tuple[sympy.Expr, sympy.Expr]] = []
        interleaved = [e for pair in zip(self._dx, self._dy) for e in pair]
        # One scalar function for all 8 numbers: called every control step.
        self._f: Callable[[float], tuple] = lambdify_math(l, interleaved)
        self._fvec = sympy.lambdify(l, interleaved[:4], modules="numpy")
        self._jets: dict[int, Callable[[float], tuple]] = {}
        self._jet_last: dict[int, tuple[float, tuple[float, ...]]] = {}
        self._speed_f = lambdify_math(l, sympy.sqrt(self._dx[1] ** 2 + self._dy[1] ** 2),
                                      cse=False)

        self.implicit_expr: sympy.Expr | None = None
        self._g: Callable[[float, float], tuple] | None = None
        if spec.implicit.strip():
            s = parse_expression(spec.implicit, ["x", "y"], what="path_implicit")
            self.implicit_expr = s
            budget = self._budgets["path_implicit"]
            sxp = differentiate(s, x, budget=budget)
            syp = differentiate(s, y, budget=budget)
            parts = [s, sxp, syp, differentiate(sxp, x, budget=budget),
                     differentiate(sxp, y, budget=budget), differentiate(syp, y, budget=budget)]
            self._g = sympy.lambdify((x, y), parts, modules="math", cse=True)
            self._gvec = sympy.lambdify((x, y), parts[:3], modules="numpy")

        self._build_grid()
        self._check_regular()
        if self.closed:
            self._check_closed()
        if self.spline is not None:
            self._check_simple(self.spline)
        if self._g is not None:
            self._check_implicit()
        self._build_arc_table()

    # ------------------------------------------------------------------
    # validation and precomputation
    # ------------------------------------------------------------------
    @staticmethod
    def _check_interval(l0: float, l1: float) -> tuple[float, float]:
        out = []
        for name, value in (("path_l0", l0), ("path_l1", l1)):
            try:
                v = float(value)
            except (TypeError, ValueError):
                raise PathError(f"{name} must be a number, got {value!r}") from None
            if not math.isfinite(v):
                raise PathError(f"{name} must be finite, got {v!r}")
            out.append(v)
        if not out[1] > out[0]:
            raise PathError(f"path_l1 (= {out[1]:g}) must be greater than path_l0 (= {out[0]:g})")
        if max(abs(out[0]), abs(out[1])) > MAX_PARAMETER:
            raise PathError(f"[path_l0, path_l1] = [{out[0]:g}, {out[1]:g}] is beyond what the "
                            f"path can be sampled on: |l| at most {MAX_PARAMETER:g}, where a "
                            "double still resolves the parameter to 1e-4")
        return out[0], out[1]

    def _build_grid(self) -> None:
        span = self.l1 - self.l0
        n = int(min(max(math.ceil(_CELLS_PER_UNIT * span), _MIN_CELLS), _MAX_CELLS))
        self._n = n
        self._h = span / n
        self._nodes = np.linspace(self.l0, self.l1, n + 1)
        vals = self._vector_sigma(self._nodes)
        self._grid_xy = np.ascontiguousarray(vals[:2].T)  # (n+1, 2)
        self._grid_speed = np.hypot(vals[2], vals[3])
        extent = np.ptp(self._grid_xy, axis=0)
        self._size = max(1.0, float(np.hypot(*extent)))

    def _check_regular(self) -> None:
        # A zero of sigma' shows up as a local minimum of the sampled
        # speed that is tiny compared with the speed two cells away; a
        # merely non-uniform parameterisation (exp(l)) does not. The most
        # suspicious interior minima are refined.
        speed, nodes = self._grid_speed, self._nodes
        padded = np.pad(speed, 2, mode="edge")
        local = np.lib.stride_tricks.sliding_window_view(padded, 5).max(axis=1)
        left = np.concatenate(([np.inf], speed[:-1]))
        right = np.concatenate((speed[1:], [np.inf]))
        cand = np.flatnonzero((speed <= left) & (speed <= right))
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = speed[cand] / local[cand]
        for i in cand[np.argsort(ratio)][:64]:
            v, at = float(speed[i]), float(nodes[i])
            lo, hi = float(nodes[max(i - 1, 0)]), float(nodes[min(i + 1, speed.size - 1)])
            # d/dl |sigma'|^2 / 2 = sigma'.sigma'' changes sign at an
            # interior minimum; Newton on it is precise where Brent
            # (~sqrt(eps)) is not.
            if v > 0 and self._speed_slope(lo)[0] < 0 < self._speed_slope(hi)[0]:
                t, _ = _bracketed_newton(self._speed_slope, lo, hi,
                                         _L_ROUNDING * max(1.0, abs(lo), abs(hi)))
                if self.arc_speed(t) < v:
                    v, at = self.arc_speed(t), t
            if not v > _REGULAR_TOL * float(local[i]):
                raise PathError(f"path is not regular: |sigma'(l)| = {v:.3g} at l = {at:.6g} "
                                f"(the tangent sigma' must not vanish on [path_l0, path_l1])")

    def _check_simple(self, spline: Spline) -> None:
        # The method assumes a curve that does not cross itself (the closest
        # point is unique near the path). Expressions are the user's to
        # check; points are data, so the polygon of the sample grid is tested
        # for crossings between cells that are not neighbours.
        from scipy.spatial import KDTree

        a, b = self._grid_xy[:-1], self._grid_xy[1:]
        n = len(a)
        reach = float(np.max(np.hypot(*(b - a).T)))
        pairs = KDTree(0.5 * (a + b)).query_pairs(reach, output_type="ndarray")
        if pairs.size == 0:
            return
        i, j = pairs.min(axis=1), pairs.max(axis=1)
        apart = (j - i > 1) & ~(self.closed & (i == 0) & (j == n - 1))
        i, j = i[apart], j[apart]

        def side(p, q, r):
            return np.sign((q[:, 0] - p[:, 0]) * (r[:, 1] - p[:, 1])
                           - (q[:, 1] - p[:, 1]) * (r[:, 0] - p[:, 0]))

        crossing = ((side(a[i], b[i], a[j]) * side(a[i], b[i], b[j]) < 0)
                    & (side(a[j], b[j], a[i]) * side(a[j], b[j], b[i]) < 0))
        if np.any(crossing):
            first = int(np.flatnonzero(crossing)[0])
            l1, l2 = float(self._nodes[i[first]]), float(self._nodes[j[first]])
            p = self._grid_xy[i[first]]
            raise PathError(f"path_points: the curve crosses itself near ({p[0]:.6g}, "
                            f"{p[1]:.6g}), between points {spline.nearest_point(l1)} and "
                            f"{spline.nearest_point(l2)} (the method needs a path that "
                            "does not cross itself)")

    def _speed_slope(self, l: float) -> tuple[float, float]:
        _, _, dx, dy, ddx, ddy, dddx, dddy = self._eval(l, wrap=False)
        return dx * ddx + dy * ddy, ddx * ddx + ddy * ddy + dx * dddx + dy * dddy

    def _check_closed(self) -> None:
        a, b = self._eval(self.l0, wrap=False), self._eval(self.l1, wrap=False)
        gap = math.hypot(a[0] - b[0], a[1] - b[1])
        if gap > _CLOSE_TOL * self._size:
            raise PathError(
                f"path_closed is true but sigma(l0) != sigma(l1): sigma({self.l0:g}) = "
                f"({a[0]:.6g}, {a[1]:.6g}), sigma({self.l1:g}) = ({b[0]:.6g}, {b[1]:.6g})")
        dgap = math.hypot(a[2] - b[2], a[3] - b[3])
        if dgap > _CLOSE_TOL * max(1.0, float(self._grid_speed.max())):
            raise PathError(
                f"path_closed is true but sigma'(l0) != sigma'(l1): sigma'({self.l0:g}) = "
                f"({a[2]:.6g}, {a[3]:.6g}), sigma'({self.l1:g}) = ({b[2]:.6g}, {b[3]:.6g})")

    def _check_implicit(self) -> None:
        xs, ys = self._grid_xy[:, 0], self._grid_xy[:, 1]
        try:
            with np.errstate(all="ignore"):
                parts = [np.broadcast_to(np.asarray(v, dtype=float), xs.shape)
                         for v in self._gvec(xs, ys)]
            svals, grad = parts[0], np.hypot(parts[1], parts[2])
            if not (np.all(np.isfinite(svals)) and np.all(np.isfinite(grad))):
                raise FloatingPointError
        except Exception:  # numpy quirk or undefined point: redo exactly, raising PathError
            rows = np.array([self.implicit_raw(px, py)[:3] for px, py in self._grid_xy.tolist()])
            svals, grad = rows[:, 0], np.hypot(rows[:, 1], rows[:, 2])
        # |s| ~ |grad s| * distance, so this is a relative geometric test.
        scale = max(1.0, float(grad.max()) * self._size)
        worst = int(np.argmax(np.abs(svals)))
        if abs(svals[worst]) >= _IMPLICIT_TOL * scale:
            raise PathError(f"path_implicit does not vanish on the curve: "
                            f"s(sigma({self._nodes[worst]:g})) = {svals[worst]:.6g}")
        # Assumption 2 of the thesis: 0 is a regular value of s. Where grad s
        # vanishes on the curve (s = (y - x)**3, say) the laws lose their
        # relative degree and converge only algebraically.
        flat = int(np.argmin(grad))
        if not grad[flat] > _GRADIENT_TOL * max(1.0, float(grad.max())):
            raise PathError(f"0 is not a regular value of path_implicit: grad s = "
                            f"{grad[flat]:.3g} on the curve at l = {self._nodes[flat]:g} "
                            "(use an s whose gradient does not vanish on the path)")

    def _build_arc_table(self) -> None:
        # Table of eq. (3.20) at the nodes of pieces on which |sigma'| is
        # smooth. Each piece is tested with four rules: Gauss 16, Gauss
        # 8, Gauss 8 on [0, 1/3] and [1/3, 1] (asymmetric, so that a kink
        # at the centre is not hidden by symmetry) and Gauss-Lobatto 8
        # (sees the end points, where Gauss rules are blind). Pieces
        # where they disagree -- kinks of the speed from abs/min/max/step,
        # fast wiggles -- are split in four, vectorised, level by level.
        self._rules = _quadrature_rules()
        self._gl = tuple(zip(*(r.tolist() for r in self._rules["g8"])))
        starts, widths = self._nodes[:-1].copy(), np.full(self._n, self._h)
        tol_abs = 0.0
        done: list[tuple[np.ndarray, np.ndarray]] = []
        total = 0
        for _ in range(_MAX_LEVELS):
            est = self._piece_estimates(starts, widths)
            value = est[0]
            if not tol_abs:  # absolute floor: 1e-15 of an average cell
                tol_abs = 1e-15 * max(float(np.mean(np.abs(value))), 1e-300)
            spread = np.max(np.abs(est[1:] - value), axis=0)
            tiny = widths <= 1e-15 * np.maximum(1.0, np.abs(starts))
            ok = (spread <= 1e-13 * np.abs(value) + tol_abs) | tiny
            done.append((starts[ok], value[ok]))
            starts, widths = starts[~ok], widths[~ok]
            total += int(ok.sum())
            if starts.size == 0:
                break
            if total + 4 * starts.size > _MAX_PIECES:
                raise PathError(
                    f"path is not resolved by {self._n} sample cells of width {self._h:.3g}: "
                    f"shorten [path_l0, path_l1] or rescale the parameter")
            starts = (starts[:, None] + widths[:, None] * (np.arange(4) / 4)).ravel()
            widths = np.repeat(widths / 4, 4)
        else:  # defensive: accept what is left (width ~ 4**-_MAX_LEVELS)
            done.append((starts, self._piece_estimates(starts, widths)[0]))
        lo = np.concatenate([d[0] for d in done])
        val = np.concatenate([d[1] for d in done])
        order = np.argsort(lo, kind="stable")
        self._tab_l = np.concatenate((lo[order], [self.l1]))
        self._tab_s = np.concatenate(([0.0], np.cumsum(val[order])))
        self._tab_list = self._tab_l.tolist()  # for bisect: faster than numpy per query
        self._length = float(self._tab_s[-1])
        # sigma' carries no information about jumps of sigma (step(...)
        # in a coordinate): a chord longer than its arc reveals one.
        cum_nodes = np.interp(self._nodes, self._tab_l, self._tab_s)
        chord = np.hypot(*np.diff(self._grid_xy, axis=0).T)
        jump = np.flatnonzero(chord > np.diff(cum_nodes) * (1.0 + 1e-9) + 1e-12 * self._size)
        if jump.size:
            i = int(jump[0])
            raise PathError(f"path is not continuous: sigma jumps between "
                            f"l = {self._nodes[i]:.6g} and l = {self._nodes[i + 1]:.6g}")

    def _piece_estimates(self, starts: np.ndarray, widths: np.ndarray) -> np.ndarray:
        """Integral of |sigma'| on each piece by the four rules, (4, n)."""
        names = ("g16", "g8", "thirds", "lobatto")
        pts = np.concatenate([(starts[:, None] + widths[:, None] * self._rules[k][0]).ravel()
                              for k in names])
        v = self._vector_sigma(pts)
        speed = np.hypot(v[2], v[3])
        out, k = [], 0
        for name in names:
            t, w = self._rules[name]
            m = starts.size * t.size
            out.append(widths * (speed[k:k + m].reshape(starts.size, t.size) @ w))
            k += m
        return np.array(out)

    def _quad(self, a: float, b: float) -> float:
        # Only for open curves queried outside [l0, l1] (rare).
        with warnings.catch_warnings():
            import scipy.integrate  # rarely needed: keep it out of every FMU's start-up

            warnings.simplefilter("ignore", scipy.integrate.IntegrationWarning)
            val, _ = scipy.integrate.quad(self._checked_speed, a, b, epsabs=_QUAD_EPSABS,
                                          epsrel=_QUAD_EPSREL, limit=500)
        return float(val)

    def _gl8(self, a: float, b: float) -> float:
        d = b - a
        total = 0.0
        for t, w in self._gl:
            total += w * self._checked_speed(a + t * d)
        return total * d

    # ------------------------------------------------------------------
    # evaluation
    # ------------------------------------------------------------------
    def _wrap(self, l: float, period: float) -> float:
        return self.l0 + (l - self.l0) % period

    def _eval(self, l: float, wrap: bool = True) -> tuple[float, ...]:
        """All 8 numbers (sigma, sigma', sigma'', sigma''' interleaved)."""
        # Python floats: numpy scalars would give nan instead of errors.
        l = float(l)
        if wrap and self.period is not None:
            l = self._wrap(l, self.period)
        try:
            raw = self._f(l)
        except _EVAL_ERRORS as exc:
            raise self._eval_error(l, exc) from None
        vals = _real_tuple(raw)
        if vals is None:
            raise self._eval_error(l, None)
        return vals

    def _eval_error(self, l: float, exc: BaseException | None) -> PathError:
        # Find which component fails, for a message naming the parameter.
        l = float(l)
        for name, exprs in (("path_x", self._dx), ("path_y", self._dy)):
            try:
                raw = sympy.lambdify(self.l_symbol, exprs, modules="math")(l)
            except _EVAL_ERRORS as err:
                return PathError(f"{name}: cannot evaluate at l = {l!r}: {error_text(err)}")
            if _real_tuple(raw) is None:
                bad = next(v for v in raw if _real_tuple((v,)) is None)
                return PathError(f"{name}: cannot evaluate at l = {l!r}: "
                                 f"result {bad!r} is not a finite real number")
        return PathError(f"path: cannot evaluate at l = {l!r}: "
                         f"{error_text(exc) if exc is not None else 'not a finite real number'}")

    def _checked_speed(self, l: float) -> float:
        l = float(l)
        try:
            v = float(self._speed_f(l))
        except _EVAL_ERRORS as exc:
            raise self._eval_error(l, exc) from None
        if not math.isfinite(v):
            raise self._eval_error(l, None)
        return v

    def _vector_sigma(self, ls: np.ndarray) -> np.ndarray:
        """sigma and sigma' at many parameters, shape (4, len(ls))."""
        try:
            with np.errstate(all="ignore"):
                out = np.array([np.broadcast_to(np.asarray(v, dtype=float), ls.shape)
                                for v in self._fvec(ls)])
            if np.all(np.isfinite(out)):
                return out
        except Exception:  # numpy printing quirk: fall back to exact scalar path
            pass
        return np.array([self._eval(t, wrap=False)[:4] for t in ls.tolist()]).T

    def derivatives(self, l: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Return sigma and its first three derivatives at l.

        Parameters
        ----------
        l : float
            Curve parameter; wrapped into [l0, l1) for closed curves.
            For open curves it is not clamped (the expressions are
            evaluated as given).

        Returns
        -------
        sigma, d1, d2, d3 : numpy.ndarray, each shape (2,)
            sigma(l), sigma'(l), sigma''(l), sigma'''(l), as needed by
            the algorithm of thesis Sec. 3.4 (after eq. 3.20).

        Raises
        ------
        PathError
            If an expression cannot be evaluated at l.
        """
        v = self._eval(float(l))
        return (np.array(v[0:2]), np.array(v[2:4]), np.array(v[4:6]), np.array(v[6:8]))

    def point(self, l: float) -> np.ndarray:
        """Return sigma(l), shape (2,) (wrapped for closed curves)."""
        v = self._eval(float(l))
        return np.array(v[0:2])

    def implicit_raw(self, x: float, y: float) -> tuple[float, ...]:
        """Return (s, s_x, s_y, s_xx, s_xy, s_yy) as floats."""
        if self._g is None:
            raise PathError("path_implicit is not given")
        x, y = float(x), float(y)
        try:
            vals = _real_tuple(self._g(x, y))
            if vals is None:
                raise ValueError("result is not a finite real number")
        except _EVAL_ERRORS as exc:
            raise PathError(f"path_implicit: cannot evaluate at (x, y) = ({x!r}, {y!r}): "
                            f"{error_text(exc)}") from None
        return vals

    def implicit(self, x: float, y: float) -> tuple[float, np.ndarray, np.ndarray]:
        """Evaluate the implicit form s, its gradient and Hessian.

        Parameters
        ----------
        x, y : float
            Point of the plane.

        Returns
        -------
        s : float
            s(x, y); the path is the zero set of s (thesis Sec. 3.4,
            Example 3.4.1).
        grad : numpy.ndarray, shape (2,)
            (ds/dx, ds/dy).
        hessian : numpy.ndarray, shape (2, 2)
            Symmetric matrix of second derivatives.

        Raises
        ------
        PathError
            If no implicit form was given or it cannot be evaluated.
        """
        s, sx, sy, sxx, sxy, syy = self.implicit_raw(float(x), float(y))
        return s, np.array((sx, sy)), np.array(((sxx, sxy), (sxy, syy)))

    def points(self, ls: np.ndarray) -> np.ndarray:
        """Return sigma at many parameters, shape (2, len(ls)).

        Closed paths are wrapped into [l0, l1), so a curve written with
        ``step()`` (not periodic as an expression) is still read as closed.
        """
        ls = np.asarray(ls, dtype=float).reshape(-1)
        if self.period is not None:
            ls = self.l0 + np.mod(ls - self.l0, self.period)
        return self._vector_sigma(ls)[:2]

    def curve_jet(self, l: float, order: int = 4) -> tuple[float, ...]:
        """sigma and its first ``order`` derivatives at l, interleaved.

        ``(s1, s2, s1', s2', ..., s1^(order), s2^(order))`` (``2 (order + 1)``
        numbers), wrapped for closed curves: what the laws, derived with sigma
        opaque, take at each step. Derivatives beyond the third are derived
        and compiled on first use (:meth:`jet_function`).
        """
        jet = self.jet_function(order)
        l = float(l)
        if self.period is not None:
            l = self._wrap(l, self.period)
        last = self._jet_last.get(order)
        if last is not None and l == last[0]:  # the law and its form ask for the same l
            return last[1]
        try:
            vals = _real_tuple(jet(l))
        except _EVAL_ERRORS as exc:
            raise self._eval_error(l, exc) from None
        if vals is None:
            raise self._eval_error(l, None)
        self._jet_last[order] = (l, vals)
        return vals

    def jet_function(self, order: int) -> Callable[[float], tuple]:
        """The compiled jet of :meth:`curve_jet`, derived on first use.

        A law asks for it when it is set up, so that the derivatives beyond
        the third, and the refusal of expressions whose derivatives grow too
        large, come then rather than at the first step.

        Raises
        ------
        ExpressionError
            If a derivative exceeds the budget of ``path_x`` or ``path_y``
            (:class:`~controllers.expressions.DerivativeBudget`).
        """
        jet = self._jets.get(order)
        if jet is None:
            derivatives = [(self._dx[k], self._dy[k]) for k in range(min(order, 3) + 1)]
            while len(derivatives) <= order:
                k = len(derivatives)
                if k - 4 == len(self._higher):
                    dx, dy = derivatives[-1]
                    self._higher.append((
                        differentiate(dx, self.l_symbol, budget=self._budgets["path_x"]),
                        differentiate(dy, self.l_symbol, budget=self._budgets["path_y"])))
                derivatives.append(self._higher[k - 4])
            exprs = [e for pair in derivatives for e in pair]
            jet = self._jets[order] = lambdify_math(self.l_symbol, exprs)
        return jet

    def tube_margin(self, l: float, p: Sequence[float] | np.ndarray) -> float:
        """Return ``1 - kappa d`` at the closest point ``sigma(l)`` of ``p``.

        ``(|sigma'|^2 + (sigma - p) . sigma'') / |sigma'|^2``: 1 on the path,
        0 at the centre of curvature of ``sigma(l)``, where the closest point
        stops being unique and its rate (see
        :func:`controllers.lie.closest_point_rate`) is infinite.
        """
        sx, sy, dx, dy, ddx, ddy = self._eval(float(l))[:6]
        speed2 = dx * dx + dy * dy
        return (speed2 + (sx - float(p[0])) * ddx + (sy - float(p[1])) * ddy) / speed2

    def arc_speed(self, l: float) -> float:
        """Return |sigma'(l)|, the derivative of eq. (3.20)."""
        v = self._eval(float(l))
        return math.hypot(v[2], v[3])

    @property
    def length(self) -> float:
        """Arc length of the curve over [l0, l1]."""
        return self._length

    @property
    def tables(self) -> PathTables:
        """The grid, arc-length table and compiled functions the run-time queries read."""
        return PathTables(self._n, self._h, self._nodes, self._grid_xy, self._tab_l,
                          self._tab_s, self._length, self._rules["g8"], self._f, self._speed_f)

    @property
    def perimeter(self) -> float | None:
        """Length of one period for closed curves, else None."""
        return self._length if self.closed else None

    def sample(self, n: int = 400) -> np.ndarray:
        """Return n points of the curve on [l0, l1], shape (n, 2)."""
        if int(n) < 1:
            return np.empty((0, 2))
        ls = np.linspace(self.l0, self.l1, int(n))
        return np.ascontiguousarray(self._vector_sigma(ls)[:2].T)

    # ------------------------------------------------------------------
    # arc length
    # ------------------------------------------------------------------
    def arc_length(self, l: float) -> float:
        """Return the arc length eta1 = g(l) of eq. (3.20).

        Parameters
        ----------
        l : float
            Curve parameter. For closed curves any real (unwrapped):
            each whole period adds the perimeter. For open curves values
            outside [l0, l1] integrate the expressions beyond the ends.

        Returns
        -------
        float
            Signed integral of |sigma'(u)| from l0 to l (negative for
            l < l0); relative accuracy about 1e-12.

        Notes
        -----
        A table of the integral is built once, on the grid cells split
        (adaptively) into pieces on which |sigma'| is smooth; a query
        adds an 8-point Gauss-Legendre integral from the nearer end of
        its piece. Outside [l0, l1] (open curves) adaptive quadrature
        is used.
        """
        l = float(l)
        if self.period is not None:
            laps = math.floor((l - self.l0) / self.period)
            r = l - laps * self.period
            if r >= self.l1:  # rounding at the seam
                laps, r = laps + 1, self.l0
            return laps * self._length + self._table_integral(max(r, self.l0))
        if l < self.l0:
            return -self._quad(l, self.l0)
        if l > self.l1:
            return self._length + self._quad(self.l1, l)
        return self._table_integral(l)

    def _table_integral(self, l: float) -> float:
        # Piece containing l, then 8-point Gauss from its nearer end.
        tab = self._tab_list
        j = min(max(bisect.bisect_right(tab, l) - 1, 0), len(tab) - 2)
        a, b = tab[j], tab[j + 1]
        if l - a <= b - l:
            return float(self._tab_s[j]) + (self._gl8(a, l) if l != a else 0.0)
        return float(self._tab_s[j + 1]) - self._gl8(l, b)

    # ------------------------------------------------------------------
    # projection
    # ------------------------------------------------------------------
    def project(self, p: Sequence[float] | np.ndarray, guess: float | None = None) -> Projection:
        """Closest point of the path to p (eqs. 3.7, 3.19).

        Parameters
        ----------
        p : array_like, shape (2,)
            Point of the plane (robot output y).
        guess : float, optional
            Previous projection parameter (warm start).

        Returns
        -------
        Projection
            Parameter, point, distance and convergence flag.

        Notes
        -----
        Policy. With a guess, Newton's method is run on
        phi(l) = (sigma(l) - p) . sigma'(l) = 0, with
        phi'(l) = |sigma'|^2 + (sigma - p) . sigma'', each step limited
        to one grid cell. Its result is trusted only if it is a true
        local minimum (phi' > 0, step below tolerance) within one cell
        of the guess; for open curves, an end point within one cell
        where the distance decreases outwards is accepted as the
        (constrained) local minimum. Otherwise -- no guess, phi' <= 0,
        no convergence, leaving the cell or the interval -- the global
        search :meth:`project_global` is used. So a warm-started
        projection follows the local closest point continuously while
        the robot stays in the tubular neighbourhood of the path.

        Open curves: l is clamped to [l0, l1]. Closed curves: with a
        guess the returned l is the unwrapped value nearest to the guess
        (continuous across laps); without a guess l is in [l0, l1).
        """
        px, py = self._check_point(p)
        if guess is not None and math.isfinite(guess):
            result = self._newton(px, py, float(guess))
            if result is not None:
                return result
            return self._global(px, py, float(guess))
        return self._global(px, py, None)

    def project_global(self, p: Sequence[float] | np.ndarray) -> Projection:
        """Closest point by global search (no warm start).

        Samples the whole interval on the precomputed grid, refines the
        best few sample minima on their bracketing cells (safeguarded
        Newton on phi, else bounded Brent on the squared distance) and
        returns the best. l is in [l0, l1] ([l0, l1) if closed).
        """
        return self._global(*self._check_point(p), None)

    @staticmethod
    def _check_point(p: Sequence[float] | np.ndarray) -> tuple[float, float]:
        px, py = float(p[0]), float(p[1])
        if not (math.isfinite(px) and math.isfinite(py)):
            raise PathError(f"cannot project the non-finite point ({px!r}, {py!r})")
        return px, py

    def _result(self, l: float, px: float, py: float, converged: bool,
                v: tuple[float, ...] | None = None) -> Projection:
        if v is None:
            v = self._eval(l)
        return Projection(l, np.array(v[0:2]), math.hypot(v[0] - px, v[1] - py), converged)

    def _newton(self, px: float, py: float, guess: float) -> Projection | None:
        h, l = self._h, guess
        for _ in range(_NEWTON_ITERS):
            x, y, dx, dy, ddx, ddy = self._eval(l)[:6]
            ex, ey = x - px, y - py
            phi = ex * dx + ey * dy
            dphi = dx * dx + dy * dy + ex * ddx + ey * ddy
            if not dphi > 0:
                return None  # not a local minimum: Newton would climb
            step = max(-h, min(h, -phi / dphi))
            new = l + step
            if self.period is None and not self.l0 <= new <= self.l1:
                return self._end_point(px, py, guess, new)
            if abs(new - guess) > h:
                return None
            if abs(step) <= _NEWTON_STEP_TOL * h or abs(step) <= _L_ROUNDING * abs(l):
                # Error after this step is O(step^2): update to first order.
                x, y = x + step * dx, y + step * dy
                return Projection(new, np.array((x, y)), math.hypot(x - px, y - py), True)
            l = new
        return None

    def _end_point(self, px: float, py: float, guess: float, beyond: float) -> Projection | None:
        end = self.l0 if beyond < self.l0 else self.l1
        if abs(end - guess) > self._h:
            return None
        v = self._eval(end)
        phi = (v[0] - px) * v[2] + (v[1] - py) * v[3]
        outward = phi > 0 if end == self.l0 else phi < 0
        return self._result(end, px, py, True, v) if outward or phi == 0 else None

    def _phi(self, l: float, px: float, py: float) -> tuple[float, float]:
        x, y, dx, dy, ddx, ddy = self._eval(l)[:6]
        ex, ey = x - px, y - py
        return ex * dx + ey * dy, dx * dx + dy * dy + ex * ddx + ey * ddy

    def _global(self, px: float, py: float, guess: float | None) -> Projection:
        xy = self._grid_xy[:-1] if self.closed else self._grid_xy  # closed: drop duplicate node
        d2 = (xy[:, 0] - px) ** 2 + (xy[:, 1] - py) ** 2
        if self.closed:
            prev, nxt = np.roll(d2, 1), np.roll(d2, -1)
        else:
            prev = np.concatenate(([np.inf], d2[:-1]))
            nxt = np.concatenate((d2[1:], [np.inf]))
        cand = np.flatnonzero((d2 <= prev) & (d2 <= nxt))
        if cand.size == 0:  # all equal (cannot really happen): any node
            cand = np.array([int(np.argmin(d2))])
        cand = cand[np.argsort(d2[cand])][:_GLOBAL_CANDIDATES]
        best: Projection | None = None
        for i in cand:
            a = float(self._nodes[i]) - self._h
            b = float(self._nodes[i]) + self._h
            if not self.closed:
                a, b = max(a, self.l0), min(b, self.l1)
            r = self._refine(px, py, a, b)
            if best is None or r.distance < best.distance:
                best = r
        assert best is not None
        l = best.l
        if self.period is not None:
            l = self._wrap(l, self.period)
            if guess is not None:  # unwrapped value nearest to the guess
                l += self.period * round((guess - l) / self.period)
            best = Projection(l, best.point, best.distance, best.converged)
        return best

    def _refine(self, px: float, py: float, a: float, b: float) -> Projection:
        """Local minimum of the distance on [a, b] (one or two cells)."""
        tol = _REFINE_TOL * max(1.0, abs(a), abs(b))
        options = []
        if not self.closed:  # end points may be the (clamped) answer
            options += [self._result(t, px, py, True) for t in (a, b) if t in (self.l0, self.l1)]
        pa, pb = self._phi(a, px, py)[0], self._phi(b, px, py)[0]
        root = None
        if pa < 0 < pb:
            root = self._safe_newton(px, py, a, b, tol)
        if root is not None:
            options.append(self._result(root[0], px, py, root[1]))
        else:
            import scipy.optimize  # rarely needed: keep it out of every FMU's start-up

            res = scipy.optimize.minimize_scalar(
                lambda t: self._dist2(t, px, py), bounds=(a, b), method="bounded",
                options={"xatol": tol})
            options.append(self._polish(px, py, float(res.x), a, b, bool(res.success)))
        return min(options, key=lambda r: r.distance)

    def _polish(self, px: float, py: float, l: float, a: float, b: float,
                converged: bool) -> Projection:
        # Brent locates a minimiser only to ~sqrt(eps); Newton on phi
        # (kept inside [a, b], phi' > 0) recovers full precision.
        start = self._result(l, px, py, converged)
        for _ in range(_NEWTON_ITERS):
            phi, dphi = self._phi(l, px, py)
            if not dphi > 0:
                return start
            new = l - phi / dphi
            if not a <= new <= b:
                return start
            if abs(new - l) <= _REFINE_TOL * max(1.0, abs(l)):
                polished = self._result(new, px, py, True)
                return polished if polished.distance <= start.distance + _POLISH_SLACK else start
            l = new
        return start

    def _dist2(self, l: float, px: float, py: float) -> float:
        v = self._eval(l)
        return (v[0] - px) ** 2 + (v[1] - py) ** 2

    def _safe_newton(self, px: float, py: float, lo: float, hi: float,
                     tol: float) -> tuple[float, bool] | None:
        """Root of phi in [lo, hi]; None if it is not a minimum."""
        l, converged = _bracketed_newton(lambda t: self._phi(t, px, py), lo, hi, tol)
        return (l, converged) if self._phi(l, px, py)[1] > 0 else None


def _bracketed_newton(fun: Callable[[float], tuple[float, float]], lo: float, hi: float,
                      tol: float) -> tuple[float, bool]:
    """Root of fun in a sign-changing bracket by safeguarded Newton.

    Parameters
    ----------
    fun : callable
        Returns (f(l), f'(l)); f(lo) < 0 < f(hi) is required.
    lo, hi : float
        Bracket.
    tol : float
        Absolute tolerance on l.

    Returns
    -------
    l : float
        Root estimate; Newton steps leaving the bracket are replaced by
        bisection, so this always converges.
    converged : bool
        Whether the tolerance was met within the iteration limit.
    """
    l = 0.5 * (lo + hi)
    for _ in range(_BRACKET_ITERS):
        f, df = fun(l)
        if f < 0:
            lo = l
        elif f > 0:
            hi = l
        else:
            return l, True
        new = l - f / df if df > 0 else math.nan
        if not lo < new < hi:
            new = 0.5 * (lo + hi)
        if abs(new - l) <= tol or hi - lo <= tol:
            return new, True
        l = new
    return l, False
