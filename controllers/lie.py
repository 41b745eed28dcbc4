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

from .expressions import differentiate

__all__ = ["lie_derivative", "TransversalChain", "transversal_chain"]


def lie_derivative(expr: sympy.Expr, field: Sequence[sympy.Expr],
                   states: Sequence[sympy.Symbol]) -> sympy.Expr:
    """Return the Lie derivative ``L_field expr = d(expr)/dx . field``.

    Parameters
    ----------
    expr : sympy.Expr
        Scalar function of the states.
    field : sequence of sympy.Expr, shape (n,)
        Vector field.
    states : sequence of sympy.Symbol, shape (n,)
        State symbols, in the order of ``field``.

    Returns
    -------
    sympy.Expr
    """
    # differentiate() drops the DiracDelta terms of abs/min/max/step, which
    # vanish wherever the derivative exists and which lambdify cannot print.
    # The path's expressions were size-checked when the Path was built; the
    # chains grow from them polynomially, so no budget here (it would cost
    # as much as the derivatives).
    return sympy.Add(*(differentiate(expr, x, budget=None) * fx
                       for x, fx in zip(states, field) if fx != 0))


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
        ``function(*states) -> tuple`` of ``xi..., lf_r, lg_lf, extra...``.
    """

    xi: tuple[sympy.Expr, ...]
    lf_r: sympy.Expr
    lg_lf: sympy.Expr
    extra: tuple[sympy.Expr, ...]
    function: Callable[..., tuple]


def transversal_chain(alpha: sympy.Expr, f: Sequence[sympy.Expr], g: Sequence[sympy.Expr],
                      states: Sequence[sympy.Symbol], relative_degree: int,
                      extra: Sequence[sympy.Expr] = ()) -> TransversalChain:
    """Derive and compile the transversal chain of ``alpha``.

    Parameters
    ----------
    alpha : sympy.Expr
        Transversal output ``s(h(x))``.
    f, g : sequence of sympy.Expr, shape (n,)
        Drift and input vector fields.
    states : sequence of sympy.Symbol, shape (n,)
        State symbols.
    relative_degree : int
        ``r``: ``L_g L_f^k alpha = 0`` for ``k < r - 1`` is assumed (it
        holds identically for the models of this package).
    extra : sequence of sympy.Expr
        Expressions compiled into the same function (diagnostics).

    Returns
    -------
    TransversalChain

    References
    ----------
    Thesis eqs. (2.4)-(2.10), (3.29)-(3.32); Appendix A.2.1.
    """
    xi = [alpha]
    for _ in range(relative_degree - 1):
        xi.append(lie_derivative(xi[-1], f, states))
    lf_r = lie_derivative(xi[-1], f, states)
    lg_lf = lie_derivative(xi[-1], g, states)
    exprs = [*xi, lf_r, lg_lf, *extra]
    # cse shares the many common subterms of the nested derivatives.
    function = sympy.lambdify(list(states), exprs, modules="math", cse=True)
    return TransversalChain(tuple(xi), lf_r, lg_lf, tuple(extra), function)
