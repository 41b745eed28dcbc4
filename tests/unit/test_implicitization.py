"""Chapter 5 implicitization: Sylvester resultant, blended pieces, the laws' implicit forms.

What is checked, and how:

* the Sylvester matrix against SymPy's resultant and against the thesis's
  printed determinant of (5.21), whose x coefficient is wrong (pinned: the
  printed form does not vanish on the curve, the corrected one does;
  docs/errata.md, "(5.21)");
* the numeric resultant of exactly polynomial pieces: zero on the whole
  polynomial curve to rounding, normalized at the piece's middle, with its
  monomial form and text agreeing with its evaluation, and its partial
  derivatives up to order 3 against SymPy and finite differences;
* the blended form: weights a partition of unity (closed and open paths,
  across the wrap point), the jet C^3 across the edges of the blending
  zones (left and right limits compared), its l-derivatives the derivatives
  of its values, s within the tolerance on the curve, and a law's jet the
  weighted sum of the pieces' partials;
* the failure modes found on real curves, each with its message pinned,
  and with what actually causes it;
* the signed distance form: s = w at sigma(l) + w n(l), gradient the unit
  normal and ds/dl = 0 at the closest point.
"""
from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import sympy

from pathfollow.controllers.approximation import approximate, approximate_curve
from pathfollow.controllers.dtfl import UnicycleDTFL
from pathfollow.controllers.errors import ImplicitFormError, ParameterError, PathError
from pathfollow.controllers.implicit_forms import ExpressionForm, distance_form
from pathfollow.controllers.path_setup import implicit_form
from pathfollow.controllers.implicitization import (ImplicitPolynomial, PiecewiseImplicit,
                                         implicit_polynomial, piecewise_implicit,
                                         sylvester_matrix)
from pathfollow.controllers.paths import Path, PathSpec

PI = math.pi
CASSINI_R = "sqrt(cos(2*l) + sqrt(1.25**4 - 1 + cos(2*l)**2))"  # (5.23), a = 1, b = 1.25
SPECS = {
    "circle": PathSpec("cos(l)", "sin(l)", "", 0.0, 2 * PI, True),
    "sine": PathSpec("sin(l)", "l", "", 0.0, 4 * PI, False),  # (5.8)
    "cassini": PathSpec(f"{CASSINI_R}*cos(l)", f"{CASSINI_R}*sin(l)", "", 0.0, 2 * PI, True),
    "5.22": PathSpec("2*cos(l) + cos(8*l)", "2*sin(l) + sin(8*l)", "", 0.0, 2 * PI, True),
}
JET3 = [(i, j, k) for i in range(4) for j in range(4) for k in range(4) if i + j + k <= 3]


@pytest.fixture(scope="module")
def paths() -> dict[str, Path]:
    return {name: Path(spec) for name, spec in SPECS.items()}


def normal(path: Path, l: float) -> np.ndarray:
    d1 = path.derivatives(l)[1]
    return np.array([-d1[1], d1[0]]) / math.hypot(*d1)


# ---------------------------------------------------------------------------
# 1. the Sylvester matrix and the thesis's (5.21)
# ---------------------------------------------------------------------------
A0, A1, A2, B0, B1, B2, X, Y, T = sympy.symbols("a0 a1 a2 b0 b1 b2 x y t")
# |S| of (5.21) as printed in the thesis.
PRINTED_5_21 = (B2 ** 2 * X ** 2 - 2 * A2 * B2 * X * Y + A2 ** 2 * Y ** 2
                + (2 * A2 * B2 * B0 + A1 * B1 * B2 - A2 * B1 ** 2 - A0 * B2 ** 2) * X
                + (A2 * B1 * A1 + 2 * A2 * B2 * A0 - 2 * A2 ** 2 * B0 - A1 ** 2 * B2) * Y
                + (A2 * B0 - A0 * B2) ** 2 + (A1 * B2 - A2 * B1) * (A1 * B0 - A0 * B1))
# The x coefficient is -2 a0 b2^2, not -a0 b2^2 (the mirror image, a <-> b,
# x <-> y, of the printed y coefficient 2 a2 b2 a0 - 2 a2^2 b0).
CORRECT_X_COEFFICIENT = 2 * A2 * B2 * B0 + A1 * B1 * B2 - A2 * B1 ** 2 - 2 * A0 * B2 ** 2


def test_sylvester_matrix_is_the_layout_of_5_21():
    S = sylvester_matrix([A2, A1, A0 - X], [B2, B1, B0 - Y])
    assert S == [[A2, A1, A0 - X, 0], [0, A2, A1, A0 - X],
                 [B2, B1, B0 - Y, 0], [0, B2, B1, B0 - Y]]


def test_sylvester_determinant_is_sympys_resultant():
    det = sympy.expand(sympy.Matrix(sylvester_matrix([A2, A1, A0 - X], [B2, B1, B0 - Y])).det())
    res = sympy.expand(sympy.resultant(A2 * T ** 2 + A1 * T + A0 - X,
                                       B2 * T ** 2 + B1 * T + B0 - Y, T))
    assert sympy.expand(det - res) == 0  # same sign, too
    # unequal degrees (3 and 2): a 5 x 5 matrix, still the resultant
    p, q = [2, -1, 0, 3], [1, 4, -2]
    det = sympy.Matrix(sylvester_matrix(p, q)).det()
    assert det == sympy.resultant(sympy.Poly(p, T), sympy.Poly(q, T))
    with pytest.raises(ValueError, match="degree >= 1"):
        sylvester_matrix([1], [1, 2])


