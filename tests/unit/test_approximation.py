"""Chapter 5 curve approximation: the thesis's tables, the better approximants, errors.

Numbers quoted from the thesis are its Tables 5.1, 5.2 and 5.6; where the
thesis cannot be reproduced as printed the test says what we get and
docs/errata.md ("Chapter 5") says why.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from numpy.polynomial import polynomial as P

from pathfollow.controllers.approximation import (METHODS, Approximation, Piece, approximate,
                                                  approximate_curve, curve_from_expressions)
from pathfollow.plots import plot_approximation
from pathfollow.controllers.errors import ExpressionError, ParameterError

PI = math.pi
CURVE_5_22 = ("2*cos(l) + cos(8*l)", "2*sin(l) + sin(8*l)")


@pytest.fixture(scope="module")
def table_5_6() -> Approximation:
    return approximate(*CURVE_5_22, 0, 2 * PI, pieces=8, tol=0.05)


# -- the thesis's tables ------------------------------------------------------

@pytest.mark.parametrize("tol, degree, error", [(0.25, 14, 0.2416), (0.05, 77, 0.0497)],
                         ids=["table 5.1", "table 5.2"])
def test_tables_5_1_and_5_2(tol, degree, error):
    approx = approximate("sin(l)", "l", 0, 4 * PI, pieces=2, tol=tol)
    assert approx.degrees == (degree, degree)
    assert [round(p.error, 4) for p in approx.pieces] == [error, error]
    assert [(p.l0, p.l1) for p in approx.pieces] == [(0, pytest.approx(2 * PI)),
                                                     (pytest.approx(2 * PI), 4 * PI)]
    assert approx.max_error < tol


def test_special_case_5_2_error_is_the_first_coordinates():
    # (5.8) has sigma2(l) = l; Bernstein polynomials of degree >= 1 reproduce
    # linear functions exactly, so the thesis's |sigma1 - p1| (5.4) is our
    # Euclidean error.
    approx = approximate("sin(l)", "l", 0, 4 * PI, pieces=2, tol=0.25)
    for piece in approx.pieces:
        l = np.linspace(piece.l0, piece.l1, approx.samples)
        p = piece.evaluate(l)
        assert np.max(np.abs(p[1] - l)) < 1e-12
        assert np.max(np.abs(np.sin(l) - p[0])) == pytest.approx(piece.error, rel=1e-9)


def test_table_5_6_degrees(table_5_6):
    assert table_5_6.degrees == (94, 96, 98, 100, 100, 98, 96, 94)
    # The thesis prints 0.0496 in every row; the errors differ per piece
    # (rows 1 and 3 round to 0.0497 and 0.0498): see docs/errata.md.
    measured = [0.049660, 0.049612, 0.049815, 0.049597]
    assert [p.error for p in table_5_6.pieces] == pytest.approx(measured + measured[::-1],
                                                                abs=2e-6)


def test_curve_5_22_at_0_25_is_not_table_5_5():
    # Table 5.5 (eps = 0.25) prints 3, 2, 2, 3, ...: Table 5.8 of the oval repeated.
    approx = approximate(*CURVE_5_22, 0, 2 * PI, pieces=8, tol=0.25)
    assert approx.degrees == (17, 18, 18, 18, 18, 18, 18, 17)
    assert approx.max_error < 0.25


def test_curve_5_9_on_0_4pi_is_a_straight_line():
    # Tables 5.3/5.4 print degree 6 and 51 on [0, 2pi], but |l| = l there.
    for method in METHODS:
        approx = approximate("abs(l)", "l", 0, 4 * PI, pieces=2, tol=0.15, method=method)
        assert approx.degrees == (1, 1)
        assert approx.max_error < 1e-12


def test_error_is_measured_on_the_grid_and_is_close_to_the_sup(table_5_6):
    curve = curve_from_expressions(*CURVE_5_22)
    for piece in table_5_6.pieces[:2]:
        fine = np.linspace(piece.l0, piece.l1, 20001)
        dense = float(np.max(np.hypot(*(curve(fine) - piece.evaluate(fine)))))
        coarse = np.linspace(piece.l0, piece.l1, table_5_6.samples)
        grid = float(np.max(np.hypot(*(curve(coarse) - piece.evaluate(coarse)))))
        assert grid == pytest.approx(piece.error, rel=1e-12)
        assert piece.error <= dense < piece.error * (1 + 1e-4)


# -- Bernstein against known closed forms ---------------------------------------

def test_bernstein_operator_on_a_parabola():
    # B_N(t^2) = t^2 + t(1 - t)/N: the error is 1/(4N), at t = 1/2, so the
    # first N with 1/(4N) < 0.012 is 21.
    approx = approximate("l", "l**2", 0, 1, tol=0.012)
    (piece,) = approx.pieces
    assert piece.degree == 21
    assert piece.error == pytest.approx(1 / 84, rel=1e-12)
    l = np.linspace(-0.2, 1.2, 15)  # also beyond the piece: it is a polynomial in l
    exact = np.array([l, l * l + l * (1 - l) / 21])
    np.testing.assert_allclose(piece.evaluate(l), exact, atol=1e-13)
    np.testing.assert_allclose(piece.derivative(l), [np.ones_like(l), 2 * l + (1 - 2 * l) / 21],
                               atol=1e-12)
    np.testing.assert_allclose(piece.derivative(l, 2), [0 * l, 2 - 2 / 21 + 0 * l], atol=1e-9)


def test_bernstein_evaluation_is_accurate_at_degree_100():
    # Control points k/N and (k/N)^2: B_100 = (t, t^2 + t(1 - t)/100) exactly.
    n = 100
    k = np.arange(n + 1) / n
    piece = Piece(2.0, 4.0, n, 0.0, "bernstein", np.array([k, k * k]))
    t = np.linspace(0, 1, 1001)
    np.testing.assert_allclose(piece.evaluate(2 + 2 * t), [t, t * t + t * (1 - t) / n],
                               atol=2e-13)


def test_bernstein_interpolates_the_piece_ends(table_5_6):
    curve = curve_from_expressions(*CURVE_5_22)
    for piece in table_5_6.pieces:
        ends = np.array([piece.l0, piece.l1])
        np.testing.assert_allclose(piece.evaluate(ends), curve(ends), atol=1e-12)


# -- the better approximants --------------------------------------------------

def test_chebyshev_and_lsq_need_a_much_lower_degree(table_5_6):
    for method in ("chebyshev", "bernstein-lsq"):
        approx = approximate(*CURVE_5_22, 0, 2 * PI, pieces=8, tol=0.05, method=method)
        assert approx.method == method
        assert all(p.method == method for p in approx.pieces)
        assert approx.max_error < 0.05
        assert all(n <= 10 for n in approx.degrees), approx.degrees
        assert all(n < m for n, m in zip(approx.degrees, table_5_6.degrees))


@pytest.mark.parametrize("method", METHODS)
def test_degree_is_the_first_that_meets_the_tolerance(method):
    curve = curve_from_expressions("cos(l)", "sin(2*l)")
    approx = approximate_curve(curve, 0, 3, tol=0.1, method=method)
    (piece,) = approx.pieces
    assert piece.error < 0.1
    with pytest.raises(ParameterError, match=rf"{method} did not reach tol = 0.1 by "
                                             rf"max_degree = {piece.degree - 1}"):
        approximate_curve(curve, 0, 3, tol=0.1, method=method, max_degree=piece.degree - 1)


@pytest.mark.parametrize("method", METHODS)
def test_a_straight_line_needs_degree_1(method):
    approx = approximate("2*l + 1", "3 - l", -1, 2, pieces=3, tol=1e-9, method=method)
    assert approx.degrees == (1, 1, 1)
    assert approx.max_error < 1e-12


@pytest.mark.parametrize("method", ["chebyshev", "bernstein-lsq"])
def test_a_cubic_is_reproduced_exactly(method):
    approx = approximate("l", "l**3 - l", -1, 2, tol=1e-9, method=method)
    (piece,) = approx.pieces
    assert piece.degree == 3 and piece.error < 1e-12
    l = np.linspace(-1.3, 2.3, 13)  # beyond the piece too
    np.testing.assert_allclose(piece.evaluate(l), [l, l ** 3 - l], atol=1e-11)
    np.testing.assert_allclose(piece.derivative(l), [1 + 0 * l, 3 * l ** 2 - 1], atol=1e-10)
    np.testing.assert_allclose(piece.derivative(l, 2), [0 * l, 6 * l], atol=1e-9)
    np.testing.assert_allclose(piece.derivative(l, 3), [0 * l, 6 + 0 * l], atol=1e-9)
    np.testing.assert_array_equal(piece.derivative(l, 4), np.zeros((2, l.size)))
    np.testing.assert_allclose(piece.derivative(l, 0), piece.evaluate(l))
    # l = 0.5 + 1.5 u on this piece
    np.testing.assert_allclose(piece.power_coefficients()[0], [0.5, 1.5, 0, 0], atol=1e-12)


def test_bernstein_does_not_reproduce_a_cubic():
    # The Bernstein operator reproduces degree <= 1 only: its error on a
    # cubic falls like 1/N and 1e-9 is out of reach.
    with pytest.raises(ParameterError, match=r"piece \[-1, 2\]: bernstein did not reach "
                                             r"tol = 1e-09 by max_degree = 50 \(error "):
        approximate("l", "l**3 - l", -1, 2, tol=1e-9, max_degree=50)


# -- power form, JSON, immutability, figures -------------------------------------

@pytest.mark.parametrize("method", METHODS)
def test_power_coefficients_reproduce_evaluate_at_moderate_degree(method):
    approx = approximate(*CURVE_5_22, 0, PI / 4, tol=1e-6 if method != "bernstein" else 0.2,
                         method=method)
    (piece,) = approx.pieces
    assert 8 <= piece.degree <= 25
    coefficients = piece.power_coefficients()
    assert coefficients.shape == (2, piece.degree + 1)
    l = np.linspace(piece.l0 - 0.01, piece.l1 + 0.01, 101)
    u = (2 * l - piece.l0 - piece.l1) / (piece.l1 - piece.l0)
    values = piece.evaluate(l)
    power = np.array([P.polyval(u, c) for c in coefficients])
    assert np.max(np.abs(power - values)) < 1e-12 * np.max(np.abs(values))


def test_to_json_is_the_documented_form():
    approx = approximate("sin(l)", "l", 0, 4 * PI, pieces=2, tol=0.25)
    document = json.loads(json.dumps(approx.to_json()))
    assert document["method"] == "bernstein" and document["tol"] == 0.25
    assert [set(p) for p in document["pieces"]] == [{"l0", "l1", "degree", "error"}] * 2
    first = document["pieces"][0]
    assert first["l0"] == 0.0 and first["l1"] == pytest.approx(2 * PI)
    assert first["degree"] == 14 and isinstance(first["degree"], int)
    assert first["error"] == pytest.approx(0.2416, abs=5e-5)


def test_pieces_are_immutable():
    (piece,) = approximate("l", "l**2", 0, 1, tol=0.1).pieces
    with pytest.raises(ValueError):
        piece.coefficients[0, 0] = 1.0
    with pytest.raises(AttributeError):
        piece.degree = 3  # type: ignore[misc]
    with pytest.raises(ValueError, match="shape"):
        Piece(0.0, 1.0, 2, 0.0, "bernstein", np.zeros((2, 2)))


def test_approximation_evaluate_uses_the_piece_holding_l():
    approx = approximate("l", "abs(l - 1)", 0, 2, pieces=2, tol=1e-9, method="chebyshev")
    l = np.array([-0.5, 0.0, 0.5, 1.0, 1.5, 2.0, 2.5])
    # each piece is a straight line; beyond the ends the end pieces continue
    np.testing.assert_allclose(approx.evaluate(l), [l, [1.5, 1, 0.5, 0, 0.5, 1, 1.5]],
                               atol=1e-12)
    np.testing.assert_allclose(approx.breakpoints, [0, 1, 2])


def test_plot_writes_a_png(tmp_path):
    approx = approximate(*CURVE_5_22, 0, 2 * PI, pieces=8, tol=0.25, method="chebyshev")
    file = plot_approximation(approx, CURVE_5_22, tmp_path / "fig.png")
    data = (tmp_path / "fig.png").read_bytes()
    assert file == tmp_path / "fig.png"
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000


# -- bad input ----------------------------------------------------------------

@pytest.mark.parametrize("kwargs, message", [
    (dict(l0=1.0, l1=1.0), r"interval \[1, 1\]: l1 must be finite and greater than l0"),
    (dict(l0=0.0, l1=math.inf), r"interval \[0, inf\]"),
    (dict(l0=math.nan, l1=1.0), r"interval \[nan, 1\]"),
    (dict(pieces=0), r"pieces = 0 must be an integer >= 1"),
    (dict(pieces=1.5), r"pieces = 1.5 must be an integer"),
    (dict(pieces=True), r"pieces = True must be an integer"),
    (dict(tol=0.0), r"tol = 0 must be positive and finite"),
    (dict(tol=math.nan), r"tol = nan must be positive"),
    (dict(method="bezier"), r"method 'bezier' is not one of bernstein, bernstein-lsq, "
                            r"chebyshev"),
    (dict(samples=1), r"samples = 1 must be an integer >= 2"),
    (dict(max_degree=0), r"max_degree = 0 must be an integer >= 1"),
])
def test_bad_arguments_are_named(kwargs, message):
    arguments = dict(l0=0.0, l1=1.0) | kwargs
    with pytest.raises(ParameterError, match=message):
        approximate("l", "l", arguments.pop("l0"), arguments.pop("l1"), **arguments)


def test_bad_expressions_and_values():
    with pytest.raises(ExpressionError, match=r"^y: unknown name 'os'"):
        approximate("l", "os", 0, 1)
    with pytest.raises(ParameterError, match=r"x is not finite \(or not real\) at l = -1 in "
                                             r"piece \[-1, 0\]"):
        approximate("sqrt(l)", "l", -1, 1, pieces=2)
    with pytest.raises(ParameterError, match=r"y is not finite .* at l = 0 in piece \[0, 1\]"):
        approximate("l", "log(l)", 0, 1)
    with pytest.raises(ParameterError, match="shape"):
        approximate_curve(lambda l: np.zeros(l.shape), 0, 1)


def test_constant_coordinates_are_broadcast():
    approx = approximate("2", "l", 0, 1, tol=1e-9)
    assert approx.degrees == (1,) and approx.max_error < 1e-12
