"""The trailer's approximate laws through the built FMUs (thesis chapter 4).

TrailerATFL and TrailerADTFL from the thesis's starts x01 and x02 on the
unit circle and on y = cos x, under our master: path error after the
transient, transversal states at the end, speed tracking, invariance, the
switching law against the approximate one, and bad parameters.
"""
from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from support import distances, run, start

pytestmark = pytest.mark.integration

D1 = L = 0.1  # the scenarios' hitch length and wheelbase


def xi_max(result, r=4, at=-1):
    return max(abs(result.column(f"controller.xi{i + 1}")[at]) for i in range(r))


def tail(result, after):
    return result.column("time") >= after


@pytest.mark.parametrize("x0, settle, peak", [(1.0, 1e-9, 1e-3), (1.2, 1e-6, 0.25)],
                         ids=["x01", "x02"])
def test_atfl_follows_the_circle_and_xi_converges(fmu_dir, x0, settle, peak):
    """Unlike the thesis's Fig. 4.2(b), xi converges to 0: the neglected term is
    proportional to L_f alpha (docs/trailer.md)."""
    result, path = run("trailer_atfl_circle", fmu_dir, overrides=start(x0=x0))
    assert result.error is None
    d = distances(result, path)
    assert d.max() < peak
    assert d[tail(result, 20.0)].max() < settle
    assert xi_max(result) < 1e-9
    assert np.all(result.column("controller.exact_law") == 0.0)  # mode approximate
    neglected = np.abs(result.column("controller.neglected"))
    assert neglected[tail(result, 20.0)].max() < 1e-9  # vanishes on the path


@pytest.mark.parametrize("x0, settle, speed", [(1.0, 1e-8, 2e-4), (1.1, 1e-6, 2e-4)],
                         ids=["x01", "x02"])
def test_adtfl_follows_the_circle_and_the_speed_profile(fmu_dir, x0, settle, speed):
    result, path = run("trailer_adtfl_circle", fmu_dir, overrides=start(x0=x0))
    assert result.error is None
    t = result.column("time")
    d = distances(result, path)
    assert d[t >= 10.0].max() < settle
    assert xi_max(result) < 1e-9
    ref = np.where(t < 20.0, -0.2, -0.4)
    error = np.abs(result.column("controller.eta2") - ref)
    assert error[(t >= 15.0) & (t < 20.0)].max() < 1e-3  # first reference reached
    assert error[t >= 35.0].max() < speed                 # and the second
    # Figs. 4.4, 4.5: the exact matrix loses rank on the path, the inverted one does not.
    on_path = t >= 10.0
    assert np.abs(result.column("controller.det_exact")[on_path]).max() < 1e-6
    assert np.abs(result.column("controller.det")[on_path]).min() > 1.0
    assert np.abs(result.column("controller.d11")[on_path]).min() > 0.5


def invariant_start():
    """Trailer axle at (1, 0) heading pi/2 on the unit circle, the car in steady turning."""
    radius = math.hypot(1.0, D1)  # the car's rear axle circle
    return dict(x0=1.0, y0=D1, theta0=math.pi / 2 + math.atan(D1),
                phi0=math.atan(L / radius), theta_trailer0=math.pi / 2)


@pytest.mark.parametrize("scenario", ["trailer_atfl_circle", "trailer_adtfl_circle"])
def test_started_on_the_path_it_stays_there(fmu_dir, scenario):
    overrides = start(**invariant_start())
    if scenario == "trailer_adtfl_circle":  # at its reference speed from the start
        overrides[("controller", "speed_ref")] = "-0.2"
        overrides[("controller", "zeta1_0")] = "0.1"
    result, path = run(scenario, fmu_dir, overrides=overrides, stop_time=20.0)
    assert result.error is None
    assert distances(result, path).max() < 1e-9


def settling_time(result, path, level=1e-3):
    d = distances(result, path)
    above = np.flatnonzero(d > level)
    return result.column("time")[above[-1]] if above.size else 0.0


@pytest.mark.parametrize("overrides", [start(x0=1.2), start(x0=2.0, y0=0.0, theta0=1.57,
                                                             phi0=0.0)],
                         ids=["x02", "1 m off"])
