"""Piecewise polynomial approximation of planar curves (thesis chapter 5).

The implicitization of chapter 5 works in two steps: approximate the
curve sigma(l) = (sigma1(l), sigma2(l)) on each piece of a partition of
[l0, l1] by a polynomial curve p_i(l), then eliminate l from
(x - p_i1(l), y - p_i2(l)) with the Sylvester resultant (5.18). This
module is the first step: Algorithm 2 with Lemma 5.3.1 (Bernstein
polynomials), and two approximants that reach the same tolerance with a
much lower degree, which matters because the resultant of two degree-N
polynomials is an N x N determinant of degree N in x and y.

For every piece the degree N is shared by both coordinates and raised
from 1 by one until the error, the largest Euclidean distance
``|sigma(l) - p(l)|`` at the same parameter value l over ``samples``
equally spaced points of the piece (endpoints included), is below the
tolerance. The error is the sup over that grid: a lower bound of the
sup over the piece that agrees with it to the digits printed for the
smooth curves of the thesis (the degrees and errors of Table 5.6 are
identical for grids of 101 and 10001 points).

Methods
-------
``"bernstein"``
    Lemma 5.3.1: ``p_i(l) = B_N(tau_i^{-1}(l))`` with control points
    ``c_k = sigma(tau_i(k/N))`` and ``tau_i(t) = k_{i-1} + t (k_i -
    k_{i-1})``. Converges like 1/N for smooth curves and reproduces
    polynomials of degree 1 only.
``"bernstein-lsq"``
    Least squares fit on the sample grid in the Bernstein basis of
    degree N (same representation, better control points).
``"chebyshev"``
    Interpolation at the N + 1 Chebyshev points (first kind) of the
    piece; converges geometrically for analytic curves.

References
----------
.. [1] The thesis, chapter 5: (5.4)-(5.7),
   Lemma 5.3.1, Algorithm 2, Tables 5.1-5.9; (A.10)-(A.11) the Bernstein
   polynomials. Errata in docs/errata.md ("Chapter 5").
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import sympy
from numpy.polynomial import chebyshev as _cheb
from numpy.typing import ArrayLike

from .errors import ParameterError
from .expressions import parse_expression

__all__ = [
    "METHODS",
    "Piece",
    "Approximation",
    "approximate",
    "approximate_curve",
    "curve_from_expressions",
]

METHODS = ("bernstein", "bernstein-lsq", "chebyshev")
"""Accepted values of ``method``."""

Curve = Callable[[np.ndarray], np.ndarray]
"""A vectorized curve: parameter values, shape (n,) -> points, shape (2, n)."""

# Points per block when a basis matrix is formed: bounds the memory of
# evaluate() for long inputs (block x (degree + 1) doubles).
_BLOCK = 8192
_BERNSTEIN = ("bernstein", "bernstein-lsq")


# -- bases --------------------------------------------------------------

def _bernstein_basis(degree: int, t: np.ndarray) -> np.ndarray:
    """Bernstein basis C(N, k) t^k (1 - t)^(N - k), shape (len(t), N + 1).

    Formed in logarithms: the binomial coefficients (~1e29 at N = 100)
    and the powers (~1e-30) would overflow or underflow separately, and
    the recurrence b_{k+1} = b_k (N - k)/(k + 1) t/(1 - t) loses accuracy
    near t = 1. Each entry has a relative error of a few ulps times
    |log entry|, so the sum over k stays accurate at degree ~100 and
    beyond. Outside [0, 1] (evaluate() slightly beyond the piece) the
    same formula holds with the signs of t^k and (1 - t)^(N - k).
    """
    k = np.arange(degree + 1)
    # math.lgamma, not scipy.special: importing scipy.special costs 0.15 s
    # at every FMU start-up.
    log_binom = np.array([math.lgamma(degree + 1.0) - math.lgamma(j + 1.0)
                          - math.lgamma(degree - j + 1.0) for j in range(degree + 1)])
    with np.errstate(divide="ignore", invalid="ignore"):
        log_t = np.log(np.abs(t))
        log_s = np.log(np.abs(1.0 - t))
        logs = log_binom + np.multiply.outer(log_t, k) + np.multiply.outer(log_s, degree - k)
    basis = np.exp(logs)
    odd_k = (k % 2).astype(bool)
    basis[np.ix_(t < 0, odd_k)] *= -1.0
    basis[np.ix_(t > 1, ((degree - k) % 2).astype(bool))] *= -1.0
    # 0 * log(0) is nan above; at the endpoints the basis is a unit vector.
    basis[t == 0] = k == 0
    basis[t == 1] = k == degree
    return basis


def _bernstein_eval(control: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Bernstein polynomial with control points (2, N + 1) at t: (2, n)."""
    degree = control.shape[1] - 1
    out = np.empty((control.shape[0], t.size))
    for start in range(0, t.size, _BLOCK):
        part = t[start:start + _BLOCK]
        out[:, start:start + part.size] = control @ _bernstein_basis(degree, part).T
    return out


