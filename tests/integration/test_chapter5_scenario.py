"""A path given only parametrically (chapter 5): car_dtfl_cassini with each implicit form.

The controller's ``path_implicit`` is empty, so the FMU derives the form
itself at initialization (``path_implicit_method``). Distances are measured
to the *true* oval (the parametric curve, projected), not to the zero set
the controller uses, so the approximation error counts.
"""
from __future__ import annotations

import numpy as np
import pytest

from support import distances, run

pytestmark = pytest.mark.integration

TOL = 1e-3  # path_implicit_tol of the scenario (the laws' default)

# Tail bound per form (t >= 15 s, h = 0.01), measured with a margin.
# distance: exact form, sampling error only (5.4e-5). chebyshev and
# bernstein-lsq: 6 pieces, s of degree 5-7, within TOL (8.1e-4, 3.5e-4).
# Algorithm 2 (bernstein) needs 64 pieces for TOL at a degree of s the
# resultant can be evaluated at; its blending zones are then short for the
# pieces' O(TOL) mismatch (the form warns at set-up: third derivative of s
# along the path ~500 1/m^2), and the car swerves at the joints (3.2e-2).
BOUNDS = {"distance": 2e-4, "chebyshev": 1.5e-3, "bernstein-lsq": 1.5e-3, "bernstein": 4e-2}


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
    assert d[0] == pytest.approx(0.2992, abs=1e-4)  # starts 0.3 m outside
    assert np.all(d[t >= 5.0] < 0.05)                  # converged within 5 s
    tail = d[t >= 15.0].max()
    assert tail < BOUNDS[method], f"{method}: tail distance {tail:.3g}"
    eta2 = result.column("controller.eta2")[t >= 15.0]
    assert np.abs(eta2 - 0.5).max() < 0.1  # and tracks the speed along it


def test_exact_forms_beat_the_approximations(runs):
    """distance < the better approximants < TOL < Algorithm 2, as the README's table says."""
    tails = {m: distances(r, p)[r.column("time") >= 15.0].max() for m, (r, p) in runs.items()}
    better = (tails["chebyshev"], tails["bernstein-lsq"])
    assert tails["distance"] < min(better) and max(better) < TOL < tails["bernstein"]
