"""Whitelist parser for path and speed-reference expressions.

User strings (``path_x``, ``speed_ref`` ...) are turned into sympy
expressions by a tokenizer and a recursive-descent parser written here.
Nothing in the input is ever executed: the text is never handed to
``eval``, ``exec``, ``compile``, :mod:`ast`, ``sympify`` or
``parse_expr`` (none of those is a sandbox).

Grammar (the public interface of every expression parameter)::

    expr  := term (('+' | '-') term)*
    term  := unary (('*' | '/') unary)*
    unary := ('+' | '-') unary | power
    power := atom ('**' unary)?          # right-associative, as in Python
    atom  := NUMBER | NAME | NAME '(' expr (',' expr)* ')' | '(' expr ')'

``NAME`` is one of the caller's variables, the constants ``pi`` and
``e``, or one of the functions ``sin cos tan asin acos atan atan2 sinh
cosh tanh exp log sqrt abs min max step``. Functions must be called and
variables must not be.

Variables become ``sympy.Symbol(name, real=True)``. Code that
differentiates a parsed expression must create its symbols the same
way (sympy symbols with different assumptions are different symbols).

The budget
----------
Hostile input must be refused in well under a second, whatever its
shape, and the limits are checked *before* the work they bound: SymPy
never builds an expression the parse tree already shows to be too big,
and differentiation stops as soon as it has spent its allowance. Every
refusal is an :class:`ExpressionError` that names the parameter and the
limit (its ``reason``, ``limit`` and ``value``), in one line.

1. The text: at most :data:`MAX_LENGTH` characters.
2. The parse tree, built by our parser before SymPy sees anything:

   * :data:`MAX_DEPTH` nesting levels (parentheses, function calls, chains
     of unary signs and chains of ``**`` all count), so that the parser
     raises :class:`ExpressionError`, never :class:`RecursionError`;
   * :data:`MAX_OPERATIONS` operators and function calls;
   * :data:`MAX_ARGUMENTS` arguments of ``min`` and ``max`` in all;
   * numbers: nonzero literals must satisfy ``1e-300 <= |v| < 1e300`` and
     have at most 30 significant digits; they are converted exactly
     (``Integer`` / ``Rational``); every constant subexpression must be
     finite in double precision (``exp(exp(exp(100)))`` would send SymPy's
     comparisons into arbitrary precision);
   * :data:`MAX_EXPONENT`: an exponent that is a number must not exceed it
     in absolute value (``2**1000`` and ``9**9**9`` are rejected before
     sympy computes them); a symbolic exponent such as ``x**l`` is allowed.

3. The SymPy expression: at most :data:`MAX_SIZE` nodes, counted as a tree
   (SymPy's automatic simplification can repeat a subexpression:
   ``sin(atan(z)) = z/sqrt(z**2 + 1)``, so a nest doubles at each level).
4. Its derivatives, by :func:`differentiate`: a :class:`DerivativeBudget`
   per parameter allows :data:`MAX_DERIVATIVE_WORK` SymPy operations for
   all its derivatives together, counted while differentiating (the
   work stops at the node that exceeds it, not after the step), and each
   derivative at most :data:`MAX_DERIVATIVE_SIZE` nodes.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Sequence
from fractions import Fraction
from typing import NamedTuple

import sympy
from sympy.core.function import ArgumentIndexError, Function
from sympy.functions.elementary.miscellaneous import MinMaxBase

from .errors import ExpressionError, ExpressionLimit

__all__ = [
    "MAX_LENGTH",
    "MAX_DEPTH",
    "MAX_OPERATIONS",
    "MAX_ARGUMENTS",
    "MAX_EXPONENT",
    "MAX_SIZE",
    "MAX_DERIVATIVE_WORK",
    "MAX_DERIVATIVE_SIZE",
    "FUNCTIONS",
    "CONSTANTS",
    "DerivativeBudget",
    "Derivatives",
    "expression_size",
    "distinct_nodes",
    "replaced_all",
    "free_symbols_of",
    "parse_expression",
    "differentiate",
]

# -- the budget (see the module docstring) ------------------------------------
# Measured with benchmarks/bench_expression_budget.py: the expressions of the
# scenarios and of chapter 5 have 10-25 operations, the highest derivative any
# law takes is the 5th of path_x / path_y (TrailerATFL/ADTFL with the signed
# distance form), and a cold SymPy spends ~10 us per unit of derivative work.

#: Longest accepted expression, in characters: room for a few hundred
#: operations, far more than anyone writes by hand.
MAX_LENGTH = 2000
#: Deepest accepted nesting (parentheses, calls, unary and power chains):
#: the parser and SymPy recurse once per level.
MAX_DEPTH = 50
#: Most operators and function calls in the parse tree. The quartic implicit
#: form of Example 3.4.1 has 25, the Cassinian oval 13; 300 keeps SymPy's
#: construction of any accepted tree well under a second.
MAX_OPERATIONS = 300
#: Most arguments of ``min`` and ``max`` in one expression, all calls
#: together: nested calls flatten into one SymPy ``Min``/``Max``, whose
#: construction compares every pair of arguments and whose derivative holds,
#: for each argument, a ``Min``/``Max`` of all the others (a 200-argument
#: ``min`` ran for over 400 s).
MAX_ARGUMENTS = 16
#: Largest accepted absolute value of a numeric exponent of ``**``.
MAX_EXPONENT = 64
#: Most nodes of the SymPy expression as a tree, after SymPy's automatic
#: simplification: three times what 300 operations make without it.
MAX_SIZE = 2000
#: Most work that all the derivatives of one parameter may cost together, in
#: units of :meth:`DerivativeBudget.charge` (a node built costs its arguments
#: times its height). The Cassinian oval's first four derivatives cost 5,600,
#: its first five 12,000 (the 5th is what the trailer laws with the signed
#: distance need); 24,000 is twice that, and about a quarter of a second of
#: SymPy, so that a refused expression is refused in well under a second.
MAX_DERIVATIVE_WORK = 24_000
#: Most nodes of one derivative as a tree (what code printers and numeric
#: back-ends without common-subexpression elimination walk): the Cassinian
#: oval's fifth derivative has 4,800, its sixth 11,800.
MAX_DERIVATIVE_SIZE = 50_000

# Bound on the exact size of a numeric power (numerator/denominator
# bits). 2048 bits (~1e616) is far beyond any sensible literal but keeps
# ((10**64)**64)**64-style towers from allocating huge integers.
_MAX_POWER_BITS = 2048
_MAX_SIGNIFICANT = 30
_MAX_DECIMAL_EXPONENT = 300


def _step(z: sympy.Expr) -> sympy.Expr:
    # Piecewise rather than Heaviside: its derivative is exactly 0 and
    # lambdify prints it for the "math" module.
    return sympy.Piecewise((sympy.S.One, z >= 0), (sympy.S.Zero, True))


# name -> (minimum arity, maximum arity or None, builder)
_FunctionEntry = tuple[int, "int | None", Callable[..., sympy.Expr]]
FUNCTIONS: dict[str, _FunctionEntry] = {
    "sin": (1, 1, sympy.sin),
    "cos": (1, 1, sympy.cos),
    "tan": (1, 1, sympy.tan),
    "asin": (1, 1, sympy.asin),
    "acos": (1, 1, sympy.acos),
    "atan": (1, 1, sympy.atan),
    "atan2": (2, 2, sympy.atan2),
    "sinh": (1, 1, sympy.sinh),
    "cosh": (1, 1, sympy.cosh),
    "tanh": (1, 1, sympy.tanh),
    "exp": (1, 1, sympy.exp),
    "log": (1, 1, sympy.log),
    "sqrt": (1, 1, sympy.sqrt),
    "abs": (1, 1, sympy.Abs),
    "min": (2, None, sympy.Min),
    "max": (2, None, sympy.Max),
    "step": (1, 1, _step),
}
"""Accepted functions: name -> (min arity, max arity or None, builder)."""

CONSTANTS: dict[str, sympy.Expr] = {"pi": sympy.pi, "e": sympy.E}
"""Accepted named constants."""

# The same functions in double precision, for the constant subexpressions of
# the parse tree (only to bound their magnitude: SymPy computes the values).
_FLOAT_FUNCTIONS: dict[str, Callable[..., float]] = {
    "sin": math.sin, "cos": math.cos, "tan": math.tan, "asin": math.asin,
    "acos": math.acos, "atan": math.atan, "atan2": math.atan2, "sinh": math.sinh,
    "cosh": math.cosh, "tanh": math.tanh, "exp": math.exp, "log": math.log,
    "sqrt": math.sqrt, "abs": math.fabs, "min": min, "max": max,
    "step": lambda z: 1.0 if z >= 0 else 0.0,
}
_FLOAT_CONSTANTS = {"pi": math.pi, "e": math.e}

_NAME_RE = re.compile(r"[A-Za-z][A-Za-z0-9_]*")
_NUMBER_RE = re.compile(
    r"(?:(?P<int>[0-9]+)(?:\.(?P<frac>[0-9]*))?|\.(?P<frac2>[0-9]+))"
    r"(?:[eE](?P<esign>[+-]?)(?P<exp>[0-9]+))?"
)
_WHITESPACE = " \t\r\n"
_OPERATORS = "+-*/(),"


class _Token(NamedTuple):
    kind: str  # "num", "name", "op" or "end"
    text: str
    column: int  # 1-based


class _Node(NamedTuple):
    """A node of the parse tree: what SymPy will be asked to build.

    ``kind`` is "num" (``number`` its exact value), "var", "const", "neg",
    "add" (``ops``: the sign tokens, None for the first term), "mul"
    (``ops``: the operator tokens, None for the first factor), "pow" or
    "call" (``token`` the function name). ``value`` is the node's value in
    double precision when it is a constant that has one, else None.
    """

    kind: str
    token: _Token
    children: tuple["_Node", ...] = ()
    ops: tuple[_Token | None, ...] = ()
    number: int | Fraction = 0
    value: float | None = None


def _show(ch: str) -> str:
    return f"'{ch}'" if ch.isprintable() else repr(ch)


def _error(what: str, message: str, reason: ExpressionLimit | None = None,
           token: _Token | None = None, limit: int | None = None,
           value: int | None = None) -> ExpressionError:
    return ExpressionError(f"{what}: {message}", what=what,
                           column=None if token is None else token.column,
                           token=None if token is None else token.text,
                           reason=reason, limit=limit, value=value)


class _Parser:
    """Recursive-descent parser with a lazy tokenizer (one per call).

    It builds a :class:`_Node` tree and counts against the budget as it
    goes, so that an expression over a limit is refused at the token that
    crosses it, before SymPy is involved.
    """

    def __init__(self, text: str, variables: Sequence[str], what: str):
        self.text = text
        self.variables = variables
        self.what = what
        # Tokens are produced lazily (one token of look-ahead) so that the
        # first problem from the left is the one reported.
        self.tokens: list[_Token] = []
        self.scan = 0  # index of the next unscanned character
        self.pos = 0
        self.depth = 0
        self.open_parens = 0
        self.operations = 0
        self.arguments = 0  # of min and max, all calls together

    # -- errors ---------------------------------------------------------
    def fail(self, message: str, token: _Token | None = None,
             reason: ExpressionLimit | None = None, limit: int | None = None,
             value: int | None = None) -> ExpressionError:
        return _error(self.what, message, reason, token, limit, value)

    def unexpected(self, tok: _Token) -> ExpressionError:
        if tok.kind == "end":
            hint = " (missing ')')" if self.open_parens else ""
            return self.fail(f"expression ended unexpectedly at column {tok.column}{hint}", tok)
        return self.fail(f"unexpected '{tok.text}' at column {tok.column}", tok)

    # -- tokenizer ------------------------------------------------------
    def _scan_token(self) -> _Token:
        text, i, n = self.text, self.scan, len(self.text)
        while i < n and text[i] in _WHITESPACE:
            i += 1
        col = i + 1
        if i >= n:
            self.scan = n
            return _Token("end", "", n + 1)
        ch = text[i]
        if not ch.isascii():
            raise self.fail(f"non-ASCII character {_show(ch)} at column {col}",
                            _Token("char", ch, col))
        if text.startswith("**", i):
            tok = _Token("op", "**", col)
        elif ch in _OPERATORS:
            tok = _Token("op", ch, col)
        elif (m := _NUMBER_RE.match(text, i)) is not None:
            tok = _Token("num", m.group(0), col)
        elif (m := _NAME_RE.match(text, i)) is not None:
            tok = _Token("name", m.group(0), col)
        else:
            raise self.fail(f"unexpected character {_show(ch)} at column {col}",
                            _Token("char", ch, col))
        self.scan = i + len(tok.text)
        return tok

    # -- helpers --------------------------------------------------------
    def peek(self) -> _Token:
        while len(self.tokens) <= self.pos:
            self.tokens.append(self._scan_token())
        return self.tokens[self.pos]

    def advance(self) -> _Token:
        tok = self.peek()
        self.pos += 1
        return tok

    def at_op(self, *ops: str) -> bool:
        tok = self.peek()
        return tok.kind == "op" and tok.text in ops

    def enter(self, tok: _Token) -> None:
        self.depth += 1
        if self.depth > MAX_DEPTH:
            raise self.fail(f"nesting deeper than {MAX_DEPTH} levels at column {tok.column}",
                            tok, "depth", MAX_DEPTH, self.depth)

    def operation(self, tok: _Token) -> None:
        """Count one operator or call against :data:`MAX_OPERATIONS`."""
        self.operations += 1
        if self.operations > MAX_OPERATIONS:
            raise self.fail(f"too many operations (more than {MAX_OPERATIONS}) at column "
                            f"{tok.column}", tok, "operations", MAX_OPERATIONS,
                            self.operations)

    def argument(self, name: _Token) -> None:
        """Count one argument of min/max against :data:`MAX_ARGUMENTS`."""
        self.arguments += 1
        if self.arguments > MAX_ARGUMENTS:
            raise self.fail(f"too many arguments of min and max (more than {MAX_ARGUMENTS} "
                            f"in all) at column {name.column}", name, "arguments",
                            MAX_ARGUMENTS, self.arguments)

    def constant(self, compute: Callable[[], float], tok: _Token,
                 problem: str = "constant too large") -> float | None:
        """The value of a constant node in double precision, or None if undefined.

        Only its magnitude is checked here: an overflow is refused, a domain
        error (``sqrt(-1)``) is left to SymPy and to the checks of the caller.
        """
        try:
            value = compute()
        except (ValueError, ZeroDivisionError, TypeError):
            return None
        except OverflowError:
            value = math.inf
        if isinstance(value, complex):
            return None
        if not math.isfinite(value):
            raise self.fail(f"{problem} at column {tok.column} (beyond double precision)",
                            tok, "number")
        return float(value)

    def expect_close(self) -> None:
        tok = self.peek()
        if not (tok.kind == "op" and tok.text == ")"):
            if tok.kind == "end":
                raise self.unexpected(tok)
            raise self.fail(f"unexpected '{tok.text}' at column {tok.column} (expected ')')", tok)
        self.advance()
        self.open_parens -= 1

    # -- grammar --------------------------------------------------------
    def parse(self) -> _Node:
        result = self.expr()
        tok = self.peek()
        if tok.kind != "end":
            raise self.unexpected(tok)
        return result

    def expr(self) -> _Node:
        first = self.term()
        terms, value = [first], first.value
        signs: list[_Token | None] = [None]
        while self.at_op("+", "-"):
            op = self.advance()
            self.operation(op)
            term = self.term()
            terms.append(term)
            signs.append(op)
            if value is not None and term.value is not None:
                left, right = value, term.value
                value = self.constant(lambda: left + (-right if op.text == "-" else right), op)
            else:
                value = None
        if len(terms) == 1:
            return first
        return _Node("add", first.token, tuple(terms), ops=tuple(signs), value=value)

    def term(self) -> _Node:
        first = self.unary()
        factors, value = [first], first.value
        ops: list[_Token | None] = [None]
        while self.at_op("*", "/"):
            op = self.advance()
            self.operation(op)
            factor = self.unary()
            factors.append(factor)
            ops.append(op)
            if value is not None and factor.value is not None:
                left, right = value, factor.value
                value = self.constant(lambda: left / right if op.text == "/" else left * right, op)
            else:
                value = None
        if len(factors) == 1:
            return first
        return _Node("mul", first.token, tuple(factors), ops=tuple(ops), value=value)

    def unary(self) -> _Node:
        if self.at_op("+", "-"):
            op = self.advance()
            self.operation(op)
            self.enter(op)
            operand = self.unary()
            self.depth -= 1
            if op.text == "+":
                return operand
            value = None if operand.value is None else -operand.value
            return _Node("neg", op, (operand,), value=value)
        return self.power()

    def power(self) -> _Node:
        base = self.atom()
        if not self.at_op("**"):
            return base
        op = self.advance()
        self.operation(op)
        self.enter(op)
        exponent = self.unary()  # right-associative: 2**3**2 == 2**9
        self.depth -= 1
        if exponent.value is not None and not abs(exponent.value) <= MAX_EXPONENT:
            raise self.fail(f"exponent {exponent.value:.6g} too large at column {op.column} "
                            f"(|exponent| must be <= {MAX_EXPONENT})", op, "number")
        value = None
        if base.value is not None and exponent.value is not None:
            x, y = base.value, exponent.value
            value = self.constant(lambda: math.pow(x, y), op, "power too large")
        return _Node("pow", op, (base, exponent), value=value)

    def atom(self) -> _Node:
        tok = self.advance()
        if tok.kind == "num":
            number = self.number(tok)
            return _Node("num", tok, number=number, value=float(number))
        if tok.kind == "name":
            known = tok.text in self.variables or tok.text in CONSTANTS or tok.text in FUNCTIONS
            if not known:  # report before looking ahead at the next token
                raise self.unknown(tok)
            if self.at_op("("):
                return self.call(tok)
            if tok.text in self.variables:
                return _Node("var", tok)
            if tok.text in CONSTANTS:
                return _Node("const", tok, value=_FLOAT_CONSTANTS[tok.text])
            raise self.fail(  # a function name without a call
                f"function '{tok.text}' must be called, as in {tok.text}(...) "
                f"(column {tok.column})", tok)
        if tok.kind == "op" and tok.text == "(":
            self.enter(tok)
            self.open_parens += 1
            inner = self.expr()
            self.expect_close()
            self.depth -= 1
            return inner
        raise self.unexpected(tok)

    def unknown(self, tok: _Token) -> ExpressionError:
        allowed = ", ".join(self.variables) or "none"
        return self.fail(f"unknown name '{tok.text}' at column {tok.column} "
                         f"(variables: {allowed})", tok)

    def call(self, name: _Token) -> _Node:
        if name.text not in FUNCTIONS:
            raise self.fail(f"'{name.text}' is not a function (column {name.column})", name)
        self.operation(name)
        low, high, _ = FUNCTIONS[name.text]
        counted = name.text in ("min", "max")
        paren = self.advance()
        self.enter(paren)
        self.open_parens += 1
        args: list[_Node] = []
        if not self.at_op(")"):
            args.append(self.expr())
            while self.at_op(","):
                if counted:
                    self.argument(name)
                self.advance()
                args.append(self.expr())
            if counted:
                self.argument(name)
        self.expect_close()
        self.depth -= 1
        if len(args) < low or (high is not None and len(args) > high):
            if high is None:
                wanted = f"at least {low} arguments"
            else:
                wanted = f"{low} argument" + ("s" if low != 1 else "")
            raise self.fail(f"function '{name.text}' takes {wanted}, got {len(args)} "
                            f"(column {name.column})", name)
        value = None
        if all(a.value is not None for a in args):
            function = _FLOAT_FUNCTIONS[name.text]
            value = self.constant(lambda: function(*(a.value for a in args)), name)
        return _Node("call", name, tuple(args), value=value)

    def number(self, tok: _Token) -> int | Fraction:
        m = _NUMBER_RE.fullmatch(tok.text)
        assert m is not None  # the tokenizer matched the same pattern
        whole = m.group("int") or ""
        frac = m.group("frac") or m.group("frac2") or ""
        if m.group("exp") is None and "." not in tok.text and len(whole) <= 15:
            return int(whole)
        digits = (whole + frac).lstrip("0")
        if not digits:
            return 0
        if len(digits) > _MAX_SIGNIFICANT:
            raise self.fail(f"number '{tok.text}' has more than {_MAX_SIGNIFICANT} "
                            f"significant digits (column {tok.column})", tok, "number")
        exp_text = (m.group("exp") or "0").lstrip("0") or "0"
        # len() check first so that 1e<huge> never becomes a huge int.
        exponent = int(exp_text) if len(exp_text) <= 6 else 10**7
        if m.group("esign") == "-":
            exponent = -exponent
        exponent -= len(frac)
        magnitude = len(digits) - 1 + exponent  # floor(log10 |value|)
        if not -_MAX_DECIMAL_EXPONENT <= magnitude < _MAX_DECIMAL_EXPONENT:
            raise self.fail(f"number '{tok.text}' out of range at column {tok.column} "
                            f"(nonzero numbers need 1e-300 <= |x| < 1e300)", tok, "number")
        mantissa = int(digits)
        if exponent >= 0:
            return mantissa * 10**exponent
        return Fraction(mantissa, 10**-exponent)


class _Builder:
    """Builds the SymPy expression of a parse tree that passed the budget."""

    def __init__(self, variables: dict[str, sympy.Symbol], what: str):
        self.variables = variables
        self.what = what
        self.sizes: dict[sympy.Basic, int] = {}

    def fail(self, message: str, token: _Token | None = None) -> ExpressionError:
        return _error(self.what, message, None, token)

    def build(self, node: _Node) -> sympy.Expr:
        """The SymPy expression of ``node``, refused as soon as it exceeds :data:`MAX_SIZE`."""
        result = self.construct(node)
        size = expression_size(result, self.sizes)
        if size > MAX_SIZE:
            raise _error(self.what, f"too many operations once SymPy has simplified it "
                         f"({size} nodes, at most {MAX_SIZE})", "size", node.token,
                         MAX_SIZE, size)
        return result

    def construct(self, node: _Node) -> sympy.Expr:
        kind = node.kind
        if kind == "num":
            number = node.number
            if isinstance(number, Fraction):
                return sympy.Rational(number.numerator, number.denominator)
            return sympy.Integer(number)
        if kind == "var":
            return self.variables[node.token.text]
        if kind == "const":
            return CONSTANTS[node.token.text]
        if kind == "neg":
            return -self.build(node.children[0])
        if kind == "add":
            terms = [self.build(c) for c in node.children]
            terms = [-t if op is not None and op.text == "-" else t
                     for t, op in zip(terms, node.ops)]
            # One Add for the whole chain: repeated a + b is quadratic in sympy.
            return sympy.Add(*terms)
        if kind == "mul":
            factors = []
            for child, op in zip(node.children, node.ops):
                factor = self.build(child)
                if op is not None and op.text == "/":
                    if factor == 0:
                        raise self.fail(f"division by zero at column {op.column}", op)
                    factor = sympy.Pow(factor, -1)
                factors.append(factor)
            return sympy.Mul(*factors)
        if kind == "pow":
            base, exponent = (self.build(c) for c in node.children)
            self.check_power(base, exponent, node.token)
            return sympy.Pow(base, exponent)
        assert kind == "call"
        name = node.token
        args = [self.build(c) for c in node.children]
        try:
            return FUNCTIONS[name.text][2](*args)
        except (TypeError, ValueError, ArithmeticError) as exc:
            raise self.fail(f"cannot evaluate '{name.text}' at column {name.column}: {exc}",
                            name) from None

    def check_power(self, base: sympy.Expr, exponent: sympy.Expr, op: _Token) -> None:
        if not exponent.is_number:
            return  # symbolic exponent (x**l): nothing to precompute
        try:
            value = complex(exponent.evalf(15))
        except (TypeError, ValueError, ArithmeticError):
            raise self.fail(f"exponent cannot be evaluated at column {op.column}", op) from None
        if not abs(value) <= MAX_EXPONENT:  # also catches nan
            shown = f"{value.real:.6g}" if value.imag == 0 else f"of magnitude {abs(value):.6g}"
            raise _error(self.what, f"exponent {shown} too large at column {op.column} "
                         f"(|exponent| must be <= {MAX_EXPONENT})", "number", op)
        # SymPy raises exact coefficients to the power (it distributes
        # (1e299*l)**64 onto the number): bound the size of the result.
        bits = max((max(abs(q.p).bit_length(), q.q.bit_length())
                    for q in base.atoms(sympy.Rational) if q != 0), default=0)
        if bits * abs(value) > _MAX_POWER_BITS:
            raise _error(self.what, f"power too large at column {op.column}", "number", op)


def _symbols(variables: Sequence[str]) -> dict[str, sympy.Symbol]:
    out: dict[str, sympy.Symbol] = {}
    for name in variables:
        if not isinstance(name, str) or _NAME_RE.fullmatch(name) is None:
            raise ValueError(f"invalid variable name {name!r}")
        if name in FUNCTIONS or name in CONSTANTS:
            raise ValueError(f"variable name {name!r} is reserved")
        out[name] = sympy.Symbol(name, real=True)
    return out


def expression_size(expr: sympy.Basic, sizes: dict[sympy.Basic, int] | None = None) -> int:
    """Nodes of ``expr`` as a tree, in time proportional to its distinct nodes.

    A subexpression that occurs twice counts twice (as in ``count_ops``,
    which walks the tree and takes seconds on a tree of 10^5 nodes that
    SymPy stores as a few hundred).

    Parameters
    ----------
    expr : sympy.Basic
        Any SymPy object.
    sizes : dict, optional
        Sizes already known, updated (to size a growing expression
        without walking its known parts again).

    Returns
    -------
    int
        1 for an atom, 1 + the sizes of the arguments otherwise.
    """
    if sizes is None:
        sizes = {}
    stack: list[tuple[sympy.Basic, bool]] = [(expr, False)]
    while stack:
        node, ready = stack.pop()
        if node in sizes:
            continue
        if ready or not node.args:
            sizes[node] = 1 + sum(sizes[a] for a in node.args)
        else:
            stack.append((node, True))
            stack.extend((a, False) for a in node.args if a not in sizes)
    return sizes[expr]


def distinct_nodes(exprs: Sequence[sympy.Basic]) -> list[sympy.Basic]:
    """Every distinct subexpression of ``exprs``, each visited once.

    ``Basic.atoms``, ``xreplace`` and ``free_symbols`` walk the tree, in
    which a law's chain repeats its subexpressions thousands of times.
    """
    seen: set[sympy.Basic] = set()
    stack = list(exprs)
    while stack:
        node = stack.pop()
        if node not in seen:
            seen.add(node)
            stack.extend(node.args)
    return list(seen)


def replaced_all(exprs: Sequence[sympy.Basic],
                 mapping: dict[sympy.Basic, sympy.Basic]) -> list[sympy.Basic]:
    """``[e.xreplace(mapping) for e in exprs]``, each distinct subexpression rebuilt once."""
    done: dict[sympy.Basic, sympy.Basic] = dict(mapping)
    stack: list[tuple[sympy.Basic, bool]] = [(e, False) for e in exprs]
    while stack:
        node, ready = stack.pop()
        if node in done:
            continue
        if not node.args:
            done[node] = node
        elif ready:
            args = [done[a] for a in node.args]
            changed = any(new is not old for new, old in zip(args, node.args))
            done[node] = node.func(*args) if changed else node
        else:
            stack.append((node, True))
            stack.extend((a, False) for a in node.args if a not in done)
    return [done[e] for e in exprs]


def free_symbols_of(exprs: Sequence[sympy.Basic]) -> set[sympy.Basic]:
    """``set().union(*(e.free_symbols for e in exprs))``, each distinct subexpression once.

    A node whose class has a ``free_symbols`` of its own (a symbol, a
    ``Derivative``, anything that binds variables) answers for itself.
    """
    found: set[sympy.Basic] = set()
    seen: set[sympy.Basic] = set()
    stack = list(exprs)
    while stack:
        node = stack.pop()
        if node in seen:
            continue
        seen.add(node)
        if type(node).free_symbols is sympy.Basic.free_symbols:
            stack.extend(node.args)
        else:
            found |= node.free_symbols
    return found


def parse_expression(
    text: str, variables: Sequence[str], *, what: str = "expression"
) -> sympy.Expr:
    """Parse a whitelisted arithmetic expression into sympy.

    Parameters
    ----------
    text : str
        The user's expression, e.g. ``"cos(l) + 0.5*step(l - 1)"``.
    variables : sequence of str
        Names allowed as variables; each becomes
        ``sympy.Symbol(name, real=True)``.
    what : str, optional
        Parameter name used in every error message (``"path_x"``).

    Returns
    -------
    sympy.Expr
        The expression; its free symbols are among the variables.
        Numbers are exact (``Integer``/``Rational``); ``step(z)`` is
        ``Piecewise((1, z >= 0), (0, True))``; ``min``/``max`` are
        ``Min``/``Max``; ``abs`` is ``Abs``; ``log`` is natural.

    Raises
    ------
    ExpressionError
        If the text is not in the grammar or exceeds a limit of the
        budget (the module docstring); the message names ``what``, the
        offending token and its column, or the limit.
    ValueError
        If ``variables`` holds an invalid or reserved name (a bug in
        the caller, not in the user input).
    """
    symbols = _symbols(variables)
    if not isinstance(text, str):
        raise ExpressionError(f"{what}: expected a string, got {type(text).__name__}", what=what)
    if len(text) > MAX_LENGTH:
        raise _error(what, f"expression too long: longer than {MAX_LENGTH} characters "
                     f"({len(text)})", "length", limit=MAX_LENGTH, value=len(text))
    if not text.strip(_WHITESPACE):
        raise ExpressionError(f"{what}: empty expression", what=what)
    tree = _Parser(text, list(symbols), what).parse()
    try:
        result = _Builder(symbols, what).build(tree)
    except ExpressionError:
        raise
    except (TypeError, ValueError, ArithmeticError, RecursionError) as exc:
        # A sympy constructor refused the (already whitelisted) input.
        raise ExpressionError(f"{what}: cannot build expression: {exc}", what=what) from None
    if result.has(sympy.zoo, sympy.nan, sympy.oo, -sympy.oo):
        raise ExpressionError(f"{what}: expression is undefined (division by zero or log(0)?)",
                              what=what)
    return result


# -- differentiation under a budget --------------------------------------------

class DerivativeBudget:
    """The work the derivatives of one parameter may cost, all together.

    One budget per parameter and per object that differentiates it (a
    :class:`~controllers.paths.Path` holds one for ``path_x``, one for
    ``path_y``...), passed to every :func:`differentiate` call for it. It
    also remembers the derivatives of the subexpressions it has seen, so a
    higher derivative does not redo the work of a lower one.

    Parameters
    ----------
    what : str
        The parameter, for the message (``"path_x"``).
    work : int, optional
        Allowed work, in SymPy operations (nodes built, weighted by their
        number of arguments); default :data:`MAX_DERIVATIVE_WORK`.
    size : int, optional
        Largest derivative, in tree nodes; default :data:`MAX_DERIVATIVE_SIZE`.

    Attributes
    ----------
    used : int
        The work spent so far.
    """

    def __init__(self, what: str = "expression", work: int = MAX_DERIVATIVE_WORK,
                 size: int = MAX_DERIVATIVE_SIZE) -> None:
        self.what = what
        self.work = int(work)
        self.size = int(size)
        self.used = 0
        self._memo: dict[sympy.Symbol, dict[sympy.Basic, sympy.Expr]] = {}
        self._heights: dict[sympy.Basic, int] = {}

    def spend(self, amount: int) -> None:
        """Count ``amount`` of work; refuse as soon as the total exceeds :attr:`work`."""
        self.used += amount
        if self.used > self.work:
            raise _error(self.what, f"derivatives grow too large (more than {self.work} "
                         "operations to differentiate it)", "derivatives",
                         limit=self.work, value=self.used)

    def charge(self, node: sympy.Expr) -> sympy.Expr:
        """Count the work of having built ``node``; return it.

        SymPy's constructors sort and compare their arguments, and a
        comparison walks down as far as two arguments agree: a node costs
        its number of arguments times its height (1 for an atom).
        """
        args = node.args
        if args:
            heights = self._heights
            height = 1 + max(self.height(a) if heights.get(a) is None else heights[a]
                             for a in args)
            heights[node] = height
            self.spend((len(args) + 1) * height)
        return node

    def height(self, expr: sympy.Basic) -> int:
        """Levels of ``expr`` (0 for an atom), remembered."""
        heights = self._heights
        stack: list[tuple[sympy.Basic, bool]] = [(expr, False)]
        while stack:
            node, ready = stack.pop()
            if node in heights:
                continue
            if ready or not node.args:
                heights[node] = 1 + max((heights[a] for a in node.args), default=-1)
            else:
                stack.append((node, True))
                stack.extend((a, False) for a in node.args if a not in heights)
        return heights[expr]

    def check_size(self, expr: sympy.Expr) -> None:
        """Refuse a derivative of more than :attr:`size` tree nodes."""
        size = expression_size(expr)
        if size > self.size:
            raise _error(self.what, f"derivatives grow too large (a derivative has {size} "
                         f"nodes, at most {self.size})", "derivatives", limit=self.size,
                         value=size)

    def memo(self, symbol: sympy.Symbol) -> dict[sympy.Basic, sympy.Expr]:
        return self._memo.setdefault(symbol, {})


# Distributions: their derivatives are DiracDelta terms, zero wherever the
# derivative exists (and lambdify cannot print them).
_DISTRIBUTIONAL = (sympy.Heaviside, sympy.sign, sympy.DiracDelta)
_CHAIN_RULE = (Function._eval_derivative, MinMaxBase._eval_derivative)


def _sympy_diff(e: sympy.Basic, s: sympy.Symbol) -> sympy.Expr:
    """SymPy's ``diff(e, s)`` of a node with no rule here, its DiracDelta terms dropped."""
    result = sympy.diff(e, s)
    if result.has(sympy.DiracDelta):
        result = result.replace(sympy.DiracDelta, lambda *args: sympy.S.Zero)
    # Only expressions are differentiated here (the conditions of a
    # Piecewise are not), and SymPy's derivative of one is one.
    if not isinstance(result, sympy.Expr):
        raise TypeError(f"the derivative of {e} in {s} is not an expression: {result!r}")
    return result