def test_printed_determinant_5_21_has_a_wrong_x_coefficient():
    det = sympy.expand(sympy.Matrix(sylvester_matrix([A2, A1, A0 - X], [B2, B1, B0 - Y])).det())
    coefficients = sympy.Poly(det, X, Y)
    assert sympy.expand(coefficients.coeff_monomial(X) - CORRECT_X_COEFFICIENT) == 0
    # all other coefficients are printed correctly; the difference is -a0 b2^2 x
    assert sympy.expand(det - PRINTED_5_21) == sympy.expand(-A0 * B2 ** 2 * X)
    # on the general curve (5.19) the corrected form vanishes identically in
    # t, the printed one is off by a0 b2^2 x(t)
    on_general = {X: A2 * T ** 2 + A1 * T + A0, Y: B2 * T ** 2 + B1 * T + B0}
    corrected = PRINTED_5_21 - A0 * B2 ** 2 * X
    assert sympy.expand(corrected.subs(on_general)) == 0
    assert sympy.expand(PRINTED_5_21.subs(on_general)
                        - A0 * B2 ** 2 * (A2 * T ** 2 + A1 * T + A0)) == 0

    # sigma(l) = (l^2 - 1, 2 l^2 + l): a2, a1, a0 = 1, 0, -1; b2, b1, b0 = 2, 1, 0
    example = {A2: 1, A1: 0, A0: -1, B2: 2, B1: 1, B0: 0}
    printed = sympy.expand(PRINTED_5_21.subs(example))
    true = sympy.expand(det.subs(example))
    assert printed == 4 * X ** 2 - 4 * X * Y + Y ** 2 + 3 * X - 4 * Y + 3
    assert true == 4 * X ** 2 - 4 * X * Y + Y ** 2 + 7 * X - 4 * Y + 3
    L = sympy.Symbol("l")
    on_curve = {X: L ** 2 - 1, Y: 2 * L ** 2 + L}
    assert sympy.expand(true.subs(on_curve)) == 0
    assert sympy.expand(printed.subs(on_curve)) == -4 * L ** 2 + 4  # = 4 at l = 0, (-1, 0)
    assert printed.subs({X: -1, Y: 0}) == 4


# ---------------------------------------------------------------------------
# 2. the numeric resultant of one piece
# ---------------------------------------------------------------------------
PARABOLA = ("l**2 - 1", "2*l**2 + l", -1.0, 2.0)
CUBIC = ("l**3 - l", "l**2 + l/2", -1.0, 1.5)


def exact_piece(curve):
    """The chebyshev piece of an exactly polynomial curve: the curve itself."""
    x, y, l0, l1 = curve
    return approximate(x, y, l0, l1, tol=1e-9, method="chebyshev").pieces[0]


def parabola(l):
    return l ** 2 - 1, 2 * l ** 2 + l


def cubic(l):
    return l ** 3 - l, l ** 2 + l / 2


@pytest.mark.parametrize("curve, sigma, degree", [(PARABOLA, parabola, 2), (CUBIC, cubic, 3)],
                         ids=["parabola", "cubic"])
def test_resultant_vanishes_on_the_whole_polynomial_curve(curve, sigma, degree):
    piece = exact_piece(curve)
    assert piece.degree == degree and piece.error < 1e-13
    s = implicit_polynomial(piece)
    assert isinstance(s, ImplicitPolynomial) and s.degree == degree
    inside = np.linspace(piece.l0, piece.l1, 301)
    assert np.max(np.abs(s(*sigma(inside)))) < 1e-12
    assert s.rounding < 1e-12  # what the form checks first: rounding only, far below any tol
    # the zero set is the whole curve, l outside the piece included
    outside = np.linspace(-6.0, 6.0, 601)
    x, y = sigma(outside)
    assert np.max(np.abs(s(x, y)) / (1.0 + x ** 2 + y ** 2) ** (degree / 2)) < 1e-12
    # and not zero off it
    x, y = sigma(inside)
    assert abs(s(x[150] + 0.1, y[150])) > 1e-3


@pytest.mark.parametrize("curve", [PARABOLA, CUBIC], ids=["parabola", "cubic"])
def test_normalized_at_the_middle_pointing_left(curve):
    piece = exact_piece(curve)
    s = implicit_polynomial(piece)
    mid = 0.5 * (piece.l0 + piece.l1)
    point, tangent = piece.evaluate([mid])[:, 0], piece.derivative([mid])[:, 0]
    d = s.partials(point[0], point[1], 1)
    grad = np.array([d[1, 0], d[0, 1]])
    assert np.hypot(*grad) == pytest.approx(1.0, abs=1e-12)
    left = np.array([-tangent[1], tangent[0]]) / np.hypot(*tangent)
    assert grad @ left == pytest.approx(1.0, abs=1e-9)  # grad s is the left normal there
    # the same curve traversed backwards: the left side flips, so does s
    x, y, l0, l1 = curve
    backwards = approximate(x.replace("l", "(-l)"), y.replace("l", "(-l)"), -l1, -l0,
                            tol=1e-9, method="chebyshev").pieces[0]
    r = implicit_polynomial(backwards)
    pts = np.random.default_rng(1).uniform(-2, 2, (2, 50))
    assert r(*pts) == pytest.approx(-s(*pts), rel=1e-9, abs=1e-12)


