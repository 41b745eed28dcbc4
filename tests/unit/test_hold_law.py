"""The sampling-aware hold of the path-following laws, in-process.

``hold`` (controllers/path_law.py, *The hold*): ``zoh`` holds the law at the
sample; ``midpoint`` and ``average`` the weighted mean of the law at the
stages of a Runge-Kutta method, each stage the exact flow of the
controller's plant model under the previous stage's command; ``*-delayed``
first predicts over one step of delay. Here: the parameter, the arithmetic
of the mean against a hand computation, purity of the stage evaluations
(no alarm, episode, warm start or switch changes), invariance at a fixed
point, the fallback to zoh, the delayed prediction, the dynamic laws'
speed, the steering time constant, and what the loop and the adapter pass.
"""
from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from pathfollow.studies.closed_loop import sampled_loop
from pathfollow.controllers.atfl import TrailerATFL
from pathfollow.controllers.dtfl import CarDTFL, UnicycleDTFL
from pathfollow.controllers.errors import ParameterError
from pathfollow.controllers.path_law import HOLD_TABLEAUS, HOLDS
from pathfollow.controllers.policy import (STEERING_TIME, limit_steering, steering_time)
from pathfollow.controllers.tfl import CarTFL, UnicycleTFL
from pathfollow.plants import CAR, TRAILER, UNICYCLE
from pathfollow.plants.integrate import step_held

SINE = {"path_x": "l", "path_y": "sin(l)", "path_implicit": "y - sin(x)", "path_l0": -10.0,
        "path_l1": 40.0, "path_closed": False}
COSINE = {"path_x": "l", "path_y": "cos(l)", "path_implicit": "y - cos(x)", "path_l0": -40.0,
          "path_l1": 10.0, "path_closed": False}
CIRCLE = {"path_x": "cos(l)", "path_y": "sin(l)", "path_implicit": "x**2 + y**2 - 1",
          "path_l0": 0.0, "path_l1": 2 * math.pi, "path_closed": True}
H = 0.01


def law_pair(cls, params):
    """A law with hold = zoh and one per other scheme, same parameters."""
    return {hold: cls({**params, "hold": hold}) for hold in HOLDS}


@pytest.fixture(scope="module")
def unicycle():
    return law_pair(UnicycleTFL, SINE)


@pytest.fixture(scope="module")
def car_dtfl():
    return {hold: CarDTFL({**COSINE, "v_nominal": 0.5, "speed_ref": "-0.5", "hold": hold})
            for hold in ("zoh", "average", "average-delayed")}


def state_of(law):
    """What an evaluation may change in a law: warm start, alarms, episodes, memory."""
    return (law._guess, law._eta1, law._diagnostics,
            {k: a.raised for k, a in law._alarms.items()},
            (law._limits._episodes.active, law._limits._episodes.count,
             law._limits._episodes.steps, law._limits._steering_alarm.raised),
            getattr(law, "_exact", None))


def test_hold_values_and_default():
    assert HOLDS[0] == "zoh" and UnicycleTFL.defaults()["hold"] == "zoh"
    for cls in (UnicycleTFL, CarTFL, UnicycleDTFL, CarDTFL, TrailerATFL):
        assert "hold" in cls.defaults(), cls
    with pytest.raises(ParameterError, match=r"hold must be one of zoh, midpoint, average"):
        UnicycleTFL({**SINE, "hold": "foh"})
    assert UnicycleTFL({**SINE, "hold": " average "}).hold == "average"
    for name, (nodes, weights) in HOLD_TABLEAUS.items():
        assert nodes[0] == 0.0 and math.isclose(sum(weights), 1.0, abs_tol=1e-15), name


def test_zoh_ignores_the_step(unicycle):
    """hold = zoh with a step is the law at the sample (the steering time aside)."""
    a, b = copy.deepcopy(unicycle["zoh"]), copy.deepcopy(unicycle["zoh"])
    for k, y in enumerate(([0.0, 1.0, 0.0], [0.3, 0.5, 0.4], [1.0, 0.9, -0.2])):
        assert a.evaluate(k * H, y) == b.evaluate(k * H, y, step=H, previous=(1.0, 0.3))


