"""Symbolic Lie derivatives of the transversal output, compiled once.

For a control-affine model ``x' = f(x) + g(x) u`` and a scalar output
``alpha(x) = s(h(x))`` of relative degree ``r``, transverse feedback
linearization needs the transversal states
``xi = (alpha, L_f alpha, ..., L_f^{r-1} alpha)`` and the two terms of
``xi_r' = L_f^r alpha + L_g L_f^{r-1} alpha u`` (thesis eqs. 2.8, 3.31).
They are derived with SymPy once per controller instance and compiled into
one numeric function, so each control step costs one call.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import sympy
from sympy.core.function import AppliedUndef

from .compiled import lambdify_math
from .expressions import Derivatives, differentiate, distinct_nodes, replaced_all

__all__ = ["lie_derivative", "lie_chain", "Linearization", "linearize", "TransversalChain",
           "transversal_chain", "OpaqueOutput", "opaque_output", "opaque_curve",
           "closest_point_rate", "compile_with_jet"]

CURVE_ORDER = 4
"""Derivatives of sigma every compiled law takes at least (``Path.curve_jet(l, 4)``); a law
that needs more (the trailer's, relative degree 4, with the signed distance) takes more."""

Index = tuple[int, int, int]
"""Orders ``(i, j, k)`` of a partial derivative d^(i+j+k) s / dx^i dy^j dl^k."""


def lie_derivative(expr: sympy.Expr, field: Sequence[sympy.Expr],
                   states: Sequence[sympy.Symbol],
                   derivatives: Derivatives | None = None) -> sympy.Expr:
    """Return the Lie derivative ``L_field expr = d(expr)/dx . field``.

    Parameters
    ----------
    expr : sympy.Expr
        Scalar function of the states.
    field : sequence of sympy.Expr, shape (n,)
        Vector field.
    states : sequence of sympy.Symbol, shape (n,)
        State symbols, in the order of ``field``.
    derivatives : Derivatives, optional
        The partial derivatives already taken (a chain's next term
        differentiates its last one's subexpressions again); default: none.

    Returns
    -------
    sympy.Expr
    """
    # Derivatives is SymPy's diff without the DiracDelta terms of
    # abs/min/max/step, which vanish wherever the derivative exists and which
    # lambdify cannot print. The path's expressions were size-checked when
    # the Path was built; the chains grow from them polynomially, so no
    # budget here (it would cost as much as the derivatives).
    if derivatives is None:
        derivatives = Derivatives()
    return sympy.Add(*(derivatives(expr, x) * fx for x, fx in zip(states, field) if fx != 0))


def lie_chain(expr: sympy.Expr, field: Sequence[sympy.Expr], states: Sequence[sympy.Symbol],
              length: int, derivatives: Derivatives | None = None) -> list[sympy.Expr]:
    """Return ``expr, L_f expr, ..., L_f^{length-1} expr`` (``derivatives``: as
    :func:`lie_derivative`'s)."""
    if derivatives is None:
        derivatives = Derivatives()
    chain = [expr]
    for _ in range(length - 1):
        chain.append(lie_derivative(chain[-1], field, states, derivatives))
    return chain


@dataclass(frozen=True)
class Linearization:
    """The terms of input-output linearization of outputs ``y_i``.

    With relative degrees ``r_i``, ``y_i^(r_i) = L_f^{r_i} y_i + sum_j
    L_{g_j} L_f^{r_i - 1} y_i u_j``; the law solves ``D u = v - b``.

    Attributes
    ----------
    chains : tuple of tuple of sympy.Expr
        Per output ``y_i, L_f y_i, ..., L_f^{r_i - 1} y_i``.
    drift : tuple of sympy.Expr
        ``b_i = L_f^{r_i} y_i``.
    decoupling : tuple of tuple of sympy.Expr
        ``D[i][j] = L_{g_j} L_f^{r_i - 1} y_i``.
    """

    chains: tuple[tuple[sympy.Expr, ...], ...]
    drift: tuple[sympy.Expr, ...]
    decoupling: tuple[tuple[sympy.Expr, ...], ...]


def linearize(outputs: Sequence[sympy.Expr], degrees: Sequence[int],
              drift: Sequence[sympy.Expr], inputs: Sequence[Sequence[sympy.Expr]],
              states: Sequence[sympy.Symbol]) -> Linearization:
    """Derive the chains, drift terms and decoupling matrix of ``outputs``.

    Parameters
    ----------
    outputs : sequence of sympy.Expr
        ``y_1, ..., y_m``.
    degrees : sequence of int
        Their relative degrees ``r_i``: ``L_{g_j} L_f^k y_i = 0`` for
        ``k < r_i - 1`` is assumed (it holds identically for the models
        here, or is the approximation a law makes).
    drift, inputs : vector fields on ``states``
        ``f`` and ``g_1, ..., g_m``.
    states : sequence of sympy.Symbol

    Returns
    -------
    Linearization

    References
    ----------
    Thesis eqs. (2.8)-(2.10), (2.16)-(2.22), (3.9)-(3.15), (3.29)-(3.32).
    """
    derivatives = Derivatives()  # one for all: the terms share their subexpressions
    chains = [lie_chain(y, drift, states, r, derivatives) for y, r in zip(outputs, degrees)]
    tops = [chain[-1] for chain in chains]
    return Linearization(
        tuple(tuple(chain) for chain in chains),
        tuple(lie_derivative(top, drift, states, derivatives) for top in tops),
        tuple(tuple(lie_derivative(top, g, states, derivatives) for g in inputs)
              for top in tops))


@dataclass(frozen=True)
class OpaqueOutput:
    """The transversal output ``alpha = s(h(x)[, lambda])`` with ``s`` opaque.

    The laws are derived once for *any* implicit form: ``s`` is an
    undefined SymPy function of the output point ``(X, Y) = h(x)`` and, for
    forms built on the closest point, of its parameter ``lambda``. The
    output point joins the state (``X' = L_f h1`` and so on) so that the
    Lie derivatives of ``s`` are plain partial derivatives, which the
    compiled chain takes as arguments (the *jet* of ``s``); the form
    supplies them numerically at each step (:mod:`controllers.implicit_forms`).

    Attributes
    ----------
    alpha : sympy.Expr
        ``s(X, Y)`` or ``s(X, Y, lambda)``.
    states : tuple of sympy.Symbol
        The state with ``X, Y`` appended.
    fields : tuple of tuple of sympy.Expr
        The vector fields (drift first, then the input fields) there.
    """

    alpha: sympy.Expr
    states: tuple[sympy.Symbol, ...]
    fields: tuple[tuple[sympy.Expr, ...], ...]


def opaque_output(output: Sequence[sympy.Expr], states: Sequence[sympy.Symbol],
                  fields: Sequence[Sequence[sympy.Expr]],
                  lam: sympy.Symbol | None = None) -> OpaqueOutput:
    """Append the output point to the state and return ``s(X, Y[, lambda])``.

    Parameters
    ----------
    output : sequence of sympy.Expr, shape (2,)
        ``h(x)``, the point that follows the path.
    states : sequence of sympy.Symbol
        State symbols (``lambda``, if used, already among them).
    fields : sequence of vector fields
        Drift and input fields on ``states``.
    lam : sympy.Symbol, optional
        The closest-point parameter, for forms that depend on it.

    Returns
    -------
    OpaqueOutput
    """
    point = sympy.symbols("X_out Y_out", real=True)
    variables = (*point, lam) if lam is not None else point
    alpha = sympy.Function("s")(*variables)
    augmented = tuple((*field, *(lie_derivative(h, field, states) for h in output))
                      for field in fields)
    return OpaqueOutput(alpha, (*states, *point), augmented)


def opaque_curve(lam: sympy.Symbol) -> tuple[sympy.Expr, sympy.Expr]:
    """``sigma1(lambda), sigma2(lambda)`` as undefined functions.

    The chains are derived with the path opaque too, so that their size
    does not grow with the path's expressions (a Cassinian oval's nested
    square roots cost seconds of differentiation); the compiled law takes
    sigma and its derivatives at lambda as arguments (``Path.curve_jet``).
    """
    return sympy.Function("sigma1")(lam), sympy.Function("sigma2")(lam)


def closest_point_rate(sigma: Sequence[sympy.Expr], lam: sympy.Symbol,
                       point: Sequence[sympy.Expr], point_rate: Sequence[sympy.Expr]
                       ) -> tuple[sympy.Expr, sympy.Expr]:
    """Exact rate of the closest-point parameter and the tube term.

    Differentiating ``(sigma(lambda) - y) . sigma'(lambda) = 0`` in time
    (implicit function theorem) gives

        lambda' = sigma' . y' / (|sigma'|^2 + (sigma - y) . sigma'')

    which is exact in the whole tubular neighbourhood (the thesis's
    ``sigma'^T y' / |sigma'|^2`` only on the path).

    Returns
    -------
    rate : sympy.Expr
        ``lambda'``.
    tube : sympy.Expr
        The denominator; it vanishes at the centres of curvature.
    """
    # The curve is opaque (or the program's own): SymPy's diff, no budget.
    d1 = [differentiate(c, lam, budget=None) for c in sigma]
    d2 = [differentiate(c, lam, budget=None) for c in d1]
    tube = (d1[0] ** 2 + d1[1] ** 2 + (sigma[0] - point[0]) * d2[0]
            + (sigma[1] - point[1]) * d2[1])
    return (d1[0] * point_rate[0] + d1[1] * point_rate[1]) / tube, tube


def compile_with_jet(exprs: Sequence[sympy.Expr], args: Sequence[sympy.Symbol],
                     alpha: sympy.Expr, curve: Sequence[sympy.Expr] = (),
                     parameters: Sequence[sympy.Symbol] = ()
                     ) -> tuple[Callable[..., tuple], tuple[Index, ...], int]:
    """Compile expressions of the opaque ``s`` (and ``sigma``) into one function.

    Every ``s`` and partial derivative of ``s`` in ``exprs`` becomes one
    argument after ``args``, then every derivative of the opaque curve
    ``sigma1, sigma2`` (:func:`opaque_curve`): if ``curve`` is given the
    function takes the whole ``Path.curve_jet(l, order)``; ``parameters``
    (numbers the expressions keep as symbols) come last.

    Returns
    -------
    function : callable
        ``function(*args, *s_jet, *Path.curve_jet(l, order), *parameters)``.
    jet : tuple of Index
        The partials of ``s`` it takes, in order (ask the form for them).
    order : int
        The derivatives of sigma it takes (at least :data:`CURVE_ORDER`), or -1
        for none.
    """
    mapping: dict[sympy.Basic, sympy.Basic] = {}
    indices: tuple[Index, ...] = ()
    jet: list[sympy.Symbol] = []
    exprs = [sympy.sympify(e) for e in exprs]
    # The trees repeat their subexpressions thousands of times: walk each distinct one once.
    derivatives = [node for node in distinct_nodes(exprs) if isinstance(node, sympy.Derivative)]
    if isinstance(alpha, AppliedUndef):  # else a concrete s: nothing to supply
        variables = alpha.args
        found = {alpha} | {d for d in derivatives if d.expr == alpha}

        def orders(term: sympy.Expr) -> Index:
            if not isinstance(term, sympy.Derivative):  # alpha itself
                return (0, 0, 0)
            # variables: each variable as many times as it is differentiated
            padded = [term.variables.count(v) for v in variables] + [0] * (3 - len(variables))
            return (padded[0], padded[1], padded[2])

        terms = sorted(found, key=lambda t: (sum(orders(t)), orders(t)))
        indices = tuple(orders(t) for t in terms)
        jet = list(sympy.symbols([f"s_{i}{j}{k}" for i, j, k in indices], real=True))
        mapping.update(zip(terms, jet))
    # The whole of Path.curve_jet(l, order) is taken (unused values ignored):
    # passing the tuple on costs less than picking from it at every step.
    curve_derivatives = [[d for d in derivatives if d.expr == function] for function in curve]
    needed = max((d.derivative_count for ds in curve_derivatives for d in ds), default=0)
    order = max(CURVE_ORDER, needed) if curve else -1
    curve_symbols = [sympy.Symbol(f"sigma{c + 1}_{k}", real=True)
                     for k in range(order + 1) for c in range(2)]
    for component, (function, ds) in enumerate(zip(curve, curve_derivatives)):
        mapping[function] = curve_symbols[component]
        for d in ds:
            mapping[d] = curve_symbols[2 * d.derivative_count + component]
    replaced = replaced_all(exprs, mapping)
    # cse shares the many common subterms of the nested derivatives.
    function = lambdify_math([*args, *jet, *curve_symbols, *parameters], replaced)
    return function, indices, order


@dataclass(frozen=True)
class TransversalChain:
    """Symbolic transversal chain of ``alpha`` and its compiled form.

    Attributes
    ----------
    xi : tuple of sympy.Expr, shape (r,)
        ``alpha, L_f alpha, ..., L_f^{r-1} alpha``.
    lf_r : sympy.Expr
        ``L_f^r alpha``.
    lg_lf : sympy.Expr
        ``L_g L_f^{r-1} alpha``, the (scalar) decoupling term.
    extra : tuple of sympy.Expr
        Further expressions compiled alongside (diagnostics).
    function : callable
        ``function(*args, *jet, *curve) -> tuple`` of ``xi..., lf_r, lg_lf, extra...``.
    jet : tuple of Index
        The partial derivatives of ``s`` that ``function`` takes after ``args``.
    curve : int
        Then the order of ``Path.curve_jet`` it takes (-1: none).
    """

    xi: tuple[sympy.Expr, ...]
    lf_r: sympy.Expr
    lg_lf: sympy.Expr
    extra: tuple[sympy.Expr, ...]
    function: Callable[..., tuple]
    jet: tuple[Index, ...]
    curve: int = 0


def transversal_chain(alpha: sympy.Expr, f: Sequence[sympy.Expr], g: Sequence[sympy.Expr],
                      states: Sequence[sympy.Symbol], relative_degree: int,
                      extra: Sequence[sympy.Expr] = (),
                      args: Sequence[sympy.Symbol] | None = None,
                      curve: Sequence[sympy.Expr] = ()) -> TransversalChain:
    """Derive and compile the transversal chain of ``alpha``.

    Parameters
    ----------
    alpha : sympy.Expr
        Transversal output: a concrete ``s(h(x))``, or the opaque
        ``s(X, Y[, lambda])`` of :func:`opaque_output`.
    f, g : sequence of sympy.Expr, shape (n,)
        Drift and input vector fields.
    states : sequence of sympy.Symbol, shape (n,)
        State symbols.
    relative_degree : int
        ``r``: ``L_g L_f^k alpha = 0`` for ``k < r - 1`` is assumed (it
        holds identically for the models of this package).
    extra : sequence of sympy.Expr
        Expressions compiled into the same function (diagnostics).
    args : sequence of sympy.Symbol, optional
        Numeric arguments of the compiled function before the jet
        (default: ``states``).
    curve : sequence of sympy.Expr, optional
        The opaque ``sigma1, sigma2`` if the fields use them.

    Returns
    -------
    TransversalChain

    References
    ----------
    Thesis eqs. (2.4)-(2.10), (3.29)-(3.32); Appendix A.2.1.
    """
    terms = linearize([alpha], [relative_degree], f, [g], states)
    xi, (lf_r,), ((lg_lf,),) = terms.chains[0], terms.drift, terms.decoupling
    function, jet, positions = compile_with_jet([*xi, lf_r, lg_lf, *extra],
                                                states if args is None else args, alpha,
                                                curve)
    return TransversalChain(tuple(xi), lf_r, lg_lf, tuple(extra), function, jet, positions)