def _chebyshev_interpolate(values: np.ndarray) -> np.ndarray:
    """Chebyshev coefficients (2, N + 1) from values at the N + 1 points.

    ``values`` are taken at ``chebpts1(N + 1)``; by the discrete
    orthogonality of T_j there, c_j = (2 - [j = 0])/(N + 1)
    sum_m f(u_m) T_j(u_m): exact for a polynomial of degree <= N.
    """
    degree = values.shape[1] - 1
    coefficients = values @ _cheb.chebvander(_cheb.chebpts1(degree + 1), degree)
    coefficients *= 2.0 / (degree + 1)
    coefficients[:, 0] /= 2.0
    return coefficients


# -- pieces -------------------------------------------------------------

@dataclass(frozen=True)
class Piece:
    """One polynomial piece p_i of an approximation.

    Attributes
    ----------
    l0, l1 : float
        The piece's parameter interval I_i = [l0, l1].
    degree : int
        Degree N shared by both coordinates.
    error : float
        Largest ``|sigma(l) - p(l)|`` over the sample grid of the piece.
    method : str
        One of :data:`METHODS`.
    coefficients : ndarray, shape (2, degree + 1)
        Native coefficients of x and y (read-only): Bernstein control
        points in t = (l - l0)/(l1 - l0) for ``"bernstein"`` and
        ``"bernstein-lsq"``, Chebyshev coefficients in u = 2t - 1 for
        ``"chebyshev"``.
    """

    l0: float
    l1: float
    degree: int
    error: float
    method: str
    coefficients: np.ndarray = field(repr=False, compare=False)

    def __post_init__(self) -> None:
        coefficients = np.array(self.coefficients, dtype=float)
        if coefficients.shape != (2, self.degree + 1):
            raise ValueError(f"coefficients must have shape (2, {self.degree + 1}), "
                             f"got {coefficients.shape}")
        if self.method not in METHODS:
            raise ValueError(f"method {self.method!r} is not one of {', '.join(METHODS)}")
        coefficients.setflags(write=False)  # a frozen piece stays frozen
        object.__setattr__(self, "coefficients", coefficients)

    def _local(self, l: ArrayLike) -> np.ndarray:
        # u in [-1, 1] on the piece; t = (u + 1)/2 for the Bernstein forms.
        l = np.asarray(l, dtype=float).reshape(-1)
        return (2.0 * l - self.l0 - self.l1) / (self.l1 - self.l0)

    def evaluate(self, l: ArrayLike) -> np.ndarray:
        """Evaluate the polynomial curve p(l).

        Parameters
        ----------
        l : array_like, shape (n,)
            Parameter values; the polynomial is defined everywhere, and
            accurate slightly outside [l0, l1] too.

        Returns
        -------
        ndarray, shape (2, n)
            ``(p1(l), p2(l))``.
        """
        u = self._local(l)
        if self.method in _BERNSTEIN:
            return _bernstein_eval(self.coefficients, (u + 1.0) / 2.0)
        return _cheb.chebval(u, self.coefficients.T)

    def derivative(self, l: ArrayLike, order: int = 1) -> np.ndarray:
        """Evaluate the derivative d^k p / dl^k.

        Parameters
        ----------
        l : array_like, shape (n,)
            Parameter values.
        order : int, optional
            Derivative order k >= 0 (0 is :meth:`evaluate`).

        Returns
        -------
        ndarray, shape (2, n)
            The k-th derivative with respect to l (not the local
            variable); zero for k > degree.
        """
        if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 0:
            raise ValueError(f"order = {order!r} must be an integer >= 0")
        order = int(order)
        u = self._local(l)
        width = self.l1 - self.l0
        if order > self.degree:
            return np.zeros((2, u.size))
        if self.method in _BERNSTEIN:
            # d^k/dt^k B_N = N!/(N-k)! sum Delta^k c_j B_{N-k, j}, dt/dl = 1/width.
            scale = math.perm(self.degree, order) / width ** order
            control = np.diff(self.coefficients, n=order, axis=1) * scale
            return _bernstein_eval(control, (u + 1.0) / 2.0)
        coefficients = _cheb.chebder(self.coefficients, m=order, scl=2.0 / width, axis=1)
        return _cheb.chebval(u, coefficients.T)

    def power_coefficients(self) -> np.ndarray:
        """Power-basis coefficients in the local variable u.

        With ``u = (2 l - l0 - l1)/(l1 - l0)`` (u in [-1, 1] on the
        piece), ``p_j(l) = sum_i P[j, i] u**i``. The conversion from the
        native basis is exact in exact arithmetic and done in floating
        point: the power basis is ill-conditioned, and the coefficients of
        a degree-100 Bernstein piece are large and of alternating sign,
        so they reproduce :meth:`evaluate` to ~1e-14 relative at degree
        10-50 but not at all at degree ~100 (the rounding of the
        coefficients, ~1e-16, is multiplied by the ~1e20 coefficients of
        T_100 in the power basis): the Bernstein pieces of Table 5.6 have
        no usable power form in double precision.

        Returns
        -------
        ndarray, shape (2, degree + 1)
            Ascending coefficients of x and y.
        """
        coefficients = np.asarray(self.coefficients)
        if self.method in _BERNSTEIN:
            # Through the Chebyshev basis: the values at the Chebyshev
            # points are accurate, their interpolant is this polynomial,
            # and the direct expansion of C(N, k) t^k (1 - t)^(N - k) in u
            # sums terms of size ~2^N (1e-11 relative at degree 46, for
            # 1e-14 this way).
            u = _cheb.chebpts1(self.degree + 1)
            coefficients = _chebyshev_interpolate(_bernstein_eval(coefficients, (u + 1) / 2))
        # cheb2poly drops trailing zeros (a constant coordinate, say): pad.
        n = self.degree + 1
        return np.array([np.pad(_cheb.cheb2poly(row), (0, n))[:n] for row in coefficients])


