"""The in-process closed loops of :mod:`pathfollow.studies.closed_loop`.

The sampled loop is checked against the adapters themselves: the plant and
controller slave objects of the generated FMU scripts stepped by a minimal
master in our master's two orders (no FMU is built), row by row to 1e-12.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from pathfollow.studies.closed_loop import (continuous_loop, integrator_chain_rate, sampled_loop,
                                    time_grid)
from pathfollow.controllers.dtfl import CarDTFL, UnicycleDTFL
from pathfollow.controllers.tfl import UnicycleTFL
from pathfollow.fmus.build import fmu_script
from pathfollow.plants import CAR, UNICYCLE


def load_slave(model: str):
    namespace: dict = {"__name__": f"_test_in_process_loop_{model}"}
    exec(compile(fmu_script(model, "pathfollow"), f"<{model} script>", "exec"), namespace)
    return namespace[model]


def slave_loop(plant, law_class, x0, h, steps, order):
    """Plant and controller slave objects under a minimal master (ssp/master.py's loop)."""
    p = load_slave(plant.name)(instance_name="plant", resources="/tmp")
    c = load_slave(law_class.model_name)(instance_name="controller", resources="/tmp")
    pr = {v.name: vr for vr, v in p.vars.items()}
    cr = {v.name: vr for vr, v in c.vars.items()}
    p_out = [pr[s] for s in plant.states]
    c_in = [cr[s] for s in law_class.inputs]
    c_out = [cr[o.name] for o in law_class.outputs]
    p_in = [pr[u] for u in plant.inputs]
    u_index = [[o.name for o in law_class.outputs].index(u) for u in plant.inputs]
    for slave in (p, c):
        slave.setup_experiment(0.0, None, None)
        slave.enter_initialization_mode()
    p.set_real([pr[f"{s}0"] for s in plant.states], list(x0))
    c.set_real(c_in, p.get_real(p_out))
    u = c.get_real(c_out)
    p.set_real(p_in, [u[i] for i in u_index])
    for slave in (p, c):
        slave.exit_initialization_mode()
    x, u = p.get_real(p_out), c.get_real(c_out)
    states, outputs = [x], [u]
    for k in range(steps):
        t = k * h
        dt = (k + 1) * h - t
        p.set_real(p_in, [u[i] for i in u_index])
        if order == "jacobi":
            c.set_real(c_in, x)
        assert p.do_step(t, dt)
        if order == "gauss-seidel":
            c.set_real(c_in, p.get_real(p_out))
        assert c.do_step(t, dt)
        x, u = p.get_real(p_out), c.get_real(c_out)
        states.append(x)
        outputs.append(u)
    return np.array(states), np.array(outputs)


CASES = [(UNICYCLE, UnicycleTFL, [1.3, 0.2, 1.0]),
         (UNICYCLE, UnicycleDTFL, [1.2, 0.3, 1.9]),
         (CAR, CarDTFL, [1.2, -0.3, 1.4, 0.1])]


@pytest.mark.parametrize("order", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("plant, law_class, x0", CASES, ids=lambda c: getattr(c, "__name__", ""))
def test_sampled_loop_equals_the_slaves_under_the_master_order(plant, law_class, x0, order):
    """Every state and every law output equals the slave objects' to 1e-12
    (measured: bit-identical), in both stepping orders; and the orders
    really differ (by more than 1e-6)."""
    h, steps = 0.05, 40
    states, outputs = slave_loop(plant, law_class, x0, h, steps, order)
    result = sampled_loop(plant, {}, x0, law_class(law_class.defaults()), h, steps * h,
                          order=order)
    assert result.failure is None
    assert result.states.shape == states.shape and result.outputs.shape == outputs.shape
    assert np.abs(result.states - states).max() <= 1e-12
    assert np.abs(result.outputs - outputs).max() <= 1e-12
    np.testing.assert_array_equal(result.time, np.arange(steps + 1) * h)
    np.testing.assert_array_equal(result.column("plant.x"), result.states[:, 0])
    np.testing.assert_array_equal(result.column("controller.omega"), result.outputs[:, 1])
    other = "jacobi" if order == "gauss-seidel" else "gauss-seidel"
    again = sampled_loop(plant, {}, x0, law_class(law_class.defaults()), h, steps * h,
                         order=other)
    assert np.abs(again.states - result.states).max() > 1e-6


def test_law_states_follow_the_held_rate():
    """zeta_k+1 = advance(zeta_k, hold of row k): the rate of the previous
    communication point, re-derived from the recorded rows."""
    law = UnicycleDTFL(UnicycleDTFL.defaults())
    result = sampled_loop(UNICYCLE, {}, [1.2, 0.3, 1.9], law, 0.1, 2.0)
    check = UnicycleDTFL(UnicycleDTFL.defaults())
    for k in range(len(result.time) - 1):
        ev = check.evaluate(result.time[k], list(result.states[k]), list(result.law_states[k]))
        np.testing.assert_allclose(ev.values, result.outputs[k], rtol=0, atol=1e-12)
        assert check.advance(list(result.law_states[k]), ev.hold, 0.1) == pytest.approx(
            list(result.law_states[k + 1]), abs=1e-15)
    assert result.column("controller.zeta1")[-1] == result.law_states[-1, 0]


def test_without_initial_exchange_the_first_step_holds_zero_inputs():
    """fmpy's scheme: the plant holds v = omega = 0 over [t0, t1]."""
    law = UnicycleTFL(UnicycleTFL.defaults())
    result = sampled_loop(UNICYCLE, {}, [1.3, 0.2, 1.0], law, 0.1, 1.0, order="jacobi",
                          initial_exchange=False)
    np.testing.assert_array_equal(result.states[1], result.states[0])
    assert np.abs(result.states[2] - result.states[1]).max() > 1e-3
    # and the law's first evaluations saw the zero connectors (the circle's centre)
    centre = UnicycleTFL(UnicycleTFL.defaults()).evaluate(0.1, [0.0, 0.0, 0.0]).values
    np.testing.assert_array_equal(result.outputs[1], centre)


def test_grid_is_the_masters_integer_grid():
    """t_k = t0 + k h, the last step shortened to end at the stop time."""
    grid = time_grid(0.0, 1.0, 0.1)
    assert len(grid) == 11 and grid[-1] == 1.0 and grid[3] == 3 * 0.1
    short = time_grid(0.5, 1.0, 0.3)
    np.testing.assert_array_equal(short, [0.5, 0.8, 1.0])
    with pytest.raises(ValueError, match="step_size"):
        time_grid(0.0, 1.0, 0.0)
    with pytest.raises(ValueError, match="order"):
        sampled_loop(UNICYCLE, {}, [0, 0, 0], UnicycleTFL({}), 0.1, 1.0, order="parallel")


def test_plant_failure_ends_the_loop_and_keeps_the_rows():
    """A car steered through phi = pi/2 in its third step: the loop ends
    there with the plant's reason, the rows before stay."""
    from pathfollow.controllers.law import ControlLaw, Evaluation, LawOutput

    class Steer(ControlLaw):
        model_name = "Steer"
        description = "constant commands"
        inputs = CAR.states
        input_descriptions = CAR.state_descriptions
        outputs = (LawOutput("v", "speed"), LawOutput("omega", "steering rate"))
        parameters = ()

        def evaluate(self, t, y, z=(), **sampling):
            return Evaluation((1.0, 20.0 if t > 0.15 else 0.0),
                              "steering hard" if t > 0.15 else None)

    result = sampled_loop(CAR, {}, [0.0, 0.0, 0.0, 1.5], Steer({}), 0.1, 2.0)
    assert result.failure is not None and result.failure.startswith("plant:")
    assert "grow without bound" in result.failure and "t = 0.2" in result.failure
    assert len(result.time) == len(result.states) == len(result.outputs) == 3
    assert result.warnings == ((2, "steering hard"),)


def test_integrator_chain_rate_is_the_derivative_of_advance():
    """The continuous loop's z' is d/dh advance(z, hold, h) at h = 0 (exact
    for the chains: advance is a polynomial of degree <= 2 in h)."""
    for law_class, z in ((UnicycleDTFL, [0.3]), (CarDTFL, [0.3, -0.2])):
        law = law_class.__new__(law_class)  # advance needs no set-up
        d = 1e-3
        plus, minus = law.advance(z, (0.7,), d), law.advance(z, (0.7,), -d)
        slope = [(a - b) / (2 * d) for a, b in zip(plus, minus)]
        assert slope == pytest.approx(integrator_chain_rate(z, (0.7,)), abs=1e-12)
    assert integrator_chain_rate([], ()) == []


def test_sampled_loop_converges_to_the_continuous_loop_at_first_order():
    """Unicycle DTFL on the default unit circle from off the path: the gap
    of the sampled loop to the continuous one at t = 2 halves with h
    (ratio within [1.7, 2.3])."""
    x0 = [1.2, 0.3, 1.9]
    times = np.linspace(0.0, 2.0, 11)
    reference = continuous_loop(UNICYCLE, {}, x0, UnicycleDTFL({}), times)
    assert reference.shape == (11, 4)
    gaps = []
    for h in (0.02, 0.01, 0.005):
        r = sampled_loop(UNICYCLE, {}, x0, UnicycleDTFL({}), h, 2.0)
        both = np.column_stack([r.states, r.law_states])
        gaps.append(np.abs(both[-1] - reference[-1]).max())
    assert gaps[0] / gaps[1] == pytest.approx(2.0, abs=0.3), gaps
    assert gaps[1] / gaps[2] == pytest.approx(2.0, abs=0.3), gaps
    assert math.isfinite(gaps[2]) and gaps[2] < 1e-2


def test_accumulated_time_is_the_other_engines_clock():
    """accumulate=True: t += h in floating point (ecos, fmpy), 0.9999999999999999
    after ten steps of 0.1, where the master's grid has 1.0; the same rows
    to rounding otherwise."""
    law = UnicycleTFL(UnicycleTFL.defaults())
    ours = sampled_loop(UNICYCLE, {}, [1.3, 0.2, 1.0], law, 0.1, 1.0)
    theirs = sampled_loop(UNICYCLE, {}, [1.3, 0.2, 1.0], UnicycleTFL(UnicycleTFL.defaults()),
                          0.1, 1.0, accumulate=True)
    assert ours.time[-1] == 1.0 and theirs.time[-1] == 0.9999999999999999
    assert len(theirs.time) == len(ours.time) == 11
    assert np.abs(theirs.states - ours.states).max() < 1e-12
