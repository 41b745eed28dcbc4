"""Tests of the whitelist expression parser."""

from __future__ import annotations

import ast
import builtins
import math
import sys
import time

import pytest
import sympy

from pathfollow.controllers.errors import ExpressionError
from pathfollow.controllers.expressions import MAX_DEPTH, MAX_LENGTH, differentiate, parse_expression

L = sympy.Symbol("l", real=True)


def value(text: str, l: float = 0.0) -> float:
    expr = parse_expression(text, ["l"], what="path_x")
    return float(sympy.lambdify(L, expr, modules="math")(l))


VALUES = [
    ("1+2*3", 0, 7),
    ("(1+2)*3", 0, 9),
    ("10-4-3", 0, 3),
    ("10/4/5", 0, 0.5),
    ("2**3**2", 0, 512),
    ("-2**2", 0, -4),
    ("2**-1", 0, 0.5),
    ("(-2)**2", 0, 4),
    ("2**3*2", 0, 16),
    ("-l**2", 3, -9),
    ("2*-l", 3, -6),
    ("--l", 3, 3),
    ("+-+l", 3, -3),
    ("l**0.5", 4, 2),
    ("l ** -2", 2, 0.25),
    ("  l  *  2 ", 3, 6),
    ("l\n+\t1", 3, 4),
    ("1e-3", 0, 1e-3),
    ("2.5E+2", 0, 250),
    (".5", 0, 0.5),
    ("1.", 0, 1),
    ("3.25e1", 0, 32.5),
    ("pi", 0, math.pi),
    ("e", 0, math.e),
    ("e**l", 2, math.e**2),
    ("sin(pi/2)", 0, 1),
    ("cos(l)", 0.3, math.cos(0.3)),
    ("tan(pi/4)", 0, 1),
    ("asin(1)", 0, math.pi / 2),
    ("acos(0.5)", 0, math.pi / 3),
    ("atan(1)", 0, math.pi / 4),
    ("atan2(1, -1)", 0, 3 * math.pi / 4),
    ("atan2(-l, -1)", 1, -3 * math.pi / 4),
    ("sinh(l)", 0.7, math.sinh(0.7)),
    ("cosh(l)", 0.7, math.cosh(0.7)),
    ("tanh(l)", 0.7, math.tanh(0.7)),
    ("exp(1)", 0, math.e),
    ("log(e**2)", 0, 2),
    ("log(l)", 10, math.log(10)),
    ("sqrt(16)", 0, 4),
    ("abs(-2.5)", 0, 2.5),
    ("abs(l)", -1.5, 1.5),
    ("min(3, l, 7)", 5, 3),
    ("max(3, l, 7)", 10, 10),
    ("min(l, 2)", 1, 1),
    ("step(l)", 0, 1),
    ("step(l)", -1e-9, 0),
    ("step(l)", 1, 1),
    ("step(l - 1) * 2 + 1", 0.5, 1),
    ("sin(l)**2 + cos(l)**2", 0.123, 1),
]


@pytest.mark.parametrize(("text", "l", "expected"), VALUES)
def test_values(text: str, l: float, expected: float) -> None:
    assert value(text, l) == pytest.approx(expected, rel=1e-14, abs=1e-14)


def test_symbols_numbers_and_step_derivative() -> None:
    expr = parse_expression("0.1*l + 3", ["l"])
    assert expr.free_symbols == {L}
    assert expr.coeff(L) == sympy.Rational(1, 10)  # exact, not a Float
    assert isinstance(parse_expression("3", ["l"]), sympy.Integer)
    assert differentiate(parse_expression("step(l)", ["l"]), L) == 0
    # abs/min/max derivatives contain no DiracDelta and lambdify with math
    for text in ("abs(l)", "max(l, 1)", "min(l, 2*l)"):
        d3 = differentiate(parse_expression(text, ["l"]), L, 3)
        assert not d3.has(sympy.DiracDelta)
        sympy.lambdify(L, d3, modules="math")(0.5)
    xy = parse_expression("x**l + y", ["x", "y", "l"])
    assert {s.name for s in xy.free_symbols} == {"x", "y", "l"}


def test_limits_boundaries() -> None:
    at_length = "1 +" + " " * (MAX_LENGTH - 4) + "1"  # exactly MAX_LENGTH characters
    assert len(at_length) == MAX_LENGTH and value(at_length) == 2
    depth_ok = "(" * (MAX_DEPTH - 1) + "l" + ")" * (MAX_DEPTH - 1)
    assert value(depth_ok, 2) == 2
    assert value("2**64") == 2.0**64
    assert value("2**pi") == pytest.approx(2**math.pi)


