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