@dataclass(frozen=True)
class Approximation:
    """A piecewise polynomial approximation of a curve.

    Attributes
    ----------
    pieces : tuple of Piece
        The pieces of the equal partition of [l0, l1], in order.
    tol : float
        The tolerance epsilon every piece's error is below.
    method : str
        One of :data:`METHODS`.
    samples : int
        Grid points per piece on which the error was measured.
    """

    pieces: tuple[Piece, ...]
    tol: float
    method: str
    samples: int

    @property
    def max_error(self) -> float:
        """Largest error over the pieces."""
        return max(piece.error for piece in self.pieces)

    @property
    def degrees(self) -> tuple[int, ...]:
        """Degree of each piece."""
        return tuple(piece.degree for piece in self.pieces)

    @property
    def interval(self) -> tuple[float, float]:
        """The whole parameter interval [l0, l1]."""
        return self.pieces[0].l0, self.pieces[-1].l1

    @property
    def breakpoints(self) -> np.ndarray:
        """Partition points k_0 < k_1 < ... < k_q+1, shape (pieces + 1,)."""
        return np.array([self.pieces[0].l0] + [piece.l1 for piece in self.pieces])

    def evaluate(self, l: ArrayLike) -> np.ndarray:
        """Evaluate the piecewise curve: each l by the piece holding it.

        Parameters
        ----------
        l : array_like, shape (n,)
            Parameter values; those below l0 or above l1 use the first or
            last piece.

        Returns
        -------
        ndarray, shape (2, n)
        """
        l = np.asarray(l, dtype=float).reshape(-1)
        index = np.clip(np.searchsorted(self.breakpoints, l, side="right") - 1,
                        0, len(self.pieces) - 1)
        out = np.empty((2, l.size))
        for i, piece in enumerate(self.pieces):
            mask = index == i
            if mask.any():
                out[:, mask] = piece.evaluate(l[mask])
        return out

    def to_json(self) -> dict:
        """The result as JSON, the form ``pathfollow implicitize --json`` prints.

        Returns
        -------
        dict
            ``{"method": .., "tol": .., "pieces": [{"l0": .., "l1": ..,
            "degree": .., "error": ..}, ...]}`` with plain Python numbers
            (``json.dumps`` ready).
        """
        return {
            "method": self.method,
            "tol": float(self.tol),
            "pieces": [{"l0": float(p.l0), "l1": float(p.l1), "degree": int(p.degree),
                        "error": float(p.error)} for p in self.pieces],
        }


