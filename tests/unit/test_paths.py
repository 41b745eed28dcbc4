"""Tests of path geometry: projection, arc length, validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate
import scipy.optimize

from pathfollow.controllers.errors import ExpressionError, PathError
from pathfollow.controllers.paths import Path, PathSpec

TWO_PI = 2 * math.pi
QUARTIC_IMPLICIT = ("-y**4 + x**3 + 7*y**3 + 4*x*y**2 - 5*x**2 - 22*y**2 - 13*x*y"
                    " + 18*x + 34*y - 23")


@pytest.fixture(scope="module")
def circle() -> Path:
    return Path(PathSpec("cos(l)", "sin(l)", "x**2 + y**2 - 1", 0.0, TWO_PI, True))


@pytest.fixture(scope="module")
def sine() -> Path:
    return Path(PathSpec("l", "sin(l)", "", -10.0, 30.0))


@pytest.fixture(scope="module")
def quartic() -> Path:
    # Thesis Example 3.4.1: not unit speed, with an implicit form.
    return Path(PathSpec("l**4 - l + 1", "l**3 + l + 1", QUARTIC_IMPLICIT, -2.0, 2.0))


def angle_diff(a: float, b: float) -> float:
    return (a - b + math.pi) % TWO_PI - math.pi


# ---------------------------------------------------------------- circle
def test_circle_projection_is_atan2(circle: Path) -> None:
    rng = np.random.default_rng(1)
    for _ in range(200):
        r, theta = rng.uniform(0.05, 3.0), rng.uniform(-4, 4)
        p = (r * math.cos(theta), r * math.sin(theta))
        for proj in (circle.project(p), circle.project_global(p)):
            assert 0.0 <= proj.l < TWO_PI
            assert abs(angle_diff(proj.l, math.atan2(p[1], p[0]))) < 1e-12
            assert proj.distance == pytest.approx(abs(r - 1.0), abs=1e-12)
            assert proj.converged
            np.testing.assert_allclose(proj.point, np.array(p) / r, atol=1e-12)


def test_circle_laps_give_continuous_unwrapped_parameter(circle: Path) -> None:
    steps = 3 * 400
    theta = 0.1
    proj = circle.project((1.1 * math.cos(theta), 1.1 * math.sin(theta)))
    start, previous = proj.l, proj.l
    for k in range(1, steps + 1):
        theta = 0.1 + 3 * TWO_PI * k / steps
        r = 1.0 + 0.2 * math.sin(5 * theta)
        proj = circle.project((r * math.cos(theta), r * math.sin(theta)), guess=previous)
        assert 0 < proj.l - previous < 0.03
        assert proj.l == pytest.approx(theta, abs=1e-12)
        previous = proj.l
    assert previous - start == pytest.approx(6 * math.pi, abs=1e-12)
    assert circle.arc_length(previous) - circle.arc_length(start) == pytest.approx(6 * math.pi)
    # a guess several laps away still yields the nearest unwrapped value
    far = circle.project((0.0, 2.0), guess=5 * TWO_PI + 1.0)
    assert far.l == pytest.approx(5 * TWO_PI + math.pi / 2, abs=1e-12)


@pytest.mark.parametrize("l", [-20.3, -7.5, -1.0, 0.0, 0.5, 3.0, TWO_PI, 3 * math.pi, 20.3, 1e3])
def test_circle_arc_length_is_parameter(circle: Path, l: float) -> None:
    assert circle.arc_length(l) == pytest.approx(l, rel=1e-12, abs=1e-12)
    assert circle.arc_speed(l) == pytest.approx(1.0, rel=1e-14)


def test_circle_properties(circle: Path) -> None:
    assert circle.closed and circle.period == TWO_PI
    assert circle.perimeter == pytest.approx(TWO_PI, rel=1e-13)
    assert circle.sample(50).shape == (50, 2)
    s, grad, hess = circle.implicit(0.6, 0.8)
    assert s == pytest.approx(0.0, abs=1e-15)
    np.testing.assert_allclose(grad, [1.2, 1.6])
    np.testing.assert_allclose(hess, [[2.0, 0.0], [0.0, 2.0]])
    np.testing.assert_allclose(circle.point(TWO_PI + 0.3), circle.point(0.3), atol=1e-15)
    assert circle.l_symbol.name == "l" and circle.l_symbol.is_real


# ------------------------------------------------------------------ sine
def brute_force_sine(p: np.ndarray, l0: float = -10.0, l1: float = 30.0) -> float:
    """Independent reference: dense grid + brentq on a hand-coded phi."""
    grid = np.linspace(l0, l1, 400_001)
    i = int(np.argmin((grid - p[0]) ** 2 + (np.sin(grid) - p[1]) ** 2))

    def phi(t: float) -> float:
        return (t - p[0]) + (math.sin(t) - p[1]) * math.cos(t)

    a, b = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    if phi(a) < 0 < phi(b):
        return scipy.optimize.brentq(phi, a, b, xtol=1e-15, rtol=1e-15)
    return float(grid[i])  # an end point


def test_sine_projection_matches_brute_force(sine: Path) -> None:
    rng = np.random.default_rng(7)
    for _ in range(60):
        t = rng.uniform(-10, 30)
        normal = np.array([-math.cos(t), 1.0]) / math.hypot(1.0, math.cos(t))
        p = np.array([t, math.sin(t)]) + rng.uniform(-0.4, 0.4) * normal
        ref = brute_force_sine(p)
        ref_dist = math.hypot(ref - p[0], math.sin(ref) - p[1])
        for proj in (sine.project(p), sine.project_global(p),
                     sine.project(p, guess=t + 0.01)):
            assert proj.l == pytest.approx(ref, abs=1e-9)
            assert proj.distance == pytest.approx(ref_dist, abs=1e-12)


def test_sine_warm_start_far_guess_uses_global_search(sine: Path) -> None:
    # Newton from l = 8 would find the local minimum near 2*pi + pi/2;
    # the guess is many cells away, so the global search is used.
    p = (0.0, 0.0)
    assert sine.project(p, guess=8.0).l == pytest.approx(0.0, abs=1e-12)


def test_sine_arc_length_matches_quad(sine: Path) -> None:
    def speed(u: float) -> float:
        return math.sqrt(1.0 + math.cos(u) ** 2)

    for l in (-10.0, -9.99, -3.3, 0.0, 1e-3, 7.77, 29.5, 30.0):
        ref, _ = scipy.integrate.quad(speed, -10.0, l, epsabs=1e-13, epsrel=1e-13, limit=200)
        assert sine.arc_length(l) == pytest.approx(ref, abs=1e-10)
    ref, _ = scipy.integrate.quad(speed, -12.0, -10.0, epsabs=1e-13, epsrel=1e-13)
    assert sine.arc_length(-12.0) == pytest.approx(-ref, abs=1e-10)  # signed below l0
    assert sine.perimeter is None and sine.period is None


def test_open_curve_end_points_are_clamped(sine: Path) -> None:
    for p, end in (((35.0, 0.0), 30.0), ((-12.0, 0.5), -10.0)):
        proj = sine.project(p)
        assert proj.l == end
        np.testing.assert_allclose(proj.point, [end, math.sin(end)])
        assert proj.distance == pytest.approx(math.hypot(p[0] - end, p[1] - math.sin(end)))
    # warm-started near the end, driving past it
    proj = sine.project((30.2, math.sin(30.0)), guess=29.995)
    assert proj.l == 30.0 and proj.converged
    proj = sine.project((30.5, 0.0), guess=25.0)  # far guess: global search
    assert proj.l == 30.0


# --------------------------------------------------------------- quartic
def test_quartic_implicit_vanishes_and_projection(quartic: Path) -> None:
    for l in np.linspace(-2, 2, 41):
        x, y = quartic.point(l)
        assert quartic.implicit(x, y)[0] == pytest.approx(0.0, abs=1e-9)
    rng = np.random.default_rng(3)
    grid = np.linspace(-2, 2, 200_001)
    xy = np.stack([grid**4 - grid + 1, grid**3 + grid + 1], axis=1)
    for _ in range(20):
        l = rng.uniform(-1.9, 1.9)
        _, d1, _, _ = quartic.derivatives(l)
        normal = np.array([-d1[1], d1[0]]) / np.hypot(*d1)
        p = quartic.point(l) + 0.05 * normal
        best = grid[np.argmin(np.sum((xy - p) ** 2, axis=1))]
        proj = quartic.project(p)
        assert proj.l == pytest.approx(best, abs=3e-5)  # grid spacing 2e-5
        assert proj.l == pytest.approx(l, abs=1e-9)
        assert quartic.project(p, guess=l + 0.005).l == pytest.approx(proj.l, abs=1e-12)


def test_implicit_gradient_and_hessian_by_finite_differences(quartic: Path) -> None:
    h = 1e-5
    for x, y in ((0.3, 0.5), (1.5, -0.7), (3.0, 4.0)):
        s, grad, hess = quartic.implicit(x, y)
        fd_grad = [(quartic.implicit(x + h, y)[0] - quartic.implicit(x - h, y)[0]) / (2 * h),
                   (quartic.implicit(x, y + h)[0] - quartic.implicit(x, y - h)[0]) / (2 * h)]
        np.testing.assert_allclose(grad, fd_grad, rtol=1e-7, atol=1e-6)
        fd_hess = np.column_stack([
            (quartic.implicit(x + h, y)[1] - quartic.implicit(x - h, y)[1]) / (2 * h),
            (quartic.implicit(x, y + h)[1] - quartic.implicit(x, y - h)[1]) / (2 * h)])
        np.testing.assert_allclose(hess, fd_hess, rtol=1e-7, atol=1e-6)
        np.testing.assert_allclose(hess, hess.T)


@pytest.mark.parametrize("name", ["quartic", "sine", "circle"])
def test_derivatives_by_finite_differences(name: str, request: pytest.FixtureRequest) -> None:
    path: Path = request.getfixturevalue(name)
    h = 1e-5
    for l in (-1.3, 0.2, 1.7):
        d = path.derivatives(l)
        plus, minus = path.derivatives(l + h), path.derivatives(l - h)
        np.testing.assert_allclose(d[0], path.point(l))
        for k in range(3):
            np.testing.assert_allclose(d[k + 1], (plus[k] - minus[k]) / (2 * h),
                                       rtol=1e-7, atol=1e-7)
        assert all(v.shape == (2,) for v in d)


# ------------------------------------------------------------ validation
@pytest.mark.parametrize("l0, l1", [(1.0, 1.0), (2.0, -1.0)])
def test_error_empty_interval(l0: float, l1: float) -> None:
    with pytest.raises(PathError, match=r"path_l1 .* must be greater than path_l0"):
        Path(PathSpec("l", "0", l0=l0, l1=l1))


def test_error_non_finite_interval() -> None:
    with pytest.raises(PathError, match=r"path_l1 must be finite"):
        Path(PathSpec("l", "0", l0=0.0, l1=math.inf))


def test_error_closed_curve_does_not_close() -> None:
    with pytest.raises(PathError, match=r"path_closed is true but sigma\(l0\) != sigma\(l1\)"):
        Path(PathSpec("cos(l)", "sin(l)", l0=0.0, l1=6.0, closed=True))
    with pytest.raises(PathError, match=r"path_closed is true but sigma'\(l0\) != sigma'\(l1\)"):
        Path(PathSpec("sin(2*pi*l)", "l*(1 - l)", l0=0.0, l1=1.0, closed=True))


def test_error_implicit_does_not_vanish() -> None:
    with pytest.raises(PathError, match=r"path_implicit does not vanish on the curve: "
                                        r"s\(sigma\([-0-9.e]+\)\) = -0\.2"):
        Path(PathSpec("cos(l)", "sin(l)", "x**2 + y**2 - 1.2", 0.0, TWO_PI, True))


@pytest.mark.parametrize("l1", [1.0, 1.1])  # cusp on a grid node / between nodes
def test_error_singular_curve(l1: float) -> None:
    with pytest.raises(PathError, match=r"path is not regular: \|sigma'\(l\)\| = .* at l = "):
        Path(PathSpec("l**3", "l**2", l0=-1.0, l1=l1))


def test_error_unparsable_expressions() -> None:
    with pytest.raises(ExpressionError, match=r"^path_x: unknown name 'os' at column 1"):
        Path(PathSpec("os.system('x')", "l"))
    with pytest.raises(ExpressionError, match=r"^path_y: unknown name 'x' at column 1"):
        Path(PathSpec("l", "x"))
    with pytest.raises(ExpressionError, match=r"^path_implicit: unknown name 'l'"):
        Path(PathSpec("l", "l", "x - l"))


def test_error_evaluation() -> None:
    with pytest.raises(PathError, match=r"^path_y: cannot evaluate at l = -1\.0: math domain"):
        Path(PathSpec("l", "sqrt(l)", l0=-1.0, l1=1.0))
    path = Path(PathSpec("l", "log(l)", l0=1.0, l1=2.0))
    with pytest.raises(PathError, match=r"^path_y: cannot evaluate at l = -3\.0: math domain"):
        path.derivatives(-3.0)
    with pytest.raises(PathError, match=r"path_implicit is not given"):
        path.implicit(0.0, 0.0)


def test_arc_length_with_kinked_speed() -> None:
    # |sigma'| jumps from 1 to sqrt(2) at l = c (inside a grid cell).
    c = 0.2987
    path = Path(PathSpec("l", f"max(l, {c})", l0=-1.0, l1=1.1))

    def exact(q: float) -> float:
        return (min(q, c) + 1.0) + max(q - c, 0.0) * math.sqrt(2.0)

    assert path.length == pytest.approx(exact(1.1), rel=1e-13)
    for q in (c - 1e-3, c - 1e-12, c, c + 1e-9, c + 4e-3, 0.9):
        assert path.arc_length(q) == pytest.approx(exact(q), rel=1e-13, abs=1e-14)


def test_quartic_arc_length_matches_quad(quartic: Path) -> None:
    def speed(u: float) -> float:
        return math.hypot(4 * u**3 - 1, 3 * u**2 + 1)

    for l in (-2.0, -0.7, 0.0, 0.63, 2.0):
        ref, _ = scipy.integrate.quad(speed, -2.0, l, epsabs=1e-13, epsrel=1e-13, limit=200)
        assert quartic.arc_length(l) == pytest.approx(ref, rel=1e-12, abs=1e-12)


def test_error_discontinuous_curve_and_bad_point(sine: Path) -> None:
    with pytest.raises(PathError, match=r"path is not continuous: sigma jumps between l = 0\.49"):
        Path(PathSpec("l", "step(l - 0.5)", l0=0.0, l1=1.0))
    with pytest.raises(PathError, match=r"cannot project the non-finite point"):
        sine.project((math.nan, 0.0))


def test_instances_are_independent() -> None:
    a = Path(PathSpec("l", "0", l0=0.0, l1=1.0))
    b = Path(PathSpec("2*l", "0", l0=0.0, l1=1.0))
    assert a.length == pytest.approx(1.0) and b.length == pytest.approx(2.0)
    assert a.arc_length(0.5) == pytest.approx(0.5) and b.arc_length(0.5) == pytest.approx(1.0)