def test_average_is_the_rk4_mean_along_the_flows(unicycle):
    """omega held = the RK4-weighted mean of the law at the stages, each the exact
    flow from the sample under the previous stage's command (a hand computation)."""
    average, plain = copy.deepcopy(unicycle["average"]), copy.deepcopy(unicycle["zoh"])
    y, t = [0.2, 0.6, 0.3], 1.0
    got = average.evaluate(t, y, step=H).values[1]
    nodes, weights = HOLD_TABLEAUS["average"]
    u = [1.0, plain.evaluate(t, y).values[1]]
    omegas = [u[1]]
    for c in nodes[1:]:
        x = step_held(UNICYCLE, t, y, u, {}, c * H)
        u = [1.0, copy.deepcopy(plain).evaluate(t + c * H, x).values[1]]
        omegas.append(u[1])
    expected = omegas[0] + sum(b * (w - omegas[0]) for b, w in zip(weights[1:], omegas[1:]))
    assert got == pytest.approx(expected, abs=1e-15)
    assert abs(got - omegas[0]) > 1e-4  # the mean differs from the law at the sample
    midpoint = copy.deepcopy(unicycle["midpoint"]).evaluate(t, y, step=H).values[1]
    x = step_held(UNICYCLE, t, y, [1.0, omegas[0]], {}, H / 2)
    assert midpoint == pytest.approx(copy.deepcopy(plain).evaluate(t + H / 2, x).values[1],
                                     abs=1e-15)


def test_stage_evaluations_change_nothing(unicycle):
    """Same inputs: the average law ends in the zoh law's state, with its log lines,
    through a start with the limits active (omega_max) and the approach to the path."""
    laws = {h: copy.deepcopy(unicycle[h]) for h in ("zoh", "average", "midpoint")}
    loop = sampled_loop(UNICYCLE, {}, [0.0, 1.0, 2.0], copy.deepcopy(unicycle["zoh"]), H, 3.0)
    for k, (t, y) in enumerate(zip(loop.time, loop.states)):
        step = None if k == 0 else H
        out = {h: law.evaluate(float(t), list(y), step=step) for h, law in laws.items()}
        assert out["average"].warning == out["zoh"].warning == out["midpoint"].warning
        for h in ("average", "midpoint"):
            assert out[h].values[2:] == out["zoh"].values[2:]  # xi, margin: of the sample
            assert state_of(laws[h]) == state_of(laws["zoh"]), (k, h)
    assert laws["average"].hold_counts["fallback"] > 0  # omega_max acted at the start
    assert laws["average"].hold_counts["held"] > 200


def test_a_constant_command_fixed_point_is_kept_to_rounding():
    """On the circle, on the path and tangent to it, every stage is the same state
    of the circle: the held command is the invariant one (within rounding)."""
    laws = law_pair(UnicycleTFL, CIRCLE)
    y = [math.cos(0.4), math.sin(0.4), 0.4 + math.pi / 2]
    omega = laws["zoh"].evaluate(0.0, y).values[1]
    assert omega == pytest.approx(1.0, abs=1e-12)
    for hold in ("midpoint", "average"):
        assert laws[hold].evaluate(0.0, y, step=0.05).values[1] == pytest.approx(omega,
                                                                               abs=1e-14)


def test_the_hold_falls_back_to_zoh_where_a_limit_acts(unicycle):
    """Heading away from the path: omega is clipped to omega_max, the held
    command is the law's at the sample, limited as zoh's is."""
    plain, average = copy.deepcopy(unicycle["zoh"]), copy.deepcopy(unicycle["average"])
    y = [0.0, 1.0, 2.0]
    zoh = plain.evaluate(0.0, y, step=H)
    held = average.evaluate(0.0, y, step=H)
    assert abs(zoh.values[1]) == 10.0 and held == zoh
    assert average.hold_counts == {"held": 0, "fallback": 1}


def test_delayed_predicts_over_the_command_the_plant_holds(unicycle):
    """*-delayed with the previous outputs: the scheme at x(t) = flow(y, previous, h)."""
    y, t = [0.2, 0.6, 0.3], 1.0
    previous = copy.deepcopy(unicycle["zoh"]).evaluate(t - H, y).values
    predicted = step_held(UNICYCLE, t - H, y, previous[:2], {}, H)
    for scheme in ("zoh", "midpoint", "average"):
        delayed = copy.deepcopy(unicycle[f"{scheme}-delayed"]).evaluate(
            t, y, step=H, previous=previous).values[1]
        if scheme == "zoh":
            direct = copy.deepcopy(unicycle["zoh"]).evaluate(t, predicted).values[1]
        else:
            direct = copy.deepcopy(unicycle[scheme]).evaluate(t, predicted, step=H).values[1]
        assert delayed == pytest.approx(direct, abs=1e-15), scheme
    # without previous outputs (the first step) the delayed hold is its scheme at y
    first = copy.deepcopy(unicycle["average-delayed"]).evaluate(t, y, step=H).values
    assert first == copy.deepcopy(unicycle["average"]).evaluate(t, y, step=H).values