def test_switching_law_does_no_worse_than_the_approximate_one(fmu_dir, overrides):
    results = {}
    for mode in ("approximate", "switching"):
        params = {**overrides, ("controller", "mode"): mode}
        result, path = run("trailer_atfl_circle", fmu_dir, overrides=params, stop_time=60.0)
        assert result.error is None
        results[mode] = (settling_time(result, path),
                         distances(result, path)[tail(result, 40.0)].max(), result)
    approximate, switching = results["approximate"], results["switching"]
    assert switching[0] <= approximate[0] + 0.05
    assert switching[1] < 1e-9
    if "1 m off" in str(overrides) or overrides[("plant", "x0")] == "2.0":
        assert np.any(switching[2].column("controller.exact_law") == 1.0)  # it did switch


def test_exact_law_alone_fails_near_the_path(fmu_dir):
    """Why the approximation: the exact law (relative degree 3) divides by the
    neglected term, which vanishes on the path; it saturates and stalls there."""
    result, path = run("trailer_atfl_circle", fmu_dir,
                       overrides={**start(x0=1.2), ("controller", "mode"): "exact"},
                       stop_time=40.0)
    assert result.error is None
    assert any("command limited" in r.message for r in result.log)
    assert distances(result, path)[tail(result, 30.0)].max() > 1e-3


@pytest.mark.parametrize("name, value, where", [
    ("controller.hitch_length", "0", "hitch_length"),
    ("controller.wheelbase", "-0.1", "wheelbase"),
    ("plant.hitch_length", "0", "hitch_length"),
    ("controller.mode", "fast", "mode"),
])
def test_bad_trailer_parameters_are_one_line_errors(tmp_path, fmu_dir, name, value, where):
    command = [sys.executable, "-m", "pathfollow.cli", "run", "trailer_atfl_circle",
               "--build-dir", str(fmu_dir), "--stop-time", "1", "--output", "r.csv",
               "--set", f"{name}={value}"]
    done = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and where in lines[0] and "Traceback" not in done.stderr
    assert not (tmp_path / "r.csv").exists()


def test_jackknifed_start_is_bounded_and_logged(fmu_dir):
    """Hitch angle near pi/2: the trailer barely follows the car; the law's
    commands stay bounded and finite and what the policy did is in the log."""
    overrides = start(x0=1.0, y0=D1, theta0=math.pi / 2 + 1.5, phi0=0.0,
                      theta_trailer0=math.pi / 2)
    result, path = run("trailer_atfl_circle", fmu_dir, overrides=overrides, stop_time=20.0)
    omega = result.column("controller.omega")
    assert np.all(np.isfinite(result.rows))
    assert np.abs(omega).max() <= 10.0 + 1e-12
    assert result.error is None or "controller" in result.error
    assert any(r.status == "warning" for r in result.log)


def test_adtfl_on_the_sinusoid(fmu_dir):
    """Beyond chapter 4: y = cos x, speed 0.3, from 0.1 m below the crest."""
    result, path = run("trailer_adtfl_sine", fmu_dir)
    assert result.error is None
    t = result.column("time")
    d = distances(result, path)
    assert d[t >= 10.0].max() < 1e-3
    assert np.abs(result.column("controller.eta2") - 0.3)[t >= 10.0].max() < 1e-2


def test_literal_reading_of_the_speed_reference_passes_zero_speed_guarded(fmu_dir):
    """sigma counterclockwise, v_nominal + zeta1 = 0.2 > 0 and eta2_ref = -0.2: the speed
    must cross zero, where the decoupling matrix is singular. The damped inverse carries
    it through (logged once), the car reverses pushing the trailer, nothing is NaN."""
    result, path = run("trailer_adtfl_circle", fmu_dir,
                       overrides={("controller", "path_y"): "sin(l)"})
    assert result.error is None and np.all(np.isfinite(result.rows))
    v = result.column("controller.v")
    assert v[0] > 0.0 and v[-1] < 0.0
    assert any("decoupling matrix nearly singular" in r.message for r in result.log)
    t = result.column("time")
    assert distances(result, path)[t >= 10.0].max() < 1e-6
    assert abs(result.column("controller.eta2")[-1] + 0.4) < 1e-4
