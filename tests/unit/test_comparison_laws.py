"""The geometric comparison laws in-process: sliding mode, pure pursuit, Stanley.

Each converges in its own sense (thesis 2.3.2: the sliding surface is
reached in finite time; pure pursuit and Stanley settle on a straight line
from an offset), and their geometry is checked where it has a closed form.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from pathfollow.studies.closed_loop import sampled_loop
from pathfollow.controllers.errors import ExpressionError, ParameterError
from pathfollow.controllers.pursuit import CarPurePursuit, CarStanley
from pathfollow.controllers.sliding_mode import UnicycleSlidingMode
from pathfollow.plants import CAR, UNICYCLE

LINE = dict(path_x="l", path_y="0", path_l0=-20.0, path_l1=60.0, path_closed=False)
CIRCLE = dict(path_x="cos(l)", path_y="sin(l)", path_l0=0.0, path_l1=2 * math.pi,
              path_closed=True)
SINE = dict(path_x="l", path_y="sin(l)", path_l0=-10.0, path_l1=40.0, path_closed=False)


def named(law, values):
    return dict(zip((o.name for o in law.outputs), values))


# -- sliding mode -------------------------------------------------------------------------
def test_sliding_mode_is_2_31_2_32_with_the_guidance_heading():
    law = UnicycleSlidingMode({**LINE, "M": 2.5, "c": 0.8})
    out = named(law, law.evaluate(0.0, [1.0, 0.5, 0.3]).values)
    theta_ref = -math.atan(0.8 * 0.5)            # path heading 0, offset 0.5 to the left
    assert out["offset"] == pytest.approx(0.5, abs=1e-12)
    assert out["theta_ref"] == pytest.approx(theta_ref, abs=1e-12)
    assert out["s_theta"] == pytest.approx(0.3 - theta_ref, abs=1e-12)
    assert out["omega"] == -2.5                   # -M sgn(s_theta)
    assert out["v"] == 1.0
    # theta_ref' = -c e' / (1 + (c e)^2), e' = v sin(theta) on a line
    assert out["theta_ref_rate"] == pytest.approx(-0.8 * math.sin(0.3) / (1 + 0.4 ** 2),
                                                  abs=1e-12)


def test_sliding_mode_travelling_against_the_parameter_flips_the_frame():
    law = UnicycleSlidingMode({**LINE, "path_direction": -1})
    out = named(law, law.evaluate(0.0, [1.0, 0.5, math.pi]).values)
    assert out["offset"] == pytest.approx(-0.5, abs=1e-12)   # right of the -x direction
    assert math.cos(out["theta_ref"] - (math.pi + math.atan(0.5))) == pytest.approx(1.0)
    assert out["s_theta"] == pytest.approx(-math.atan(0.5), abs=1e-12)  # turn left, to y = 0


@pytest.mark.parametrize("start", [[0.0, 1.0, 0.0], [0.0, -0.6, 1.2]])
def test_sliding_surface_is_reached_in_finite_time_and_kept(start):
    """|s| falls to the sampling band M h before |s(0)| / (M - max |theta_ref'|) and stays."""
    h, M = 1e-3, 3.0
    run = sampled_loop(UNICYCLE, {}, start, UnicycleSlidingMode({**SINE, "M": M}), h, 8.0)
    assert run.failure is None
    s = np.abs(run.column("controller.s_theta"))
    rate = np.abs(run.column("controller.theta_ref_rate"))
    band = 2.0 * M * h
    reached = int(np.flatnonzero(s <= band)[0])
    bound = s[0] / (M - rate[:reached + 1].max())
    assert 0.0 < run.time[reached] <= bound + h
    assert s[reached:].max() <= band


def test_sliding_mode_approaches_the_path_on_the_surface():
    run = sampled_loop(UNICYCLE, {}, [0.0, 1.0, 0.0], UnicycleSlidingMode(dict(LINE)), 1e-3,
                       12.0)
    offset = np.abs(run.column("controller.offset"))
    assert offset[0] == pytest.approx(1.0)
    assert offset[run.time >= 10.0].max() < 1e-3


def test_sign_chatters_under_the_hold_and_the_boundary_layer_does_not():
    def tail_flips(switching):
        law = UnicycleSlidingMode({**SINE, "switching": switching})
        run = sampled_loop(UNICYCLE, {}, [0.0, 1.0, 0.0], law, 0.01, 20.0)
        omega = run.column("controller.omega")[run.time >= 10.0]
        return np.count_nonzero(np.diff(np.sign(omega)) != 0) / len(omega)

    assert tail_flips("sign") > 0.3        # omega switches sign at most steps
    assert tail_flips("tanh") < 0.05
    assert tail_flips("sat") < 0.05


# -- pure pursuit and Stanley -------------------------------------------------------------
def test_pure_pursuit_on_a_circle_asks_for_the_circle():
    """From the path, tangent to it, the arc through the goal is the path: phi = atan(l kappa)."""
    law = CarPurePursuit({**CIRCLE, "wheelbase": 0.7, "lookahead": 0.4,
                          "lookahead_gain": 0.0, "speed_ref": "1"})
    out = named(law, law.evaluate(0.0, [1.0, 0.0, math.pi / 2, 0.0]).values)
    assert out["phi_ref"] == pytest.approx(math.atan(0.7), abs=1e-9)
    assert (out["goal_x"], out["goal_y"]) == pytest.approx((math.cos(0.4), math.sin(0.4)),
                                                           abs=1e-9)
    assert out["v"] == 1.0 and out["eta2"] == pytest.approx(1.0, abs=1e-12)


def test_stanley_is_heading_error_plus_cross_track_at_the_front_axle():
    law = CarStanley({**LINE, "wheelbase": 1.0, "k_stanley": 2.0, "k_soft": 0.5,
                      "speed_ref": "1.5"})
    theta = 0.2
    out = named(law, law.evaluate(0.0, [0.0, 0.3, theta, 0.1]).values)
    e_front = 0.3 + math.sin(theta)
    assert out["offset"] == pytest.approx(e_front, abs=1e-12)
    assert out["phi_ref"] == pytest.approx(-theta - math.atan(2.0 * e_front / 2.0), abs=1e-12)
    assert out["omega"] == pytest.approx(10.0 * (out["phi_ref"] - 0.1), abs=1e-12)


@pytest.mark.parametrize("law_class", [CarPurePursuit, CarStanley])
@pytest.mark.parametrize("ref, theta0", [("1", 0.0), ("-1", math.pi)])
def test_pursuit_laws_settle_on_a_line_from_an_offset(law_class, ref, theta0):
    law = law_class({**LINE, "speed_ref": ref})
    run = sampled_loop(CAR, {"wheelbase": 1.0}, [0.0, 1.0, theta0, 0.0], law, 0.01, 25.0)
    assert run.failure is None
    tail = run.time >= 20.0
    assert np.abs(run.points[tail, 1]).max() < 1e-4          # the rear axle on y = 0
    eta2 = run.column("controller.eta2")[tail]
    assert np.abs(eta2 - float(ref)).max() < 1e-4            # the speed loop's reference
    heading = np.cos(run.states[tail, 2] - theta0)
    assert heading.min() > 1 - 1e-6                          # driving forward, the right way


def test_speed_loop_holds_the_path_speed_where_the_geometry_changes_it():
    """On the unit circle 0.2 m outside, eta2 = v / 1.2: the integral brings it to the reference."""
    law = CarPurePursuit({**CIRCLE, "speed_ref": "0.8", "k_speed": 2.0})
    run = sampled_loop(CAR, {"wheelbase": 1.0}, [1.0, 0.0, math.pi / 2, 0.0], law, 0.01, 20.0)
    tail = run.time >= 15.0
    assert np.abs(run.column("controller.eta2")[tail] - 0.8).max() < 1e-3
    off = CarPurePursuit({**CIRCLE, "speed_ref": "0.8", "k_speed": 0.0})
    run = sampled_loop(CAR, {"wheelbase": 1.0}, [1.0, 0.0, math.pi / 2, 0.0], off, 0.01, 1.0)
    assert run.column("controller.v")[-1] == 0.8             # k_speed = 0: feedforward only


@pytest.mark.parametrize("law_class, params, error, match", [
    (UnicycleSlidingMode, {"M": 0.0}, ParameterError, r"M must be positive"),
    (UnicycleSlidingMode, {"M": 20.0}, ParameterError, r"M = 20 exceeds omega_max"),
    (UnicycleSlidingMode, {"c": -1.0}, ParameterError, r"c must be positive"),
    (UnicycleSlidingMode, {"v_nominal": 0.0}, ParameterError, r"v_nominal must be positive"),
    (UnicycleSlidingMode, {"switching": "sigmoid"}, ParameterError, r"switching must be one"),
    (UnicycleSlidingMode, {"path_direction": 0}, ParameterError, r"path_direction must be"),
    (UnicycleSlidingMode, {"boundary": 0.0}, ParameterError, r"boundary must be positive"),
    (UnicycleSlidingMode, {"path_implicit": "y"}, ParameterError, r"unknown parameter"),
    (CarPurePursuit, {"lookahead": 0.0}, ParameterError, r"lookahead must be positive"),
    (CarPurePursuit, {"lookahead_gain": -0.1}, ParameterError, r"lookahead_gain must be >= 0"),
    (CarPurePursuit, {"speed_ref": "sin(t"}, ExpressionError, r"^speed_ref: "),
    (CarPurePursuit, {"k_speed": -1.0}, ParameterError, r"k_speed must be >= 0"),
    (CarPurePursuit, {"speed_ref": "sqrt(-1)"}, ParameterError, r"speed_ref"),
    (CarStanley, {"k_stanley": 0.0}, ParameterError, r"k_stanley must be positive"),
    (CarStanley, {"wheelbase": -1.0}, ParameterError, r"wheelbase must be positive"),
    (CarStanley, {"phi_max": 2.0}, ParameterError, r"phi_max must lie in"),
    (CarStanley, {"path_x": "__import__('os')"}, ExpressionError, r"path_x"),
])
def test_bad_parameters(law_class, params, error, match):
    base = dict(LINE) if law_class is not UnicycleSlidingMode else dict(SINE)
    with pytest.raises(error, match=match):
        law_class({**base, **params})


def test_a_speed_ref_that_is_not_real_is_an_error_not_nan():
    law = CarPurePursuit({**LINE, "speed_ref": "sqrt(t - 1)"})
    with pytest.raises(ParameterError, match=r"^speed_ref"):
        law.evaluate(0.0, [0.0, 1.0, 0.0, 0.0])
