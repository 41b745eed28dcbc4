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

TOL = 1e-3  # path_implicit_tol of the scenario (the laws' default)

# Tail bound per form (t >= 15 s, h = 0.01), measured with a margin.
# distance: exact form, sampling error only (5e-5). chebyshev: 8 pieces of
# degree 5 within TOL (5.8e-4). The Bernstein forms need 64 pieces of
# degree 1-4 for TOL at a degree of s the resultant can be evaluated at;
# such pieces are within TOL in position but their curvature is off by up to
# ~8 TOL / width^2, so the car swerves by ~2e-2 at the joints where the
# blended zero set bends (measured 2.4e-2 and 2.6e-2, periodic in eta1).
BOUNDS = {"distance": 2e-4, "chebyshev": 1.2e-3, "bernstein-lsq": 4e-2, "bernstein": 4e-2}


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
    """distance < chebyshev < Bernstein forms, as the side-by-side table says."""
    tails = {m: distances(r, p)[r.column("time") >= 15.0].max() for m, (r, p) in runs.items()}
    assert tails["distance"] < tails["chebyshev"] < min(tails["bernstein"],
                                                        tails["bernstein-lsq"])
    assert tails["chebyshev"] < TOL
