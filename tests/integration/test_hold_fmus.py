"""The sampling-aware hold through the FMUs, Python and native.

The scenarios on curved paths hold ``average`` (the mean of the law over
each step along its own prediction, ``controllers/path_law.py``); circles,
lines and the singular start hold ``zoh``. Here, through our master: the
issue's targets at h = 0.01, invariance on circles and lines with the
scheme, speed tracking of the dynamic laws, the singular start, Jacobi
with and without the delayed prediction, the h = 0.05 Jacobi run that used
to stop, the convergence to the continuous loop, and the native FMUs of a
delayed hold and of the switching trailer law against the Python ones.
"""
from __future__ import annotations

import numpy as np
import pytest

from pathfollow.studies.closed_loop import continuous_loop
from pathfollow.controllers.dtfl import CarDTFL, UnicycleDTFL
from pathfollow.export import export_system
from pathfollow.plants import CAR, UNICYCLE
from pathfollow.scenarios import open_target, speed_reference
from pathfollow.ssp.master import RunOptions, simulate
from support import distances, run, scenario_setup, start

pytestmark = pytest.mark.integration


def hold(value: str, **more: str) -> dict:
    return {("controller", "hold"): value, **{("controller", k): v for k, v in more.items()}}


def tail(values: np.ndarray) -> np.ndarray:
    return values[int(0.8 * (len(values) - 1)):]


@pytest.mark.parametrize("name, bound", [
    ("unicycle_tfl_sine", 1e-5),          # measured 4.3e-6 (zoh 4.3e-4)
    ("car_tfl_sine", 1e-5),               # 5.9e-6 (zoh 5.3e-4)
    ("car_dtfl_sine", 1e-5),              # 5.9e-6 (zoh 5.3e-4)
    ("car_dtfl_sine_pathspeed", 1e-4),    # 2.7e-5 (zoh 1.3e-3)
])
def test_the_issue_targets_at_the_default_step(fmu_dir, name, bound):
    """The scenarios as shipped (hold = average), h = 0.01, Gauss-Seidel: the
    tail distance meets the issue's bound, 50 to 100 times below zoh's."""
    result, path = run(name, fmu_dir)
    assert result.error is None
    ours = tail(distances(result, path)).max()
    assert ours < bound, ours
    plain, _ = run(name, fmu_dir, overrides=hold("zoh"))
    assert ours * 40 < tail(distances(plain, path)).max()


@pytest.mark.parametrize("name", ["unicycle_tfl_circle", "unicycle_tfl_line",
                                  "unicycle_dtfl_circle"])
@pytest.mark.parametrize("mode, scheme", [("gauss-seidel", "average"),
                                          ("gauss-seidel", "midpoint"),
                                          ("jacobi", "average-delayed")])
def test_invariance_on_circles_and_lines_is_kept(fmu_dir, name, mode, scheme):
    """Each stage is the exact flow of the model under a command: on a path the
    robot follows with a constant command every stage stays on it, and the
    tail distance stays at rounding (measured <= 1e-14), as with zoh."""
    result, path = run(name, fmu_dir, mode=mode, overrides=hold(scheme))
    assert result.error is None
    assert tail(distances(result, path)).max() < 1e-9