def _chain_rule(e: Function, derivative: Callable[[sympy.Basic], sympy.Expr],
                charge: Callable[[sympy.Expr], sympy.Expr] = lambda x: x) -> sympy.Expr:
    """The derivative of ``f(a1, ..., an)``: the sum of ``f_i * da_i`` over the
    arguments whose derivative is not zero, as ``Function._eval_derivative``
    forms it (``charge`` counts each product against a budget)."""
    terms = []
    for i, a in enumerate(e.args, 1):
        da = derivative(a)
        if da.is_zero:
            continue
        try:
            df = e.fdiff(i)
        except ArgumentIndexError:
            df = Function.fdiff(e, i)
        terms.append(charge(charge(df) * da))
    return sympy.Add(*terms)


class _Differentiator:
    """``d/d symbol`` with SymPy's own rules, node by node, under a budget.

    Each rule is the one of the node's ``_eval_derivative`` in SymPy,
    applied bottom-up over the distinct nodes, with every node built
    charged to the budget as it is built (:meth:`DerivativeBudget.charge`),
    and with the derivatives of ``Heaviside``, ``sign`` and ``DiracDelta``
    taken as 0 at once rather than built and dropped afterwards (the
    derivative of a ``Min`` of ``n`` arguments would otherwise hold ``n``
    nested ``Min`` derivatives). Products are built as one ``Mul`` where
    SymPy multiplies pairwise (re-sorting the product at each factor): the
    same product, and the results are SymPy's up to the grouping of terms.
    """

    def __init__(self, symbol: sympy.Symbol, budget: DerivativeBudget) -> None:
        self.symbol = symbol
        self.budget = budget
        self.memo = budget.memo(symbol)

    def __call__(self, expr: sympy.Basic) -> sympy.Expr:
        found = self.memo.get(expr)
        if found is None:
            found = self.memo[expr] = self.rule(expr)
        return found

    def product(self, factors: Sequence[sympy.Expr]) -> sympy.Expr:
        # A Rational times an Add distributes, as in SymPy's pairwise product.
        head, rest = factors[0], list(factors[1:])
        while rest and (head.is_Rational or rest[0].is_Rational):
            head = head * rest.pop(0)
        return self.budget.charge(sympy.Mul(head, *rest) if rest else head)

    def rule(self, e: sympy.Basic) -> sympy.Expr:
        s, charge = self.symbol, self.budget.charge
        zero = sympy.S.Zero
        if e == s:
            return sympy.S.One
        if not e.args:
            return zero
        if isinstance(e, sympy.Add):
            return charge(sympy.Add(*[self(a) for a in e.args]))
        if isinstance(e, sympy.Mul):
            args = list(e.args)
            terms = []
            for i, a in enumerate(args):
                d = self(a)
                if d:
                    terms.append(self.product(args[:i] + [d] + args[i + 1:]))
            return charge(sympy.Add.fromiter(terms))
        if isinstance(e, sympy.Pow):
            base, exponent = e.args
            dbase, dexp = self(base), self(exponent)
            if not (dbase or dexp):
                return zero
            inner = charge(charge(dexp * sympy.log(base))
                           + charge(charge(dbase * exponent) / base))
            return charge(e * inner)
        if isinstance(e, _DISTRIBUTIONAL):
            return zero
        if isinstance(e, sympy.Piecewise):
            pieces = [(self(x), c) for x, c in (pair.args for pair in e.args)]
            if not any(x for x, _ in pieces):
                return zero
            return charge(e.func(*pieces))
        real = s.is_extended_real
        if isinstance(e, sympy.Abs) and real:
            a = e.args[0]
            da = self(a)
            if not da:
                return zero
            if a.is_extended_real or a.is_imaginary:
                return charge(da * sympy.sign(sympy.conjugate(a)))
            rv = (sympy.re(a) * sympy.re(da) + sympy.im(a) * sympy.im(da)) / sympy.Abs(a)
            self.budget.spend(expression_size(rv))  # rewrite walks the tree
            return charge(rv.rewrite(sympy.sign))
        if isinstance(e, (sympy.re, sympy.im, sympy.conjugate)) and real:
            da = self(e.args[0])
            return charge(e.func(da)) if da else zero
        if isinstance(e, Function) and type(e)._eval_derivative in _CHAIN_RULE:
            return charge(_chain_rule(e, self, charge))
        # Anything else (Derivative of an opaque function, ...): SymPy's own
        # diff, charged the size of its result.
        result = _sympy_diff(e, s)
        self.budget.spend(expression_size(result))
        return result


