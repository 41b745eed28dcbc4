"""Implicitization by the Sylvester resultant (thesis 5.4.2) and its use in the laws.

A polynomial piece ``p(u) = (a(u), b(u))`` of an approximation
(:mod:`controllers.approximation`) is turned into an implicit polynomial
``s(x, y) = Res_u(a(u) - x, b(u) - y)``: the determinant of the Sylvester
matrix (5.18), which vanishes exactly where the two polynomials in ``u``
have a common root, i.e. on the polynomial curve (5.19)-(5.21). Its degree
is ``max(deg a, deg b)`` in ``(x, y)``.

Numerically the determinant is never expanded symbolically (the thesis's
Maple step): ``s`` is a polynomial of degree ``deg b`` in ``x`` and
``deg a`` in ``y``, so its values on a tensor grid of Chebyshev points
determine it exactly, and it is stored in the tensor Chebyshev basis of a
box around the piece (well conditioned, cheap derivatives). Each piece is
normalized so that ``|grad s| = 1`` at its middle, with ``grad s``
pointing to the left of the direction of travel, so that neighbouring
pieces agree to first order.

:class:`PiecewiseImplicit` blends the pieces into one implicit form for
the laws: near a break point ``b`` between pieces ``i`` and ``i + 1``,
``s = (1 - w) s_i + w s_{i+1}`` with ``w`` a C^3 smoothstep of the
closest-point parameter over ``[b - delta, b + delta]``; each piece is
approximated on its interval widened by ``delta``, so both are accurate
there. ``s`` is then C^3 in ``(x, y, lambda)`` and the transversal states
do not jump at break points.

Where it breaks (checked when the form is built, reported as an
:class:`~controllers.errors.ImplicitFormError`, a ``PathError`` naming the
piece, with the check that failed in ``check``): the determinants of the
2N x 2N Sylvester matrices lose digits with the degree, until ``s`` no
longer vanishes even on the polynomial curve it was computed from (zero
there in exact arithmetic, so what is left is rounding: measured first,
so that a resultant with no digits left is refused as such, whatever else
its rounding happens to look like); ``grad s`` vanishes at singular points
of the polynomial curve; the residual ``|s(sigma(l))|`` adds the
approximation error; and the zero set of the resultant holds the *whole*
polynomial curve, ``u`` outside the piece included, which may pass near
the path (a spurious branch inside the tube).
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from numpy.polynomial import chebyshev as cheb
from numpy.polynomial import polynomial as power_series

from .approximation import METHODS, Piece, approximate_curve
from .errors import ImplicitFormError, PathError
from .implicit_forms import ImplicitForm, JetFunction
from .lie import Index
from .paths import Path

ArrayLike = np.ndarray | Sequence[float] | float

__all__ = ["sylvester_matrix", "ImplicitPolynomial", "implicit_polynomial",
           "PiecewiseImplicit", "piecewise_implicit", "AUTO_DEGREE", "OVERLAP"]

AUTO_DEGREE = 8
"""Largest degree of ``s`` per piece when the law chooses the number of pieces."""
MAX_IMPLICIT_DEGREE = 40
"""Largest degree of ``s`` ever computed (memory: (N+1)^2 Sylvester matrices of size 2N)."""
BLEND_JERK_WARN = 10.0
"""Warn above this third derivative of s along the path from blending [1/m^2]."""
AUTO_PIECES = (1, 2, 3, 4, 6, 8, 12, 16, 24, 32, 48, 64, 96, 128, 192, 256)
"""Piece counts the automatic choice tries, in order (more is not always better:
a piece boundary may fall where a polynomial piece has a singular point)."""
MAX_DEGREE = 200
"""Largest degree of the approximation per piece."""
OVERLAP = 0.2
"""Half-width of the blending zone at a break point, as a fraction of a piece."""
_TRIM = 1e-11  # power coefficients below this (relative) are rounding: lower degree
_BOX_PAD = 0.5  # the Chebyshev box: the piece's bounding box padded by this x its size
_RESIDUAL_FACTOR = 2.0  # accept |s| / |grad s| on the path up to this x the tolerance
_GRADIENT_MIN = 0.05  # smallest |grad s| on the piece (1 at its middle)


def sylvester_matrix(p: Sequence, q: Sequence) -> list[list]:
    """The Sylvester matrix of ``p`` and ``q`` (thesis 5.17, layout of 5.21).

    Parameters
    ----------
    p, q : sequence
        Coefficients, highest degree first (numbers or SymPy expressions,
        e.g. ``a0 - x``): ``p = a_n x^n + ... + a_0``, degree ``n = len(p) - 1``.

    Returns
    -------
    list of list
        ``(n + m) x (n + m)``: ``m`` shifted rows of ``p`` above ``n``
        shifted rows of ``q``. Its determinant is the resultant, zero
        exactly when ``p`` and ``q`` share a root (for nonzero leading
        coefficients). (5.18) lists the rows in the opposite order, which
        changes only the sign.
    """
    n, m = len(p) - 1, len(q) - 1
    if n < 1 or m < 1:
        raise ValueError("both polynomials need degree >= 1")
    size = n + m
    rows = [[0] * i + list(p) + [0] * (size - n - 1 - i) for i in range(m)]
    rows += [[0] * i + list(q) + [0] * (size - m - 1 - i) for i in range(n)]
    return rows


def _trimmed(coefficients: np.ndarray, slack: float) -> np.ndarray:
    """Ascending coefficients without leading ones that do not matter.

    Dropping ``c_k u^k`` moves the curve by at most ``|c_k|`` on the piece
    (``|u| <= 1``): leading coefficients are dropped while their sum stays
    within ``slack`` (or below rounding). A near-zero leading coefficient
    would make the Sylvester determinant degenerate (all of ``s`` scales
    with a power of it), so this is what keeps short pieces implicitizable.
    """
    scale = float(np.max(np.abs(coefficients[1:]))) if coefficients.size > 1 else 0.0
    keep, dropped = len(coefficients), 0.0
    while keep > 2:
        c = abs(coefficients[keep - 1])
        if c <= _TRIM * scale or dropped + c <= slack:
            dropped += c
            keep -= 1
        else:
            break
    return coefficients[:keep]


@dataclass(frozen=True)
class ImplicitPolynomial:
    """``s(x, y) = Res_u(a(u) - x, b(u) - y)``, normalized, in a Chebyshev box.

    Attributes
    ----------
    coefficients : ndarray, shape (deg_x + 1, deg_y + 1)
        Tensor Chebyshev coefficients in ``((x - cx)/hx, (y - cy)/hy)``.
    center, half : tuple of float
        The box ``[cx - hx, cx + hx] x [cy - hy, cy + hy]``; the polynomial
        is valid everywhere, the basis is well conditioned in the box.
    degree : int
        Total degree in ``(x, y)`` (``max(deg a, deg b)``).
    rounding : float
        Largest ``|s| / max(|grad s|, 0.05)`` on the polynomial curve ``s``
        was computed from (``u`` in [-1, 1], leading coefficients dropped
        within the slack): zero in exact arithmetic, so this is what
        rounding in the determinants left, a lower bound on the distance
        [m] from that curve to the computed zero set where ``|grad s|``
        is not small.
    """

    coefficients: np.ndarray
    center: tuple[float, float]
    half: tuple[float, float]
    degree: int
    rounding: float = 0.0
    _stacks: tuple[np.ndarray, np.ndarray] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        # Per axis, the stacked derivative matrices D_k / h^k (k = 0..3):
        # one product gives the basis and its derivatives (called every step).
        stacks = []
        for axis in (0, 1):
            n, h = self.coefficients.shape[axis] - 1, self.half[axis]
            stacks.append(np.array([_derivative_matrix(n, k) / h ** k if k else np.eye(n + 1)
                                    for k in range(4)]))
        object.__setattr__(self, "_stacks", (stacks[0], stacks[1]))

    def partials(self, x: float, y: float, order: int = 3) -> np.ndarray:
        """All ``d^(i+j) s / dx^i dy^j`` for ``i, j <= order`` at one point.

        Returns
        -------
        ndarray, shape (order + 1, order + 1)
            Entry ``[i, j]``.
        """
        rows = []
        for value, axis in ((x, 0), (y, 1)):
            t = (value - self.center[axis]) / self.half[axis]
            # T_0..T_n at t by the three-term recurrence (small n: cheaper
            # than chebvander's array set-up).
            n = self.coefficients.shape[axis] - 1
            basis = [1.0, t]
            for _ in range(n - 1):
                basis.append(2.0 * t * basis[-1] - basis[-2])
            rows.append(self._stacks[axis][:order + 1] @ np.array(basis[:n + 1]))
        return rows[0] @ self.coefficients @ rows[1].T

    def __call__(self, x: ArrayLike, y: ArrayLike) -> np.ndarray:
        """Evaluate ``s`` at many points."""
        tx = (np.asarray(x, dtype=float) - self.center[0]) / self.half[0]
        ty = (np.asarray(y, dtype=float) - self.center[1]) / self.half[1]
        return cheb.chebval2d(tx, ty, self.coefficients)

    def monomial_coefficients(self) -> np.ndarray:
        """Coefficients ``Q[i, j]`` of ``x^i y^j`` (for reading; ill-conditioned)."""
        result = self.coefficients
        for axis in (0, 1):
            n = result.shape[axis]
            # Chebyshev -> powers of t, then t = (x - c)/h -> powers of x.
            to_power = np.array([np.pad(cheb.cheb2poly(row), (0, n))[:n] for row in np.eye(n)])
            c, h = self.center[axis], self.half[axis]
            shift = np.array([[math.comb(i, k) * (-c) ** (i - k) / h ** i if k <= i else 0.0
                               for k in range(n)] for i in range(n)])
            change = to_power @ shift  # row: T_i as powers of x
            result = change.T @ result if axis == 0 else result @ change
        return result

    def text(self, digits: int = 6) -> str:
        """``s(x, y) = 0`` in the monomial basis of ``x`` and ``y``, for reading."""
        q = self.monomial_coefficients()
        largest = float(np.max(np.abs(q)))
        terms = []
        for total in range(q.shape[0] + q.shape[1] - 1, -1, -1):
            for i in range(min(total, q.shape[0] - 1), -1, -1):
                j = total - i
                # Terms beyond the degree, or far below the largest, are the
                # rounding of the change of basis.
                if j >= q.shape[1] or total > self.degree or abs(q[i, j]) <= 1e-9 * largest:
                    continue
                monomial = "*".join(([f"x**{i}" if i > 1 else "x"] if i else [])
                                    + ([f"y**{j}" if j > 1 else "y"] if j else []))
                value = f"{abs(q[i, j]):.{digits}g}"
                term = value if not monomial else (monomial if value == "1"
                                                    else f"{value}*{monomial}")
                terms.append(("-" if q[i, j] < 0 else "+", term))
        if not terms:
            return "0 = 0"
        text = " ".join(f"{sign} {term}" for sign, term in terms)
        return (text[2:] if text.startswith("+ ") else "-" + text[2:]) + " = 0"


_DERIVATIVE_CACHE: dict[tuple[int, int], np.ndarray] = {}


def _derivative_matrix(n: int, k: int) -> np.ndarray:
    """``D`` with ``D @ chebvander(t, n)[0]`` = the k-th derivatives of ``T_0..T_n`` at t."""
    key = (n, k)
    if key not in _DERIVATIVE_CACHE:
        eye = np.eye(n + 1)
        d = np.zeros((n + 1, n + 1))
        d[:, :] = np.array([np.pad(cheb.chebder(eye[i], m=k), (0, k))[:n + 1]
                            for i in range(n + 1)])
        _DERIVATIVE_CACHE[key] = d
    return _DERIVATIVE_CACHE[key]


def implicit_polynomial(piece: Piece, slack: float = 0.0,
                        max_degree: int | None = None) -> ImplicitPolynomial:
    """Implicitize one polynomial piece by the Sylvester resultant (5.18).

    Parameters
    ----------
    piece : controllers.approximation.Piece
        ``p(l)``, degree ``N``.
    slack : float, optional
        How far [m] the curve may move when leading power coefficients
        that hardly matter are dropped (lowering the degree); 0 drops only
        those at rounding level. The laws pass ``(tol - error) / 2``.

    Returns
    -------
    ImplicitPolynomial
        Zero on the whole polynomial curve ``p(u)``, ``u`` real; normalized
        so that ``|grad s| = 1`` at ``p`` of the piece's middle, pointing to
        the left of ``p'``; its ``rounding`` says how far from zero it is
        on that curve, in fact.
    """
    power = piece.power_coefficients()
    mid = 0.5 * (piece.l0 + piece.l1)
    samples = piece.evaluate(np.linspace(piece.l0, piece.l1, 65))
    low, high = samples.min(axis=1), samples.max(axis=1)
    size = max(float(np.max(high - low)), 1e-12)
    center = 0.5 * (low + high)
    half = 0.5 * (high - low) + _BOX_PAD * size
    # Scaled coordinates keep the matrix entries O(1).
    a = _trimmed((power[0] - np.eye(1, power.shape[1])[0] * center[0]) / half[0],
                 slack / half[0])
    b = _trimmed((power[1] - np.eye(1, power.shape[1])[0] * center[1]) / half[1],
                 slack / half[1])
    deg_x, deg_y = len(b) - 1, len(a) - 1  # Res is of degree deg b in x, deg a in y
    limit = MAX_IMPLICIT_DEGREE if max_degree is None else min(max_degree,
                                                               MAX_IMPLICIT_DEGREE)
    if max(deg_x, deg_y) > limit:
        raise ImplicitFormError(f"piece [{piece.l0:.6g}, {piece.l1:.6g}]: s would have degree "
                                f"{max(deg_x, deg_y)} > {limit} (a {deg_x + deg_y}-square "
                                "Sylvester matrix per grid point)", check="degree",
                                piece=(float(piece.l0), float(piece.l1)), degree=piece.degree,
                                value=float(max(deg_x, deg_y)))
    if len(a) < 2 and len(b) < 2:
        raise ImplicitFormError(f"piece [{piece.l0:g}, {piece.l1:g}]: the curve is a point "
                                "there", check="degenerate",
                                piece=(float(piece.l0), float(piece.l1)), degree=piece.degree)
    if len(a) < 2 or len(b) < 2:
        # A constant coordinate: the piece is a segment of x = c or y = c,
        # whose implicit form is exact (no resultant needed).
        coefficients = np.zeros((1, 2)) if len(b) < 2 else np.zeros((2, 1))
        coefficients[0, 0] = -(b[0] if len(b) < 2 else a[0])
        coefficients[(0, 1) if len(b) < 2 else (1, 0)] = 1.0
        deg_x, deg_y = coefficients.shape[0] - 1, coefficients.shape[1] - 1
    else:
        tx, ty = cheb.chebpts1(deg_x + 1), cheb.chebpts1(deg_y + 1)
        try:
            values = _resultant_grid(a, b, tx, ty)
        except ImplicitFormError as error:  # name the piece
            raise ImplicitFormError(f"piece [{piece.l0:g}, {piece.l1:g}]: {error}",
                                    check=error.check, piece=(float(piece.l0), float(piece.l1)),
                                    degree=piece.degree) from None
        vx, vy = cheb.chebvander(tx, deg_x), cheb.chebvander(ty, deg_y)
        coefficients = np.linalg.solve(vx, np.linalg.solve(vy, values.T).T)
    poly = ImplicitPolynomial(coefficients, (float(center[0]), float(center[1])),
                              (float(half[0]), float(half[1])), max(deg_x, deg_y))
    point = piece.evaluate([mid])[:, 0]
    tangent = piece.derivative([mid])[:, 0]
    d = poly.partials(point[0], point[1], 1)
    grad = np.array([d[1, 0], d[0, 1]])
    norm = float(np.hypot(*grad))
    if not norm > 0.0 or not math.isfinite(norm):
        raise ImplicitFormError(f"piece [{piece.l0:g}, {piece.l1:g}]: the resultant has no "
                                "gradient on the curve (singular point or degenerate piece)",
                                check="degenerate", piece=(float(piece.l0), float(piece.l1)),
                                degree=piece.degree)
    left = np.array([-tangent[1], tangent[0]])
    sign = 1.0 if grad @ left >= 0.0 else -1.0
    normalized = ImplicitPolynomial(coefficients * (sign / norm), poly.center, poly.half,
                                    poly.degree)
    u = np.linspace(-1.0, 1.0, 201)
    own = np.array([center[0] + half[0] * power_series.polyval(u, a),
                    center[1] + half[1] * power_series.polyval(u, b)])
    values, gradient = _values_and_gradients(normalized, own)
    # Where |grad s| is small the gradient check speaks; dividing by at least
    # its threshold keeps this a lower bound on the distance that stays
    # finite at a singular point of the curve (where s and grad s both vanish).
    rounding = float(np.max(np.abs(values) / np.maximum(gradient, _GRADIENT_MIN)))
    return ImplicitPolynomial(normalized.coefficients, poly.center, poly.half, poly.degree,
                              rounding)


def _values_and_gradients(poly: ImplicitPolynomial,
                          xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``s`` and ``|grad s|`` at the points ``xy`` (shape (2, n))."""
    c, (hx, hy) = poly.coefficients, poly.half
    tx, ty = (xy[0] - poly.center[0]) / hx, (xy[1] - poly.center[1]) / hy
    # The basis is 1 wide in a coordinate s is constant in: no derivative there.
    sx = (cheb.chebval2d(tx, ty, cheb.chebder(c, axis=0)) / hx if c.shape[0] > 1
          else np.zeros_like(tx))
    sy = (cheb.chebval2d(tx, ty, cheb.chebder(c, axis=1)) / hy if c.shape[1] > 1
          else np.zeros_like(ty))
    return cheb.chebval2d(tx, ty, c), np.hypot(sx, sy)


