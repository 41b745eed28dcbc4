"""Exceptions raised while validating user-supplied path data.

Every exception derives from :class:`ValueError`, so code that only
wants to report "bad parameter" can catch ``ValueError``; code that
wants the details (which parameter, where in the string, which check on
which piece) catches the specific class and reads its attributes.
"""

from __future__ import annotations

from typing import Literal

__all__ = ["ExpressionError", "ExpressionLimit", "ImplicitFormError", "ParameterError",
           "PathError", "error_text", "one_line"]


ExpressionLimit = Literal["length", "depth", "operations", "arguments", "size", "number",
                          "derivatives"]
"""The limits of :mod:`controllers.expressions`, as :attr:`ExpressionError.reason`."""


def one_line(text: str) -> str:
    """Return ``text`` with every run of whitespace made one space.

    Messages go to logs, table cells and the command line's one line per
    problem; a newline or tab from a library's message would break them.

    Parameters
    ----------
    text : str
        Any message (``str(error)``).

    Returns
    -------
    str
        The words of ``text`` joined by single spaces, without leading or
        trailing whitespace.

    Examples
    --------
    >>> one_line("bad value\\n  at  line 3 ")
    'bad value at line 3'
    """
    return " ".join(str(text).split())


class ExpressionError(ValueError):
    """An expression string is not in the accepted grammar.

    Parameters
    ----------
    message : str
        Complete one-line message; by convention it starts with the
        parameter name, e.g. ``"path_x: unknown name 'os' at column 1"``.
    what : str
        Name of the parameter the expression came from (``"path_x"``).
    column : int or None
        1-based column of the offending character or token, if any.
    token : str or None
        The offending token text, if any.
    reason : str or None
        Which limit of :mod:`controllers.expressions` refused the
        expression: ``"length"``, ``"depth"``, ``"operations"``,
        ``"arguments"``, ``"size"``, ``"number"`` or ``"derivatives"``;
        None for text that is not in the grammar at all.
    limit, value : int or None
        For a refused limit: the limit, and the count that exceeded it
        (for ``"derivatives"`` the work spent when differentiation
        stopped, which exceeds the limit by at most one SymPy constructor).
    """

    def __init__(
        self,
        message: str,
        *,
        what: str = "expression",
        column: int | None = None,
        token: str | None = None,
        reason: ExpressionLimit | None = None,
        limit: int | None = None,
        value: int | None = None,
    ) -> None:
        super().__init__(message)
        self.what = what
        self.column = column
        self.token = token
        self.reason = reason
        self.limit = limit
        self.value = value


class PathError(ValueError):
    """A path specification is invalid or cannot be evaluated.

    Raised for inconsistent intervals, curves that are not regular or do
    not close, implicit forms that do not vanish on the curve, and for
    run-time evaluation failures (domain errors, overflow).
    """


FormCheck = Literal["gradient", "residual", "branch", "degree", "degenerate"]


class ImplicitFormError(PathError):
    """A piece of a chapter 5 implicit form fails one of its checks.

    A program reads the check, the piece and the measured value here
    instead of parsing the message. A resultant of high degree whose
    determinants lost their digits fails several checks at once, by
    amounts rounding decides; it is always reported as ``"residual"``
    (measured on its own polynomial curve, where ``s`` is zero in exact
    arithmetic, before the other checks).

    Parameters
    ----------
    message : str
        Complete one-line message, starting with the piece
        (``"piece [0, 1.88496] (degree 39, bernstein): ..."``).
    check : {"gradient", "residual", "branch", "degree", "degenerate"}
        The check that refused the piece: ``|grad s|`` nearly vanishes on
        the path; the zero set of ``s`` lies too far from the path, or
        from the polynomial curve it was computed from (rounding); a
        spurious branch of the zero set crosses a normal near the path;
        ``s`` would exceed the degree limit; the piece or its resultant is
        degenerate (a point, no gradient, all determinants zero).
    piece : tuple of float or None
        The piece's parameter interval ``(l0, l1)``, blending zones
        included, when known.
    degree : int or None
        Degree of the piece's polynomial approximation, when known.
    method : str or None
        The approximation method (``"bernstein"``, ...), when known.
    value : float or None
        The measured quantity that failed the check (the smallest
        ``|grad s|``, the largest ``|s| / |grad s|``, the number of
        crossings, the degree of ``s``), when there is one.
    """

    def __init__(self, message: str, *, check: FormCheck,
                 piece: tuple[float, float] | None = None, degree: int | None = None,
                 method: str | None = None, value: float | None = None) -> None:
        super().__init__(message)
        self.check: FormCheck = check
        self.piece = piece
        self.degree = degree
        self.method = method
        self.value = value


class ParameterError(ValueError):
    """A control-law parameter has a value the law cannot use.

    The message is one line and names the model and the parameter, e.g.
    ``"UnicycleTFL: parameter k1 = 2.0 must be negative"``.
    """


_WORDS = {
    "math domain error": "math domain error (the log or square root of a negative number, "
                         "say)",
    "math range error": "numerical overflow (a value beyond 1.8e308)",
    "(34, 'Numerical result out of range')": "numerical overflow (a value beyond 1.8e308)",
}


def error_text(error: BaseException) -> str:
    """One line saying in words what an arithmetic failure was.

    Python words an overflow in ``**`` as ``(34, 'Numerical result out of
    range')`` and one in ``exp`` as ``math range error``; a user should read
    "numerical overflow" for both.

    Parameters
    ----------
    error : BaseException
        The failure (usually an ArithmeticError or ValueError).

    Returns
    -------
    str
    """
    if isinstance(error, ZeroDivisionError):
        return "division by zero"
    text = one_line(str(error))
    if isinstance(error, OverflowError) and text not in _WORDS:
        return f"numerical overflow ({text})" if text else "numerical overflow"
    return _WORDS.get(text, text or type(error).__name__)