def test_speed_tracking_of_the_dynamic_laws_does_not_get_worse(fmu_dir):
    """Tail |eta2 - eta2_ref|, h = 0.01. Where it is sampling (speed references
    of time and arc length), the average hold's is far smaller: pathspeed
    1.7e-4 against zoh's 2.0e-3, falling with h^2, decay 1.8e-7 against
    1.1e-5. Where it is the decay of the last reference step (car_dtfl_sine,
    unicycle_dtfl_circle: the continuous loop's own tail error, 8.67e-3 and
    2.48e-3), the average hold is the closer to the continuous loop's (by
    7e-6 and 4e-6, zoh by 8e-6 and 7.4e-5)."""
    errors: dict[tuple, float] = {}  # each run once (pathspeed's average at h = 0.01 twice)

    def speed_error(name, overrides, h=0.01):
        key = (name, tuple(sorted(overrides.items())), h)
        if key not in errors:
            result, _ = run(name, fmu_dir, step_size=h, overrides=overrides)
            assert result.error is None
            _, params = scenario_setup(name, fmu_dir)
            ref = speed_reference(params["speed_ref"])
            t = result.column("time")
            errors[key] = np.abs(tail(result.column("controller.eta2")
                                      - ref(t, result.column("controller.eta1")))).max()
        return errors[key]

    for name, factor in (("car_dtfl_sine_pathspeed", 10.0), ("car_dtfl_sine_decay", 50.0)):
        average, zoh = speed_error(name, hold("average")), speed_error(name, hold("zoh"))
        assert average * factor < zoh, (name, average, zoh)
    finer = speed_error("car_dtfl_sine_pathspeed", hold("average"), h=0.005)
    assert 0.2 < finer / speed_error("car_dtfl_sine_pathspeed", hold("average")) < 0.3
    for name, plant, law_class in (("car_dtfl_sine", CAR, CarDTFL),
                                   ("unicycle_dtfl_circle", UNICYCLE, UnicycleDTFL)):
        plant_params, law_params = scenario_setup(name, fmu_dir)
        physical = {p.name: plant_params[p.name] for p in plant.parameters}
        x0 = [float(plant_params[f"{v}0"]) for v in plant.states]
        times = np.arange(0, 2001) * 0.01
        states = continuous_loop(plant, physical, x0, law_class(law_params), times,
                                 breaks=(10.0,), rtol=1e-10)
        law, n = law_class(law_params), len(plant.states)
        names = [o.name for o in law.outputs]
        eta = np.array([[law.evaluate(0.0, list(x[:n]), list(x[n:])).values[names.index(e)]
                         for e in ("eta1", "eta2")] for x in states])
        ref = speed_reference(law_params["speed_ref"])
        continuous = np.abs(tail(eta[:, 1] - ref(times, eta[:, 0]))).max()
        gaps = {k: abs(speed_error(name, hold(k)) - continuous) for k in ("zoh", "average")}
        assert gaps["average"] < gaps["zoh"], (name, continuous, gaps)


def test_singular_starts_with_the_average_hold(fmu_dir):
    """The singular starts of the zoh tests, with hold = average. Heading exactly
    normal to the line (margin 0): the same warning at t = 0, omega at
    omega_max while the limit acts, where the hold falls back to the law at
    the sample (those rows are zoh's), then convergence (measured 2.2e-10 at
    10 s, zoh 5.3e-10). From the circle's centre at zero speed (tube margin 0,
    D singular): the escape and its log line, |omega| <= omega_max, on the
    circle at the end (measured 2.3e-16). And Fig. 2.9's start (theta0 = pi):
    on the circle to rounding."""
    line = start(x0=2.0, y0=-1.0, theta0=3 * np.pi / 4)
    average, path = run("unicycle_tfl_line", fmu_dir, stop_time=10.0,
                        overrides={**line, **hold("average")})
    zoh, _ = run("unicycle_tfl_line", fmu_dir, stop_time=10.0, overrides=line)
    assert average.error is None and zoh.error is None
    assert average.column("controller.margin")[0] < 1e-12
    warnings = [r.message for r in average.log if r.status == "warning"]
    assert warnings and "nearly normal to the path" in warnings[0]
    omega = zoh.column("controller.omega")
    limited = int(np.argmax(np.abs(omega) < 10.0))  # first row below the limit
    assert limited >= 2 and np.all(np.abs(omega[:limited]) == 10.0)
    assert np.array_equal(np.asarray(average.rows[:limited]), np.asarray(zoh.rows[:limited]))
    assert distances(average, path)[-1] < 1e-8

    centre = {**start(x0=0.0, y0=0.0), **hold("average", zeta1_0="-1.0")}
    result, path = run("unicycle_dtfl_circle", fmu_dir, overrides=centre)
    assert result.error is None and np.all(np.isfinite(np.asarray(result.rows, dtype=float)))
    assert np.abs(result.column("controller.omega")).max() <= 10.0
    assert any("tubular neighbourhood" in r.message for r in result.log)
    assert distances(result, path)[-1] < 1e-9

    result, path = run("unicycle_tfl_circle_fig29", fmu_dir, overrides=hold("average"))
    assert result.error is None and tail(distances(result, path)).max() < 1e-9


@pytest.mark.parametrize("name", ["unicycle_tfl_sine", "car_dtfl_sine"])
def test_jacobi_with_the_delayed_average_is_gauss_seidel(fmu_dir, name):
    """Jacobi (one step of delay): the plain average keeps the delay (tail 9e-4
    / 1.1e-3 against zoh's 1.3e-3 / 1.6e-3); average-delayed predicts x(t)
    with the controller's model under the command the plant holds, which
    with an exact model is the plant's own step: the rows equal the
    Gauss-Seidel run's (measured to 0)."""
    gs, path = run(name, fmu_dir)
    delayed, _ = run(name, fmu_dir, mode="jacobi", overrides=hold("average-delayed"))
    plain, _ = run(name, fmu_dir, mode="jacobi")
    zoh, _ = run(name, fmu_dir, mode="jacobi", overrides=hold("zoh"))
    for result in (gs, delayed, plain, zoh):
        assert result.error is None
    for column in ("plant.x", "plant.y", "plant.px", "plant.py"):
        assert np.abs(delayed.column(column) - gs.column(column)).max() < 1e-12, column
    d = {k: tail(distances(r, path)).max() for k, r in
         (("gs", gs), ("plain", plain), ("zoh", zoh))}
    assert d["gs"] < 1e-5 and d["plain"] < 0.8 * d["zoh"], d


