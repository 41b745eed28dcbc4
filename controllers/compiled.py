"""Compiling SymPy expressions into numeric functions, keeping their source.

Every symbolic piece of a law (the transversal chain, the implicit form's
jet, the path's derivatives, a speed reference) is compiled here with
:func:`sympy.lambdify` for the Python FMUs. The function keeps the
expressions it was made from as ``function.symbolic = (args, exprs)``, so
that the native export (:mod:`fmus.native`) prints the very same
expressions as C.
"""
from __future__ import annotations

from typing import Any, Callable, Sequence

import sympy

__all__ = ["lambdify_math", "symbolic_source"]


def lambdify_math(args: Sequence[sympy.Symbol] | sympy.Symbol, exprs: Any,
                  cse: bool = True) -> Callable[..., Any]:
    """``sympy.lambdify(args, exprs, modules="math", cse=cse)``, with its source kept.

    Parameters
    ----------
    args : sympy.Symbol or sequence of sympy.Symbol
        The function's arguments.
    exprs : sympy.Expr or sequence of sympy.Expr
        What it returns (a sequence: a tuple of floats).
    cse : bool
        Share common subexpressions (the chains' nested derivatives).

    Returns
    -------
    callable
        The compiled function, with attribute ``symbolic = (args, exprs)``
        (both tuples; a single expression becomes a 1-tuple).
    """
    function = sympy.lambdify(args, exprs, modules="math", cse=cse)
    arguments = tuple(args) if isinstance(args, (list, tuple)) else (args,)
    outputs = tuple(exprs) if isinstance(exprs, (list, tuple)) else (exprs,)
    function.symbolic = (arguments, outputs)
    return function


def symbolic_source(function: Callable[..., Any]) -> tuple[tuple, tuple]:
    """The ``(args, exprs)`` a function of :func:`lambdify_math` was compiled from."""
    source = getattr(function, "symbolic", None)
    if source is None:
        raise TypeError(f"{function!r} was not compiled by lambdify_math")
    return source