def _resultant_grid(a: np.ndarray, b: np.ndarray, tx: np.ndarray,
                    ty: np.ndarray) -> np.ndarray:
    """``det S(x, y)`` on the tensor grid ``tx x ty``, scaled to avoid overflow.

    ``s`` is defined up to a constant factor, so the determinants are
    computed as (sign, log|det|) and divided by the largest.
    """
    n, m = len(a) - 1, len(b) - 1
    base = np.array(sylvester_matrix(list(a[::-1]), list(b[::-1])), dtype=float)
    xs, ys = np.repeat(tx, len(ty)), np.tile(ty, len(tx))
    matrices = np.broadcast_to(base, (len(xs), n + m, n + m)).copy()
    # The constant coefficients a0 - x (rows of p) and b0 - y (rows of q).
    rows_p, rows_q = np.arange(m), np.arange(n)
    matrices[:, rows_p, rows_p + n] -= xs[:, None]
    matrices[:, m + rows_q, rows_q + m] -= ys[:, None]
    sign, logdet = np.linalg.slogdet(matrices)
    finite = np.isfinite(logdet)
    if not np.any(finite):
        raise ImplicitFormError("the Sylvester determinants are all zero: the polynomials share "
                                "a factor (a degenerate piece)", check="degenerate")
    values = np.where(finite, sign * np.exp(logdet - np.max(logdet[finite])), 0.0)
    return values.reshape(len(tx), len(ty))


