"""The trailer's approximate laws in-process (thesis chapter 4)."""
from __future__ import annotations

import math

import numpy as np
import pytest
import sympy

from pathfollow.controllers.atfl import TrailerADTFL, TrailerATFL
from pathfollow.controllers.errors import ParameterError
from pathfollow.plants.trailer import TRAILER

D1 = L = 0.1
V = 0.2
LENGTHS = {"wheelbase": L, "hitch_length": D1}


def named(law, values):
    return dict(zip((o.name for o in law.outputs), values))


def invariant_state():
    """Trailer axle at (1, 0), tangent to the unit circle, the car turning steadily."""
    return [1.0, D1, math.pi / 2 + math.atan(D1), math.atan(L / math.hypot(1.0, D1)),
            math.pi / 2]


def reference_chain():
    """alpha = |h(x)|^2 - 1 and its Lie derivatives, derived here from (4.1)-(4.2)."""
    x = sympy.symbols("x1:6", real=True)
    g_v, g_omega = TRAILER.columns(x, LENGTHS, sympy)
    f = [V * c for c in g_v]
    px, py = TRAILER.output(x, LENGTHS, sympy)
    alpha = px ** 2 + py ** 2 - 1

    def lie(e, field):
        return sum(sympy.diff(e, xi) * fi for xi, fi in zip(x, field))

    chain = [alpha]
    for _ in range(4):
        chain.append(lie(chain[-1], f))
    exprs = [*chain[:4], lie(chain[2], g_omega), lie(chain[1], g_omega), lie(chain[0], g_omega),
             lie(chain[3], g_omega), chain[4]]
    return sympy.lambdify(x, exprs, modules="math")


@pytest.fixture(scope="module")
def atfl():
    return TrailerATFL({**LENGTHS, "v_nominal": V})


def test_chain_and_neglected_term_against_an_independent_derivation(atfl):
    """xi = (alpha, L_f alpha, L_f^2 alpha, L_f^3 alpha) (4.10); L_g alpha = L_g L_f alpha
    = 0 exactly; the output ``neglected`` is L_g L_f^2 alpha (4.6); and the law is
    (4.12) with v_t = k . xi."""
    reference = reference_chain()
    rng = np.random.default_rng(7)
    for _ in range(20):
        x = [1.0 + rng.uniform(-0.1, 0.1), D1 + rng.uniform(-0.1, 0.1),
             math.pi / 2 + rng.uniform(-0.3, 0.3), rng.uniform(-0.5, 0.5),
             math.pi / 2 + rng.uniform(-0.3, 0.3)]
        atfl._guess = None
        out = named(atfl, atfl.evaluate(0.0, x).values)
        xi1, xi2, xi3, xi4, neglected, lg_lf, lg, lg_lf3, lf4 = reference(*x)
        assert lg == 0 and lg_lf == 0
        for i, want in enumerate((xi1, xi2, xi3, xi4)):
            assert out[f"xi{i + 1}"] == pytest.approx(want, rel=1e-9, abs=1e-12)
        assert out["neglected"] == pytest.approx(neglected, rel=1e-9, abs=1e-12)
        v_t = sum(k * e for k, e in zip(atfl.k_transversal, (xi1, xi2, xi3, xi4)))
        if abs(out["omega"]) < atfl.omega_max and abs(xi1) < 0.01:  # no limit acted
            assert out["omega"] == pytest.approx((v_t - lf4) / lg_lf3, rel=1e-8)


def test_on_the_path_everything_vanishes(atfl):
    out = named(atfl, atfl.evaluate(0.0, invariant_state()).values)
    for name in ("xi1", "xi2", "xi3", "xi4", "neglected"):
        assert abs(out[name]) < 1e-12, name
    assert out["exact_law"] == 0.0


def test_dynamic_law_decoupling_matrices_on_the_path():
    """(4.18) loses rank on the path (its alpha row vanishes); (4.19) does not."""
    law = TrailerADTFL({**LENGTHS, "path_y": "-sin(l)", "v_nominal": 0.1, "zeta1_0": 0.1,
                        "speed_ref": "-0.2"})
    out = named(law, law.evaluate(0.0, invariant_state(), [0.1, 0.0]).values)
    assert abs(out["d21"]) < 1e-12 and abs(out["d22"]) < 1e-12
    assert abs(out["det_exact"]) < 1e-12
    assert abs(out["det"]) > 1.0 and abs(out["d11"]) > 0.5
    assert out["det_exact"] == pytest.approx(out["d11"] * out["d22"] - out["d12"] * out["d21"],
                                             abs=1e-15)
    assert [o.name for o in law.outputs][:13] == [
        "v", "omega", "xi1", "xi2", "xi3", "xi4", "eta1", "eta2", "eta3", "margin",
        "tube_margin", "zeta1", "zeta2"]


@pytest.mark.parametrize("params, match", [
    ({"mode": "fast"}, r"^TrailerATFL: mode must be one of approximate, exact, switching"),
    ({"mode": "switching", "switch_on": 0.1, "switch_off": 0.2}, r"switch_off .* below"),
    ({"hitch_length": 0.0}, r"^TrailerATFL: hitch_length must be positive, got 0$"),
    ({"wheelbase": -1.0}, r"^TrailerATFL: wheelbase must be positive"),
    ({"k4": 1.0}, r"do not stabilize the transversal chain"),
    ({"exact_poles": "1, -1, -1"}, r"exact_poles must be negative"),
])
def test_bad_parameters(params, match):
    with pytest.raises(ParameterError, match=match):
        TrailerATFL({**LENGTHS, **params})


def test_switching_hysteresis():
    """Exact law above switch_on (relative to v^2 |grad s| / (l d1)), back below switch_off."""
    law = TrailerATFL({**LENGTHS, "v_nominal": V, "mode": "switching", "switch_on": 0.02,
                       "switch_off": 0.01})
    near = invariant_state()
    far = [1.6, 0.4, 2.5, 0.3, 1.2]
    used = []
    for state in (near, far, far, near):
        law._guess = None
        used.append(named(law, law.evaluate(0.0, state).values)["exact_law"])
    assert used == [0.0, 1.0, 1.0, 0.0]
