"""What the approximate TFL of thesis chapter 4 neglects, and what that does.

    python benchmarks/trailer_neglected_term.py            # everything (about 1-2 min)
    python benchmarks/trailer_neglected_term.py --quick    # smaller symbolic checks, x01 runs only
    python benchmarks/trailer_neglected_term.py --out DIR  # where the figures go
                                                           # (default results/trailer/)

Sections (findings and the printed numbers are discussed in docs/trailer.md):

1. Symbolic (exact, sympy) for the fixed-speed system (4.5) with the drift ``v`` times the
   speed column of the plant (``pathfollow.plants.trailer.columns``) and alpha = s(h(x)),
   s an undefined function and s = X^2 + Y^2 - 1: L_g alpha, L_g L_f alpha, L_g L_f^2 alpha,
   the closed form L_g L_f^2 alpha = -(v/l) sec^2(x4) tan(x3 - x5) L_f alpha, and the
   thesis's printed L_f alpha and L_g L_f^2 alpha of (4.6) against it.
2. Symbolic, dynamic extension (4.15): the decoupling matrix (4.18) is
   (1/V) [L_f pi; L_f alpha] [1, -(V^2/l) sec^2(x4) tan(x3 - x5)], V = v + x6, for any
   pi(h(x)) and alpha(h(x)): rank <= 1 everywhere, its alpha row proportional to xi2.
3. Numbers: the steady-turning point of x01 (d1, l), the Jacobian of the closed-loop
   transversal dynamics of the approximate laws (4.12)/(4.14) and (4.19) at points of the
   path-following manifold on the unit circle, and simulations of the true plant under the
   approximate laws from x01, x02 (4.3.1) and x01, x02 (4.4.1), with figures.

It is a script, not a test: nothing asserts; it prints. Needs numpy, scipy, sympy
(matplotlib for the figures, skipped if missing).
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time

import numpy as np
import sympy as sp
from scipy.integrate import solve_ivp

from pathfollow.plants.trailer import TRAILER, columns, output

# --------------------------------------------------------------------------- symbols
X5 = sp.symbols("x1:6", real=True)
X7 = sp.symbols("x1:8", real=True)
v, l, d1 = sp.symbols("v l d1", real=True, nonzero=True)
PARAMS_SYM = {"wheelbase": l, "hitch_length": d1}


def lie(h, F, xs):
    """L_F h for a scalar h and a vector field F (lists/Matrix) in the states xs."""
    return sum(sp.diff(h, xi) * Fi for xi, Fi in zip(xs, F))


def grad_symbols(expr):
    """Replace the Subs(Derivative(s(..)), ..) atoms of an undefined s by s_X, s_XY, ..."""
    rep = {}
    for sub in expr.atoms(sp.Subs):
        der = sub.expr
        fn = der.expr
        counts = [0, 0]
        for var, n in der.variable_count:
            counts[list(fn.args).index(var)] += n
        rep[sub] = sp.Symbol(f"{fn.func}_" + "X" * counts[0] + "Y" * counts[1])
    return expr.xreplace(rep)


def is_zero(expr) -> bool:
    e = sp.expand_trig(sp.expand(expr))
    return sp.simplify(e) == 0


def numerically_zero(expr, n=100, seed=3) -> bool:
    """Quick stand-in for is_zero: |expr| < 1e-9 at n random points of its free symbols."""
    syms = sorted(expr.free_symbols, key=str)
    fn = sp.lambdify(syms, expr)
    rng = np.random.default_rng(seed)
    return all(abs(fn(*rng.uniform(-1.4, 1.4, len(syms)))) < 1e-9 for _ in range(n))


def fixed_speed_fields(xs=X5, thesis_typo=False):
    """Drift f = v g_v (4.5) and g = g_omega. thesis_typo: third entry (1/l) tan x4 as printed."""
    g_v, g_w = columns(list(xs), PARAMS_SYM, sp)
    f = [v * c for c in g_v]
    if thesis_typo:
        f[2] = sp.tan(xs[3]) / l
    return f, list(g_w)


def dynamic_fields(xs=X7):
    """(4.15): V = v + x6, x6' = x7, x7' = u1 (g1 = e7), u2 the steering rate (g2 = e4)."""
    g_v, g_w = columns(list(xs[:5]), PARAMS_SYM, sp)
    V = v + xs[5]
    f = [V * c for c in g_v] + [xs[6], 0]
    g1 = [0] * 6 + [1]
    g2 = list(g_w) + [0, 0]
    return f, g1, g2


# --------------------------------------------------------------------------- section 1
def section_fixed_speed(quick: bool) -> None:
    print("=" * 78)
    print("1. Fixed speed (4.5): the neglected term L_g L_f^2 alpha, alpha = s(h(x))")
    print("=" * 78)
    x1, x2, x3, x4, x5 = X5
    f, g = fixed_speed_fields()
    s = sp.Function("s")
    px, py = output(list(X5), PARAMS_SYM, sp)
    alpha = s(px, py)
    Lf1 = lie(alpha, f, X5)
    Lf2 = lie(Lf1, f, X5)
    Lg0 = grad_symbols(lie(alpha, g, X5))
    Lg1 = grad_symbols(lie(Lf1, g, X5))
    Lg2 = grad_symbols(lie(Lf2, g, X5))
    sX, sY, sXX, sXY, sYY = sp.symbols("s_X s_Y s_XX s_XY s_YY")
    delta = x3 - x5
    e5 = (sp.cos(x5), sp.sin(x5))
    e5p = (-sp.sin(x5), sp.cos(x5))
    grad_e5 = sX * e5[0] + sY * e5[1]
    grad_e5p = sX * e5p[0] + sY * e5p[1]
    print(f"general s:  L_g alpha = {sp.simplify(Lg0)},  L_g L_f alpha = {sp.simplify(Lg1)}")
    print("  (x4 enters alpha'' only through x3' = (v/l) tan x4: relative degree >= 3 everywhere)")
    lf_claim = v * sp.cos(delta) * grad_e5
    print("  L_f alpha == v cos(x3-x5) (grad s . e5)              :",
          is_zero(grad_symbols(Lf1) - lf_claim))
    closed = -(v**2 / l) / sp.cos(x4)**2 * sp.sin(delta) * grad_e5
    print("  L_g L_f^2 alpha == -(v^2/l) sec^2 x4 sin(x3-x5) (grad s . e5):",
          is_zero(Lg2 - closed))
    c = -(v / l) / sp.cos(x4)**2 * sp.tan(delta)
    print("  L_g L_f^2 alpha == c(x) L_f alpha, c = -(v/l) sec^2 x4 tan(x3-x5):",
          is_zero(Lg2 - c * lf_claim))
    print("    grad s . e5 = (grad s(p)) . (cos x5, sin x5), e5 the trailer heading,"
          " p = h(x) the trailer axle;")
    print("    c is smooth where cos(x3 - x5) != 0 (hitch angle below 90 deg)")
    # readable L_f^2 alpha (checked numerically in quick mode, symbolically otherwise)
    H_e5 = sXX * e5[0]**2 + 2 * sXY * e5[0] * e5[1] + sYY * e5[1]**2
    lf2_claim = v**2 * (sp.cos(delta)**2 * H_e5
                        + sp.sin(delta) * sp.cos(delta) / d1 * grad_e5p
                        - sp.sin(delta) * (sp.tan(x4) / l - sp.sin(delta) / d1) * grad_e5)
    lf2 = grad_symbols(Lf2)
    if quick:
        rng = np.random.default_rng(1)
        syms = list(X5) + [v, l, d1, sX, sY, sXX, sXY, sYY]
        fa = sp.lambdify(syms, lf2 - lf2_claim)
        err = max(abs(fa(*rng.uniform(-1.5, 1.5, len(syms)))) for _ in range(200))
        print(f"  L_f^2 alpha == v^2 [cos^2 d e5'He5 + sin d cos d/d1 (grad s.e5perp)"
              f" - sin d (tan x4/l - sin d/d1)(grad s.e5)]: max |diff| at 200 random points"
              f" = {err:.1e}")
    else:
        print("  L_f^2 alpha == v^2 [cos^2 d e5'He5 + sin d cos d/d1 (grad s.e5perp)"
              " - sin d (tan x4/l - sin d/d1)(grad s.e5)], d = x3-x5:",
              is_zero(lf2 - lf2_claim))

    # unit circle
    zero = numerically_zero if quick else is_zero
    print("\nunit circle s = X^2 + Y^2 - 1 (4.4):")
    a_c = (px**2 + py**2 - 1)
    Lf1c = lie(a_c, f, X5)
    Lf2c = lie(Lf1c, f, X5)
    Lg2c = lie(Lf2c, g, X5)
    pe5 = x1 * sp.cos(x5) + x2 * sp.sin(x5) - d1           # = p . e5
    print("  L_f alpha == 2 v cos(x3-x5) (x1 cos x5 + x2 sin x5 - d1) :",
          zero(Lf1c - 2 * v * sp.cos(delta) * pe5))
    print("  L_g L_f^2 alpha == -(2 v^2/l) sec^2 x4 sin(x3-x5) (x1 cos x5 + x2 sin x5 - d1):",
          zero(Lg2c + 2 * v**2 / l / sp.cos(x4)**2 * sp.sin(delta) * pe5))
    # the thesis's printed forms
    thesis_lf = 2 * v * (x1 * sp.cos(x3) / 2 + x2 * sp.sin(x3) / 2 - d1 * sp.cos(delta)
                         + x1 * sp.cos(x3 - 2 * x5) / 2 + x2 * sp.cos(x3 - 2 * x5) / 2)
    thesis_lf_fixed = thesis_lf - v * x2 * sp.cos(x3 - 2 * x5) - v * x2 * sp.sin(x3 - 2 * x5)
    print("  thesis L_f alpha (printed, '+ x2 cos(x3 - 2x5)/2') == L_f alpha:",
          zero(thesis_lf - Lf1c),
          "; with '- x2 sin(x3 - 2x5)/2' instead:", zero(thesis_lf_fixed - Lf1c))
    P1, P2 = x1 - d1 * sp.cos(x5), x2 - d1 * sp.sin(x5)
    # (4.6) as typeset: (1/l)(v cos x3 (2 P2 - v sin x3 (2 P1))) + (v cos d (2 d1 sin x5) P1 - 2 d1 cos x5 P2)/(l d1)
    printed_literal = (v * sp.cos(x3) * (2 * P2 - v * sp.sin(x3) * 2 * P1)) / l \
        + (v * sp.cos(delta) * (2 * d1 * sp.sin(x5)) * P1 - 2 * d1 * sp.cos(x5) * P2) / (l * d1)
    printed_repaired = (v * sp.cos(x3) * 2 * P2 - v * sp.sin(x3) * 2 * P1) / l \
        + v * sp.cos(delta) * (2 * d1 * sp.sin(x5) * P1 - 2 * d1 * sp.cos(x5) * P2) / (l * d1)
    ft, gt = fixed_speed_fields(thesis_typo=True)
    Lg2_typo = lie(lie(lie(a_c, ft, X5), ft, X5), gt, X5)
    print("  (4.6) printed, parentheses repaired ((1/l)[v cos x3 2P2 - v sin x3 2P1]"
          " + v cos d [2 d1 sin x5 P1 - 2 d1 cos x5 P2]/(l d1)):")
    print("     == -(2v/l) sin(x3-x5)(p.e5)  [= cos^2(x4)/v * correct]      :",
          zero(printed_repaired + 2 * v / l * sp.sin(delta) * pe5))
    print("     == L_g L_f^2 alpha in the thesis's own (4.5) (x3' = tan(x4)/l), at x4 = 0:",
          zero((Lg2_typo - printed_repaired).subs(x4, 0)))
    rng = np.random.default_rng(7)
    syms = list(X5) + [v, l, d1]
    fl, fr, fc = (sp.lambdify(syms, e) for e in (printed_literal, printed_repaired, Lg2c))
    print("  at random states (v, l, d1 random too):  literal (4.6) | repaired | correct")
    for _ in range(3):
        z = list(rng.uniform(-1, 1, 5)) + list(rng.uniform(0.2, 1.5, 3))
        print(f"     {fl(*z):+10.5f}  {fr(*z):+10.5f}  {fc(*z):+10.5f}")
    print("  where L_g L_f^2 alpha = 0: sin(x3 - x5) = 0 (car and trailer aligned) OR"
          " p.e5 = 0 <=> xi2 = L_f alpha = 0\n  (the trailer moves tangent to the level set of s"
          " through it); the thesis's x3 = x5 = 0 is a special case of the first.")


# --------------------------------------------------------------------------- section 2
def section_dynamic(quick: bool) -> None:
    print()
    print("=" * 78)
    print("2. Dynamic extension (4.15): the decoupling matrix (4.18)")
    print("=" * 78)
    zero = numerically_zero if quick else is_zero
    if quick:
        print("  (--quick: identities checked at 100 random points, not simplified)")
    x1, x2, x3, x4, x5, x6, x7 = X7
    f, g1, g2 = dynamic_fields()
    s, q = sp.Function("s"), sp.Function("q")
    px, py = output(list(X7[:5]), PARAMS_SYM, sp)
    V = v + x6
    delta = x3 - x5
    e5 = (sp.cos(x5), sp.sin(x5))
    # (L_f h / V) [1, -(V^2/l) sec^2 x4 tan d], written without tan (cos d cancels):
    row_factor = [sp.cos(delta), -(V**2 / l) / sp.cos(x4)**2 * sp.sin(delta)]
    rows_of = {}
    for name, fn in (("alpha = s(h(x))", s), ("pi = q(h(x))", q)):
        h = fn(px, py)
        Lf1 = lie(h, f, X7)
        Lf2 = lie(Lf1, f, X7)
        rows = [grad_symbols(lie(Lf2, gi, X7)) for gi in (g1, g2)]
        low = [grad_symbols(lie(e, gi, X7)) for e in (h, Lf1) for gi in (g1, g2)]
        gX, gY = sp.symbols(f"{fn}_X {fn}_Y")
        lf = V * sp.cos(delta) * (gX * e5[0] + gY * e5[1])
        print(f"  {name}: (4.17) L_g1,2 of it and of L_f of it all zero:",
              all(zero(e) for e in low),
              "; L_f = V cos(x3-x5) (grad . e5):", zero(grad_symbols(Lf1) - lf))
        grad_e5 = gX * e5[0] + gY * e5[1]
        ok = [zero(r - grad_e5 * rf) for r, rf in zip(rows, row_factor)]
        print(f"     [L_g1 L_f^2, L_g2 L_f^2] == (L_f/V) [1, -(V^2/l) sec^2 x4 tan(x3-x5)]:",
              all(ok))
        rows_of[fn] = rows
    det = rows_of[q][0] * rows_of[s][1] - rows_of[q][1] * rows_of[s][0]
    print("  det D(4.18) (pi row first) == 0 identically, for any s and q:", zero(det))
    print("  => D(4.18) = (1/V) [eta2; xi2] [1, -(V^2/l) sec^2 x4 tan(x3-x5)],"
          " eta2 = L_f pi, xi2 = L_f alpha:")
    print("     det D(4.18) = 0 at EVERY state (rank 1 wherever eta2 or xi2 != 0);"
          " the alpha row is xi2 times a smooth row,\n     zero on {xi2 = 0} (which contains"
          " the path-following manifold), not only 'on the curve'.")
    print("     Reason: the inputs enter the trailer axle's acceleration only along e5:"
          "  p'' = (x7 cos d - V sin d d') e5 + (V cos d) x5' e5perp.")


# --------------------------------------------------------------------------- numerics
def steady_turning(d1v: float, lv: float, angle: float = 0.0, radius: float = 1.0):
    """State on the path-following manifold of the circle: trailer axle at angle, heading CCW."""
    x5 = angle + math.pi / 2
    delta = math.atan(d1v / radius)
    x4 = math.atan(lv / math.hypot(radius, d1v))
    px, py = radius * math.cos(angle), radius * math.sin(angle)
    return np.array([px + d1v * math.cos(x5), py + d1v * math.sin(x5), x5 + delta, x4, x5])


def section_parameters() -> None:
    print()
    print("=" * 78)
    print("3a. Parameters: which d1, l put x01 on the path-following manifold")
    print("=" * 78)
    x01 = (1.00, 0.10, 1.67, 0.10, 1.57)
    x01d = (1.000, 0.1000, 1.6705, 0.1042, 1.5708)
    print("  trailer axle on the unit circle at (1, 0), heading x5 = pi/2 needs x2 = d1 sin x5:"
          " d1 = 0.1")
    print("  steady turning on radius R (trailer): tan(x3 - x5) = d1/R, tan x4 = l/sqrt(R^2 + d1^2)")
    for name, x in (("x01 (4.3.1)", x01), ("x01 (4.4.1)", x01d)):
        d1_fit = math.tan(x[2] - x[4])
        l_fit = math.tan(x[3]) * math.hypot(1.0, 0.1)
        p = output(x, {"wheelbase": 0.1, "hitch_length": 0.1})
        print(f"  {name}: trailer axle {p[0]:.6f}, {p[1]:.6f} (|p| = {math.hypot(*p):.6f}),"
              f" d1 from hitch angle = {d1_fit:.4f}, l from x4 = {l_fit:.4f}")
    st = steady_turning(0.1, 0.1)
    print(f"  with d1 = l = 0.1 the exact manifold point at (1, 0) is x = "
          f"({st[0]:.4f}, {st[1]:.4f}, {st[2]:.4f}, {st[3]:.4f}, {st[4]:.4f})")
    print("  the same point is on the manifold for either sign of v: the trailer moves"
          " counter-clockwise for v > 0, clockwise for v < 0 (car reversing)")


class ATFL:
    """The approximate law (4.12), (4.14) for the unit circle, lambdified."""

    def __init__(self, k, thesis_typo=False):
        f, g = fixed_speed_fields(thesis_typo=thesis_typo)
        px, py = output(list(X5), PARAMS_SYM, sp)
        a = px**2 + py**2 - 1
        xis = [a]
        for _ in range(4):
            xis.append(lie(xis[-1], f, X5))
        lgl3 = lie(xis[3], g, X5)
        lgl2 = lie(xis[2], g, X5)
        pi_ = sp.atan2(py, px)
        args = list(X5) + [v, l, d1]
        self.k = np.asarray(k, float)
        self._xi = sp.lambdify(args, xis[:4], cse=True)
        self._lf4 = sp.lambdify(args, xis[4], cse=True)
        self._lgl3 = sp.lambdify(args, lgl3, cse=True)
        self._lgl2 = sp.lambdify(args, lgl2, cse=True)
        T = sp.Matrix([pi_] + xis[:4])
        self._dT = sp.lambdify(args, T.jacobian(X5), cse=True)

    def xi(self, x, p):
        return np.array(self._xi(*x, *p))

    def u(self, x, p):
        xi = self.xi(x, p)
        return (-self._lf4(*x, *p) + self.k @ xi) / self._lgl3(*x, *p)

    def neglected(self, x, p):
        return self._lgl2(*x, *p)


def plant_rhs(x, v_cmd, omega, d1v, lv):
    g_v, g_w = columns(x, {"wheelbase": lv, "hitch_length": d1v})
    return [v_cmd * a + omega * b for a, b in zip(g_v, g_w)]


def transversal_jacobian(xi_dot, dT, x, h=1e-6):
    """d(xi')/d(xi) at x on the manifold: Jacobian in x times the xi-columns of dT^-1."""
    n = len(x)
    J = np.zeros((len(xi_dot(x)), n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = h
        J[:, j] = (np.asarray(xi_dot(x + e)) - np.asarray(xi_dot(x - e))) / (2 * h)
    Tinv = np.linalg.inv(dT(x))
    return J @ Tinv


def gains_poles(poles):
    """k_i < 0 of (4.14) for v_t = k1 xi1 + ... + kn xin with the chain's poles."""
    c = np.poly(poles)             # s^n + c1 s^(n-1) + ... + cn
    return -c[1:][::-1]            # k1 = -cn, ..., kn = -c1


def section_atfl(args) -> None:
    print()
    print("=" * 78)
    print("3b. Approximate TFL (4.12)/(4.14), unit circle, d1 = l = 0.1")
    print("=" * 78)
    d1v, lv, vv = 0.1, 0.1, args.v
    k = gains_poles([-2.0] * 4)
    print(f"  v = {vv}, gains (4.14) k = {tuple(float(z) for z in k)} (poles of the chain at -2)")
    t0 = time.perf_counter()
    law = ATFL(k)
    print(f"  (law set up in {time.perf_counter() - t0:.1f} s)")
    p = (vv, lv, d1v)

    # Jacobian of the closed-loop transversal dynamics on the manifold
    def F(x):
        return np.array(plant_rhs(x, vv, law.u(x, p), d1v, lv))

    def xi_dot(x):
        return law._dT(*x, *p)[1:] @ F(x)

    print("  closed-loop transversal Jacobian d(xi')/d(xi) on the manifold (true plant):")
    for ang in (0.0, 1.0, 2.5):
        xs = steady_turning(d1v, lv, ang)
        A = transversal_jacobian(xi_dot, lambda z: law._dT(*z, *p), xs)[:, 1:]
        ev = np.linalg.eigvals(A)
        c_star = -(vv / lv) / math.cos(xs[3])**2 * math.tan(xs[2] - xs[4])
        print(f"    angle {ang:.1f}: |xi| = {np.abs(law.xi(xs, p)).max():.1e}, u* = "
              f"{law.u(xs, p):+.1e}, c* = {c_star:+.3f}, A[2,1] - c* u* = "
              f"{A[2, 1] - c_star * law.u(xs, p):+.1e}, eig = "
              + ", ".join(f"{z.real:+.3f}{z.imag:+.3f}j" for z in ev))
    print("    => the linearization is the nominal chain with (4.14): all eigenvalues at -2"
          " (up to the\n       1e-3 splitting of a 4-fold root): locally exponentially stable")

    starts = {"x01": (1.00, 0.10, 1.67, 0.10, 1.57), "x02": (1.20, 0.10, 1.67, 0.10, 1.57)}
    # (v, law built on the printed (4.5)?, starts)
    configs = [(vv, False, ("x01",) if args.quick else ("x01", "x02"))]
    if not args.quick:
        configs += [(-vv, False, ("x01", "x02")), (0.5, True, ("x01",))]
    runs = {}
    for vc, typo, names in configs:
        pc = (vc, lv, d1v)
        lw = ATFL(k, thesis_typo=True) if typo else law
        for name in names:
            sol = simulate_atfl(lw, starts[name], pc, args.t_atfl, d1v, lv, vc)
            runs[(name, vc, typo)] = sol
            label = f"v = {vc:+g}, from {name}" + (
                ", law built on the printed (4.5) [x3' = tan(x4)/l]" if typo else "")
            report_atfl(label, sol, law, pc)
    plot_atfl(runs, args.out, law)


def simulate_atfl(law, x0, p, T, d1v, lv, vv):
    def rhs(t, x):
        return plant_rhs(x, vv, law.u(x, p), d1v, lv)
    t_eval = np.linspace(0, T, int(T * 50) + 1)
    sol = solve_ivp(rhs, (0, T), np.asarray(x0, float), t_eval=t_eval, rtol=1e-10,
                    atol=1e-12, method="LSODA")
    return sol


def report_atfl(name, sol, law, p):
    xs = sol.y.T
    xi = np.array([law.xi(x, p) for x in xs])
    pts = np.array([output(x, {"wheelbase": p[1], "hitch_length": p[2]}) for x in xs])
    dist = np.abs(np.hypot(pts[:, 0], pts[:, 1]) - 1)
    negl = np.array([law.neglected(x, p) for x in xs])
    T = sol.t[-1]
    late = sol.t >= min(10.0, T / 2)
    print(f"  {name}: status {sol.status}, t_end = {T:g}")
    print(f"     |xi| at t=0: {np.abs(xi[0]).max():.2e}; max |xi_i| at the end: "
          + ", ".join(f"{z:.1e}" for z in np.abs(xi[-1])))
    print(f"     path distance | |p| - 1 |: at t=0 {dist[0]:.2e}, max over all {dist.max():.3e},"
          f" max for t >= {sol.t[late][0]:g}: {dist[late].max():.2e}, at the end {dist[-1]:.1e}")
    print(f"     neglected L_g L_f^2 alpha: max |.| {np.abs(negl).max():.2e}, at the end"
          f" {abs(negl[-1]):.1e}; steering: max |phi| = {np.abs(xs[:, 3]).max():.3f} rad")


def plot_atfl(runs, out, law):
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("  (matplotlib missing: no figures)")
        return
    os.makedirs(out, exist_ok=True)
    for (name, vv, typo), sol in runs.items():
        law_label = "printed (4.5) in the law" if typo else "correct model"
        xs = sol.y.T
        pts = np.array([output(x, {"wheelbase": 0.1, "hitch_length": 0.1}) for x in xs])
        fig, ax = plt.subplots(1, 2, figsize=(11, 4.8))
        draw_on_circle(ax[0], xs, pts)
        ax[0].set_title(f"ATFL from {name}, v = {vv} ({law_label})")
        xi = np.array([law.xi(x, (vv, 0.1, 0.1)) for x in xs])
        for i in range(4):
            ax[1].semilogy(sol.t, np.abs(xi[:, i]) + 1e-16, label=f"|xi{i + 1}|")
        ax[1].set_xlabel("t [s]")
        ax[1].legend()
        ax[1].set_title("transversal states (log scale)")
        tag = ("fwd" if vv > 0 else "rev") + (f"_v{vv:g}_printed45" if typo else "")
        fn = os.path.join(out, f"atfl_{tag}_{name}.png")
        fig.tight_layout()
        fig.savefig(fn, dpi=110)
        plt.close(fig)
        print(f"  figure: {fn}")


# --------------------------------------------------------------------------- ADTFL
class ADTFL:
    """Approximate dynamic TFL (4.15)-(4.19) on the unit circle, pi = angle (4.9)."""

    def __init__(self, k, kt):
        f, g1, g2 = dynamic_fields()
        px, py = output(list(X7[:5]), PARAMS_SYM, sp)
        a = px**2 + py**2 - 1
        pi_ = sp.atan2(py, px)
        xis = [a]
        for _ in range(4):
            xis.append(lie(xis[-1], f, X7))
        etas = [pi_]
        for _ in range(3):
            etas.append(lie(etas[-1], f, X7))
        D = sp.Matrix([[lie(etas[2], g1, X7), lie(etas[2], g2, X7)],
                       [lie(xis[3], g1, X7), lie(xis[3], g2, X7)]])
        D18 = sp.Matrix([[lie(xis[2], g1, X7), lie(xis[2], g2, X7)]])
        args = list(X7) + [v, l, d1]
        self.k = np.asarray(k, float)
        self.kt = np.asarray(kt, float)
        self._all = sp.lambdify(args, [xis[:4], etas[1:3], xis[4], etas[3], D, D18], cse=True)
        T = sp.Matrix([etas[0], etas[1], etas[2]] + xis[:4])
        self._dT = sp.lambdify(args, T.jacobian(X7), cse=True)

    def evaluate(self, x, p, ref):
        xi, eta, lf4a, lf3p, D, D18 = self._all(*x, *p)
        xi = np.asarray(xi, float)
        v_t = self.k @ xi
        v_par = -self.kt[0] * (eta[0] - ref) - self.kt[1] * eta[1]
        u = np.linalg.solve(np.asarray(D, float), [-lf3p + v_par, -lf4a + v_t])
        return u, xi, np.asarray(eta, float), np.asarray(D18, float).ravel(), np.linalg.det(D)


def section_adtfl(args) -> None:
    print()
    print("=" * 78)
    print("3c. Approximate dynamic TFL (4.15)-(4.19), unit circle, d1 = l = 0.1")
    print("=" * 78)
    d1v, lv = 0.1, 0.1
    k = gains_poles([-2.0] * 4)
    kt = (4.0, 4.0)      # eta2' = eta3, eta3' = -4 (eta2 - ref) - 4 eta3: poles -2, -2
    t0 = time.perf_counter()
    law = ADTFL(k, kt)
    print(f"  gains: transversal k = {tuple(float(z) for z in k)}, tangential"
          f" v_par = -{kt[0]} (eta2 - ref) - {kt[1]} eta3 (law set up in"
          f" {time.perf_counter() - t0:.1f} s)")
    readings = {
        "A (reverse)": dict(v_nom=-0.3, refs=(-0.2, -0.4)),
        "B (forward, CCW)": dict(v_nom=0.1, refs=(0.2, 0.4)),
    }
    # Jacobian on the manifold (reading A, eta2 = ref)
    for rname, rd in readings.items():
        p = (rd["v_nom"], lv, d1v)
        V = rd["refs"][0] / math.cos(math.atan(d1v))       # |p'| = V cos d = eta2 on R = 1
        xs = np.concatenate([steady_turning(d1v, lv, 0.7), [V - rd["v_nom"], 0.0]])
        u, xi, eta, d18, det = law.evaluate(xs, p, rd["refs"][0])

        def F(x, p=p, rd=rd):
            uu = law.evaluate(x, p, rd["refs"][0])[0]
            fv, g1, g2 = dyn_rhs_parts(x, p)
            return fv + g1 * uu[0] + g2 * uu[1]

        def sub_dot(x, p=p):
            return law._dT(*x, *p)[1:] @ F(x)      # (eta2, eta3, xi1..xi4)'

        J = transversal_jacobian(sub_dot, lambda z, p=p: law._dT(*z, *p), xs)[:, 1:]
        ev = np.linalg.eigvals(J)
        print(f"  reading {rname}: on the manifold (V = {V:.4f}): |xi| = {np.abs(xi).max():.1e},"
              f" u* = ({u[0]:+.1e}, {u[1]:+.1e}), row (4.18) of alpha = ({d18[0]:+.1e},"
              f" {d18[1]:+.1e}), det D(4.19) = {det:+.4f}")
        print("     Jacobian of (eta2, eta3, xi)' in (eta2, eta3, xi): eig = "
              + ", ".join(f"{z.real:+.3f}{z.imag:+.3f}j" for z in ev))
    dets = []
    for Vc in (0.4, 0.2, 0.01, -0.2):
        xs = np.concatenate([steady_turning(d1v, lv, 0.7), [Vc - 0.1, 0.0]])
        dets.append(law.evaluate(xs, (0.1, lv, d1v), 0.0)[4] / Vc**3)
    print("  det D(4.19) / V^3 on the manifold at V = 0.4, 0.2, 0.01, -0.2: "
          + ", ".join(f"{z:.4f}" for z in dets) + "  (so det ~ V^3: singular at V = 0)")
    starts = {"x01": (1.000, 0.1000, 1.6705, 0.1042, 1.5708, 0.1000, 0.0000),
              "x02": (1.100, 0.1000, 1.6705, 0.1042, 1.5708, 0.1000, 0.0000)}
    runs = {}
    for rname, rd in readings.items():
        for name, x0 in starts.items():
            if args.quick and (name == "x02" or rname.startswith("B")):
                continue
            runs[(rname, name)] = simulate_adtfl(law, x0, rd, args.t_adtfl, lv, d1v)
            report_adtfl(f"reading {rname}, v_nominal = {rd['v_nom']}, from {name}",
                         runs[(rname, name)], rd)
    plot_adtfl(runs, readings, args.out)


def dyn_rhs_parts(x, p):
    vn, lv, d1v = p
    g_v, g_w = columns(x[:5], {"wheelbase": lv, "hitch_length": d1v})
    V = vn + x[5]
    fv = np.array([V * a for a in g_v] + [x[6], 0.0])
    g1 = np.array([0.0] * 6 + [1.0])
    g2 = np.array(list(g_w) + [0.0, 0.0], float)
    return fv, g1, g2


def simulate_adtfl(law, x0, rd, T, lv, d1v):
    p = (rd["v_nom"], lv, d1v)
    ts, ys, logs = [], [], []
    x = np.asarray(x0, float)
    for (ta, tb), ref in zip(((0.0, 20.0), (20.0, T)), rd["refs"]):
        def rhs(t, z, ref=ref):
            u = law.evaluate(z, p, ref)[0]
            fv, g1, g2 = dyn_rhs_parts(z, p)
            return fv + g1 * u[0] + g2 * u[1]
        t_eval = np.linspace(ta, tb, int((tb - ta) * 20) + 1)
        sol = solve_ivp(rhs, (ta, tb), x, t_eval=t_eval, rtol=1e-9, atol=1e-11, method="LSODA")
        ts.append(sol.t)
        ys.append(sol.y.T)
        logs += [(law.evaluate(z, p, ref), ref) for z in sol.y.T]
        x = sol.y[:, -1]
        if sol.status != 0:
            break
    return dict(t=np.concatenate(ts), x=np.concatenate(ys), logs=logs, p=p)


def report_adtfl(name, run, rd):
    t, xs = run["t"], run["x"]
    xi = np.array([lg[0][1] for lg in run["logs"]])
    eta = np.array([lg[0][2] for lg in run["logs"]])
    ref = np.array([lg[1] for lg in run["logs"]])
    d18 = np.array([lg[0][3] for lg in run["logs"]])
    det = np.array([lg[0][4] for lg in run["logs"]])
    pts = np.array([output(x[:5], {"wheelbase": 0.1, "hitch_length": 0.1}) for x in xs])
    dist = np.abs(np.hypot(pts[:, 0], pts[:, 1]) - 1)
    late = (t >= 10.0)
    V = run["p"][0] + xs[:, 5]
    print(f"  {name}: t_end = {t[-1]:g}")
    print(f"     max |xi_i| at the end: " + ", ".join(f"{z:.1e}" for z in np.abs(xi[-1]))
          + f"; path distance: at t=0 {dist[0]:.2e}, max {dist.max():.3e},"
          f" max for t >= 10: {dist[late].max():.2e}")
    for ta, tb in ((15, 20), (35, 40)):
        m = (t >= ta) & (t < tb - 1e-9)
        if m.any():
            print(f"     t in [{ta}, {tb}]: eta2 - ref max |.| = {np.abs(eta[m, 0] - ref[m]).max():.1e}"
                  f", V = v_nominal + zeta1 in [{V[m].min():+.4f}, {V[m].max():+.4f}]")
    print(f"     speed V in [{V.min():+.3f}, {V.max():+.3f}] (never 0: {np.all(np.sign(V) == np.sign(V[0]))}),"
          f" min |det D(4.19)| = {np.abs(det).min():.3e}, max |alpha row of (4.18)| ="
          f" {np.abs(d18).max():.2e}")


def plot_adtfl(runs, readings, out):
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return
    os.makedirs(out, exist_ok=True)
    for (rname, name), run in runs.items():
        t, xs = run["t"], run["x"]
        pts = np.array([output(x[:5], {"wheelbase": 0.1, "hitch_length": 0.1}) for x in xs])
        eta = np.array([lg[0][2] for lg in run["logs"]])
        ref = np.array([lg[1] for lg in run["logs"]])
        xi = np.array([lg[0][1] for lg in run["logs"]])
        fig, ax = plt.subplots(1, 3, figsize=(15, 4.6))
        draw_on_circle(ax[0], xs, pts)
        ax[0].set_title(f"ADTFL, reading {rname}, from {name}")
        ax[1].plot(t, eta[:, 0], label="eta2")
        ax[1].plot(t, ref, "k--", label="eta2_ref")
        ax[1].set_xlabel("t [s]")
        ax[1].legend()
        ax[1].set_title("speed along the path")
        for i in range(4):
            ax[2].semilogy(t, np.abs(xi[:, i]) + 1e-16, label=f"|xi{i + 1}|")
        ax[2].legend()
        ax[2].set_xlabel("t [s]")
        ax[2].set_title("transversal states")
        tag = rname.split()[0]
        fn = os.path.join(out, f"adtfl_{tag}_{name}.png")
        fig.tight_layout()
        fig.savefig(fn, dpi=110)
        plt.close(fig)
        print(f"  figure: {fn}")


def draw_on_circle(ax, xs, pts) -> None:
    """The unit circle, the trailer axle's and the car's rear axle's paths."""
    th = np.linspace(0, 2 * np.pi, 400)
    ax.plot(np.cos(th), np.sin(th), "k--", lw=0.8, label="path")
    ax.plot(pts[:, 0], pts[:, 1], label="trailer axle")
    ax.plot(xs[:, 0], xs[:, 1], lw=0.8, label="car rear axle")
    ax.set_aspect("equal")
    ax.legend()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smoke run (< 30 s)")
    ap.add_argument("--out", default="results/trailer", help="figure folder")
    ap.add_argument("--v", type=float, default=1.0, help="fixed speed of the ATFL runs")
    ap.add_argument("--t-atfl", type=float, default=30.0)
    ap.add_argument("--t-adtfl", type=float, default=40.0)
    args = ap.parse_args(argv)
    if args.quick:
        args.t_atfl, args.t_adtfl = min(args.t_atfl, 12.0), min(args.t_adtfl, 22.0)
    assert TRAILER.states == ("x", "y", "theta", "phi", "theta_trailer")
    t0 = time.perf_counter()
    for section in (lambda: section_fixed_speed(args.quick), lambda: section_dynamic(args.quick),
                    section_parameters, lambda: section_atfl(args), lambda: section_adtfl(args)):
        t1 = time.perf_counter()
        section()
        print(f"  [{time.perf_counter() - t1:.1f} s]")
    print(f"\n(total {time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