def test_parabola_is_the_corrected_5_21():
    s = implicit_polynomial(exact_piece(PARABOLA))
    q = s.monomial_coefficients()  # q[i, j]: x^i y^j
    assert q.shape == (3, 3)
    expected = np.array([[3.0, -4.0, 1.0], [7.0, -4.0, 0.0], [4.0, 0.0, 0.0]])
    assert q / q[0, 0] * 3.0 == pytest.approx(expected, abs=1e-11)
    assert s.text() == ("1.26491*x**2 - 1.26491*x*y + 0.316228*y**2 + 2.21359*x "
                        "- 1.26491*y + 0.948683 = 0")  # 0.316228 (4x^2 - 4xy + y^2 + 7x - 4y + 3)


@pytest.mark.parametrize("curve", [PARABOLA, CUBIC], ids=["parabola", "cubic"])
def test_monomial_coefficients_and_text_agree_with_evaluation(curve):
    s = implicit_polynomial(exact_piece(curve))
    q = s.monomial_coefficients()
    pts = np.random.default_rng(2).uniform(-3, 3, (2, 40))
    monomial = sum(q[i, j] * pts[0] ** i * pts[1] ** j
                   for i in range(q.shape[0]) for j in range(q.shape[1]))
    assert monomial == pytest.approx(s(*pts), rel=1e-10, abs=1e-11)
    x, y = sympy.symbols("x y")
    for digits, tol in ((6, 1e-5), (16, 1e-12)):
        text = s.text(digits)
        assert text.endswith(" = 0")
        expr = sympy.sympify(text[:-4], locals={"x": x, "y": y})
        f = sympy.lambdify((x, y), expr, "numpy")
        scale = np.sum(np.abs(q)) * 27.0 ** (s.degree / 2)
        assert np.max(np.abs(f(*pts) - s(*pts))) < tol * scale


def test_trimming_and_degree_limit():
    # a cubic whose leading coefficient is tiny: dropped within the slack
    piece = approximate("l + 1e-6*l**3", "l**2", -1.0, 1.0, tol=1e-12,
                        method="chebyshev").pieces[0]
    assert piece.degree == 3
    assert implicit_polynomial(piece).degree == 3
    lowered = implicit_polynomial(piece, slack=1e-5)
    assert lowered.degree == 2
    ls = np.linspace(-1, 1, 101)
    assert np.max(np.abs(lowered(ls + 1e-6 * ls ** 3, ls ** 2))) < 2e-5
    with pytest.raises(PathError, match=r"piece \[-1, 1\]: s would have degree 3 > 2"):
        implicit_polynomial(piece, max_degree=2)


def test_partials_against_sympy_of_the_monomial_form():
    s = implicit_polynomial(exact_piece(CUBIC))
    q = s.monomial_coefficients()
    x, y = sympy.symbols("x y")
    expr = sum(sympy.Float(q[i, j], 17) * x ** i * y ** j
               for i in range(q.shape[0]) for j in range(q.shape[1]))
    derivative = {(i, j): sympy.lambdify((x, y), sympy.diff(expr, x, i, y, j))
                  for i in range(4) for j in range(4)}
    for px, py in np.random.default_rng(3).uniform(-1.5, 1.5, (10, 2)):
        d = s.partials(px, py, 3)
        assert d.shape == (4, 4)
        for (i, j), f in derivative.items():
            assert d[i, j] == pytest.approx(f(px, py), rel=1e-9, abs=1e-9), (i, j)
    assert s.partials(0.3, 0.2, 2).shape == (3, 3)


def test_partials_against_finite_differences_on_a_higher_degree_piece():
    # an arc of the circle to 1e-6: degree 7 in x and in y
    piece = approximate("cos(l)", "sin(l)", 0, 2, tol=1e-6, method="chebyshev").pieces[0]
    s = implicit_polynomial(piece)
    assert s.coefficients.shape == (8, 8)
    h = 1e-5
    for px, py in ((0.5, 0.9), (-0.3, 1.0), (1.1, 0.2)):
        d = s.partials(px, py, 3)
        assert d[0, 0] == pytest.approx(float(s(px, py)), abs=1e-13)
        # d/dx of entry [i, j] is entry [i + 1, j], d/dy is entry [i, j + 1]
        dx = (s.partials(px + h, py, 3) - s.partials(px - h, py, 3)) / (2 * h)
        dy = (s.partials(px, py + h, 3) - s.partials(px, py - h, 3)) / (2 * h)
        slack = 1e-6 * (1.0 + np.abs(d))
        assert np.all(np.abs(dx[:3, :] - d[1:, :]) <= slack[:3, :] + 1e-6 * np.abs(d[1:, :]))
        assert np.all(np.abs(dy[:, :3] - d[:, 1:]) <= slack[:, :3] + 1e-6 * np.abs(d[:, 1:]))