class Derivatives:
    """SymPy's ``diff``, each distinct subexpression differentiated once.

    For expressions built by the program (the laws' chains), not by the
    user: no budget. ``sympy.diff`` differentiates a subexpression again
    wherever it occurs and walks every partial result once more (to put its
    ``Derivative`` objects in canonical order), so the Lie derivatives of a
    chain, whose trees repeat the same subexpressions thousands of times,
    cost time in the size of the tree. Here the nodes SymPy differentiates
    by a rule of its own (``Add``, ``Mul``, ``Pow``, and functions by the
    chain rule: ``sin``, the opaque ``s`` and ``sigma``) are built by that
    rule with the same operations, bottom-up over the distinct nodes, and
    remembered per symbol for every later call; every other node (a
    ``Derivative``, ``Abs``, ``Piecewise``, ...) is SymPy's ``diff`` of that
    node. The result is ``sympy.diff(expr, symbol)`` itself (equal as an
    expression) without its ``DiracDelta`` terms (see :func:`differentiate`),
    for an ``expr`` that has none: the derivatives of ``Heaviside``, ``sign``
    and ``DiracDelta`` are 0 at once.
    """

    def __init__(self) -> None:
        self._memo: dict[sympy.Symbol, dict[sympy.Basic, sympy.Expr]] = {}

    def __call__(self, expr: sympy.Basic, symbol: sympy.Symbol) -> sympy.Expr:
        """``d expr / d symbol``."""
        memo = self._memo.setdefault(symbol, {})
        stack: list[tuple[sympy.Basic, bool]] = [(sympy.sympify(expr), False)]
        while stack:
            node, ready = stack.pop()
            if node in memo:
                continue
            kind = self._kind(node)
            # The rules build on the arguments' derivatives; SymPy's diff needs none here.
            needs = kind in ("add", "mul", "pow", "chain")
            pending = [a for a in node.args if a not in memo] if needs else []
            if ready or not pending:
                memo[node] = self._rule(node, kind, symbol, memo)
            else:
                stack.append((node, True))
                stack.extend((a, False) for a in pending)
        return memo[sympy.sympify(expr)]

    @staticmethod
    def _kind(node: sympy.Basic) -> str:
        """Which of SymPy's rules differentiates ``node`` ('': its own diff)."""
        kind = type(node)
        if kind is sympy.Add:
            return "add"
        if kind is sympy.Mul:
            return "mul"
        if kind is sympy.Pow:
            return "pow"
        if isinstance(node, _DISTRIBUTIONAL):
            return "distribution"
        if isinstance(node, Function) and type(node)._eval_derivative is Function._eval_derivative:
            return "chain"
        return ""

    @staticmethod
    def _rule(e: sympy.Basic, kind: str, s: sympy.Symbol,
              d: dict[sympy.Basic, sympy.Expr]) -> sympy.Expr:
        zero = sympy.S.Zero
        if not e.args:
            return sympy.S.One if e == s else zero
        if kind == "add":  # Add._eval_derivative
            return sympy.Add(*[d[a] for a in e.args])
        if kind == "mul":  # Mul._eval_derivative_n_times, n = 1: one Mul per factor
            assert isinstance(e, sympy.Mul)  # what _kind calls "mul"
            args = list(e.args)
            return sympy.Add(*[sympy.Mul(*args[:i], d[a], *args[i + 1:])
                               for i, a in enumerate(args) if d[a] is not zero])
        if kind == "pow":  # Pow._eval_derivative
            assert isinstance(e, sympy.Pow)  # what _kind calls "pow"
            base, exponent = e.args
            dbase, dexp = d[base], d[exponent]
            if dbase is zero and dexp is zero:
                return zero
            log_term = zero if dexp is zero else dexp * sympy.log(base)
            return e * (log_term + dbase * exponent / base)
        if kind == "distribution":  # a DiracDelta term, dropped
            return zero
        if kind == "chain":  # Function._eval_derivative
            assert isinstance(e, Function)  # what _kind calls "chain"
            return _chain_rule(e, d.__getitem__)
        return _sympy_diff(e, s)


