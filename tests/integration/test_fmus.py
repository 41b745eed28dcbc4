"""The built FMUs through FMI calls: validation, standalone runs, accuracy."""
from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu
from scipy.integrate import solve_ivp

from pathfollow.controllers.tfl import CarTFL, UnicycleTFL
from pathfollow.fmus.registry import model_names, plants

pytestmark = pytest.mark.integration

PLANT_INPUTS = {"Unicycle": (1.0, 0.4), "Car": (1.0, 0.05), "Trailer": (0.8, 0.05)}
PLANT_START = {"Unicycle": {"x0": 0.5, "y0": -0.2, "theta0": 0.3},
               "Car": {"x0": 0.5, "y0": -0.2, "theta0": 0.3, "phi0": 0.1},
               "Trailer": {"x0": 0.5, "y0": -0.2, "theta0": 0.3, "phi0": 0.1,
                           "theta_trailer0": 0.2, "hitch_length": 0.7}}

PLANTS = plants()


def plant_case(model: str) -> tuple[tuple[float, float], dict[str, float]]:
    """Inputs and start values for a plant's FMU: the tabled ones, or generic
    ones from its declaration (a plant added to the registry is tested too)."""
    plant = PLANTS[model]
    generic = {f"{s}0": 0.1 * (k + 1) for k, s in enumerate(plant.states)}
    return PLANT_INPUTS.get(model, (1.0, 0.05)), PLANT_START.get(model, generic)


@pytest.mark.parametrize("model", model_names())
def test_fmu_validates_clean(fmu_dir, model):
    assert validate_fmu(str(fmu_dir / f"{model}.fmu")) == []


@pytest.mark.parametrize("model", model_names())
def test_output_dependencies_are_declared(fmu_dir, model):
    md = read_model_description(str(fmu_dir / f"{model}.fmu"))
    inputs = {v.name for v in md.modelVariables if v.causality == "input"}
    for unknown in md.outputs:
        deps = {v.name for v in unknown.dependencies}
        if model in PLANTS:
            assert deps == set(), unknown.variable.name  # plants: no feedthrough
        else:
            assert deps == inputs, unknown.variable.name
    assert {u.variable.name for u in md.initialUnknowns} == {u.variable.name for u in md.outputs}


@pytest.mark.parametrize("model", sorted(PLANTS))
@pytest.mark.parametrize("h", [1e-3, 1e-2, 0.1])
def test_plant_fmu_matches_solve_ivp_under_constant_inputs(fmu_dir, model, h):
    plant = PLANTS[model]
    (v, omega), start = plant_case(model)
    inputs = np.array([(0.0, v, omega)], dtype=[("time", float), ("v", float), ("omega", float)])
    result = simulate_fmu(str(fmu_dir / f"{model}.fmu"), stop_time=10.0, step_size=h,
                          output_interval=h, start_values=start, input=inputs,
                          output=list(plant.states))
    params = dict(plant.default_params(), **{k: v for k, v in start.items()
                                             if k in plant.default_params()})
    x0 = [start[f"{s}0"] for s in plant.states]
    ref = solve_ivp(plant.rhs_array, (0.0, 10.0), x0, args=((v, omega), params),
                    method="DOP853", rtol=1e-12, atol=1e-12).y[:, -1]
    assert result["time"][-1] == pytest.approx(10.0)
    got = np.array([result[s][-1] for s in plant.states])
    assert np.max(np.abs(got - ref)) < 1e-8


@pytest.mark.parametrize("model", sorted(PLANTS))
def test_plant_outputs_are_right_at_t0(fmu_dir, model):
    _, start = plant_case(model)
    result = simulate_fmu(str(fmu_dir / f"{model}.fmu"), stop_time=0.1, step_size=0.1,
                          output_interval=0.1, start_values=start)
    for state in PLANTS[model].states:
        assert result[state][0] == start[f"{state}0"]
    if model == "Trailer":
        d1 = start["hitch_length"]
        assert result["px"][0] == pytest.approx(start["x0"] - d1 * math.cos(start["theta_trailer0"]))


@pytest.mark.parametrize("law", [UnicycleTFL, CarTFL])
def test_controller_fmu_runs_standalone_and_is_right_at_t0(fmu_dir, law):
    # Inputs held at a point off the unit circle: outputs at t = 0 equal the law.
    state = [1.2, 0.3, 1.9] + ([0.1] if law is CarTFL else [])
    names = list(law.inputs)
    inputs = np.array([(0.0, *state)], dtype=[("time", float)] + [(n, float) for n in names])
    result = simulate_fmu(str(fmu_dir / f"{law.model_name}.fmu"), stop_time=0.5,
                          step_size=0.1, output_interval=0.1, input=inputs,
                          output=[o.name for o in law.outputs])
    expected = law(law.defaults()).evaluate(0.0, state).values
    for out, value in zip(law.outputs, expected):
        assert result[out.name][0] == pytest.approx(value, rel=1e-12, abs=1e-12), out.name
        assert np.all(np.isfinite(result[out.name]))


def test_fmus_run_their_own_embedded_sources(fmu_dir, tmp_path):
    """In a fresh process, an FMU imports its embedded copy under a versioned
    name, never the host's ``plants``/``controllers`` (which may be another
    version, or a user's package of the same name)."""
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from fmpy import simulate_fmu\n"
        f"simulate_fmu({str(fmu_dir / 'CarTFL.fmu')!r}, stop_time=0.2, step_size=0.1)\n"
        "ours = [m for m in sys.modules if m.split('.')[0] in ('plants', 'controllers', 'fmus', 'pathfollow')]\n"
        "runtime = [m for m in sys.modules if m.startswith('pathfollow_rt_')]\n"
        "print(len(ours), len(runtime), sys.modules[runtime[0]].__file__)\n")
    done = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    ours, runtime, location = done.stdout.split()
    assert ours == "0" and int(runtime) > 5
    assert "/resources/pathfollow_rt_" in location


def test_tracking_scenario_through_the_fmus(fmu_dir):
    """Fig. 2.9's tracker under our master: the target is reached (tracking error
    below 1e-6 after 10 s) and the robot then runs on the unit circle."""
    from support import run

    result, path = run("unicycle_tracking_circle", fmu_dir)
    assert path is None and result.error is None
    t = result.column("time")
    error = np.hypot(result.column("controller.x_e"), result.column("controller.y_e"))
    assert error[0] > 1.0 and error[t >= 10.0].max() < 1e-6
    radius = np.hypot(result.column("plant.px"), result.column("plant.py"))
    assert np.abs(radius[t >= 10.0] - 1.0).max() < 1e-6