def _smoothstep(t: float) -> tuple[float, float, float, float]:
    """C^3 step ``S(t) = t^4 (35 - 84 t + 70 t^2 - 20 t^3)`` and S', S'', S'''."""
    u = 1.0 - t
    return (t ** 4 * (35.0 - 84.0 * t + 70.0 * t * t - 20.0 * t ** 3),
            140.0 * t ** 3 * u ** 3,
            420.0 * t * t * u * u * (1.0 - 2.0 * t),
            840.0 * t * u * (1.0 - 5.0 * t + 5.0 * t * t))


@dataclass(frozen=True)
class PieceReport:
    """How well one implicitized piece represents the path.

    Attributes
    ----------
    l0, l1 : float
        The piece's interval with its blending zones.
    degree : int
        Degree of the approximating polynomials (both coordinates).
    implicit_degree : int
        Degree of ``s`` (after dropping leading coefficients within the slack).
    error : float
        Approximation error ``sup |sigma - p|`` on the interval [m].
    residual : float
        ``sup |s(sigma(l))| / |grad s(sigma(l))|`` on the interval: to first
        order the distance from the path to the zero set of ``s`` [m].
    gradient_min, gradient_max : float
        Range of ``|grad s|`` on the path over the interval (1 at the middle).
    """

    l0: float
    l1: float
    degree: int
    implicit_degree: int
    error: float
    residual: float
    gradient_min: float
    gradient_max: float


