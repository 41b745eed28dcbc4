"""The wheelbase study of thesis 3.6 through the built FMUs and our master.

The steady offsets of ``car_tfl_circle`` against the closed form, the
ordering of the errors on ``car_tfl_sine`` (the thesis's qualitative
result), and runs that diverge, stop early or cannot start recorded as such.
"""
from __future__ import annotations

import math

import pytest

from pathfollow.scenarios import SCENARIO_DIR
from pathfollow.ssp.errors import SystemDescriptionError
from pathfollow.studies import robustness as rb

pytestmark = pytest.mark.integration

GAINS = (8.0, 12.0, 6.0)  # the scenarios' CarTFL defaults


@pytest.fixture(scope="module")
def circle_runs(fmu_dir):
    """car_tfl_circle at the thesis's small errors, 60 s (settled after 30 s)."""
    runs, path = rb.run_deltas("car_tfl_circle", [0.0, 0.1, 0.5, 1.0], stop_time=60.0,
                               settle_time=30.0, build_dir=fmu_dir)
    return runs


def test_the_circle_settles_at_the_closed_form_offset(circle_runs):
    nominal, *wrong = circle_runs
    assert nominal.status == "converged" and nominal.path_error_max < 1e-12
    assert nominal.xi_max < 1e-11  # the start is on the manifold: xi = 0 throughout
    for run in wrong:
        steady = rb.circle_steady_state(*GAINS, 1.0, 1.0, run.delta)
        assert not steady.saturated
        assert run.status == "bounded" and run.stopped is None
        assert run.offset_spread < 1e-9  # settled: a circle about the origin
        assert run.offset_mean == pytest.approx(steady.offset, abs=1e-9), run.delta
        assert run.path_error_max == pytest.approx(steady.offset, abs=1e-6)
        # the controller's xi at the steady state is (R^2 - 1, 0, -2 v^2 delta / l)
        assert run.xi_max == pytest.approx(math.hypot(steady.xi[0], steady.xi[2]), rel=1e-6)


def test_the_saturated_branch_of_the_closed_form(fmu_dir):
    """delta = 5: the bounded approach holds xi1, R = k3 v delta / (max_approach k2 l)."""
    (run,), _ = rb.run_deltas("car_tfl_circle", [5.0], stop_time=200.0, settle_time=150.0,
                              build_dir=fmu_dir, keep_results=False)
    steady = rb.circle_steady_state(*GAINS, 1.0, 1.0, 5.0)
    assert steady.saturated and steady.offset == pytest.approx(2.125)
    assert run.steering_limited  # on the way there, not at the steady circle
    assert run.offset_mean == pytest.approx(steady.offset, abs=1e-8)
    assert run.result is None  # not kept


def test_the_thesis_ordering_on_the_sinusoid(fmu_dir):
    runs, _ = rb.run_deltas("car_tfl_sine", [0.1, 0.5, 1.0], stop_time=20.0, settle_time=10.0,
                            build_dir=fmu_dir)
    errors = [run.path_error_max for run in runs]
    assert all(run.status == "bounded" for run in runs)
    assert errors[0] < 0.05 and errors[0] < errors[1] < errors[2] < 0.5, errors
    assert all(run.metrics is not None and run.metrics.end_time == 20.0 for run in runs)


def test_diverging_failing_and_interrupted_runs_are_records(fmu_dir):
    """delta = 50 on the circle leaves it (growing, steering limit); a robot wheelbase of
    -1 cannot start; an implicit form the robot leaves the domain of ends the run with a
    Discard; an interrupt ends a run early. None of them stops the study."""
    runs, _ = rb.run_deltas("car_tfl_circle", [50.0, -2.0], stop_time=20.0, build_dir=fmu_dir)
    far, impossible = runs
    assert far.status == "growing" and far.steering_limited and far.stopped is None
    assert far.path_error_max > 5.0
    assert impossible.status == "failed" and impossible.result is None
    assert "must be positive" in impossible.notes[0]

    domain = {("controller", "path_implicit"): "sqrt(2 - x**2 - y**2) - 1"}
    (left,), _ = rb.run_deltas("car_tfl_circle", [1.0], stop_time=10.0, overrides=domain,
                               build_dir=fmu_dir)
    assert left.status == "stopped early" and left.end_time < 10.0
    assert "discard" in left.stopped and "math domain error" in left.stopped
    assert left.metrics is not None and math.isfinite(left.path_error_max)

    calls = []

    def stop() -> str | None:
        calls.append(1)
        return "interrupted" if len(calls) > 200 else None

    (cut,), _ = rb.run_deltas("car_tfl_sine", [0.1], stop_time=10.0, build_dir=fmu_dir,
                              stop_requested=stop)
    assert cut.status == "stopped early" and cut.stopped.startswith("interrupted at t = 2")
    assert cut.end_time == pytest.approx(2.0)
    assert cut.row()["status"] == "stopped early"


@pytest.mark.parametrize("settle_time", [None, 5.0])
def test_a_system_without_a_stop_time_is_refused_before_any_run(settle_time, tmp_path,
                                                                 fmu_dir):
    """Without stop_time the DefaultExperiment's is taken: none there is bad input, named
    with the file, whether or not the settling time is given."""
    text = (SCENARIO_DIR / "car_tfl_circle.ssd").read_text()
    ssd = tmp_path / "no_stop.ssd"
    ssd.write_text(text.replace(' stopTime="30"', ""))
    assert ssd.read_text() != text
    with pytest.raises(SystemDescriptionError) as refused:
        rb.run_deltas(str(ssd), [0.1], settle_time=settle_time, build_dir=fmu_dir)
    assert refused.value.file == ssd


def test_a_controller_without_a_wheelbase_is_refused_before_any_run(fmu_dir):
    """The unicycle's controller has no model of a wheelbase to vary against: bad input,
    named with the scenario's file, not a KeyError."""
    with pytest.raises(SystemDescriptionError) as refused:
        rb.run_deltas("unicycle_tfl_circle", [0.1], stop_time=1.0, build_dir=fmu_dir)
    assert refused.value.file == SCENARIO_DIR / "unicycle_tfl_circle.ssd"


def test_figure_3_9_is_drawn_for_the_runs(fmu_dir, tmp_path):
    """One column per delta, three rows: a PNG of that many panels' size."""
    from matplotlib.image import imread

    runs, path = rb.run_deltas("car_tfl_circle", [0.0, 0.5], stop_time=2.0, build_dir=fmu_dir)
    png = rb.plot_figure_39(runs, path, tmp_path / "fig39.png", "car_tfl_circle",
                            deltas=(0.0, 0.5))
    height, width = imread(png).shape[:2]
    assert (height, width) == (11 * 110, round(2 * 4.2 * 110))