# -- input --------------------------------------------------------------

def _real_values(values: object, shape: tuple[int, ...]) -> np.ndarray:
    # lambdify returns a scalar for a constant coordinate and may return
    # complex numbers (sympy turns (-1)**(1/2) into I): a non-real value
    # becomes nan, which the finiteness check then names.
    array = np.asarray(values)
    if np.iscomplexobj(array):
        array = np.where(np.imag(array) == 0, np.real(array), np.nan)
    return np.broadcast_to(np.asarray(array, dtype=float), shape)


def curve_from_expressions(x: str, y: str) -> Curve:
    """Compile sigma(l) from two expression strings in ``l``.

    Parameters
    ----------
    x, y : str
        sigma1(l) and sigma2(l) in the grammar of
        :mod:`controllers.expressions` (e.g. ``"2*cos(l) + cos(8*l)"``).

    Returns
    -------
    callable
        ``curve(l)``: parameter values, shape (n,) -> shape (2, n).
        Where an expression is undefined or not real, the value is nan.

    Raises
    ------
    ExpressionError
        If a string is not an accepted expression (names ``x`` or ``y``).
    """
    l = sympy.Symbol("l", real=True)
    functions = [sympy.lambdify(l, parse_expression(text, ["l"], what=what), modules="numpy")
                 for text, what in ((x, "x"), (y, "y"))]

    def curve(values: np.ndarray) -> np.ndarray:
        values = np.asarray(values, dtype=float).reshape(-1)
        with np.errstate(all="ignore"):  # domain errors become nan, reported by the caller
            return np.stack([_real_values(f(values), values.shape) for f in functions])

    return curve


