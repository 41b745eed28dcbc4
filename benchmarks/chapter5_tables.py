"""Thesis Tables 5.1-5.9 as we compute them, and the three approximants side by side.

Usage::

    python benchmarks/chapter5_tables.py                  # tables + methods (a few seconds)
    python benchmarks/chapter5_tables.py --figures out/   # also Figures 5.1-5.6 as PNG
    python benchmarks/chapter5_tables.py --search-cassini # redo the (a, b) search (~5 s)

Section 1 prints every table of chapter 5 next to the thesis's printed
values, with the rows that agree to the printed digits marked ``=``.
Where the thesis cannot be reproduced as printed (Tables 5.3-5.5, the
errors of 5.6, 5.8 and 5.9), the reason is in docs/errata.md ("Chapter 5").

Section 2 compares the methods of :mod:`controllers.approximation`
(degree per piece, largest error, wall time) on the curves (5.8), (5.22)
and the Cassinian oval (5.23).

The thesis never states the constants a and b of the Cassinian oval
(5.23). ``CASSINI_A``, ``CASSINI_B`` below are inferred by
:func:`search_cassini` (run with ``--search-cassini``): among the (a, b)
whose Bernstein degrees are exactly those of Tables 5.8 and 5.9, the one
whose largest errors come closest to the printed 0.2199 and 0.0480.
It is a script, not a test: nothing asserts a speed.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path as FilePath

import numpy as np


from pathfollow.controllers.approximation import (METHODS, Approximation, Piece,  # noqa: E402
                                                  approximate_curve, curve_from_expressions)
from pathfollow.plots import plot_approximation  # noqa: E402
from pathfollow.controllers.errors import ParameterError  # noqa: E402

PI = math.pi

#: Cassinian oval constants inferred by ``search_cassini()`` (see the module docstring):
#: its optimum a = 1.7443, b = 1.7678 lies on the edge of the region with the printed
#: degrees (piece 2's degree-1 error is 0.2500 there); this is a rounded point inside.
CASSINI_A = 1.745
CASSINI_B = 1.7686

CURVE_5_8 = ("sin(l)", "l")
CURVE_5_9 = ("abs(l)", "l")
CURVE_5_22 = ("2*cos(l) + cos(8*l)", "2*sin(l) + sin(8*l)")


def cassini(a: float, b: float) -> Callable[[np.ndarray], np.ndarray]:
    """The Cassinian oval (5.23): r = sqrt(M/2) (cos l, sin l).

    M = 2 a^2 cos 2l + 2 sqrt(b^4 - a^4 + a^4 cos^2 2l); for b > a one oval.
    """
    def curve(l: np.ndarray) -> np.ndarray:
        l = np.asarray(l, dtype=float)
        c2 = np.cos(2 * l)
        m = 2 * a * a * c2 + 2 * np.sqrt(b ** 4 - a ** 4 + a ** 4 * c2 ** 2)
        r = np.sqrt(m / 2)
        return np.stack([r * np.cos(l), r * np.sin(l)])
    return curve


# -- the thesis's tables ------------------------------------------------------

# (table, curve label, curve, (l0, l1), pieces, eps, printed rows (error, N))
TABLES = [
    ("5.1", "(5.8)", CURVE_5_8, (0, 4 * PI), 2, 0.25, [(0.2416, 14)] * 2),
    ("5.2", "(5.8)", CURVE_5_8, (0, 4 * PI), 2, 0.05, [(0.0497, 77)] * 2),
    ("5.3", "(5.9)", CURVE_5_9, (0, 4 * PI), 2, 0.45, [(0.4282, 6), (0.00, 1)]),
    ("5.4", "(5.9)", CURVE_5_9, (0, 4 * PI), 2, 0.15, [(0.1470, 51), (0.00, 1)]),
    ("5.5", "(5.22)", CURVE_5_22, (0, 2 * PI), 8, 0.25,
     [(0.2199, n) for n in (3, 2, 2, 3, 3, 2, 2, 3)]),
    ("5.6", "(5.22)", CURVE_5_22, (0, 2 * PI), 8, 0.05,
     [(0.0496, n) for n in (94, 96, 98, 100, 100, 98, 96, 94)]),
    ("5.8", "(5.23)", None, (0, 2 * PI), 8, 0.25,
     [(0.2199, n) for n in (3, 2, 2, 3, 3, 2, 2, 3)]),
    ("5.9", "(5.23)", None, (0, 2 * PI), 8, 0.05,
     [(0.0480, n) for n in (15, 9, 9, 15, 15, 9, 9, 15)]),
]

NOTES = {
    "5.3": "on [0, 4pi] |l| = l: a straight line on both pieces (see errata)",
    "5.4": "on [0, 4pi] |l| = l: a straight line on both pieces (see errata)",
    "5.5": "the printed table is Table 5.8 (the oval) repeated; ours is (5.22) at 0.25",
    "5.6": "caption says eps = 0.25, text and numbers 0.05; one error printed in every row",
    "5.8": f"a = {CASSINI_A}, b = {CASSINI_B} inferred (the thesis gives none)",
    "5.9": f"a = {CASSINI_A}, b = {CASSINI_B} inferred; caption says eps = 0.25",
}


def _curve(spec: tuple[str, str] | None) -> Callable[[np.ndarray], np.ndarray]:
    return cassini(CASSINI_A, CASSINI_B) if spec is None else curve_from_expressions(*spec)


def _print_table(name: str, label: str, approx: Approximation,
                 printed: Sequence[tuple[float, int]] | None, note: str = "") -> None:
    l0, l1 = approx.interval
    print(f"Table {name}: curve {label} on [{l0:.4g}, {l1:.4g}], {len(approx.pieces)} pieces, "
          f"eps = {approx.tol:g}, {approx.method}" + (f"  -- {note}" if note else ""))
    print(f"  {'i':>2}  {'partition':<19} {'ours: error':>11} {'N':>4}   "
          f"{'thesis: error':>13} {'N':>4}")
    for i, piece in enumerate(approx.pieces):
        line = f"  {i + 1:>2}  [{piece.l0:7.4f}, {piece.l1:7.4f}]  {piece.error:11.5f} " \
               f"{piece.degree:>4}"
        if printed is not None:
            error, degree = printed[i]
            same = degree == piece.degree and round(piece.error, 4) == round(error, 4)
            line += f"   {error:13.4f} {degree:>4}  {'=' if same else ''}"
        print(line)


def thesis_tables(samples: int, figures: FilePath | None) -> None:
    """Section 1: Tables 5.1-5.9, ours next to the printed values."""
    for name, label, spec, (l0, l1), pieces, eps, printed in TABLES:
        approx = approximate_curve(_curve(spec), l0, l1, pieces=pieces, tol=eps,
                                   samples=samples)
        _print_table(name, label, approx, printed, NOTES.get(name, ""))
        if name in ("5.3", "5.4"):
            # The thesis's text puts the kink l = 0 inside the first piece:
            # our illustration of it, on [-pi, 3pi] (kink at its centre; the
            # error at a kink falls like 1/sqrt(N), hence max_degree 400).
            kink = approximate_curve(_curve(spec), -PI, 3 * PI, pieces=2, tol=eps,
                                     samples=samples, max_degree=400)
            _print_table(f"{name} (kink inside piece 1)", label, kink, printed,
                         "[-pi, 3pi] for [0, 4pi]")
            # A kink at the centre of a piece of length 2.7405 gives the printed
            # degree 6 and error 0.4282, but not the 51 and 0.1470 of Table 5.4.
            short = approximate_curve(_curve(spec), -1.37025, 1.37025, tol=eps,
                                      samples=samples, max_degree=400)
            print(f"  kink at the centre of [-1.37025, 1.37025]: N = {short.degrees[0]}, "
                  f"error {short.max_error:.4f}")
            approx = kink
        if figures is not None:
            number = {"5.1": "5.1", "5.2": "5.2", "5.3": "5.3", "5.4": "5.4",
                      "5.5": "5.5a", "5.6": "5.5b", "5.8": "5.6a", "5.9": "5.6b"}[name]
            file = figures / f"figure_{number.replace('.', '_')}.png"
            plot_approximation(approx, _curve(spec), file,
                               title=f"Fig. {number}: curve {label}, eps = {eps:g}")
            print(f"  wrote {file}")
        print()


# -- the methods side by side -------------------------------------------------

def methods_side_by_side(samples: int, tolerances: Sequence[float]) -> None:
    """Section 2: degree per piece, largest error and time of each method."""
    cases = [("(5.8)", CURVE_5_8, (0, 4 * PI), 2), ("(5.22)", CURVE_5_22, (0, 2 * PI), 8),
             ("(5.23)", None, (0, 2 * PI), 8)]
    print(f"{'curve':<7} {'eps':>6}  {'method':<13} {'max error':>10} {'time s':>7}  "
          "degree per piece")
    for label, spec, (l0, l1), pieces in cases:
        curve = _curve(spec)
        for eps in tolerances:
            for method in METHODS:
                start = time.perf_counter()
                try:
                    approx = approximate_curve(curve, l0, l1, pieces=pieces, tol=eps,
                                               method=method, samples=samples)
                except ParameterError as error:
                    elapsed = time.perf_counter() - start
                    print(f"{label:<7} {eps:>6g}  {method:<13} {'-':>10} {elapsed:7.3f}  "
                          f"not reached: {error}")
                    continue
                elapsed = time.perf_counter() - start
                print(f"{label:<7} {eps:>6g}  {method:<13} {approx.max_error:10.5f} "
                      f"{elapsed:7.3f}  {' '.join(map(str, approx.degrees))}")
        print()


# -- the Cassinian constants --------------------------------------------------

_DEGREES = {0.25: (3, 2), 0.05: (15, 9)}  # Tables 5.8, 5.9: pieces 1 and 2 (the rest mirror)
_PRINTED = {0.25: 0.2199, 0.05: 0.0480}


def _cassini_errors(a: float, b: float, t: np.ndarray) -> dict[tuple[int, int], float]:
    """Bernstein errors of the oval on pieces 1, 2 at the degrees that matter.

    By the oval's symmetry in both axes, pieces 3-8 of [0, 2pi] are mirror
    images of pieces 1 and 2 and have the same degrees and errors: the
    degree pattern of the tables holds iff, on piece i, degree N - 1
    misses eps and N meets it.
    """
    curve = cassini(a, b)
    out = {}
    for piece in (0, 1):
        l0, l1 = piece * PI / 4, (piece + 1) * PI / 4
        grid = l0 + (l1 - l0) * t
        values = curve(grid)
        for eps, degrees in _DEGREES.items():
            n = degrees[piece]
            for degree in (n - 1, n):
                # Lemma 5.3.1's control points, the piece evaluated as approximate_curve does.
                control = curve(l0 + (l1 - l0) * np.arange(degree + 1) / degree)
                p = Piece(l0, l1, degree, 0.0, "bernstein", control)
                out[(piece, degree)] = float(np.max(np.hypot(*(values - p.evaluate(grid)))))
    return out


def _cassini_score(a: float, b: float, t: np.ndarray) -> float:
    """Relative distance to the printed errors; inf off the degree pattern."""
    if not b > a > 0:
        return math.inf
    errors = _cassini_errors(a, b, t)
    for eps, degrees in _DEGREES.items():
        for piece, n in enumerate(degrees):
            if not (errors[(piece, n - 1)] >= eps > errors[(piece, n)]):
                return math.inf
    # The printed value is the same in every row: compare with the
    # largest error over the pieces (piece 1's, for this oval).
    return math.hypot(*(max(errors[(0, d[0])], errors[(1, d[1])]) / _PRINTED[eps] - 1
                        for eps, d in _DEGREES.items()))


def search_cassini(samples: int = 2001, verbose: bool = True) -> tuple[float, float, float]:
    """Infer a, b of (5.23) from Tables 5.8 and 5.9.

    A coarse grid over a in [0.5, 4], b/a in (1, 1.08] finds the degree
    pattern only for a in ~[1.74, 2.06], b/a in ~[1.012, 1.029] (b just
    above a: a pinched oval); a finer grid there and a Nelder-Mead
    refinement of the relative distance of the largest errors over the
    pieces to 0.2199 and 0.0480 (infinite off the pattern) give the best
    (a, b). No (a, b) meets both printed errors: the best is ~0.5 % off.

    Returns
    -------
    (a, b, score) : tuple of float
    """
    from scipy.optimize import minimize

    coarse = np.linspace(0.0, 1.0, 501)
    t = np.linspace(0.0, 1.0, samples)
    start = time.perf_counter()
    hits = [(a, a * r) for a in np.linspace(0.5, 4.0, 36) for r in np.linspace(1.002, 1.08, 40)
            if math.isfinite(_cassini_score(a, a * r, coarse))]
    if verbose:
        print(f"coarse scan: {len(hits)} of 1440 points give the degrees of Tables 5.8/5.9 "
              f"(a in [{min(h[0] for h in hits):.3g}, {max(h[0] for h in hits):.3g}])")
    best = (math.inf, 0.0, 0.0)
    for a in np.linspace(1.7, 2.1, 41):
        for r in np.linspace(1.008, 1.032, 49):
            best = min(best, (_cassini_score(a, a * r, coarse), a, a * r))
    if verbose:
        print(f"fine grid: best a = {best[1]:.4f}, b = {best[2]:.4f}, score {best[0]:.4f}")
    result = minimize(lambda p: _cassini_score(p[0], p[1], t), best[1:], method="Nelder-Mead",
                      options={"xatol": 1e-5, "fatol": 1e-7, "initial_simplex":
                               [best[1:], (best[1] + 0.01, best[2]),
                                (best[1], best[2] + 0.002)]})
    a, b = (float(v) for v in result.x)
    if verbose:
        print(f"refined: a = {a:.5f}, b = {b:.5f}, score {result.fun:.5f} "
              f"({time.perf_counter() - start:.1f} s)")
        for name, (pa, pb) in (("refined", (a, b)), ("cached", (CASSINI_A, CASSINI_B))):
            errors = _cassini_errors(pa, pb, t)
            print(f"  {name} a = {pa:.5g}, b = {pb:.5g}: " + "; ".join(
                f"eps {eps:g}: piece 1 N = {d[0]} error {errors[(0, d[0])]:.5f} "
                f"(N - 1: {errors[(0, d[0] - 1)]:.5f}), piece 2 N = {d[1]} error "
                f"{errors[(1, d[1])]:.5f} (N - 1: {errors[(1, d[1] - 1)]:.5f})"
                for eps, d in _DEGREES.items()))
    return a, b, float(result.fun)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=2001,
                        help="grid points per piece for the error (default 2001)")
    parser.add_argument("--figures", type=FilePath, default=None,
                        help="folder for Figures 5.1-5.6 as PNG")
    parser.add_argument("--search-cassini", action="store_true",
                        help="redo the search for a, b of (5.23)")
    parser.add_argument("--tol", type=float, nargs="+", default=[0.25, 0.05, 1e-3],
                        help="tolerances of the side-by-side (default 0.25 0.05 0.001)")
    args = parser.parse_args(argv)

    if args.search_cassini:
        print("== Cassinian oval (5.23): a, b from Tables 5.8/5.9 ==")
        search_cassini(args.samples)
        print(f"(the script uses CASSINI_A = {CASSINI_A}, CASSINI_B = {CASSINI_B})\n")
    if args.figures is not None:
        args.figures.mkdir(parents=True, exist_ok=True)
    print("== Tables 5.1-5.9 (Algorithm 2, Bernstein; '=' marks rows equal to the "
          "printed digits) ==\n")
    thesis_tables(args.samples, args.figures)
    print("== Methods side by side ==\n")
    methods_side_by_side(args.samples, args.tol)
    return 0


if __name__ == "__main__":
    sys.exit(main())
