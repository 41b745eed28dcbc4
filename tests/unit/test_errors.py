"""The exception module: one-line messages, structured form failures."""
from __future__ import annotations

import pytest

from pathfollow.controllers import errors
from pathfollow.controllers.errors import ImplicitFormError, PathError, one_line


@pytest.mark.parametrize("text, expected", [
    ("bad value\n  at\tline 3 ", "bad value at line 3"),
    ("  one\r\ntwo  ", "one two"),
    ("", ""),
    ("already one line", "already one line"),
])
def test_one_line(text, expected):
    assert one_line(text) == expected


def test_one_line_is_exported():
    assert "one_line" in errors.__all__ and "ImplicitFormError" in errors.__all__


def test_implicit_form_error_is_a_path_error_with_fields():
    error = ImplicitFormError("piece [0, 1] (degree 3, chebyshev): bad", check="residual",
                              piece=(0.0, 1.0), degree=3, method="chebyshev", value=0.5)
    assert isinstance(error, PathError) and isinstance(error, ValueError)
    assert str(error) == "piece [0, 1] (degree 3, chebyshev): bad"
    assert (error.check, error.piece, error.degree, error.method, error.value) == (
        "residual", (0.0, 1.0), 3, "chebyshev", 0.5)
    with pytest.raises(PathError, match=r"^piece \[0, 1\]"):
        raise error


def test_arithmetic_failures_are_worded_for_users():
    import math

    from pathfollow.controllers.errors import error_text

    def failure(call):
        try:
            call()
        except (ArithmeticError, ValueError) as error:
            return error
        raise AssertionError("no failure")

    overflow = "numerical overflow (a value beyond 1.8e308)"
    assert error_text(failure(lambda: 10.0 ** 1000)) == overflow   # was "(34, 'Numerical ...')"
    assert error_text(failure(lambda: math.exp(1000))) == overflow   # was "math range error"
    assert error_text(failure(lambda: 1 / 0)) == "division by zero"
    assert error_text(failure(lambda: math.log(-1))).startswith("math domain error")
    assert error_text(ValueError("x must be\n positive")) == "x must be positive"
