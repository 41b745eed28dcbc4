"""Exceptions raised while validating user-supplied path data.

Both exceptions derive from :class:`ValueError`, so code that only
wants to report "bad parameter" can catch ``ValueError``; code that
wants the details (which parameter, where in the string) catches the
specific class.
"""

from __future__ import annotations

__all__ = ["ExpressionError", "ParameterError", "PathError"]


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
    """

    def __init__(
        self,
        message: str,
        *,
        what: str = "expression",
        column: int | None = None,
        token: str | None = None,
    ) -> None:
        super().__init__(message)
        self.what = what
        self.column = column
        self.token = token


class PathError(ValueError):
    """A path specification is invalid or cannot be evaluated.

    Raised for inconsistent intervals, curves that are not regular or do
    not close, implicit forms that do not vanish on the curve, and for
    run-time evaluation failures (domain errors, overflow).
    """


class ParameterError(ValueError):
    """A control-law parameter has a value the law cannot use.

    The message is one line and names the model and the parameter, e.g.
    ``"UnicycleTFL: parameter k1 = 2.0 must be negative"``.
    """