class PiecewiseImplicit(ImplicitForm):
    """Chapter 5's implicit form: resultants of polynomial pieces, blended in ``l``.

    Build it with :func:`piecewise_implicit`. ``s`` depends on the
    closest-point parameter only through the blending weights.
    """

    uses_projection = True
    warnings: tuple[str, ...] = ()
    blend_jerk: float = 0.0

    def __init__(self, polynomials: Sequence[ImplicitPolynomial], breaks: np.ndarray,
                 delta: float, closed: bool, reports: Sequence[PieceReport],
                 method: str) -> None:
        self.polynomials = tuple(polynomials)
        self.breaks = np.asarray(breaks, dtype=float)
        self._break_list = [float(v) for v in self.breaks]
        self.delta = float(delta)
        self.closed = closed
        self.reports = tuple(reports)
        self.method = method
        degrees = ", ".join(str(r.implicit_degree) for r in reports)
        self.name = (f"{method} resultant ({len(self.polynomials)} pieces, degrees "
                     f"{degrees})")

    def weights(self, l: float) -> list[tuple[int, tuple[float, float, float, float]]]:
        """Active pieces at ``l`` and the weight with its three derivatives in ``l``."""
        b, n, delta = self._break_list, len(self.polynomials), self.delta
        if self.closed:
            l = b[0] + (l - b[0]) % (b[-1] - b[0])
        # bisect on a list of floats: numpy's scalar calls cost more than the rest.
        p = min(max(bisect.bisect_right(b, l) - 1, 0), n - 1)
        one = (1.0, 0.0, 0.0, 0.0)
        if l < b[p] + delta and (self.closed or p > 0):
            q, start = (p - 1) % n, b[p] - delta
        elif l > b[p + 1] - delta and (self.closed or p < n - 1):
            q, start = (p + 1) % n, b[p + 1] - delta
        else:
            return [(p, one)]
        s = _smoothstep(min(max((l - start) / (2.0 * delta), 0.0), 1.0))
        scale = [1.0 / (2.0 * delta) ** k for k in range(4)]
        rising = (s[0] * scale[0], s[1] * scale[1], s[2] * scale[2], s[3] * scale[3])
        falling = (1.0 - rising[0], -rising[1], -rising[2], -rising[3])
        later = q if q == (p + 1) % n and l > b[p + 1] - delta else p
        earlier = p if later == q else q
        return [(later, rising), (earlier, falling)]

    def _derive_jet(self, indices: Sequence[Index]) -> JetFunction:
        order = max((i + j for i, j, _ in indices), default=0)
        polynomials, weights = self.polynomials, self.weights
        rows_i = np.array([i for i, _, _ in indices], dtype=int)
        rows_j = np.array([j for _, j, _ in indices], dtype=int)
        orders_k = np.array([k for _, _, k in indices], dtype=int)

        def jet(x: float, y: float, l: float) -> tuple[float, ...]:
            terms = (np.asarray(w)[orders_k] * polynomials[p].partials(x, y, order)[rows_i, rows_j]
                     for p, w in weights(l))
            total = next(terms)  # weights() gives one piece or two, never none
            for term in terms:
                total = total + term
            return tuple(total.tolist())
        return jet