def _check_int(name: str, value: object, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ParameterError(f"{name} = {value!r} must be an integer >= {minimum}")
    return int(value)


MAX_PIECES = 100_000
MAX_DEGREE_LIMIT = 1000
MAX_SAMPLES = 1_000_000
_TOL_FLOOR = 1e-13  # relative to the curve's size
_STAGNATION = 20  # degrees without a 1 % improvement


def _check_arguments(l0: float, l1: float, pieces: int, tol: float, method: str,
                     max_degree: int, samples: int) -> tuple[float, float, int, float, int, int]:
    try:
        l0, l1, tol = float(l0), float(l1), float(tol)
    except (TypeError, ValueError):
        raise ParameterError(f"interval [{l0!r}, {l1!r}] and tol = {tol!r} must be numbers") \
            from None
    if not (math.isfinite(l0) and math.isfinite(l1)) or not l1 > l0:
        raise ParameterError(f"interval [{l0:g}, {l1:g}]: l1 must be finite and greater "
                             "than l0")
    pieces = _check_int("pieces", pieces, 1)
    if not (math.isfinite(tol) and tol > 0):
        raise ParameterError(f"tol = {tol:g} must be positive and finite")
    if method not in METHODS:
        raise ParameterError(f"method {method!r} is not one of {', '.join(METHODS)}")
    max_degree = _check_int("max_degree", max_degree, 1)
    samples = _check_int("samples", samples, 2)
    # Limits that keep a mistyped option from running for minutes or
    # exhausting memory (the grid is samples x (degree + 1) numbers).
    for name, value, limit in (("pieces", pieces, MAX_PIECES), ("max_degree", max_degree,
                               MAX_DEGREE_LIMIT), ("samples", samples, MAX_SAMPLES)):
        if value > limit:
            raise ParameterError(f"{name} = {value} is above the limit {limit}")
    edges = np.linspace(l0, l1, pieces + 1)
    if np.any(np.diff(edges) <= 0):
        raise ParameterError(f"interval [{l0:g}, {l1:g}] is too short for {pieces} pieces")
    return l0, l1, pieces, tol, max_degree, samples


def _sample(curve: Curve, l: np.ndarray, names: Sequence[str], interval: str) -> np.ndarray:
    """Curve at l, shape (2, n), checked finite (ParameterError otherwise)."""
    with np.errstate(all="ignore"):
        values = np.asarray(curve(l), dtype=float)
    if values.shape != (2, l.size):
        raise ParameterError(f"curve must return an array of shape (2, {l.size}), "
                             f"got {values.shape}")
    bad = ~np.isfinite(values)
    if bad.any():
        row, column = np.argwhere(bad)[0]
        raise ParameterError(f"{names[row]} is not finite (or not real) at l = "
                             f"{l[column]:.6g} in piece {interval}")
    return values


# -- the degree loop ----------------------------------------------------

def _fit(method: str, degree: int, curve: Curve, l0: float, l1: float, t: np.ndarray,
         values: np.ndarray, names: Sequence[str], interval: str) -> np.ndarray:
    """Native coefficients (2, degree + 1) of one candidate piece."""
    if method == "bernstein":
        # Lemma 5.3.1: c_k = sigma(tau_i(k/N)) (Algorithm 2 prints
        # sigma_1(k/N), without tau_i: see docs/errata.md).
        nodes = l0 + (l1 - l0) * np.arange(degree + 1) / degree
        return _sample(curve, nodes, names, interval)
    if method == "bernstein-lsq":
        solution, *_ = np.linalg.lstsq(_bernstein_basis(degree, t), values.T, rcond=None)
        return solution.T
    # Chebyshev interpolation at the first-kind points of the piece.
    u = _cheb.chebpts1(degree + 1)
    return _chebyshev_interpolate(_sample(curve, (l0 + l1) / 2 + (l1 - l0) / 2 * u, names,
                                          interval))


def _approximate_piece(curve: Curve, l0: float, l1: float, tol: float, method: str,
                       max_degree: int, samples: int, names: Sequence[str]) -> Piece:
    interval = f"[{l0:.6g}, {l1:.6g}]"
    t = np.linspace(0.0, 1.0, samples)
    grid = l0 + (l1 - l0) * t
    grid[-1] = l1
    values = _sample(curve, grid, names, interval)
    u = 2.0 * t - 1.0
    error = math.inf
    scale = max(1.0, float(np.max(np.abs(values))))
    if tol < _TOL_FLOOR * scale:
        raise ParameterError(f"piece {interval}: tol = {tol:g} is below what double "
                             f"precision resolves on a curve of size {scale:.3g} "
                             f"(>= {_TOL_FLOOR * scale:.3g})")
    best, best_degree = math.inf, 0
    for degree in range(1, max_degree + 1):  # Algorithm 2: N = 1, 2, ... per piece
        coefficients = _fit(method, degree, curve, l0, l1, t, values, names, interval)
        if method in _BERNSTEIN:
            approx = _bernstein_eval(coefficients, t)
        else:
            approx = _cheb.chebval(u, coefficients.T)
        error = float(np.max(np.hypot(*(values - approx))))
        if error < tol:
            return Piece(l0, l1, degree, error, method, coefficients)
        if error < 0.99 * best:
            best, best_degree = error, degree
        elif degree - best_degree >= _STAGNATION and method != "bernstein":
            # Least squares and interpolation have hit rounding (Bernstein
            # converges slowly but steadily, like 1/N: not stagnation).
            raise ParameterError(f"piece {interval}: {method} stopped improving at error "
                                 f"{best:.4g} (degree {best_degree}), above tol = {tol:g}")
    raise ParameterError(f"piece {interval}: {method} did not reach tol = {tol:g} by "
                         f"max_degree = {max_degree} (error {error:.4g} at degree "
                         f"{max_degree})")


def approximate_curve(curve: Curve, l0: float, l1: float, *, pieces: int = 1,
                      tol: float = 0.05, method: str = "bernstein", max_degree: int = 200,
                      samples: int = 2001,
                      names: Sequence[str] = ("x", "y")) -> Approximation:
    """Approximate a curve piecewise by polynomials (Algorithm 2).

    [l0, l1] is split into ``pieces`` equal pieces I_i. On each, the
    degree N (shared by x and y) starts at 1 and is raised by 1 until
    ``max |sigma(l) - p_i(l)| < tol`` over ``samples`` equally spaced
    points of I_i, endpoints included (5.4).

    Parameters
    ----------
    curve : callable
        Vectorized sigma: parameter values, shape (n,) -> shape (2, n).
    l0, l1 : float
        Parameter interval, finite, l1 > l0.
    pieces : int, optional
        Number of equal pieces q + 1 >= 1.
    tol : float, optional
        Tolerance epsilon > 0 on the Euclidean error.
    method : {"bernstein", "bernstein-lsq", "chebyshev"}, optional
        The approximant (see the module docstring).
    max_degree : int, optional
        Highest degree tried per piece.
    samples : int, optional
        Grid points per piece for the error (>= 2); it should exceed the
        degrees many times over: the error is measured only there (and
        ``"bernstein-lsq"`` fits there).
    names : sequence of 2 str, optional
        Names of the coordinates in error messages.

    Returns
    -------
    Approximation

    Raises
    ------
    ParameterError
        For an invalid argument, a curve value that is not finite on a
        piece (naming the coordinate, l and the piece), or a piece that
        does not reach ``tol`` by ``max_degree`` (naming the piece, the
        method, the degree and the error reached).

    References
    ----------
    Thesis, Lemma 5.3.1 and Algorithm 2; (5.4).
    """
    l0, l1, pieces, tol, max_degree, samples = _check_arguments(
        l0, l1, pieces, tol, method, max_degree, samples)
    edges = np.linspace(l0, l1, pieces + 1)
    result = tuple(_approximate_piece(curve, float(a), float(b), tol, method, max_degree,
                                      samples, names)
                   for a, b in zip(edges[:-1], edges[1:]))
    return Approximation(result, tol, method, samples)


def approximate(x: str, y: str, l0: float, l1: float, *, pieces: int = 1, tol: float = 0.05,
                method: str = "bernstein", max_degree: int = 200,
                samples: int = 2001) -> Approximation:
    """Approximate the curve (x(l), y(l)) given as expressions.

    Parameters
    ----------
    x, y : str
        sigma1(l) and sigma2(l), expressions in ``l`` (the grammar of
        :mod:`controllers.expressions`, parsed without eval).
    l0, l1, pieces, tol, method, max_degree, samples
        As in :func:`approximate_curve`.

    Returns
    -------
    Approximation

    Raises
    ------
    ExpressionError
        If ``x`` or ``y`` is not an accepted expression.
    ParameterError
        As in :func:`approximate_curve`.

    Examples
    --------
    Table 5.1 of the thesis:

    >>> a = approximate("sin(l)", "l", 0, 4 * math.pi, pieces=2, tol=0.25)
    >>> a.degrees, round(a.max_error, 4)
    ((14, 14), 0.2416)
    """
    return approximate_curve(curve_from_expressions(x, y), l0, l1, pieces=pieces, tol=tol,
                             method=method, max_degree=max_degree, samples=samples)