# ---------------------------------------------------------------------------
# 3. the blended piecewise form
# ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def forms(paths) -> dict[str, PiecewiseImplicit]:
    return {"sine": piecewise_implicit(paths["sine"], "chebyshev", 0, 1e-3),
            "circle": piecewise_implicit(paths["circle"], "chebyshev", 0, 1e-3),
            "cassini": piecewise_implicit(paths["cassini"], "chebyshev", 0, 1e-3)}


def test_auto_pieces_on_the_thesis_curves(forms):
    assert len(forms["sine"].polynomials) == 3 and not forms["sine"].closed
    assert len(forms["circle"].polynomials) == 4 and forms["circle"].closed
    assert len(forms["cassini"].polynomials) == 6
    for form in forms.values():
        assert all(r.implicit_degree <= 8 for r in form.reports)
        assert all(r.error < 1e-3 for r in form.reports)
        assert form.uses_projection and "chebyshev resultant" in form.name


@pytest.mark.parametrize("name", ["sine", "circle", "cassini"])
def test_weights_are_a_partition_of_unity(forms, name):
    form = forms[name]
    b, delta = form.breaks, form.delta
    period = b[-1] - b[0]
    ls = np.concatenate([np.linspace(b[0] - (period if form.closed else 1.0),
                                     b[-1] + (period if form.closed else 1.0), 4001),
                         *(edge + np.array([-1e-9, 0.0, 1e-9]) for edge in
                           np.concatenate([b - delta, b + delta, b]))])
    blended = 0
    for l in ls:
        w = form.weights(l)
        assert 1 <= len(w) <= 2
        assert sum(v[0] for _, v in w) == pytest.approx(1.0, abs=1e-14)
        for k in (1, 2, 3):
            assert abs(sum(v[k] for _, v in w)) < 1e-9 * (1 / (2 * delta)) ** k
        assert all(-1e-13 <= v[0] <= 1 + 1e-13 for _, v in w)  # S(1 - e): rounding
        blended += len(w) == 2
    assert blended > 100
    if form.closed:  # the wrap point: periodic, and blending the last piece with the first
        n = len(form.polynomials)
        for l in (b[0], b[0] + 0.5 * delta, b[-1] - 0.5 * delta, b[-1] - 1e-12):
            assert sorted(p for p, _ in form.weights(l)) == [0, n - 1]
            for shift in (-period, period, 3 * period):
                assert flat(form.weights(l + shift)) == pytest.approx(flat(form.weights(l)),
                                                                      abs=1e-9)
        # at the wrap point itself: halfway, S = 1/2, S' = 35/16, S'' = 0, S''' = -105/2
        c = 1 / (2 * delta)
        assert flat(form.weights(b[0])) == pytest.approx(
            [0.5, 35 / 16 * c, 0.0, -105 / 2 * c ** 3, 0.5, -35 / 16 * c, 0.0, 105 / 2 * c ** 3],
            abs=1e-12)
    else:  # the ends of an open path: one piece, weight 1
        assert form.weights(b[0] - 5.0) == [(0, (1.0, 0.0, 0.0, 0.0))]
        assert form.weights(b[-1] + 5.0) == [(len(form.polynomials) - 1, (1.0, 0.0, 0.0, 0.0))]


def flat(weights):
    """The weights of ``PiecewiseImplicit.weights`` as one list, by piece."""
    return [float(v) for _, w in sorted(weights) for v in w]


def zone_edges(form):
    """Edges of every blending zone (and the wrap point of a closed path)."""
    b, delta = form.breaks, form.delta
    inner = b if form.closed else b[1:-1]
    edges = np.sort(np.concatenate([inner - delta, inner + delta]))
    return [float(e) for e in edges] + ([float(b[-1])] if form.closed else [])


@pytest.mark.parametrize("name", ["sine", "circle", "cassini"])
def test_jet_is_c3_across_the_zone_edges(forms, paths, name):
    form, path = forms[name], paths[name]
    jet = form.jet_function(JET3)
    largest_jump = 0.0
    for edge in zone_edges(form):
        # a point near the path, off it
        point = path.point(edge) + 0.05 * normal(path, edge)
        # C^3: every entry (the third l-derivative included) has equal left
        # and right limits; their difference shrinks with the distance to the
        # edge (linearly: the fourth derivative of the step jumps there),
        # where a jump would stay.
        far, near = (np.max(np.abs(np.array(jet(*point, edge - e)) - jet(*point, edge + e)))
                     for e in (1e-8, 1e-10))
        assert near <= 0.02 * far + 1e-12, edge
        # what a jump would look like: the two pieces differ there
        pieces = [p for p, _ in form.weights(edge + 2e-9 if edge < form.breaks[-1] else edge)]
        if len(pieces) == 2:
            a, c = (form.polynomials[p].partials(*point, 0)[0, 0] for p in pieces)
            largest_jump = max(largest_jump, abs(a - c))
    # the pieces disagree by far more than the continuity tolerance: the
    # test would see a C^2 (or C^0) blend
    assert largest_jump > 1e-6
    # periodic across the wrap point
    if form.closed:
        point = path.point(0.3) + 0.05 * normal(path, 0.3)
        for l in (0.01, form.breaks[-1] - 0.01):
            assert jet(*point, l) == pytest.approx(jet(*point, l + form.breaks[-1]), abs=1e-12)