def piecewise_implicit(path: Path, method: str = "chebyshev", pieces: int = 0,
                       tol: float = 1e-3) -> PiecewiseImplicit:
    """Derive chapter 5's implicit form of ``path`` (approximation + resultant).

    Parameters
    ----------
    path : Path
        The parametric path (its ``implicit_expr`` is not used).
    method : str
        Approximant: ``"bernstein"`` (Algorithm 2), ``"bernstein-lsq"`` or
        ``"chebyshev"``.
    pieces : int
        Number of equal pieces of ``[l0, l1]``; 0: the smallest power of two
        for which every piece passes the checks with ``s`` of degree at most
        :data:`AUTO_DEGREE`.
    tol : float
        Approximation tolerance per piece [m].

    Returns
    -------
    PiecewiseImplicit

    Raises
    ------
    ImplicitFormError
        A :class:`PathError`: a piece cannot be implicitized accurately;
        ``check`` says which check refused it (``"gradient"``,
        ``"residual"``, ``"branch"``, ``"degree"``, ``"degenerate"``),
        ``piece``, ``degree`` and ``method`` which piece. A resultant
        whose determinants lost their digits is ``"residual"``: it is
        measured on its own polynomial curve before anything else.
    PathError
        Other failures of the path.
    """
    from .errors import ParameterError

    def curve(ls: np.ndarray) -> np.ndarray:
        return path.points(ls)

    if method not in METHODS:
        raise ParameterError(f"implicit method must be one of {', '.join(METHODS)}, "
                             f"got {method!r}")
    counts = [pieces] if pieces else [n for n in AUTO_PIECES if n > 1 or not path.closed]
    last_error: Exception | None = None
    for count in counts:
        try:
            return _build(path, curve, method, count, tol,
                          None if pieces else AUTO_DEGREE)
        except (ParameterError, PathError) as error:
            if pieces:  # the user's choice: say why it fails
                raise
            last_error = error  # a piece needs a higher degree or fails: more pieces
    message = (f"cannot derive the implicit form by {method} with up to {counts[-1]} pieces: "
               f"{last_error}")
    if isinstance(last_error, ImplicitFormError):  # the last count's refused piece
        raise ImplicitFormError(message, check=last_error.check, piece=last_error.piece,
                                degree=last_error.degree, method=last_error.method,
                                value=last_error.value)
    raise PathError(message)


