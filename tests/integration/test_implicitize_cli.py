"""``pathfollow implicitize``: its JSON, the table, plots and bad input.

Run in-process through ``ssp.cli.main`` (no FMUs involved).
"""
from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest
import sympy

from pathfollow.controllers.approximation import METHODS
from pathfollow import cli
from pathfollow.cli import main

pytestmark = pytest.mark.integration

TABLE_5_1 = ["implicitize", "--x", "sin(l)", "--y", "l", "--interval", "0", "4*pi",
             "--pieces", "2", "--tol", "0.25"]


def test_json_is_the_documented_form_with_table_5_1(capsys):
    assert main(TABLE_5_1 + ["--json"]) == 0
    out = capsys.readouterr().out
    document = json.loads(out)  # one JSON object and nothing else
    pieces = document["pieces"]
    assert len(pieces) == 2
    assert all({"l0", "l1", "degree", "error"} <= set(p) for p in pieces)
    assert [p["degree"] for p in pieces] == [14, 14]
    assert [round(p["error"], 4) for p in pieces] == [0.2416, 0.2416]
    assert pieces[0]["l0"] == 0 and pieces[1]["l1"] == pytest.approx(4 * math.pi)
    assert pieces[0]["l1"] == pytest.approx(2 * math.pi) == pieces[1]["l0"]


def test_table_output(capsys):
    assert main(TABLE_5_1) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split() == ["piece", "interval", "degree", "error", "method", "tol"]
    assert lines[1].split() == ["1", "[0,", "6.28319]", "14", "0.241597", "bernstein", "0.25"]
    assert lines[2].split()[:4] == ["2", "[6.28319,", "12.5664]", "14"]
    assert lines[3] == "max error 0.241597 over 2 pieces"


def test_method_samples_and_max_degree_are_passed_on(capsys):
    args = ["implicitize", "--x", "2*cos(l) + cos(8*l)", "--y", "2*sin(l) + sin(8*l)",
            "--interval", "0", "2*pi", "--pieces", "8", "--method", "chebyshev",
            "--samples", "501", "--json"]
    assert main(args) == 0
    document = json.loads(capsys.readouterr().out)
    assert document["method"] == "chebyshev"
    assert [p["degree"] for p in document["pieces"]] == [5] * 8
    assert max(p["error"] for p in document["pieces"]) < 0.05
    assert main(args[:-1] + ["--max-degree", "4"]) == 2
    err = capsys.readouterr().err
    assert "chebyshev did not reach tol = 0.05 by max_degree = 4" in err


def test_help_lists_every_method():
    assert cli.IMPLICITIZE_METHODS == METHODS


@pytest.mark.parametrize("args, message", [
    (["--x", "sin(l", "--y", "l", "--interval", "0", "1"], "pathfollow: x: expression ended"),
    (["--x", "l", "--y", "import os", "--interval", "0", "1"], "pathfollow: y: "),
    (["--x", "l", "--y", "l", "--interval", "1", "0"],
     "pathfollow: interval [1, 0]: l1 must be finite and greater than l0"),
    (["--x", "l", "--y", "l", "--interval", "0", "pie"], "pathfollow: interval L1: unknown "
                                                         "name 'pie'"),
    (["--x", "l", "--y", "l", "--interval", "0", "1", "--method", "bezier"],
     "pathfollow: method 'bezier' is not one of bernstein, bernstein-lsq, chebyshev"),
    (["--x", "l", "--y", "l", "--interval", "0", "1", "--pieces", "0"],
     "pathfollow: pieces = 0 must be an integer >= 1"),
    (["--x", "sqrt(l)", "--y", "l", "--interval", "(-1)", "1"],
     "pathfollow: x is not finite (or not real) at l = -1"),
    (["--x", "l", "--y", "l", "--interval", "0"], "expected 2 arguments"),
])
def test_bad_input_is_one_line_and_exit_2(capsys, args, message):
    assert _status(["implicitize", *args]) == 2
    err = capsys.readouterr().err
    assert message in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


def _status(argv: list[str]) -> int:
    """main's exit status; argparse's usage errors exit through SystemExit."""
    try:
        return main(argv)
    except SystemExit as exit_:
        return int(exit_.code)


def test_plot_is_written_and_json_stays_clean(tmp_path, capsys):
    png = tmp_path / "fig.png"
    assert main(TABLE_5_1 + ["--json", "--plot", str(png)]) == 0
    captured = capsys.readouterr()
    json.loads(captured.out)
    assert f"wrote {png}" in captured.err
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000


def test_implicit_prints_a_resultant_that_vanishes_on_the_curve(capsys):
    args = ["implicitize", "--x", "l", "--y", "l**2 - l", "--interval", "0", "2",
            "--pieces", "2", "--method", "chebyshev", "--tol", "1e-9", "--implicit"]
    assert main(args) == 0
    lines = [line for line in capsys.readouterr().out.splitlines()
             if re.match(r"piece \d+: ", line)]
    assert [line.split(":")[0] for line in lines] == ["piece 1", "piece 2"]
    x, y = sympy.symbols("x y")
    for line in lines:
        text = line.split(": ", 1)[1]
        assert text.endswith(" = 0")
        s = sympy.lambdify((x, y), sympy.sympify(text[:-4]), "numpy")  # our own output
        l = np.linspace(0, 2, 9)
        gradient_scale = 1 + max(abs(float(c)) for c in
                                 sympy.Poly(sympy.sympify(text[:-4]), x, y).coeffs())
        assert np.max(np.abs(s(l, l * l - l))) < 1e-6 * gradient_scale
    assert main(args + ["--json"]) == 0
    pieces = json.loads(capsys.readouterr().out)["pieces"]
    assert all(p["implicit"].endswith(" = 0") for p in pieces)


def test_implicit_refuses_a_degree_too_high_to_print(capsys):
    args = ["implicitize", "--x", "2*cos(l) + cos(8*l)", "--y", "2*sin(l) + sin(8*l)",
            "--interval", "0", "2*pi", "--pieces", "8", "--implicit"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "--implicit: piece 1 [0, 0.785398] has degree 94" in err
