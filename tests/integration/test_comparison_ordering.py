"""Section 2.3's argument, measured: TFL follows the path more closely than each comparison law.

The thesis's comparisons (Figs. 2.9, 2.10) and the car comparison against
pure pursuit and Stanley, through the built FMUs under our master at
h = 0.01, with the controller-independent metrics of
:mod:`pathfollow.metrics` (``pathfollow compare``). Each comparison law also
converges in its own sense.
"""
from __future__ import annotations

import numpy as np
import pytest

from pathfollow.compare import CompareSettings, run_comparison

pytestmark = pytest.mark.integration

# Stop early (the laws settle within 6 s) and measure from 8 s on.
SETTINGS = dict(step_size=0.01, stop_time=16.0, settle_time=8.0)


@pytest.fixture(scope="module")
def compared(fmu_dir, tmp_path_factory):
    cache = {}

    def get(*targets: str):
        if targets not in cache:
            out = tmp_path_factory.mktemp("compare")
            comparison = run_comparison(
                targets, CompareSettings(**SETTINGS, build_dir=fmu_dir), out)
            assert all(run.result.error is None for run in comparison.runs)
            cache[targets] = {run.label: run for run in comparison.runs}
        return cache[targets]

    return get


@pytest.mark.parametrize("tfl, other, factor", [
    ("unicycle_tfl_circle_fig29", "unicycle_tracking_circle", 1e3),   # measured 1e5
    ("unicycle_tfl_sine", "unicycle_smc_sine", 5.0),                  # measured 18
    ("car_dtfl_sine", "car_purepursuit_sine", 3.0),                    # measured 6.7
    ("car_dtfl_sine", "car_stanley_sine", 100.0),                      # measured 530
])
def test_tfl_has_the_smaller_steady_path_error(compared, tfl, other, factor):
    runs = compared(tfl, other)
    ours, theirs = runs[tfl].metrics, runs[other].metrics
    assert ours.path_error_max * factor < theirs.path_error_max, (
        ours.path_error_max, theirs.path_error_max)
    assert ours.path_error_rms < theirs.path_error_rms


def test_sliding_mode_reaches_its_surface_and_chatters_there(compared):
    run = compared("unicycle_tfl_sine", "unicycle_smc_sine")["unicycle_smc_sine"]
    t = run.result.column("time")
    s = np.abs(run.result.column("controller.s_theta"))
    omega = run.result.column("controller.omega")
    band = 2 * 3.0 * 0.01                      # M h, twice: the sampled surface
    reached = t[np.flatnonzero(s <= band)[0]]
    assert reached < 1.0 and s[t >= reached].max() <= band
    assert set(np.unique(np.abs(omega[t >= reached]))) == {3.0}     # omega = +-M
    assert run.metrics.omega_variation > 100 * compared(
        "unicycle_tfl_sine", "unicycle_smc_sine")["unicycle_tfl_sine"].metrics.omega_variation


def test_stanley_puts_its_front_axle_on_the_path(compared):
    """Stanley works in its own sense: its front axle stays far closer to the
    path than the rear axle (the car's output point), which cuts inside the
    bends (measured 0.047 against 0.29 m: without curvature feedforward the
    front axle keeps an offset on a bend too; on a line both converge,
    ``tests/unit/test_comparison_laws.py``)."""
    run = compared("car_dtfl_sine", "car_stanley_sine")["car_stanley_sine"]
    t = run.result.column("time")
    front = np.abs(run.result.column("controller.offset"))[t >= 8.0]
    assert front.max() < 0.25 * run.metrics.path_error_max