@pytest.mark.parametrize("name", ["sine", "circle", "cassini"])
def test_l_derivatives_of_the_jet_are_derivatives_of_its_values(forms, paths, name):
    form, path = forms[name], paths[name]
    jet = form.jet_function(JET3)
    index = {ijk: n for n, ijk in enumerate(JET3)}
    b, delta = form.breaks, form.delta
    h = 1e-4 * delta
    inner = b if form.closed else b[1:-1]
    for centre in inner:
        for l in (centre - 0.6 * delta, centre - 0.1 * delta, centre + 0.4 * delta):
            point = path.point(l) + 0.03 * normal(path, l)
            up, down, mid = (np.array(jet(*point, l + e)) for e in (h, -h, 0.0))
            for (i, j, k), n in index.items():
                if k == 0 or i + j + k > 3:
                    continue
                lower = index[(i, j, k - 1)]
                numeric = (up[lower] - down[lower]) / (2 * h)
                assert mid[n] == pytest.approx(numeric, rel=1e-5, abs=1e-7 / delta ** k), \
                    (l, (i, j, k))


@pytest.mark.parametrize("name", ["sine", "circle", "cassini"])
def test_s_vanishes_on_the_curve_within_the_tolerance(forms, paths, name):
    form, path = forms[name], paths[name]
    jet = form.jet_function([(0, 0, 0), (1, 0, 0), (0, 1, 0)])
    ls = np.linspace(path.l0, path.l1, 1201)
    values = np.array([jet(*path.point(l), l) for l in ls])
    assert np.max(np.abs(values[:, 0])) < 1e-3
    grad = np.hypot(values[:, 1], values[:, 2])
    assert grad.min() > 0.2 and grad.max() < 5.0
    # grad s points to the left of the direction of travel everywhere
    normals = np.array([normal(path, l) for l in ls])
    assert np.all(np.sum(values[:, 1:] * normals, axis=1) > 0.9 * grad)


def test_a_laws_jet_is_the_weighted_sum_of_partials(monkeypatch):
    asked = []
    original = PiecewiseImplicit.jet_function

    def recording(self, indices):
        asked.append(tuple(indices))
        return original(self, indices)

    monkeypatch.setattr(PiecewiseImplicit, "jet_function", recording)
    law = UnicycleDTFL({"path_implicit": "", "path_implicit_method": "chebyshev",
                        "v_nominal": 0.5, "speed_ref": "0.5"})
    assert isinstance(law.form, PiecewiseImplicit) and len(asked) == 1
    indices = asked[0]
    assert (0, 0, 0) in indices and any(k > 0 for _, _, k in indices)
    assert max(i + j + k for i, j, k in indices) == 2  # unicycle: relative degree 2
    form = law.form
    for l in np.linspace(-1.0, 7.5, 37):
        x, y = 1.07 * math.cos(l), 1.07 * math.sin(l)
        expected = [0.0] * len(indices)
        for p, w in form.weights(l):
            d = form.polynomials[p].partials(x, y, 3)
            for n, (i, j, k) in enumerate(indices):
                expected[n] += w[k] * d[i, j]
        assert law._jet(x, y, l) == pytest.approx(expected, rel=1e-12, abs=1e-12)
    # and the law runs on it: on the circle, heading along it
    ev = law.evaluate(0.0, [1.0, 0.0, PI / 2], [0.0])
    values = dict(zip((o.name for o in law.outputs), ev.values))
    assert abs(values["xi1"]) < 1e-3 and ev.warning is None


# ---------------------------------------------------------------------------
# 4. failure modes
# ---------------------------------------------------------------------------
def refused(build, *args, **kwargs) -> ImplicitFormError:
    """The ImplicitFormError (a PathError, a ValueError) that ``build`` raises."""
    with pytest.raises(ImplicitFormError) as info:
        build(*args, **kwargs)
    assert isinstance(info.value, PathError) and isinstance(info.value, ValueError)
    return info.value


def test_one_piece_on_a_closed_curve_has_a_singular_point(paths):
    # pieces = 1 on the unit circle: the piece with its blending zones covers
    # 1.4 turns, the polynomial curve crosses itself, grad s vanishes there.
    with pytest.raises(PathError, match=r"piece \[-1\.25664, 7\.53982\] \(degree 10, "
                       r"chebyshev\): grad s nearly vanishes on the path \(\|grad s\| from "
                       r"2\.87e-05 to 1, 1 at the middle\): the polynomial curve has a "
                       r"singular point there, or the degree is too high for the resultant "
                       r"to be evaluated; try another number of pieces or method") as info:
        piecewise_implicit(paths["circle"], "chebyshev", pieces=1)
    assert info.value.check == "gradient" and info.value.degree == 10
    assert info.value.piece == pytest.approx((-0.4 * PI, 2.4 * PI))
    # the automatic choice starts at 2 pieces for a closed path and finds 4 (2, 3 fail)
    assert len(piecewise_implicit(paths["circle"], "chebyshev").polynomials) == 4


