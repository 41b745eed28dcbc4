"""The scenario specs and the .ssd files generated from them."""
from __future__ import annotations

import dataclasses
import math
import subprocess
import sys

import pytest
from lxml import etree

from pathfollow.scenario_specs import SCENARIOS, ScenarioSpecError, scenario_spec
from pathfollow.scenarios import SCENARIO_DIR, scenario_names
from pathfollow.ssd_writer import COMMENT_TAIL, main, ssd_bytes, stale, write_all
from pathfollow.ssp.reader import read_ssd


def test_every_committed_ssd_is_what_its_spec_generates():
    # A spec edited without `python -m pathfollow.ssd_writer` fails here.
    assert stale() == []
    assert scenario_names() == sorted(s.name for s in SCENARIOS)


@pytest.mark.parametrize("scenario", SCENARIOS, ids=lambda s: s.name)
def test_generated_ssd_reads_back_as_the_spec(scenario, tmp_path):
    path = tmp_path / f"{scenario.name}.ssd"
    path.write_bytes(ssd_bytes(scenario))
    system = read_ssd(path)  # schema-valid SSP 1.0
    assert [c.name for c in system.components] == ["plant", "controller"]
    assert system.component("plant").source == f"resources/{scenario.plant}.fmu"
    assert system.default_experiment.stop_time == scenario.stop_time
    for name, spec in (("plant", scenario.plant_parameters),
                       ("controller", scenario.controller_parameters)):
        values = {k: p.value for k, p in system.parameters_for(name, "scenario").items()}
        assert values == spec
        # 1 == 1.0 == True: the types must agree too
        assert all(isinstance(values[k], bool) == isinstance(v, bool) and
                   isinstance(values[k], str) == isinstance(v, str) for k, v in spec.items())
    # wiring: controller inputs from the plant outputs of the same name, v and omega back
    controller = system.component("controller")
    inputs = [c.name for c in controller.connectors if c.kind == "input"]
    expected = [f"plant.{n} -> controller.{n}" for n in inputs]
    expected += ["controller.v -> plant.v", "controller.omega -> plant.omega"]
    assert [str(c) for c in system.connections] == expected
    comment = etree.parse(str(path)).getroot().getprevious()
    assert comment.text.strip().endswith(COMMENT_TAIL)


def test_comment_keeps_its_text_without_a_double_hyphen():
    root = etree.fromstring(ssd_bytes(scenario_spec("car_dtfl_cassini")))
    text = root.getprevious().text
    assert "--" not in text and "bernstein with - -set" in text


def _edited(**changes):
    return dataclasses.replace(scenario_spec("unicycle_tfl_circle"), **changes)


@pytest.mark.parametrize("changes, match", [
    ({"controller_parameters": {"v_nominl": 1.0}}, r"scenario 'unicycle_tfl_circle': "
     r"controller \(UnicycleTFL\) parameter 'v_nominl': no such parameter"),
    ({"plant_parameters": {"x0": "0.3"}}, r"plant \(Unicycle\) parameter 'x0': '0.3' is not "
     r"a Real value"),
    ({"controller_parameters": {"path_closed": 1}}, r"parameter 'path_closed': 1 is not a "
     r"Boolean value"),
    ({"plant_parameters": {"y0": math.inf}}, r"parameter 'y0': Real value inf is not finite"),
    ({"plant": "Bicycle"}, r"scenario 'unicycle_tfl_circle': unknown FMU model 'Bicycle'"),
])
def test_bad_spec_is_refused_naming_scenario_and_parameter(changes, match):
    scenario = _edited(**changes)
    with pytest.raises(ScenarioSpecError, match=match):
        ssd_bytes(scenario)


def test_controller_input_without_a_plant_output_is_refused():
    scenario = _edited(plant="Unicycle", controller="CarTFL", controller_parameters={})
    with pytest.raises(ScenarioSpecError, match=r"controller input 'phi' is no output of "
                                                r"plant Unicycle"):
        ssd_bytes(scenario)


def test_a_new_scenario_is_a_spec(tmp_path):
    spec = _edited(name="unicycle_tfl_big_circle", description="a circle of radius 2",
                   controller_parameters={"path_x": "2*cos(l)", "path_y": "2*sin(l)",
                                          "path_implicit": "x**2 + y**2 - 4"})
    changed = write_all(tmp_path, [spec])
    assert changed == [tmp_path / "unicycle_tfl_big_circle.ssd"]
    system = read_ssd(changed[0])
    assert system.parameters_for("controller")["path_x"].value == "2*cos(l)"
    assert write_all(tmp_path, [spec]) == []  # unchanged files are not rewritten


def test_check_names_stale_missing_and_unknown_files(tmp_path, capsys):
    specs = [scenario_spec("unicycle_tfl_line"), scenario_spec("unicycle_tfl_sine")]
    write_all(tmp_path, specs)
    assert main(["--check", "--out", str(tmp_path)]) == 1  # the other 8 have no file here
    (tmp_path / "unicycle_tfl_line.ssd").write_bytes(
        (SCENARIO_DIR / "unicycle_tfl_line.ssd").read_bytes().replace(b'"-2.0"', b'"-2.5"'))
    (tmp_path / "extra.ssd").write_text("<x/>")
    assert stale(tmp_path, specs) == [
        "unicycle_tfl_line.ssd: differs from its spec in pathfollow/scenario_specs.py "
        "(regenerate: python -m pathfollow.ssd_writer)",
        "extra.ssd: no spec in pathfollow/scenario_specs.py"]
    (tmp_path / "unicycle_tfl_sine.ssd").unlink()
    assert "unicycle_tfl_sine.ssd: missing" in stale(tmp_path, specs)[1]


def test_the_writer_runs_without_docstrings():
    # python -OO strips the module docstring its command line describes itself with.
    done = subprocess.run([sys.executable, "-OO", "-m", "pathfollow.ssd_writer", "--check"],
                          capture_output=True, text=True, timeout=300)
    assert (done.returncode, done.stderr) == (0, "")


def test_unknown_spec_name_lists_the_known_ones():
    with pytest.raises(ScenarioSpecError, match=r"no scenario spec named 'nope' \(scenarios: "
                                                r"car_dtfl_cassini, "):
        scenario_spec("nope")
