"""A path given only parametrically (chapter 5): car_dtfl_cassini with each implicit form.

The controller's ``path_implicit`` is empty, so the FMU derives the form
itself at initialization (``path_implicit_method``). Distances are measured
to the *true* oval (the parametric curve, projected), not to the zero set
the controller uses, so the approximation error counts.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pytest

from support import distances, run

pytestmark = pytest.mark.integration

TOL = 1e-3  # path_implicit_tol of the scenario (the laws' default)


class Bounds(NamedTuple):
    """What one form's run must meet."""

    converged: float  # distance for t >= 5 s
    tail: float       # distance for t >= 15 s
    peak: float       # |eta2 - 0.5| for t >= 15 s
    mean: float       # |mean of eta2 - 0.5| for t >= 15 s


# Bounds per form (h = 0.01).
# distance: exact form, sampling error only (tail 8.5e-7). chebyshev and
# bernstein-lsq: 6 pieces, s of degree 5-7, within TOL (7.6e-4, 3.3e-4).
# These three runs agree to 4 digits on each OpenBLAS kernel tried.
# Algorithm 2 (bernstein) needs 64 pieces for TOL at a degree of s the
# resultant can be evaluated at; its blending zones are then short for the
# pieces' O(TOL) mismatch (the form warns at set-up: third derivative of s
# along the path ~500 1/m^2), and the car swerves and saturates at the
# joints, again and again. That closed loop is chaotic: a start moved by
# 1e-13 m, or another kernel's rounding of the same form, grows to 1e-3 m
# within 5 s, so the run is one draw from a spread. Over 33 draws (start
# moved by up to 1e-9 m; kernels Haswell (= Zen), SkylakeX, Sandybridge,
# Prescott) the distance after 5 s reached 0.020 to 0.033, |eta2 - 0.5|
# in the tail 0.060 to 0.119 at its peak and 0.027 to 0.040 on average
# (the car is slower along the path): its bounds sit 3 and 2.5 times above
# the spread.
BOUNDS = {"distance": Bounds(0.05, 2e-4, 0.1, 0.1),
          "chebyshev": Bounds(0.05, 1.5e-3, 0.1, 0.1),
          "bernstein-lsq": Bounds(0.05, 1.5e-3, 0.1, 0.1),
          "bernstein": Bounds(0.1, 0.1, 0.3, 0.1)}


@pytest.fixture(scope="module")
def runs(fmu_dir):
    out = {}
    for method in BOUNDS:
        result, path = run("car_dtfl_cassini", fmu_dir,
                           overrides={("controller", "path_implicit_method"): method})
        out[method] = (result, path)
    return out


@pytest.mark.parametrize("method", list(BOUNDS))
def test_converges_and_stays_on_the_oval(runs, method):
    result, path = runs[method]
    assert result.error is None
    assert path.implicit_expr is None  # the controller had only sigma
    t = result.column("time")
    d = distances(result, path)
    bounds = BOUNDS[method]
    assert d[0] == pytest.approx(0.2992, abs=1e-4)  # starts 0.3 m outside
    assert np.all(d[t >= 5.0] < bounds.converged)      # converged within 5 s
    tail = d[t >= 15.0].max()
    assert tail < bounds.tail, f"{method}: tail distance {tail:.3g}"
    error = result.column("controller.eta2")[t >= 15.0] - 0.5  # tracks the speed
    assert np.abs(error).max() < bounds.peak and abs(error.mean()) < bounds.mean


def test_exact_forms_beat_the_approximations(runs):
    """distance < the better approximants < TOL < Algorithm 2, as the table of docs/implicit-forms.md says
    (Algorithm 2's tail: 0.020 or more in every draw, 20 TOL)."""
    tails = {m: distances(r, p)[r.column("time") >= 15.0].max() for m, (r, p) in runs.items()}
    better = (tails["chebyshev"], tails["bernstein-lsq"])
    assert tails["distance"] < min(better) and max(better) < TOL < tails["bernstein"]