def differentiate(expr: sympy.Expr, symbol: sympy.Symbol, order: int = 1,
                  what: str = "expression",
                  budget: DerivativeBudget | int | None = MAX_DERIVATIVE_WORK) -> sympy.Expr:
    """Differentiate and drop distributional terms, under a budget.

    Derivatives of ``abs``, ``min`` and ``max`` produce ``sign`` and
    ``Heaviside`` (printable by ``lambdify``), whose derivatives are
    ``DiracDelta`` terms, zero wherever the derivative exists and not
    printable by lambdify: they are 0 here.

    Parameters
    ----------
    expr : sympy.Expr
        Expression, typically from :func:`parse_expression`.
    symbol : sympy.Symbol
        Variable; create it as ``sympy.Symbol(name, real=True)``.
    order : int, optional
        Derivative order (>= 1).
    what : str, optional
        Name of the parameter the expression came from, for the message
        (a :class:`DerivativeBudget` names its own).
    budget : DerivativeBudget, int or None, optional
        The parameter's budget, shared by all the calls that differentiate
        it; an int is the work of a fresh one; None: no budget and SymPy's
        ``diff`` (by :class:`Derivatives`), for expressions built by the
        program (the laws' chains), not by the user.

    Returns
    -------
    sympy.Expr
        The ``order``-th derivative without ``DiracDelta`` terms.

    Raises
    ------
    ExpressionError
        With ``reason == "derivatives"``, as soon as the budget is spent
        or a derivative is larger than its size limit.
    """
    if budget is None:
        derivatives = Derivatives()
        for _ in range(order):
            expr = derivatives(expr, symbol)
        return expr
    if not isinstance(budget, DerivativeBudget):
        budget = DerivativeBudget(what, budget)
    derivative = _Differentiator(symbol, budget)
    for _ in range(order):
        try:
            expr = derivative(expr)
        except RecursionError:
            raise _error(budget.what, "derivatives grow too large (nested too deeply to "
                         "differentiate)", "derivatives") from None
        budget.check_size(expr)
    return expr
