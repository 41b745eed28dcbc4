"""Whitelist parser for path and speed-reference expressions.

User strings (``path_x``, ``speed_ref`` ...) are turned into sympy
expressions by a tokenizer and a recursive-descent parser written here.
Nothing in the input is ever executed: the text is never handed to
``eval``, ``exec``, ``compile``, :mod:`ast`, ``sympify`` or
``parse_expr`` (none of those is a sandbox).

Grammar (the public contract)::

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

Limits, chosen so that hostile input is rejected quickly:

* :data:`MAX_LENGTH` characters per expression;
* :data:`MAX_DEPTH` nesting levels (parentheses, function calls, chains
  of unary signs and chains of ``**`` all count), so that the parser
  raises :class:`ExpressionError`, never :class:`RecursionError`;
* :data:`MAX_EXPONENT`: an exponent that is a number must not exceed it
  in absolute value (``2**1000`` and ``9**9**9`` are rejected before
  sympy computes them); a symbolic exponent such as ``x**l`` is allowed;
* numbers: nonzero literals must satisfy ``1e-300 <= |v| < 1e300`` and
  have at most 30 significant digits; they are converted exactly
  (``Integer`` / ``Rational``).
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from typing import NamedTuple

import sympy

from .errors import ExpressionError

__all__ = [
    "MAX_OPERATIONS",
    "MAX_DERIVATIVE_OPERATIONS",
    "MAX_DEPTH",
    "MAX_EXPONENT",
    "MAX_LENGTH",
    "FUNCTIONS",
    "CONSTANTS",
    "parse_expression",
    "differentiate",
]

#: Longest accepted expression, in characters.
MAX_LENGTH = 2000
#: Deepest accepted nesting (parentheses, calls, unary and power chains).
MAX_DEPTH = 50
#: Largest accepted absolute value of a numeric exponent of ``**``.
MAX_EXPONENT = 64

# Bound on the exact size of a numeric power (numerator/denominator
# bits). 2048 bits (~1e616) is far beyond any sensible literal but keeps
# ((10**64)**64)**64-style towers from allocating huge integers.
_MAX_POWER_BITS = 2048
MAX_OPERATIONS = 300
"""Largest expression a user may write, in SymPy operations (``count_ops``)."""
MAX_DERIVATIVE_OPERATIONS = 40_000
"""Largest derivative :func:`differentiate` returns before it refuses: the
derivatives of a product of many factors or of deeply nested functions grow
combinatorially, and would otherwise take minutes."""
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


def _show(ch: str) -> str:
    return f"'{ch}'" if ch.isprintable() else repr(ch)


class _Parser:
    """Recursive-descent parser with a lazy tokenizer (one per call)."""

    def __init__(self, text: str, variables: dict[str, sympy.Symbol], what: str):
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

    # -- errors ---------------------------------------------------------
    def fail(self, message: str, token: _Token | None = None) -> ExpressionError:
        return ExpressionError(
            f"{self.what}: {message}",
            what=self.what,
            column=None if token is None else token.column,
            token=None if token is None else token.text,
        )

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
            raise self.fail(f"nesting deeper than {MAX_DEPTH} levels at column {tok.column}", tok)

    def expect_close(self) -> None:
        tok = self.peek()
        if not (tok.kind == "op" and tok.text == ")"):
            if tok.kind == "end":
                raise self.unexpected(tok)
            raise self.fail(f"unexpected '{tok.text}' at column {tok.column} (expected ')')", tok)
        self.advance()
        self.open_parens -= 1

    # -- grammar --------------------------------------------------------
    def parse(self) -> sympy.Expr:
        result = self.expr()
        tok = self.peek()
        if tok.kind != "end":
            raise self.unexpected(tok)
        return result

    def expr(self) -> sympy.Expr:
        terms = [self.term()]
        while self.at_op("+", "-"):
            negative = self.advance().text == "-"
            term = self.term()
            terms.append(-term if negative else term)
        # One Add for the whole chain: repeated a + b is quadratic in sympy.
        return terms[0] if len(terms) == 1 else sympy.Add(*terms)

    def term(self) -> sympy.Expr:
        factors = [self.unary()]
        while self.at_op("*", "/"):
            op = self.advance()
            factor = self.unary()
            if op.text == "/":
                if factor == 0:
                    raise self.fail(f"division by zero at column {op.column}", op)
                factor = sympy.Pow(factor, -1)
            factors.append(factor)
        return factors[0] if len(factors) == 1 else sympy.Mul(*factors)

    def unary(self) -> sympy.Expr:
        if self.at_op("+", "-"):
            op = self.advance()
            self.enter(op)
            operand = self.unary()
            self.depth -= 1
            return -operand if op.text == "-" else operand
        return self.power()

    def power(self) -> sympy.Expr:
        base = self.atom()
        if not self.at_op("**"):
            return base
        op = self.advance()
        self.enter(op)
        exponent = self.unary()  # right-associative: 2**3**2 == 2**9
        self.depth -= 1
        self.check_power(base, exponent, op)
        return sympy.Pow(base, exponent)

    def check_power(self, base: sympy.Expr, exponent: sympy.Expr, op: _Token) -> None:
        if not exponent.is_number:
            return  # symbolic exponent (x**l): nothing to precompute
        try:
            value = complex(exponent.evalf(15))
        except (TypeError, ValueError, ArithmeticError):
            raise self.fail(f"exponent cannot be evaluated at column {op.column}", op) from None
        if not abs(value) <= MAX_EXPONENT:  # also catches nan
            shown = f"{value.real:.6g}" if value.imag == 0 else f"of magnitude {abs(value):.6g}"
            raise self.fail(
                f"exponent {shown} too large at column {op.column} "
                f"(|exponent| must be <= {MAX_EXPONENT})", op)
        # SymPy raises exact coefficients to the power (it distributes
        # (1e299*l)**64 onto the number): bound the size of the result.
        bits = max((max(abs(q.p).bit_length(), q.q.bit_length())
                    for q in base.atoms(sympy.Rational) if q != 0), default=0)
        if bits * abs(value) > _MAX_POWER_BITS:
            raise self.fail(f"power too large at column {op.column}", op)

    def atom(self) -> sympy.Expr:
        tok = self.advance()
        if tok.kind == "num":
            return self.number(tok)
        if tok.kind == "name":
            known = tok.text in self.variables or tok.text in CONSTANTS or tok.text in FUNCTIONS
            if not known:  # report before looking ahead at the next token
                raise self.unknown(tok)
            if self.at_op("("):
                return self.call(tok)
            if tok.text in self.variables:
                return self.variables[tok.text]
            if tok.text in CONSTANTS:
                return CONSTANTS[tok.text]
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

    def call(self, name: _Token) -> sympy.Expr:
        if name.text not in FUNCTIONS:
            raise self.fail(f"'{name.text}' is not a function (column {name.column})", name)
        low, high, builder = FUNCTIONS[name.text]
        paren = self.advance()
        self.enter(paren)
        self.open_parens += 1
        args: list[sympy.Expr] = []
        if not self.at_op(")"):
            args.append(self.expr())
            while self.at_op(","):
                self.advance()
                args.append(self.expr())
        self.expect_close()
        self.depth -= 1
        if len(args) < low or (high is not None and len(args) > high):
            if high is None:
                wanted = f"at least {low} arguments"
            else:
                wanted = f"{low} argument" + ("s" if low != 1 else "")
            raise self.fail(f"function '{name.text}' takes {wanted}, got {len(args)} "
                            f"(column {name.column})", name)
        try:
            return builder(*args)
        except (TypeError, ValueError, ArithmeticError) as exc:
            raise self.fail(f"cannot evaluate '{name.text}' at column {name.column}: {exc}",
                            name) from None

    def number(self, tok: _Token) -> sympy.Expr:
        m = _NUMBER_RE.fullmatch(tok.text)
        assert m is not None  # the tokenizer matched the same pattern
        whole = m.group("int") or ""
        frac = m.group("frac") or m.group("frac2") or ""
        if m.group("exp") is None and "." not in tok.text and len(whole) <= 15:
            return sympy.Integer(int(whole))
        digits = (whole + frac).lstrip("0")
        if not digits:
            return sympy.S.Zero
        if len(digits) > _MAX_SIGNIFICANT:
            raise self.fail(f"number '{tok.text}' has more than {_MAX_SIGNIFICANT} "
                            f"significant digits (column {tok.column})", tok)
        exp_text = (m.group("exp") or "0").lstrip("0") or "0"
        # len() check first so that 1e<huge> never becomes a huge int.
        exponent = int(exp_text) if len(exp_text) <= 6 else 10**7
        if m.group("esign") == "-":
            exponent = -exponent
        exponent -= len(frac)
        magnitude = len(digits) - 1 + exponent  # floor(log10 |value|)
        if not -_MAX_DECIMAL_EXPONENT <= magnitude < _MAX_DECIMAL_EXPONENT:
            raise self.fail(f"number '{tok.text}' out of range at column {tok.column} "
                            f"(nonzero numbers need 1e-300 <= |x| < 1e300)", tok)
        mantissa = int(digits)
        if exponent >= 0:
            return sympy.Integer(mantissa * 10**exponent)
        return sympy.Rational(mantissa, 10**-exponent)


def _symbols(variables: Sequence[str]) -> dict[str, sympy.Symbol]:
    out: dict[str, sympy.Symbol] = {}
    for name in variables:
        if not isinstance(name, str) or _NAME_RE.fullmatch(name) is None:
            raise ValueError(f"invalid variable name {name!r}")
        if name in FUNCTIONS or name in CONSTANTS:
            raise ValueError(f"variable name {name!r} is reserved")
        out[name] = sympy.Symbol(name, real=True)
    return out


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
        If the text is not in the grammar or exceeds a limit; the
        message names ``what``, the offending token and its column.
    ValueError
        If ``variables`` holds an invalid or reserved name (a bug in
        the caller, not in the user input).
    """
    symbols = _symbols(variables)
    if not isinstance(text, str):
        raise ExpressionError(f"{what}: expected a string, got {type(text).__name__}", what=what)
    if len(text) > MAX_LENGTH:
        raise ExpressionError(f"{what}: expression longer than {MAX_LENGTH} characters", what=what)
    if not text.strip(_WHITESPACE):
        raise ExpressionError(f"{what}: empty expression", what=what)
    parser = _Parser(text, symbols, what)
    try:
        result = parser.parse()
    except ExpressionError:
        raise
    except (TypeError, ValueError, ArithmeticError, RecursionError) as exc:
        # A sympy constructor refused the (already whitelisted) input.
        raise ExpressionError(f"{what}: cannot build expression: {exc}", what=what) from None
    if result.has(sympy.zoo, sympy.nan, sympy.oo, -sympy.oo):
        raise ExpressionError(f"{what}: expression is undefined (division by zero or log(0)?)",
                              what=what)
    operations = sympy.count_ops(result)
    if operations > MAX_OPERATIONS:
        raise ExpressionError(f"{what}: expression too large ({operations} operations, at most "
                              f"{MAX_OPERATIONS})", what=what)
    return result