@pytest.mark.parametrize("scheme, bound", [("zoh", 1.5e-2), ("average", 1e-2),
                                           ("average-delayed", 1e-3)])
def test_car_dtfl_sine_completes_under_jacobi_at_h_005(fmu_dir, scheme, bound):
    """The run that stopped at t = 6.15 (phi at pi/2): the steering limit's
    time constant was 0.02 s whatever the step, so a rate held over 0.05 s
    overshot phi_max 2.5 times. With T = max(0.02, 4 h) it completes (tail
    8.9e-3 zoh, 6.6e-3 average, 1.5e-4 average-delayed) and |phi| stays
    below pi/2 (measured 0.95)."""
    result, path = run("car_dtfl_sine", fmu_dir, mode="jacobi", step_size=0.05,
                       overrides=hold(scheme))
    assert result.error is None, result.error
    assert result.column("time")[-1] == pytest.approx(20.0)
    assert np.abs(result.column("plant.phi")).max() < 1.3
    assert tail(distances(result, path)).max() < bound


def test_the_average_converges_to_the_continuous_loop_faster(fmu_dir):
    """car_dtfl_sine with the reference stepping at t = 5 (test_dtfl.py's zoh
    case: gaps 0.70, 0.42, 0.22 at h = 0.04, 0.02, 0.01): with the average
    hold the gap in (x, y) to the continuous loop is 0.33, 6.1e-3, 6.1e-4."""
    overrides = hold("average", speed_ref="-0.5 - 0.5*step(t - 5)")
    plant_params, law_params = scenario_setup("car_dtfl_sine", fmu_dir, overrides)
    physical = {p.name: plant_params[p.name] for p in CAR.parameters}
    x0 = [float(plant_params[f"{s}0"]) for s in CAR.states]
    times = np.arange(0, 1001) * 0.01
    reference = continuous_loop(CAR, physical, x0, CarDTFL(law_params), times, breaks=(5.0,),
                                rtol=1e-10)
    gaps = []
    for h in (0.02, 0.01):
        result, _ = run("car_dtfl_sine", fmu_dir, step_size=h, stop_time=10.0,
                        overrides=overrides)
        got = np.column_stack([result.column("plant.x"), result.column("plant.y")])
        gaps.append(np.abs(got - reference[::round(h / 0.01), :2]).max())
    assert gaps[0] < 0.02 and gaps[1] < 2e-3 and gaps[1] / gaps[0] < 0.3, gaps


def _numeric(result):
    rows = np.asarray(result.rows, dtype=object)
    keep = [k for k in range(len(result.columns))
            if all(isinstance(v, (int, float)) for v in rows[:, k])]
    return [result.columns[k] for k in keep], rows[:, keep].astype(float)


@pytest.mark.parametrize("name, overrides", [
    ("car_dtfl_sine", hold("average-delayed")),
    ("unicycle_tfl_sine", hold("midpoint-delayed")),
    ("trailer_atfl_circle", hold("average")),
    ("trailer_adtfl_sine", hold("average-delayed")),
])
def test_native_hold_equals_the_python_one(fmu_dir, tmp_path, name, overrides):
    """The C hold (runtime/path_law.c, the model printed with the controller's
    lengths) runs the Python one's operations: the rows agree within 1e-9 in
    both modes (measured <= 5e-13), for the delayed holds and the trailer's laws
    (the scenarios themselves: test_native_export.py)."""
    ssp = tmp_path / f"{name}.ssp"
    export_system(name, ssp, overrides=overrides, build_dir=fmu_dir)
    for mode in ("gauss-seidel", "jacobi"):
        with open_target(str(ssp), fmu_dir) as opened:
            native = simulate(opened.system, opened.fmus, RunOptions(mode=mode))
        python, _ = run(name, fmu_dir, mode=mode, overrides=overrides)
        assert native.error is None and python.error is None
        (columns, a), (same, b) = _numeric(native), _numeric(python)
        assert columns == same and a.shape == b.shape
        gap = np.abs(a - b).max(axis=0)
        assert gap.max() <= 1e-9, (mode, columns[int(gap.argmax())], gap.max())