def test_dynamic_law_holds_the_mean_speed_and_rate(car_dtfl):
    """CarDTFL: v held = the mean of v_nominal + zeta1 over the stages (the extension
    advanced with each stage's u1), u1 the mean of the stages' u1."""
    plain, average = copy.deepcopy(car_dtfl["zoh"]), copy.deepcopy(car_dtfl["average"])
    y, z, t = [0.5, math.cos(0.5) - 0.05, math.pi + 0.3, 0.1], [0.2, -0.3], 2.0
    names = [o.name for o in plain.outputs]
    at_sample = plain.evaluate(t, y, z)
    held = average.evaluate(t, y, z, step=H)
    nodes, weights = HOLD_TABLEAUS["average"]
    stages = [(0.5 + z[0], at_sample.values[1], at_sample.hold[0])]
    for c in nodes[1:]:
        v, omega, u1 = stages[-1]
        x = step_held(CAR, t, y, [v, omega], {"wheelbase": 1.0}, c * H)
        zc = plain.advance(z, [u1], c * H)
        e = copy.deepcopy(plain).evaluate(t + c * H, x, zc)
        stages.append((0.5 + zc[0], e.values[1], e.hold[0]))
    mean = [s0 + sum(b * (s[k] - s0) for b, s in zip(weights[1:], stages[1:]))
            for k, s0 in enumerate(stages[0])]
    assert held.values[names.index("v")] == pytest.approx(mean[0], abs=1e-15)
    assert held.values[1] == pytest.approx(mean[1], abs=1e-14)
    assert held.hold[0] == pytest.approx(mean[2], abs=1e-13)
    assert held.values[names.index("v")] != at_sample.values[names.index("v")]
    assert held.values[names.index("zeta1")] == at_sample.values[names.index("zeta1")]


def test_switching_trailer_law_commits_its_switch_at_the_sample_only():
    """TrailerATFL, mode = switching: the stages read the switch, never flip it
    (from 0.5 m outside the circle the law switches to the exact law and back,
    at 1.58 s and 1.69 s)."""
    params = {**CIRCLE, "v_nominal": 0.2, "wheelbase": 0.1, "hitch_length": 0.1,
              "mode": "switching"}
    plain = TrailerATFL({**params, "hold": "zoh"})
    average = TrailerATFL({**params, "hold": "average"})
    loop = sampled_loop(TRAILER, {"wheelbase": 0.1, "hitch_length": 0.1},
                        [1.5, 0.1, 1.67, 0.1, 1.57], TrailerATFL({**params, "hold": "zoh"}), H,
                        2.0)
    flips = 0
    for k, (t, y) in enumerate(zip(loop.time, loop.states)):
        before = plain._exact
        a = plain.evaluate(float(t), list(y), step=None if k == 0 else H)
        b = average.evaluate(float(t), list(y), step=None if k == 0 else H)
        flips += plain._exact != before
        assert plain._exact == average._exact and a.values[-1] == b.values[-1]
    assert flips == 2


def test_steering_time_constant_is_four_steps():
    assert steering_time(None) == STEERING_TIME == 0.02
    assert steering_time(0.001) == steering_time(0.005) == 0.02
    assert steering_time(0.01) == pytest.approx(0.04) and steering_time(0.05) == pytest.approx(0.2)
    phi_max = 1.2
    for h in (0.005, 0.01, 0.05, 0.1):
        for delayed in (False, True):
            phi, previous = 0.0, 0.0
            for _ in range(200):  # full steering towards phi_max, the command held over h
                seen = previous if delayed else phi
                omega, _ = limit_steering(seen, 1e6, phi_max, steering_time(h))
                previous, phi = phi, phi + h * omega
                assert phi <= phi_max + 1e-12, (h, delayed, phi)
            assert phi == pytest.approx(phi_max, abs=1e-6), (h, delayed)


def test_the_loop_passes_the_step_and_the_last_outputs():
    """sampled_loop as ControllerSlave: no step at t0, then h and the last outputs."""
    seen = []

    class Recorder(UnicycleTFL):
        def evaluate(self, t, y, z=(), *, step=None, previous=()):
            result = super().evaluate(t, y, z, step=step, previous=previous)
            seen.append((step, tuple(previous), result.values))
            return result

    sampled_loop(UNICYCLE, {}, [0.0, 1.0, 0.0], Recorder({**SINE, "hold": "average"}), 0.1,
                 0.3)
    assert [s for s, _, _ in seen] == pytest.approx([None, 0.1, 0.1, 0.1])
    assert seen[0][1] == () and all(p == seen[k][2] for k, (_, p, _) in enumerate(seen[1:]))