def _build(path: Path, curve, method: str, count: int, tol: float,
           max_implicit_degree: int | None) -> PiecewiseImplicit:
    breaks = np.linspace(path.l0, path.l1, count + 1)
    delta = OVERLAP * (breaks[1] - breaks[0])
    polynomials, reports = [], []
    for p in range(count):
        lo = breaks[p] - (delta if path.closed or p > 0 else 0.0)
        hi = breaks[p + 1] + (delta if path.closed or p < count - 1 else 0.0)
        piece = approximate_curve(curve, lo, hi, pieces=1, tol=tol, method=method,
                                  max_degree=MAX_DEGREE).pieces[0]
        span = (float(lo), float(hi))
        try:
            poly = implicit_polynomial(piece, 0.5 * max(tol - piece.error, 0.0),
                                       max_implicit_degree)
        except ImplicitFormError as error:  # add what only the form knows
            error.method = method
            raise
        where = f"piece [{lo:.6g}, {hi:.6g}] (degree {piece.degree}, {method})"
        # First: rounding, which can make a resultant look like anything else
        # (a vanishing gradient, a far zero set), by amounts the BLAS decides.
        if not poly.rounding <= _RESIDUAL_FACTOR * tol:
            raise ImplicitFormError(
                f"{where}: the resultant of degree {poly.degree} does not vanish on its own "
                f"polynomial curve (|s| / |grad s| reaches {poly.rounding:.3g} there, 0 in exact "
                "arithmetic): its determinants lost their digits to rounding; try another "
                "number of pieces or method", check="residual", piece=span,
                degree=piece.degree, method=method, value=poly.rounding)
        ls = np.linspace(lo, hi, 201)
        values, gradient = _values_and_gradients(poly, curve(ls))
        if not float(np.min(gradient)) >= _GRADIENT_MIN:
            raise ImplicitFormError(
                f"{where}: grad s nearly vanishes on the path (|grad s| from "
                f"{np.min(gradient):.3g} to {np.max(gradient):.3g}, 1 at the middle): the "
                "polynomial curve has a singular point there, or the degree is too high for "
                "the resultant to be evaluated; try another number of pieces or method",
                check="gradient", piece=span, degree=piece.degree, method=method,
                value=float(np.min(gradient)))
        report = PieceReport(float(lo), float(hi), piece.degree, poly.degree, piece.error,
                             float(np.max(np.abs(values) / gradient)),
                             float(np.min(gradient)), float(np.max(gradient)))
        if not report.residual <= _RESIDUAL_FACTOR * tol:
            raise ImplicitFormError(
                f"{where}: the zero set of the resultant lies up to {report.residual:.3g} "
                f"from the path (|s| / |grad s|; the approximation error is "
                f"{piece.error:.3g}, the rounding on the polynomial curve {poly.rounding:.3g}); "
                "try another number of pieces or method", check="residual", piece=span,
                degree=piece.degree, method=method, value=report.residual)
        try:
            _check_branches(poly, path, ls, where)
        except ImplicitFormError as error:
            error.piece, error.degree, error.method = span, piece.degree, method
            raise
        polynomials.append(poly)
        reports.append(report)
    form = PiecewiseImplicit(polynomials, breaks, delta, path.closed, reports, method)
    form.blend_jerk = _blend_jerk(form, path)
    if form.blend_jerk > BLEND_JERK_WARN:
        form.warnings = (f"the blending zones are short for the pieces' mismatch: the third "
                         f"derivative of s along the path reaches {form.blend_jerk:.3g} 1/m^2 "
                         f"there (over {BLEND_JERK_WARN:g}); a law of relative degree 3 (the "
                         "car) swerves and saturates at the joints; use distance, fewer "
                         "pieces or another method",)
    return form


