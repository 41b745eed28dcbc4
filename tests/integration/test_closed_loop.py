"""Plant and controller FMUs in closed loop under our master.

Checked against the same closed loop integrated by ``solve_ivp`` with the
law applied continuously: the co-simulation must converge to it as the
communication step shrinks, Gauss-Seidel (no delay) ahead of Jacobi.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from pathfollow.controllers.tfl import CarTFL, UnicycleTFL
from pathfollow.plants import CAR, UNICYCLE
from pathfollow.results import path_distance
from support import (CIRCLE_FOR_CAR, closed_loop_reference, distances, run, scenario_setup,
                     start)

pytestmark = pytest.mark.integration

@pytest.mark.parametrize("name, overrides", [
    ("unicycle_tfl_circle", start(x0=1.0, y0=0.0, theta0=math.pi / 2)),
    ("unicycle_tfl_line", start(x0=-1.0, y0=-1.0, theta0=math.pi / 4)),
    ("car_tfl_sine", {**CIRCLE_FOR_CAR, **start(x0=0.0, y0=1.0, theta0=math.pi,
                                                 phi0=math.pi / 4)}),
])
def test_path_invariance_on_constant_curvature(fmu_dir, name, overrides):
    """On the path, tangent (and steady steering): the robot stays on it.

    On a line or a circle the held command draws the exact path, so the
    sampled loop is invariant too (PF2).
    """
    result, path = run(name, fmu_dir, stop_time=20.0, overrides=overrides)
    assert result.error is None
    assert distances(result, path).max() < 1e-6


@pytest.mark.parametrize("plant, law, name", [(UNICYCLE, UnicycleTFL, "unicycle_tfl_sine"),
                                              (CAR, CarTFL, "car_tfl_sine")])
def test_path_invariance_of_the_continuous_law_on_varying_curvature(fmu_dir, plant, law, name):
    """Started on y = sin x / cos x tangent, the continuous loop stays on it."""
    plant_params, law_params = scenario_setup(name, fmu_dir)
    x = 0.3
    curve = (math.sin if "sin" in law_params["path_y"] else math.cos)
    slope = math.cos(x) if curve is math.sin else -math.sin(x)
    second = -math.sin(x) if curve is math.sin else -math.cos(x)
    plant_params.update(x0=x, y0=curve(x), theta0=math.atan(slope))
    if plant is CAR:
        curvature = second / (1.0 + slope ** 2) ** 1.5
        plant_params["phi0"] = math.atan(plant_params["wheelbase"] * curvature)
    times = np.linspace(0.0, 20.0, 401)
    states = closed_loop_reference(plant, law, plant_params, law_params, times)
    path = law(law_params).path
    assert path_distance(path, states[:, 0], states[:, 1]).max() < 1e-6


TAIL_LIMITS = {"unicycle_tfl_circle": 1e-6, "unicycle_tfl_line": 1e-6,
               "unicycle_tfl_sine": 2e-3, "car_tfl_sine": 2e-3}


@pytest.mark.parametrize("name", sorted(TAIL_LIMITS))
def test_scenario_converges_and_stays(fmu_dir, name):
    """Default step 0.01: the tail (last 20 %) distance meets the issue's bound."""
    result, path = run(name, fmu_dir)
    assert result.error is None
    d = distances(result, path)
    assert d[0] > 0.3  # the scenarios start off the path
    tail = d[int(0.8 * (len(d) - 1)):]
    assert tail.max() < TAIL_LIMITS[name]
    assert np.all(np.abs(result.column("controller.omega")) <= 10.0)


@pytest.mark.parametrize("hold, low, high", [("zoh", 0.4, 0.6), ("average", 0.2, 0.3)])
def test_sampling_error_on_varying_curvature_has_the_order_of_the_hold(fmu_dir, hold, low,
                                                                       high):
    """On y = sin x the zero-order hold leaves a tail error proportional to h
    (halving with h: 8.6e-4, 4.3e-4, 2.2e-4); the average hold one
    proportional to h^2 (quartered: 1.7e-5, 4.3e-6, 1.1e-6)."""
    tails = []
    for h in (0.02, 0.01, 0.005):
        result, path = run("unicycle_tfl_sine", fmu_dir, step_size=h,
                           overrides={("controller", "hold"): hold})
        d = distances(result, path)
        tails.append(d[int(0.8 * (len(d) - 1)):].max())
    ratios = [tails[1] / tails[0], tails[2] / tails[1]]
    assert all(low < r < high for r in ratios), (tails, ratios)


@pytest.mark.parametrize("plant, law, name", [(UNICYCLE, UnicycleTFL, "unicycle_tfl_sine"),
                                              (CAR, CarTFL, "car_tfl_sine")])
def test_master_converges_to_the_continuous_closed_loop(fmu_dir, plant, law, name):
    """The gap to solve_ivp halves with h (first order); Gauss-Seidel beats Jacobi."""
    plant_params, law_params = scenario_setup(name, fmu_dir)
    gaps = {"gauss-seidel": [], "jacobi": []}
    steps = (0.04, 0.02, 0.01)
    for h in steps:
        times = np.arange(0, round(10.0 / h) + 1) * h
        reference = closed_loop_reference(plant, law, plant_params, law_params, times)
        for mode in gaps:
            result, _ = run(name, fmu_dir, step_size=h, stop_time=10.0, mode=mode)
            got = np.column_stack([result.column(f"plant.{s}") for s in plant.states])
            gaps[mode].append(np.abs(got[:, :2] - reference[:, :2]).max())
    for mode, gap in gaps.items():
        assert gap[1] / gap[0] < 0.6 and gap[2] / gap[1] < 0.6, (mode, gap)
    assert all(g < j for g, j in zip(gaps["gauss-seidel"], gaps["jacobi"])), gaps


def test_singularity_is_not_stepped_over(fmu_dir):
    """Line y = x from (2, -1) heading pi/2: the pure law drives the heading
    normal to the line within a fraction of a second; the bounded approach
    keeps the margin away from 0 and the turn rate bounded, and it converges."""
    overrides = start(x0=2.0, y0=-1.0, theta0=math.pi / 2)
    overrides.update({("controller", "k1"): "-2500", ("controller", "k2"): "-100"})
    result, path = run("unicycle_tfl_line", fmu_dir, stop_time=10.0, overrides=overrides)
    assert result.error is None
    assert np.all(np.isfinite(result.rows))
    assert np.abs(result.column("controller.omega")).max() <= 10.0
    assert result.column("controller.margin").min() > 0.5
    assert distances(result, path)[-1] < 1e-6


def test_singular_start_is_logged_and_bounded(fmu_dir):
    """Heading exactly normal to the line at t = 0: warning, omega = omega_max."""
    overrides = start(x0=2.0, y0=-1.0, theta0=3 * math.pi / 4)
    result, _ = run("unicycle_tfl_line", fmu_dir, stop_time=2.0, overrides=overrides)
    assert result.error is None
    assert result.column("controller.margin")[0] < 1e-12
    assert abs(result.column("controller.omega")[0]) == pytest.approx(10.0)
    warnings = [r for r in result.log if r.status == "warning"]
    assert warnings and "nearly normal to the path" in warnings[0].message
