"""SymPy expressions printed as C functions for the native FMUs.

The laws are derived symbolically (:mod:`controllers.lie`, the path's
derivatives, the implicit forms, the commands); the Python FMUs compile
those expressions with :func:`controllers.compiled.lambdify_math`. The
native FMUs print the *same* compiled form
(:func:`controllers.compiled.shared_form`: the same arguments, temporaries
and order of terms) with SymPy's C99 printer, each node the operation the
Python printer writes, into functions of the form

    static void name(const double *in, double *out)

(:func:`c_function`), or with each argument read where the runtime keeps it
(:func:`bound_function`), so that a C law calls one function where the
Python law calls one lambdified function, and computes the same doubles.
"""
from __future__ import annotations

import re
from typing import Any, Iterable, Sequence, cast

import sympy
from sympy.printing.c import C99CodePrinter
from sympy.printing.precedence import PRECEDENCE

from ...controllers.compiled import shared_form
from ...controllers.expressions import free_symbols_of
from ...controllers.waypoints import spline_of

__all__ = ["ExportError", "c_function", "bound_function", "c_array", "c_string",
           "spline_table_name"]


class ExportError(ValueError):
    """A component cannot be exported natively (one line: what and why)."""


class _Printer(C99CodePrinter):
    """C99 with every number a double literal (no integer division in C).

    Each node the floating-point operation Python's printer writes
    (controllers.compiled.PythonPrinter): a square as a product, ``x**-1``
    and ``x**(-1/2)`` as divisions, other powers (a cube root too) by
    ``pow``, and ``Mod`` as Python's float modulo (``py_mod``, base.h).
    """

    def _print_Pow(self, expr: sympy.Pow) -> str:
        base = self.parenthesize(expr.base, PRECEDENCE["Mul"])
        if expr.exp == 2:
            return f"({base}*{base})"
        if expr.exp == -1:
            return f"(1.0/{base})"
        if expr.exp == sympy.S.Half:
            return f"sqrt({self._print(expr.base)})"
        if expr.exp == -sympy.S.Half:
            return f"(1.0/sqrt({self._print(expr.base)}))"
        return f"pow({self._print(expr.base)}, {self._print(expr.exp)})"

    def _print_Mod(self, expr: sympy.Mod) -> str:
        return f"py_mod({self._print(expr.args[0])}, {self._print(expr.args[1])})"

    def _print_Integer(self, expr: sympy.Integer) -> str:
        return f"{int(expr)}.0"

    def _print_Rational(self, expr: sympy.Rational) -> str:
        return f"{int(expr.p)}.0/{int(expr.q)}.0"

    def _print_Function(self, expr: sympy.Function) -> str:
        # A waypoint path's coordinate or derivative: the runtime's evaluation over the
        # tables model.c holds for it (runtime/spline.c), where lambdify calls Spline.value.
        found = spline_of(expr.func)
        if found is None:
            return super()._print_Function(expr)
        spline, axis, order = found
        return (f"spline_value(&{spline_table_name(spline)}, {axis}, {order}, "
                f"{self._print(expr.args[0])})")


def spline_table_name(spline: Any) -> str:
    """The C name of a :class:`~controllers.waypoints.Spline`'s ``SplineTable`` in model.c."""
    return f"SPLINE_{spline.digest}"


def c_function(name: str, args: Sequence[sympy.Symbol], exprs: Sequence[sympy.Expr],
               what: str, cse: bool = True) -> str:
    """Return C source of ``static void name(const double *in, double *out)``.

    Parameters
    ----------
    name : str
        The C function's name.
    args : sequence of sympy.Symbol
        ``in[k]`` is ``args[k]``.
    exprs : sequence of sympy.Expr
        ``out[k]`` is ``exprs[k]``; every free symbol must be in ``args``.
    what : str
        What the expressions are, for the error message.
    cse : bool
        Share common subexpressions, as ``lambdify(..., cse=True)`` does;
        False prints each expression whole, as ``lambdify``'s default (the
        same operations in the same order as a Python function compiled so).

    Raises
    ------
    ExportError
        If an expression has a symbol that is not an argument, or a
        function the C printer cannot print.
    """
    return bound_function(f"static void {name}(const double *in, double *out)", args,
                          [f"in[{k}]" for k in range(len(args))], exprs,
                          [f"out[{k}]" for k in range(len(exprs))], what, cse)


