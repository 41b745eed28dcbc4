"""Kanayama's trajectory-tracking law in-process (thesis 2.3.1, [30])."""
from __future__ import annotations

import math

import numpy as np
import pytest

from pathfollow.studies.closed_loop import sampled_loop
from pathfollow.controllers.errors import ExpressionError, ParameterError, PathError
from pathfollow.controllers.tracking import UnicycleTracking
from pathfollow.plants import UNICYCLE


def named(law, values):
    return dict(zip((o.name for o in law.outputs), values))


def test_errors_are_the_rotated_difference_and_the_law_is_kanayamas():
    law = UnicycleTracking({"k_x": 1.5, "k_y": 3.0, "k_theta": 2.5})
    t, state = 0.7, [0.2, 1.1, 0.4]
    out = named(law, law.evaluate(t, state).values)
    x_r, y_r = math.cos(t), math.sin(t)            # the default reference (cos t, sin t)
    theta_r, v_r, omega_r = t + math.pi / 2, 1.0, 1.0  # (2.27) on the unit circle
    dx, dy, th = x_r - state[0], y_r - state[1], state[2]
    x_e, y_e = math.cos(th) * dx + math.sin(th) * dy, -math.sin(th) * dx + math.cos(th) * dy
    theta_e = theta_r - th
    assert (out["x_r"], out["y_r"]) == pytest.approx((x_r, y_r), abs=1e-15)
    assert (out["x_e"], out["y_e"], out["theta_e"]) == pytest.approx((x_e, y_e, theta_e), abs=1e-12)
    assert out["v"] == pytest.approx(v_r * math.cos(theta_e) + 1.5 * x_e, abs=1e-12)
    assert out["omega"] == pytest.approx(
        omega_r + v_r * (3.0 * y_e + 2.5 * math.sin(theta_e)), abs=1e-12)


def tail_error(reference, start, h):
    law = UnicycleTracking({"ref_x": reference[0], "ref_y": reference[1]})
    run = sampled_loop(UNICYCLE, {}, start, law, h, 25.0)
    assert run.failure is None
    e = np.hypot(run.column("controller.x_e"), run.column("controller.y_e"))
    assert e[0] > 0.1
    return e[run.time >= 20.0].max()


def test_tracking_error_converges_to_zero_on_the_circle():
    """Fig. 2.9's reference: a held command draws the exact circle, so the
    sampled loop converges as the continuous one does."""
    assert tail_error(("cos(t)", "sin(t)"), [0.0, 1.2, 0.0], 0.01) < 1e-6


def test_tracking_error_on_a_varying_curvature_is_the_sampling_error():
    """Not unit speed, varying curvature: the zero-order hold leaves an error
    of order h, which halves when h halves."""
    reference, start = ("t", "0.5*sin(t)"), [0.0, -0.5, 0.3]
    coarse, fine = (tail_error(reference, start, h) for h in (0.01, 0.005))
    assert coarse < 1e-3
    assert 1.7 < coarse / fine < 2.3, (coarse, fine)


def test_error_dynamics_are_2_29():
    """Along the sampled loop, the errors' rates are (2.29) (first order in h)."""
    law = UnicycleTracking({})
    h = 1e-4
    run = sampled_loop(UNICYCLE, {}, [0.3, 0.9, 1.0], law, h, 0.2)
    x_e, y_e, th_e = (run.column(f"controller.{n}") for n in ("x_e", "y_e", "theta_e"))
    v, omega = run.column("controller.v"), run.column("controller.omega")
    k = 100
    rates = np.array([x_e[k + 1] - x_e[k], y_e[k + 1] - y_e[k], th_e[k + 1] - th_e[k]]) / h
    v_r = omega_r = 1.0
    expected = [omega[k] * y_e[k] + v_r * math.cos(th_e[k]) - v[k],
                -omega[k] * x_e[k] + v_r * math.sin(th_e[k]), omega_r - omega[k]]
    np.testing.assert_allclose(rates, expected, atol=1e-3)


@pytest.mark.parametrize("params, error, match", [
    ({"ref_x": "1", "ref_y": "0"}, ParameterError, r"does not move at t = 0"),
    ({"k_x": 0.0}, ParameterError, r"^UnicycleTracking: k_x must be positive"),
    ({"k_theta": -1.0}, ParameterError, r"k_theta must be positive"),
    ({"ref_x": "__import__('os')"}, ExpressionError, r"^ref_x: "),
    ({"ref_y": "sin(t"}, ExpressionError, r"^ref_y: "),
])
def test_bad_parameters(params, error, match):
    with pytest.raises(error, match=match):
        UnicycleTracking(params)


def test_a_reference_that_stops_is_an_error_not_nan():
    law = UnicycleTracking({"ref_x": "cos(min(t, 1))", "ref_y": "sin(min(t, 1))"})
    assert all(math.isfinite(v) for v in law.evaluate(0.5, [1.0, 0.0, 1.6]).values)
    with pytest.raises(PathError, match=r"reference stops at t = 2"):
        law.evaluate(2.0, [1.0, 0.0, 1.6])