def test_high_degree_resultant_loses_all_digits(paths):
    # (5.22) in 2 chebyshev pieces: degree 26; the determinant does not
    # vanish even on the approximating polynomial itself. How much rounding
    # leaves there depends on the BLAS kernel (|s| / |grad s| 0.17 to 1.3 m,
    # |grad s| down to 1e-3 or 1e-2), so the form measures it before the
    # other checks: refused as rounding on every kernel, far above 2 tol.
    error = refused(piecewise_implicit, paths["5.22"], "chebyshev", pieces=2)
    assert error.check == "residual" and error.value > 2 * 1e-3, error
    assert error.piece == pytest.approx((-0.2 * PI, 1.2 * PI)) and error.degree == 26
    assert error.method == "chebyshev"
    assert str(error).startswith("piece [-0.628319, 3.76991] (degree 26, chebyshev): ")
    assert str(error).endswith("; try another number of pieces or method")
    # What decides it is the degree, not the curve or the approximation:
    # the approximation is within tol, and a piece of a quarter of the
    # length (s of degree 10) vanishes on its own curve to ~1e-11, more
    # than a million times closer.
    piece = approximate_curve(paths["5.22"].points, -0.2 * PI, 1.2 * PI, tol=1e-3,
                              method="chebyshev").pieces[0]
    assert piece.error < 1e-3
    s = implicit_polynomial(piece)
    short = implicit_polynomial(approximate_curve(paths["5.22"].points, -0.05 * PI, 0.3 * PI,
                                                  tol=1e-3, method="chebyshev").pieces[0])
    assert (s.degree, short.degree) == (26, 10)
    assert s.rounding > 2 * 1e-3 and s.rounding > 1e6 * short.rounding


def test_high_degree_bernstein_piece_fails_the_residual_check(paths):
    # (5.8) in 8 Bernstein pieces at 0.01: the first piece has degree 39,
    # s too (78-square Sylvester matrices). s is zero on its own polynomial
    # curve in exact arithmetic; computed, |s| / |grad s| reaches 1.1 to
    # 3.4 m there, by OpenBLAS kernel, and the same rounding puts the
    # smallest |grad s| on the path anywhere from 0.03 to 0.1, across the
    # gradient check's 0.05. Measured first, rounding is what refuses it.
    error = refused(piecewise_implicit, paths["sine"], "bernstein", pieces=8, tol=0.01)
    assert error.check == "residual" and error.value > 2 * 0.01, error
    assert error.piece == pytest.approx((0.0, 1.2 * PI / 2)) and error.degree == 39
    assert error.method == "bernstein"
    assert str(error).startswith("piece [0, 1.88496] (degree 39, bernstein): ")
    # The approximation is within tol: what fails is the resultant of its
    # degree. The same arc to 1e-6 by chebyshev needs degree 7, whose s
    # vanishes on its own curve to rounding (~1e-15), over 1e8 times closer.
    piece = approximate_curve(paths["sine"].points, 0.0, 1.2 * PI / 2, tol=0.01,
                              method="bernstein").pieces[0]
    assert piece.degree == 39 and piece.error < 0.01
    s = implicit_polynomial(piece)
    low = implicit_polynomial(approximate_curve(paths["sine"].points, 0.0, 1.2 * PI / 2,
                                                tol=1e-6, method="chebyshev").pieces[0])
    assert (s.degree, low.degree) == (39, 7)
    assert s.rounding > 2 * 0.01 and s.rounding > 1e8 * low.rounding


def test_far_from_uniform_grad_s_is_not_blamed_on_rounding(paths):
    # (5.8) in 2 Bernstein pieces at 0.2, piece 2 of degree 31: the
    # resultant (without dropping coefficients) vanishes on the polynomial
    # curve to 1e-8 and |grad s| grows to ~200 away from the middle; the
    # residual is measured as |s| / |grad s|, so what fails is the branch
    # check (the polynomial curve of degree 31 comes back near the path).
    with pytest.raises(PathError, match=r"piece \[5\.02655, 12\.5664\] \(degree 31, bernstein\): "
                       r"the zero set of the resultant crosses the normal at l = 6\.53451 2 times"
                       ) as info:
        piecewise_implicit(paths["sine"], "bernstein", pieces=2, tol=0.2)
    assert (info.value.check, info.value.value, info.value.degree) == ("branch", 2.0, 31)
    piece = approximate_curve(paths["sine"].points, 1.6 * PI, 4 * PI, tol=0.2,
                              method="bernstein").pieces[0]
    s = implicit_polynomial(piece)
    ls = np.linspace(piece.l0, piece.l1, 201)
    # rounding (1e-8 or so, by BLAS kernel) is negligible against the tolerance
    assert s.rounding < 1e-4 * 0.2
    assert np.max(np.abs(s(*piece.evaluate(ls)))) < 1e-4 * 0.2
    grads = np.array([s.partials(x, y, 1) for x, y in paths["sine"].points(ls).T])
    norms = np.hypot(grads[:, 1, 0], grads[:, 0, 1])
    assert norms.max() / norms.min() > 1e4


