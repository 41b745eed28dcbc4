"""Compiling SymPy expressions into numeric functions, keeping their source.

Every symbolic piece of a law (the transversal chain, the implicit form's
jet, the path's derivatives, a speed reference, a command) is compiled here
with :func:`sympy.lambdify` for the Python FMUs. The function keeps the
expressions it was made from as ``function.symbolic = (args, exprs)``, so
that the native export (:mod:`fmus.native`) prints the very same
expressions as C.

Both go through :func:`shared_form`: the arguments renamed ``a0, a1, ...``
by position and the common subexpressions taken out as ``t0, t1, ...`` by
one :func:`sympy.cse`, so the Python and the C functions have the same
temporaries and the same terms in the same order (SymPy orders the terms of
a sum by their symbols' names). Their printers write each node as the same
floating-point operation (:class:`PythonPrinter` here, the C printer of
:mod:`fmus.native.codegen`): a square as a product, every float with the 17
digits that give it back exactly. The two then agree bit for bit, where
the C is compiled without fused multiply-adds.
"""
from __future__ import annotations

from typing import Any, Callable, Sequence, cast

import sympy
from sympy.printing.precedence import PRECEDENCE
from sympy.printing.pycode import PythonCodePrinter

from .expressions import distinct_nodes, replaced_all

__all__ = ["lambdify_math", "symbolic_source", "shared_form", "SharedForm", "PythonPrinter"]

SharedForm = tuple[list[sympy.Symbol], list[tuple[sympy.Symbol, sympy.Basic]], list[sympy.Basic]]
"""The renamed arguments, the temporaries ``(t_k, value)`` in order, and the values."""


def shared_form(args: Sequence[sympy.Symbol], exprs: Sequence[sympy.Basic],
                cse: bool = True) -> SharedForm:
    """The form of ``exprs`` that the Python and the C functions both print.

    Parameters
    ----------
    args : sequence of sympy.Symbol
        The function's arguments: ``args[k]`` becomes ``a{k}``.
    exprs : sequence of sympy.Basic
        Its values.
    cse : bool
        Take the common subexpressions out (as ``t0, t1, ...``); False
        keeps each value whole.

    Returns
    -------
    SharedForm
        ``(renamed arguments, temporaries, values)``.
    """
    renamed: dict[sympy.Basic, sympy.Basic] = {
        a: sympy.Symbol(f"a{k}", real=True) for k, a in enumerate(args)}
    values = replaced_all([sympy.sympify(e) for e in exprs], renamed)
    if not cse:
        return [cast(sympy.Symbol, renamed[a]) for a in args], [], values
    # sympy is unannotated: with the defaults cse returns (replacements, expressions).
    temporaries, reduced = cast(tuple[list, list], sympy.cse(
        values, symbols=sympy.numbered_symbols("t")))
    return [cast(sympy.Symbol, renamed[a]) for a in args], temporaries, reduced


class PythonPrinter(PythonCodePrinter):
    """Python's printer, each node the floating-point operation the C printer writes.

    A float with 17 significant digits (SymPy's 15 do not always give the
    double back); ``x**2`` as ``x*x``, which C compilers make of ``pow(x, 2)``
    and which the C library's ``pow`` does not always round as exactly.
    """

    def _print_Float(self, expr: sympy.Float) -> str:
        return repr(float(expr))

    def _print_Pow(self, expr: sympy.Pow, rational: bool = False) -> str:
        if expr.exp == 2:
            base = self.parenthesize(expr.base, PRECEDENCE["Mul"])
            return f"({base}*{base})"
        return super()._print_Pow(expr, rational=rational)


def lambdify_math(args: Sequence[sympy.Symbol] | sympy.Symbol, exprs: Any,
                  cse: bool = True) -> Callable[..., Any]:
    """``sympy.lambdify(args, exprs, modules="math", cse=cse)`` on its :func:`shared_form`.

    Parameters
    ----------
    args : sympy.Symbol or sequence of sympy.Symbol
        The function's arguments.
    exprs : sympy.Expr or sequence of sympy.Expr
        What it returns (a sequence: a list of floats).
    cse : bool
        Share common subexpressions (the chains' nested derivatives).

    Returns
    -------
    callable
        The compiled function, with attribute ``symbolic = (args, exprs)``
        (both tuples; a single expression becomes a 1-tuple).
    """
    arguments = tuple(args) if isinstance(args, (list, tuple)) else (args,)
    outputs = tuple(exprs) if isinstance(exprs, (list, tuple)) else (exprs,)
    single = not isinstance(exprs, (list, tuple))
    function = _lambdify(arguments, outputs, cse, single)
    function.symbolic = (arguments, outputs)
    return function


def _lambdify(arguments: tuple, outputs: tuple, cse: bool, single: bool) -> Callable[..., Any]:
    renamed, temporaries, values = shared_form(arguments, outputs, cse)
    # lambdify looks for implemented functions (a waypoint path's spline) by walking
    # the whole tree, a second of a trailer's chain: walked here over its distinct nodes,
    # and skipped when there are none (the same function either way).
    implemented = any(hasattr(node, "_imp_") for node in distinct_nodes(values))
    printer = PythonPrinter({"fully_qualified_modules": False, "inline": True,
                             "allow_unknown_functions": True, "user_functions": {}})
    shared = (temporaries, values[0] if single else values)
    # sympy is unannotated: its cse parameter takes a function too (documented).
    return sympy.lambdify(renamed, shared[1], modules="math", printer=printer,
                          use_imps=implemented, cse=cast(Any, lambda _: shared))


def symbolic_source(function: Callable[..., Any]) -> tuple[tuple, tuple]:
    """The ``(args, exprs)`` a function of :func:`lambdify_math` was compiled from."""
    source = getattr(function, "symbolic", None)
    if source is None:
        raise TypeError(f"{function!r} was not compiled by lambdify_math")
    return source