HOSTILE = [
    ("__import__('os').system('echo hi')", "unexpected character '_' at column 1", 1),
    ("().__class__.__bases__", "unexpected '\\)' at column 2", 2),
    ("lambda: 1", "unknown name 'lambda' at column 1", 1),
    ("l if l else 1", "unexpected 'if' at column 3", 3),
    ("open('x')", "unknown name 'open' at column 1", 1),
    ("l.real", "unexpected character '\\.' at column 2", 2),
    ("l[0]", "unexpected character '\\[' at column 2", 2),
    ('"abc"', "unexpected character '\"' at column 1", 1),
    ("9**9**9", "exponent .* too large at column 2", 2),
    ("2**1000", "exponent 1000 too large at column 2", 2),
    ("(10**64)**64", "power too large at column 9", 9),
    ("(" * 10000 + "l" + ")" * 10000, "longer than 2000 characters", None),
    ("1+" * 3000 + "1", "longer than 2000 characters", None),
    ("-" * 500 + "1", "nesting deeper than 50 levels at column 51", 51),
    ("(" * 60 + "l" + ")" * 60, "nesting deeper than 50 levels at column 51", 51),
    ("2**" * 60 + "1", "nesting deeper than 50 levels at column 152", 152),
    ("sin()", "function 'sin' takes 1 argument, got 0 \\(column 1\\)", 1),
    ("sin(l, l)", "function 'sin' takes 1 argument, got 2 \\(column 1\\)", 1),
    ("atan2(l)", "function 'atan2' takes 2 arguments, got 1 \\(column 1\\)", 1),
    ("1 + min(l)", "function 'min' takes at least 2 arguments, got 1 \\(column 5\\)", 5),
    ("foo(l)", "unknown name 'foo' at column 1", 1),
    ("x", "unknown name 'x' at column 1", 1),
    ("sin", "function 'sin' must be called", 1),
    ("l(2)", "'l' is not a function \\(column 1\\)", 1),
    ("1 2", "unexpected '2' at column 3", 3),
    ("1e999", "number '1e999' out of range at column 1", 1),
    ("1e-400", "number '1e-400' out of range at column 1", 1),
    ("1" * 40 + ".5", "more than 30 significant digits", 1),
    ("λ", "non-ASCII character 'λ' at column 1", 1),
    ("l + ﬁ", "non-ASCII character 'ﬁ' at column 5", 5),
    ("", "empty expression", None),
    ("  \t ", "empty expression", None),
    ("l;1", "unexpected character ';' at column 2", 2),
    ("l # comment", "unexpected character '#' at column 3", 3),
    ("1 == 1", "unexpected character '=' at column 3", 3),
    ("sin(l+", "expression ended unexpectedly at column 7 \\(missing '\\)'\\)", 7),
    ("1 +", "expression ended unexpectedly at column 4$", 4),
    ("(1 2)", "unexpected '2' at column 4 \\(expected '\\)'\\)", 4),
    ("1/0", "division by zero at column 2", 2),
    ("log(0)", "undefined", None),
]


@pytest.mark.parametrize(("text", "pattern", "column"), HOSTILE,
                         ids=[repr(case[0])[:24] for case in HOSTILE])
def test_hostile_rejected(text: str, pattern: str, column: int | None) -> None:
    start = time.perf_counter()
    with pytest.raises(ExpressionError, match="^path_x: (.* )?" + pattern) as info:
        parse_expression(text, ["l"], what="path_x")
    assert time.perf_counter() - start < 0.5  # rejected quickly
    assert info.value.what == "path_x"
    assert info.value.column == column
    assert "\n" not in str(info.value)
    assert isinstance(info.value, ValueError)


def test_what_names_parameter() -> None:
    with pytest.raises(ExpressionError, match=r"^speed_ref: unknown name 'os' at column 1"):
        parse_expression("os", ["eta1"], what="speed_ref")
    with pytest.raises(ExpressionError, match=r"^path_y: expression ended unexpectedly") as info:
        parse_expression("cos(l", ["l"], what="path_y")
    assert info.value.token == ""


def test_bad_variable_names_are_caller_bugs() -> None:
    for bad in (["sin"], ["pi"], ["_x"], ["a b"]):
        with pytest.raises(ValueError) as info:
            parse_expression("1", bad)
        assert not isinstance(info.value, ExpressionError)


def test_never_uses_eval_exec_compile_or_sympify(monkeypatch: pytest.MonkeyPatch) -> None:
    texts = ["sin(l)**2 + 0.5*step(l - 1)", "atan2(l, 2) - max(l, 1, 2.5e-1)",
             "sqrt(abs(l)) / (1 + exp(-l))", "2**-1 * l**3 - log(l + 1)"]
    expected = [parse_expression(t, ["l"]) for t in texts]  # warm up lazy imports

    def forbidden(*args: object, **kwargs: object) -> None:
        raise AssertionError("forbidden call while parsing")

    original = sympy.sympify  # the one function object every sympy module binds

    def no_strings(a: object, *args: object, **kwargs: object) -> object:
        if isinstance(a, str):
            raise AssertionError("sympify of a string while parsing")
        return original(a, *args, **kwargs)

    # Patched only around the parse calls: pytest itself needs compile/ast.
    with monkeypatch.context() as m:
        for name in ("eval", "exec", "compile"):
            m.setattr(builtins, name, forbidden)
        m.setattr(ast, "parse", forbidden)
        # sympify of a *string* anywhere in sympy (each module binds its
        # own name) and parse_expr in any form are forbidden; sympify of
        # sympy objects inside sympy constructors is harmless.
        for module in list(sys.modules.values()):
            if getattr(module, "sympify", None) is original:
                m.setattr(module, "sympify", no_strings)
            name = getattr(module, "__name__", "")
            if name.startswith("sympy") and hasattr(module, "parse_expr"):
                m.setattr(module, "parse_expr", forbidden)
        got = [parse_expression(t, ["l"]) for t in texts]
        try:
            parse_expression("__import__('os')", ["l"])
            rejected = False
        except ExpressionError:
            rejected = True
    assert got == expected
    assert rejected