def test_degree_cap_before_any_determinant(paths):
    # (5.22) in 1 chebyshev piece: s of degree 45, 46^2 Sylvester matrices of
    # size 89 (and Bernstein pieces of degree ~150 would need ~17 GB): refused
    # before anything is computed.
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow either
        with pytest.raises(PathError, match=r"piece \[-1\.25664, 7\.53982\]: s would have "
                           r"degree 45 > 40 \(a 89-square Sylvester matrix per grid point\)"
                           ) as info:
            piecewise_implicit(paths["5.22"], "chebyshev", pieces=1)
    assert (info.value.check, info.value.value, info.value.method) == ("degree", 45.0,
                                                                         "chebyshev")


def test_spurious_branch_of_the_polynomial_curve(paths):
    # The Cassinian oval in 8 bernstein-lsq pieces: the degree-5 polynomial
    # curve of piece 2 comes back within 0.32 of the path beyond the piece.
    with pytest.raises(PathError, match=r"piece \[0\.628319, 1\.72788\] \(degree 5, "
                       r"bernstein-lsq\): the zero set of the resultant crosses the normal at "
                       r"l = 1\.61792 2 times within 0\.349 of the path \(a spurious branch "
                       r"near the path\); try another number of pieces or method") as info:
        piecewise_implicit(paths["cassini"], "bernstein-lsq", pieces=8)
    assert (info.value.check, info.value.degree, info.value.method) == ("branch", 5,
                                                                          "bernstein-lsq")
    assert info.value.piece == pytest.approx((0.628319, 1.72788), abs=1e-5)
    path = paths["cassini"]
    lo, hi = 0.2 * PI, 0.55 * PI
    piece = approximate_curve(path.points, lo, hi, tol=1e-3, method="bernstein-lsq").pieces[0]
    assert piece.degree == 5
    ls = np.linspace(lo, hi, 201)
    l = ls[int(np.argmin(np.abs(ls - 1.61792)))]
    u = np.linspace(lo - 3 * (hi - lo), hi + 3 * (hi - lo), 8001)
    far = (u < lo) | (u > hi)
    distance = np.hypot(*(piece.evaluate(u[far]) - path.point(l)[:, None]))
    assert distance.min() < 0.349
    # and chebyshev passes with this count
    assert len(piecewise_implicit(path, "chebyshev", pieces=8).polynomials) == 8


def test_bad_method_in_auto_mode_is_reported(paths):
    # refused at once, not after trying every piece count
    with pytest.raises(ParameterError, match=r"^implicit method must be one of bernstein, "
                       r"bernstein-lsq, chebyshev, got 'nope'$"):
        piecewise_implicit(paths["circle"], "nope")


# ---------------------------------------------------------------------------
# 5. the signed distance and the user's expression
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("name, ls", [("circle", (0.0, 1.0, 4.0)), ("sine", (0.5, 2.0, 7.0)),
                                      ("cassini", (0.0, 0.8, 1.6, 3.5))])
def test_distance_form_is_the_signed_distance(paths, name, ls):
    path = paths[name]
    form = distance_form(path)
    assert form.uses_projection and form.name == "signed distance"
    jet = form.jet_function([(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1), (2, 0, 0)])
    for l in ls:
        n = normal(path, l)
        for w in (-0.2, -0.05, 0.0, 0.1, 0.25):
            point = path.point(l) + w * n
            closest = path.project(point, l)
            assert closest.l == pytest.approx(l, abs=1e-8)  # l is the closest point
            s, sx, sy, sl, sxx = jet(*point, l)
            assert s == pytest.approx(w, abs=1e-12)
            assert (sx, sy) == pytest.approx(tuple(n), abs=1e-12)
            assert sl == pytest.approx(0.0, abs=1e-12)
            assert sxx == 0.0  # linear in (x, y) at fixed l
        # off the closest point ds/dl does not vanish
        point = path.point(l) + 0.2 * n
        assert abs(jet(*point, l + 0.1)[3]) > 1e-3