def _blend_jerk(form: PiecewiseImplicit, path: Path) -> float:
    """Largest third derivative of ``s`` along the path from blending [1/m^2].

    In a zone ``s = (1 - w) s_i + w s_j``; on the path ``s_i - s_j`` is of
    the order of the approximation error, and the third derivative of
    ``w`` of ``(2 delta)^-3``: this is what a relative-degree-3 law must
    follow, per unit arc length cubed.
    """
    worst = 0.0
    b, n = form.breaks, len(form.polynomials)
    third = np.array([abs(_smoothstep(t)[3]) for t in np.linspace(0.0, 1.0, 41)])
    for k in (range(n) if form.closed else range(1, n)):
        ls = np.linspace(b[k] - form.delta, b[k] + form.delta, 41)
        xy = path.points(ls)
        speed = np.array([path.arc_speed(l) for l in ls])
        mismatch = np.abs(form.polynomials[k](xy[0], xy[1])
                          - form.polynomials[k - 1](xy[0], xy[1]))
        worst = max(worst, float(np.max(mismatch * third / (2.0 * form.delta * speed) ** 3)))
    return worst


def _check_branches(poly: ImplicitPolynomial, path: Path, ls: np.ndarray, where: str) -> None:
    """Refuse a piece whose zero set crosses a normal of the path twice.

    Along each normal segment ``sigma(l) + w n(l)``, ``|w| <= W`` (a third
    of the radius of curvature, at most half the piece's size), ``s`` must
    change sign exactly once: otherwise another branch of the resultant
    (the polynomial curve beyond the piece, or an isolated real point)
    lies inside the tube the law works in.
    """
    xy = path.points(ls)
    d1, d2 = (np.array([path.derivatives(l)[k] for l in ls]).T for k in (1, 2))
    speed = np.hypot(d1[0], d1[1])
    kappa = np.abs(d1[0] * d2[1] - d1[1] * d2[0]) / speed ** 3
    size = float(np.max(np.ptp(xy, axis=1)))
    width = min(0.5 * size, 1.0 / (3.0 * max(float(kappa.max()), 1e-12)))
    normal = np.array([-d1[1], d1[0]]) / speed
    offsets = np.linspace(-width, width, 41)
    for k in range(0, len(ls), 5):
        points = xy[:, k:k + 1] + normal[:, k:k + 1] * offsets
        signs = np.sign(poly(points[0], points[1]))
        signs = signs[signs != 0.0]  # s exactly 0 on the path: not a crossing of its own
        crossings = int(np.count_nonzero(signs[1:] * signs[:-1] < 0))
        if crossings != 1:
            raise ImplicitFormError(
                f"{where}: the zero set of the resultant crosses the normal at l = "
                f"{ls[k]:.6g} {crossings} times within {width:.3g} of the path (a spurious "
                "branch near the path); try another number of pieces or method",
                check="branch", value=float(crossings))