def differentiate(expr: sympy.Expr, symbol: sympy.Symbol, order: int = 1,
                  what: str = "expression",
                  budget: int | None = MAX_DERIVATIVE_OPERATIONS) -> sympy.Expr:
    """Differentiate and drop distributional terms.

    Derivatives of ``abs``, ``min`` and ``max`` produce ``sign`` and
    ``Heaviside`` (printable by ``lambdify``) and then ``DiracDelta``,
    which is zero wherever the derivative exists and which lambdify
    cannot print; it is replaced by 0.

    Parameters
    ----------
    expr : sympy.Expr
        Expression, typically from :func:`parse_expression`.
    symbol : sympy.Symbol
        Variable; create it as ``sympy.Symbol(name, real=True)``.
    order : int, optional
        Derivative order (>= 1).
    what : str, optional
        Name of the parameter the expression came from, for the message.
    budget : int or None, optional
        Largest derivative (in ``count_ops``) accepted; None skips the
        check (it costs as much as the derivative itself), for expressions
        built from ones already checked.

    Returns
    -------
    sympy.Expr
        The ``order``-th derivative without ``DiracDelta`` terms.
    """
    for _ in range(order):
        expr = sympy.diff(expr, symbol)
        if expr.has(sympy.DiracDelta):
            expr = expr.replace(sympy.DiracDelta, lambda *args: sympy.S.Zero)
        if budget is not None and expr.count_ops() > budget:
            raise ExpressionError(f"{what}: expression too complex to differentiate: a "
                                  f"derivative has more than {budget} "
                                  "operations", what=what)
    return expr