def test_expression_form_and_implicit_form_dispatch(paths):
    circle = Path(PathSpec("cos(l)", "sin(l)", "x**2 + y**2 - 1", 0.0, 2 * PI, True))
    form = implicit_form(circle, "chebyshev")  # the user's expression wins
    assert isinstance(form, ExpressionForm) and not form.uses_projection
    assert form.name == "path_implicit"
    jet = form.jet_function([(0, 0, 0), (1, 0, 0), (0, 1, 0), (2, 0, 0), (1, 1, 0), (3, 0, 0)])
    assert jet(0.6, 0.8, 123.0) == pytest.approx((0.0, 1.2, 1.6, 2.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="path_implicit does not depend on the projection"):
        form.jet_function([(0, 0, 1)])
    assert implicit_form(paths["circle"]).name == "signed distance"
    assert isinstance(implicit_form(paths["circle"], "bernstein-lsq"), PiecewiseImplicit)
    x, y = sympy.symbols("x y", real=True)
    bad = ExpressionForm(sympy.sqrt(x) - y, x, y, name="my form")
    f = bad.jet_function([(0, 0, 0), (1, 0, 0)])
    assert f(4.0, 1.0, 0.0) == pytest.approx((1.0, 0.25))
    with pytest.raises(PathError, match=r"my form: cannot evaluate s and its derivatives at "
                       r"\(x, y\) = \(-1, 0\)"):
        f(-1.0, 0.0, 0.0)


def test_short_blend_zones_are_warned_about_and_logged(paths):
    """Algorithm 2 at 1e-3 needs 64 pieces on the oval: the form says so at set-up,
    and a law built on it puts the warning in its set-up messages (FMU log)."""
    good = piecewise_implicit(paths["cassini"], "chebyshev", 0, 1e-3)
    assert good.blend_jerk < 10 and good.warnings == ()
    spec = SPECS["cassini"]
    law = UnicycleDTFL({**UnicycleDTFL.defaults(), "path_x": spec.x, "path_y": spec.y,
                        "path_implicit": "", "path_implicit_method": "bernstein"})
    form = law.form  # piecewise_implicit of the oval at path_implicit_tol = 1e-3, built once
    assert isinstance(form, PiecewiseImplicit)
    assert len(form.polynomials) == 64 and form.blend_jerk > 100
    assert "blending zones are short" in form.warnings[0]
    assert [w for w, _ in law.setup_messages] == [False, True]
    assert law.setup_messages[0][1].startswith("path_implicit derived: bernstein resultant "
                                               "(64 pieces")


# ---------------------------------------------------------------------------
# 6. cases found in review
# ---------------------------------------------------------------------------
def test_a_constant_coordinate_has_its_exact_form():
    """(l, 0): power rows of unequal length once crashed; now s is y = 0 exactly."""
    path = Path(PathSpec("l", "0", "", -2.0, 2.0, False))
    form = piecewise_implicit(path, "chebyshev", 0, 1e-3)
    poly = form.polynomials[0]
    assert poly.degree == 1
    for x, y in ((0.3, 0.2), (-1.0, -0.5)):
        assert float(poly(x, y)) == pytest.approx(y, abs=1e-12)  # |grad s| = 1, left: +y


def test_s_exactly_zero_on_the_path_is_not_a_missing_crossing():
    """On y = x the resultant is exactly 0 at the curve points; the branch
    check once counted 0 crossings there and refused every piece count."""
    path = Path(PathSpec("l", "l", "", -10.0, 40.0, False))
    for method in ("chebyshev", "bernstein"):
        form = piecewise_implicit(path, method, 0, 1e-3)
        assert len(form.polynomials) == 1 and form.reports[0].implicit_degree == 1


@pytest.mark.parametrize("method", ["distance"])
def test_beyond_the_end_of_an_open_path_the_law_follows_the_tangent(method):
    """The closest point stays at the end: the form's l-partials are held at 0
    there, so on the tangent line, heading along it, xi = 0 and omega = 0
    (a resultant form follows its last polynomial's continuation instead:
    for sin on [-6, 6], xi1 = -6e-4 at the end and -2.5e-2 0.5 m beyond)."""
    from pathfollow.controllers.tfl import UnicycleTFL
    law = UnicycleTFL({**UnicycleTFL.defaults(), "path_x": "l", "path_y": "sin(l)",
                       "path_l0": -6.0, "path_l1": 6.0, "path_closed": False,
                       "path_implicit": "", "path_implicit_method": method})
    slope = math.cos(6.0)
    for ahead in (0.5, 2.0):
        x = 6.0 + ahead / math.hypot(1.0, slope)
        state = [x, math.sin(6.0) + slope * (x - 6.0), math.atan(slope)]
        law._guess = None
        values = law.evaluate(0.0, state).values
        assert values[2] == pytest.approx(0.0, abs=1e-9)   # xi1
        assert values[1] == pytest.approx(0.0, abs=1e-6)   # omega


def test_runaway_options_are_refused():
    circle = Path(PathSpec("cos(l)", "sin(l)", "", 0.0, 2 * PI, True))
    with pytest.raises(ParameterError, match=r"samples = 10000000 is above the limit 1000000"):
        approximate("cos(l)", "sin(l)", 0.0, 1.0, samples=10_000_000)
    with pytest.raises(ParameterError, match=r"tol = 1e-15 is below what double precision"):
        approximate("cos(l)", "sin(l)", 0.0, 1.0, tol=1e-15, method="chebyshev")
    with pytest.raises(PathError, match=r"cannot derive the implicit form by bernstein-lsq"):
        piecewise_implicit(circle, "bernstein-lsq", 0, 1e-15)


def test_closed_path_pieces_are_fitted_to_the_wrapped_curve():
    """The wrap piece extends beyond l1; sigma there is read wrapped, not from
    an expression that is not periodic (here it jumps by 5 past l = 6.5)."""
    path = Path(PathSpec("cos(l) + 5*step(l - 6.5)", "sin(l)", "", 0.0, 2 * PI, True))
    form = piecewise_implicit(path, "chebyshev", 0, 1e-3)
    assert len(form.polynomials) == 4
    assert max(r.residual for r in form.reports) < 2e-3
