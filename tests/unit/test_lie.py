"""Lie derivatives and the transversal chain against the thesis's hand-derived forms.

Unicycle at fixed speed on the unit circle (thesis section 2.1) and the car
at fixed speed (3.29) with a general path function s (3.10). The drift and
input fields are taken from the plant models themselves
(``columns(..., lib=sympy)``), so these tests also pin the controllers'
symbolic model to the plant's.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
import sympy
from sympy.core.function import AppliedUndef

from pathfollow.controllers.lie import lie_derivative, transversal_chain
from pathfollow.plants import CAR, UNICYCLE

x1, x2, x3, x4 = sympy.symbols("x y theta phi", real=True)
v = sympy.Symbol("v", real=True, nonzero=True)
l = sympy.Symbol("l", positive=True)


def unicycle_fields(speed):
    g_v, g_omega = UNICYCLE.columns((x1, x2, x3), {}, sympy)
    return [speed * c for c in g_v], list(g_omega)


def car_fields(speed, wheelbase):
    g_v, g_omega = CAR.columns((x1, x2, x3, x4), {"wheelbase": wheelbase}, sympy)
    return [speed * c for c in g_v], list(g_omega)


def is_zero(expr):
    return sympy.simplify(expr) == 0


# ---------------------------------------------------------------------------
# lie_derivative
# ---------------------------------------------------------------------------
def test_lie_derivative_is_gradient_dot_field():
    states = (x1, x2, x3)
    expr = x1 ** 2 * sympy.sin(x3) + x2
    field = [x2, -x1, x1 * x2]
    expected = 2 * x1 * sympy.sin(x3) * x2 + 1 * (-x1) + x1 ** 2 * sympy.cos(x3) * x1 * x2
    assert is_zero(lie_derivative(expr, field, states) - expected)


def test_lie_derivative_of_constant_field_is_directional_derivative():
    states = (x1, x2)
    assert lie_derivative(sympy.exp(x1) * x2, [0, 1], states) == sympy.exp(x1)
    assert lie_derivative(x1 * x2, [0, 0], states) == 0


# ---------------------------------------------------------------------------
# unicycle on the unit circle (thesis 2.1)
# ---------------------------------------------------------------------------
ALPHA_CIRCLE = x1 ** 2 + x2 ** 2 - 1
LF_ALPHA = 2 * v * (x1 * sympy.cos(x3) + x2 * sympy.sin(x3))
LF2_ALPHA = 2 * v ** 2
LGLF_ALPHA = 2 * v * (x2 * sympy.cos(x3) - x1 * sympy.sin(x3))


def test_unicycle_circle_symbolic():
    f, g = unicycle_fields(v)
    states = (x1, x2, x3)
    assert lie_derivative(ALPHA_CIRCLE, g, states) == 0  # relative degree > 1
    lf = lie_derivative(ALPHA_CIRCLE, f, states)
    assert is_zero(lf - LF_ALPHA)
    assert is_zero(lie_derivative(lf, f, states) - LF2_ALPHA)
    assert is_zero(lie_derivative(lf, g, states) - LGLF_ALPHA)


def test_unicycle_circle_chain_symbolic():
    # The chain is compiled with modules="math": v must be a number there,
    # so the symbolic check uses a rational speed.
    speed = sympy.Rational(7, 10)
    f, g = unicycle_fields(speed)
    chain = transversal_chain(ALPHA_CIRCLE, f, g, (x1, x2, x3), 2)
    assert len(chain.xi) == 2
    assert is_zero(chain.xi[0] - ALPHA_CIRCLE)
    assert is_zero(chain.xi[1] - LF_ALPHA.subs(v, speed))
    assert is_zero(chain.lf_r - LF2_ALPHA.subs(v, speed))
    assert is_zero(chain.lg_lf - LGLF_ALPHA.subs(v, speed))


@pytest.mark.parametrize("speed", [1.0, -0.6])
def test_unicycle_circle_chain_numeric(speed):
    f, g = unicycle_fields(speed)
    extra = (sympy.diff(ALPHA_CIRCLE, x1), x1 * x2)
    chain = transversal_chain(ALPHA_CIRCLE, f, g, (x1, x2, x3), 2, extra=extra)
    forms = [e.subs(v, speed) for e in (ALPHA_CIRCLE, LF_ALPHA, LF2_ALPHA, LGLF_ALPHA)]
    exact = sympy.lambdify((x1, x2, x3), [*forms, *extra], modules="math")
    rng = np.random.default_rng(3)
    for _ in range(50):
        point = rng.uniform([-2, -2, -math.pi], [2, 2, math.pi])
        got = chain.function(*point)
        want = exact(*point)
        assert len(got) == 2 + 2 + len(extra)
        np.testing.assert_allclose(np.asarray(got, dtype=float), want, rtol=1e-13, atol=1e-13)


# ---------------------------------------------------------------------------
# car at fixed speed (3.29), general s: (3.10) with x5 = 0
# ---------------------------------------------------------------------------
S = sympy.Function("s")
ALPHA_GENERAL = S(x1, x2)
SX, SY = sympy.diff(ALPHA_GENERAL, x1), sympy.diff(ALPHA_GENERAL, x2)


def car_decoupling(speed, wheelbase, sx, sy):
    """Thesis (3.10), first line, x5 = 0: (v^2/l)(s_y cos x3 - s_x sin x3) sec^2 x4."""
    return speed ** 2 / wheelbase * (sy * sympy.cos(x3) - sx * sympy.sin(x3)) \
        * sympy.sec(x4) ** 2


def test_car_relative_degree_general_s():
    f, g = car_fields(v, l)
    states = (x1, x2, x3, x4)
    lf = lie_derivative(ALPHA_GENERAL, f, states)
    lf2 = lie_derivative(lf, f, states)
    assert lie_derivative(ALPHA_GENERAL, g, states) == 0
    assert is_zero(lie_derivative(lf, g, states))
    assert is_zero(lf - v * (SX * sympy.cos(x3) + SY * sympy.sin(x3)))
    assert is_zero(lie_derivative(lf2, g, states) - car_decoupling(v, l, SX, SY))
    # Non-trivial: the decoupling term is not identically zero.
    assert not is_zero(lie_derivative(lf2, g, states))


CONCRETE_S = x1 ** 3 - sympy.sin(x2) + x1 * x2 / 3


@pytest.mark.parametrize("speed, wheelbase", [(1.0, 1.0), (-0.8, 0.5)])
def test_car_chain_concrete_s(speed, wheelbase):
    f, g = car_fields(speed, wheelbase)
    states = (x1, x2, x3, x4)
    chain = transversal_chain(CONCRETE_S, f, g, states, 3)
    sx, sy = sympy.diff(CONCRETE_S, x1), sympy.diff(CONCRETE_S, x2)
    expected = car_decoupling(sympy.nsimplify(speed), sympy.nsimplify(wheelbase), sx, sy)
    assert len(chain.xi) == 3
    assert is_zero(chain.lg_lf - expected)
    # numerically, through the compiled function
    want = sympy.lambdify(states, expected, modules="math")
    want_xi2 = sympy.lambdify(states, speed * (sx * sympy.cos(x3) + sy * sympy.sin(x3)),
                              modules="math")
    rng = np.random.default_rng(5)
    for _ in range(50):
        point = rng.uniform([-2, -2, -math.pi, -1.3], [2, 2, math.pi, 1.3])
        values = chain.function(*point)
        assert len(values) == 5
        assert values[0] == pytest.approx(float(CONCRETE_S.subs(dict(zip(states, point)))),
                                          rel=1e-13, abs=1e-13)
        assert values[1] == pytest.approx(want_xi2(*point), rel=1e-12, abs=1e-12)
        assert values[4] == pytest.approx(want(*point), rel=1e-12, abs=1e-12)


def test_car_chain_lf3_by_finite_differences():
    """L_f^3 alpha is the derivative of xi3 along the drift."""
    speed, wheelbase = 0.9, 0.7
    f, g = car_fields(speed, wheelbase)
    states = (x1, x2, x3, x4)
    chain = transversal_chain(CONCRETE_S, f, g, states, 3)
    drift = sympy.lambdify(states, f, modules="math")
    rng = np.random.default_rng(9)
    for _ in range(20):
        point = rng.uniform([-2, -2, -math.pi, -1.0], [2, 2, math.pi, 1.0])
        direction = np.array(drift(*point), dtype=float)
        eps = 1e-5
        up = chain.function(*(point + eps * direction))[2]
        down = chain.function(*(point - eps * direction))[2]
        lf3 = chain.function(*point)[3]
        assert (up - down) / (2 * eps) == pytest.approx(lf3, rel=1e-6, abs=1e-6)


# ---------------------------------------------------------------------------
# the derivatives are SymPy's, each distinct subexpression differentiated once
# ---------------------------------------------------------------------------
def sympy_lie_derivative(expr, field, states):
    """The Lie derivative by ``sympy.diff`` itself, DiracDelta terms dropped."""
    terms = []
    for x, fx in zip(states, field):
        if fx != 0:
            d = sympy.diff(expr, x)
            terms.append(d.replace(sympy.DiracDelta, lambda *args: 0) * fx)
    return sympy.Add(*terms)


@pytest.mark.parametrize("plant, degrees, extension", [
    ("car", [3], 0), ("trailer", [3], 0), ("car", [2, 3], 1)])
def test_the_chains_of_the_laws_models_are_sympys_diff_term_for_term(plant, degrees, extension):
    """The trailer's and the car's models with the signed distance's s(X, Y, lambda) and
    sigma(lambda) opaque (what the laws derive), fixed speed and dynamically extended: the
    chain, the drift terms and the decoupling matrix equal sympy.diff's as expressions, so
    the compiled laws compute what they computed with it."""
    from pathfollow.controllers.lie import linearize
    from pathfollow.controllers.path_law import symbolic_model
    from pathfollow.plants import TRAILER

    model_plant = {"car": CAR, "trailer": TRAILER}[plant]
    lengths = {q.name: q.default for q in model_plant.parameters}
    zeta = sympy.symbols(f"zeta1:{extension + 1}", real=True) if extension else ()
    speed = 0.7 + (zeta[0] if zeta else 0)
    model = symbolic_model(model_plant, lengths, speed, zeta, sympy.Symbol("l", real=True), True)
    outputs = [model.alpha] if len(degrees) == 1 else [
        model.sigma[0] * model.states[0] + model.sigma[1] * model.states[1], model.alpha]
    got = linearize(outputs, degrees, model.drift, model.inputs, model.states)
    for k, (y, r) in enumerate(zip(outputs, degrees)):
        chain = [y]
        for _ in range(r - 1):
            chain.append(sympy_lie_derivative(chain[-1], model.drift, model.states))
        assert got.chains[k] == tuple(chain)
        assert got.drift[k] == sympy_lie_derivative(chain[-1], model.drift, model.states)
        assert got.decoupling[k] == tuple(sympy_lie_derivative(chain[-1], g, model.states)
                                          for g in model.inputs)


def test_functions_without_a_chain_rule_are_sympys_own_and_lose_their_dirac_deltas():
    f = sympy.Function("f")
    expr = (sympy.Abs(x1 - x2) * sympy.sin(x3) + sympy.Heaviside(x2) * x1 ** 2
            + sympy.Max(x1, x3) / (1 + f(x1, x2) ** 2) + sympy.atan2(x2, x1 * x3))
    states, field = (x1, x2, x3), [x2, -x1 ** 2, sympy.cos(x1)]
    got = lie_derivative(expr, field, states)
    assert got == sympy_lie_derivative(expr, field, states)
    assert not got.has(sympy.DiracDelta)


def test_each_distinct_subexpression_is_differentiated_once_along_a_chain(monkeypatch):
    from pathfollow.controllers import expressions
    from pathfollow.controllers.lie import linearize
    from pathfollow.controllers.path_law import symbolic_model

    ruled: list[tuple] = []
    rule = expressions.Derivatives._rule

    def counted(e, kind, s, d):
        ruled.append((e, s))
        return rule(e, kind, s, d)

    model = symbolic_model(CAR, {"wheelbase": 0.5}, 0.7, (), sympy.Symbol("l", real=True), True)
    monkeypatch.setattr(expressions.Derivatives, "_rule", staticmethod(counted))
    linearize([model.alpha], [3], model.drift, model.inputs, model.states)
    assert ruled and len(ruled) == len(set(ruled))


def test_the_walks_over_distinct_nodes_equal_sympys_walks_over_the_tree():
    """compile_with_jet and the C printer walk a chain's distinct nodes only: the same
    atoms, replacements and free symbols as SymPy's walks over the whole tree."""
    from pathfollow.controllers.expressions import (distinct_nodes, free_symbols_of,
                                                    replaced_all)
    from pathfollow.controllers.lie import linearize
    from pathfollow.controllers.path_law import symbolic_model

    model = symbolic_model(CAR, {"wheelbase": 0.5}, 0.7, (), sympy.Symbol("l", real=True), True)
    terms = linearize([model.alpha], [3], model.drift, model.inputs, model.states)
    exprs = [*terms.chains[0], terms.drift[0], terms.decoupling[0][0]]
    nodes = set(distinct_nodes(exprs))
    assert {d for e in exprs for d in e.atoms(sympy.Derivative)} == {
        n for n in nodes if isinstance(n, sympy.Derivative)}
    assert {a for e in exprs for a in e.atoms()} == {n for n in nodes if not n.args}
    mapping = {d: sympy.Symbol(f"d{k}", real=True) for k, d in enumerate(sorted(
        (n for n in nodes if isinstance(n, (sympy.Derivative, AppliedUndef))), key=str))}
    replaced = replaced_all(exprs, mapping)
    assert replaced == [e.xreplace(mapping) for e in exprs]
    for group in (exprs, replaced):
        assert free_symbols_of(group) == set().union(*(e.free_symbols for e in group))