def bound_function(signature: str, args: Sequence[sympy.Symbol], inputs: Sequence[str],
                   exprs: Sequence[sympy.Expr], outputs: Sequence[str], what: str,
                   cse: bool = True) -> str:
    """Return C source of a function whose arguments are read where the runtime keeps them.

    :func:`c_function` with each argument bound to a C expression of the
    function's parameters (``v->r[12]``, ``y[2]``, ``values[5]``) and each
    value to an lvalue, so that the runtime calls it without packing and
    unpacking arrays.

    Parameters
    ----------
    signature : str
        The C function's head, e.g. ``static void law_command(const Values *v,
        const double *y, double *out)``.
    args : sequence of sympy.Symbol
        The expressions' arguments.
    inputs : sequence of str
        The C expression each argument is read from, in the order of ``args``.
    exprs : sequence of sympy.Expr
        The values; every free symbol must be in ``args``.
    outputs : sequence of str
        The lvalue each value is written to, in the order of ``exprs``.
    what, cse
        As :func:`c_function`.
    """
    if len(inputs) != len(args) or len(outputs) != len(exprs):
        raise ExportError(f"{what}: {len(args)} arguments and {len(exprs)} values bound to "
                          f"{len(inputs)} inputs and {len(outputs)} outputs")
    allowed = set(args)
    for e in exprs:
        extra = free_symbols_of([sympy.sympify(e)]) - allowed
        if extra:
            names = ", ".join(sorted(str(s) for s in extra))
            raise ExportError(f"{what}: the expressions use {names}, which the native law "
                              "does not supply")
    # The form lambdify_math compiles for the Python law: the same temporaries, the same
    # order of terms. (No "basic" cse optimizations: on the trailer's chain they cost
    # seconds for a fifth fewer operations.)
    renamed, temporaries, reduced = shared_form(args, exprs, cse)
    printer = _Printer()
    lines = [signature, "{"]
    used = free_symbols_of([*(sympy.sympify(v) for _, v in temporaries),
                            *(sympy.sympify(v) for v in reduced)])
    for k, symbol in enumerate(renamed):
        if symbol in used:  # an argument the expressions do not use is not read
            lines.append(f"    const double a{k} = {inputs[k]};")
    for symbol, value in temporaries:
        lines.append(f"    const double {symbol} = {_print(printer, value, what)};")
    for target, value in zip(outputs, reduced):
        lines.append(f"    {target} = {_print(printer, value, what)};")
    lines += _unused_parameters(signature, "\n".join(lines[2:]))
    lines.append("}")
    return "\n".join(lines) + "\n"


def _unused_parameters(signature: str, body: str) -> list[str]:
    """``(void)name;`` for each parameter of ``signature`` the body never names."""
    inside = signature[signature.index("(") + 1:signature.rindex(")")]
    names = [re.findall(r"\w+", part)[-1] for part in inside.split(",") if part.strip()]
    return [f"    (void){name};" for name in names
            if name != "void" and not re.search(rf"\b{name}\b", body)]


def _print(printer: _Printer, expr: sympy.Basic, what: str) -> str:
    try:
        # A str for a printer with human=True (the default): pyright, reading
        # unannotated sympy, also sees the tuple of human=False.
        text = cast(str, printer.doprint(expr))
    except NotImplementedError:  # SymPy >= 1.13 raises (strict) where older ones comment
        text = "Not supported"
    if "Not supported" in text or "\n" in text.strip() and "//" in text:
        raise ExportError(f"{what}: {expr} has a function the C printer cannot print")
    return " ".join(text.split())


def c_array(values: Iterable[float]) -> str:
    """``{v0, v1, ...}`` with every double written exactly (17 significant digits)."""
    return "{" + ", ".join(f"{float(v):.17g}" for v in values) + "}"


def c_string(text: str) -> str:
    """A C string literal of ``text`` (escaped; non-ASCII as octal escapes)."""
    out = []
    for byte in text.encode("utf-8"):
        char = chr(byte)
        if char in "\\\"":
            out.append("\\" + char)
        elif 32 <= byte < 127 and char != "?":
            out.append(char)
        else:
            out.append(f"\\{byte:03o}")
    return '"' + "".join(out) + '"'
