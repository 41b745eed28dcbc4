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

from .expressions import distinct_nodes, replaced_all

__all__ = ["lambdify_math", "symbolic_source", "printed_names"]


def printed_names(args: Sequence[Any]) -> dict[sympy.Basic, sympy.Basic]:
    """``args[k] -> a<k>`` (real): the names the native export prints the arguments with.

    (:func:`fmus.native.codegen.bound_function` renames them so.)
    """
    return {a: sympy.Symbol(f"a{k}", real=True) for k, a in enumerate(args)}


def lambdify_math(args: Sequence[sympy.Symbol] | sympy.Symbol, exprs: Any,
                  cse: bool = True, now: bool = True,
                  as_printed: bool = False) -> Callable[..., Any]:
    """``sympy.lambdify(args, exprs, modules="math", cse=cse)``, with its source kept.

    Parameters
    ----------
    args : sympy.Symbol or sequence of sympy.Symbol
        The function's arguments.
    exprs : sympy.Expr or sequence of sympy.Expr
        What it returns (a sequence: a tuple of floats).
    cse : bool
        Share common subexpressions (the chains' nested derivatives).
    now : bool
        Compile now; False: at the first call (for what is printed as C and
        maybe never called: lambdify costs a second on the trailer's chain).
    as_printed : bool
        Compile the expressions over the arguments renamed as the native
        export prints them (:func:`printed_names`). SymPy orders the terms of
        a sum and the factors of a product by name, and a float sum or
        product of three or more depends on that order: so renamed, the
        Python function and the printed C evaluate the same tree, bit for
        bit. ``symbolic`` keeps the names of ``args``.

    Returns
    -------
    callable
        The compiled function, with attribute ``symbolic = (args, exprs)``
        (both tuples; a single expression becomes a 1-tuple).
    """
    arguments = tuple(args) if isinstance(args, (list, tuple)) else (args,)
    outputs = tuple(exprs) if isinstance(exprs, (list, tuple)) else (exprs,)
    symbolic = (arguments, outputs)
    compiled: Any = args
    if as_printed:
        renamed = printed_names(arguments)
        values = replaced_all([sympy.sympify(e) for e in outputs], renamed)
        compiled = list(renamed.values())
        exprs, outputs = (values if isinstance(exprs, (list, tuple)) else values[0],
                          tuple(values))
    if not now:
        return _AtFirstCall(compiled, exprs, cse, symbolic, outputs)
    function = _lambdify(compiled, exprs, cse, outputs)
    function.symbolic = symbolic
    return function


def _lambdify(args: Any, exprs: Any, cse: bool, outputs: tuple) -> Callable[..., Any]:
    # lambdify looks for implemented functions (a waypoint path's spline) by walking
    # the whole tree, a second of a trailer's chain: walked here over its distinct nodes,
    # and skipped when there are none (the same function either way).
    implemented = any(hasattr(node, "_imp_") for node in distinct_nodes(
        [sympy.sympify(e) for e in outputs]))
    return sympy.lambdify(args, exprs, modules="math", cse=cse, use_imps=implemented)


class _AtFirstCall:
    """A function of :func:`lambdify_math` compiled when it is first called."""

    def __init__(self, args: Any, exprs: Any, cse: bool, symbolic: tuple[tuple, tuple],
                 outputs: tuple) -> None:
        self._source = (args, exprs, cse, outputs)
        self._function: Callable[..., Any] | None = None
        self.symbolic = symbolic

    def __call__(self, *values: Any) -> Any:
        if self._function is None:
            args, exprs, cse, outputs = self._source
            self._function = _lambdify(args, exprs, cse, outputs)
        return self._function(*values)


def symbolic_source(function: Callable[..., Any]) -> tuple[tuple, tuple]:
    """The ``(args, exprs)`` a function of :func:`lambdify_math` was compiled from."""
    source = getattr(function, "symbolic", None)
    if source is None:
        raise TypeError(f"{function!r} was not compiled by lambdify_math")
    return source
