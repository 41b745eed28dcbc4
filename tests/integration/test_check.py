"""The component test kit: reference cases per FMU and ``pathfollow check``.

Every FMU of the registry has cases in ``fmus/cases`` (the FMI Cross-Check
layout), every built FMU passes them through fmpy, the cases are what
``--regenerate`` writes, and a changed reference or a changed gain fails
with the variable and time where it leaves the band. The native FMUs run
the same cases in ``test_native_export.py``.
"""
from __future__ import annotations

import json
import re
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy.util import read_csv

import native_fmus
from pathfollow.cli import main
from pathfollow.check import (CASES, FMUS_CASES, CheckInputError, ControllerCase, PlantCase,
                                   check_fmu, read_case, read_cases, regenerate)
from pathfollow.check.cases import uncovered_models
from pathfollow.check.generate import plant_reference
from pathfollow.fmus.registry import model_names

pytestmark = pytest.mark.integration


def test_every_fmu_has_committed_cases_and_they_are_the_defined_ones():
    assert uncovered_models() == []
    committed = sorted(f"{m}/{c.name}" for m in model_names() for c in read_cases(FMUS_CASES, m))
    assert committed == sorted(f"{c.model}/{c.name}" for c in CASES)
    for case in (read_case(FMUS_CASES / c.model / c.name) for c in CASES):
        assert 100 <= len(case.reference) <= 1000, case.label  # small, and enough to pin
        assert case.rel_tol == 1e-6


@pytest.mark.parametrize("model", model_names())
def test_every_built_fmu_passes_its_cases(model, fmu_dir):
    outcomes = check_fmu(fmu_dir / f"{model}.fmu")
    assert [o.status for o in outcomes] == ["passed"] * len(outcomes), \
        [o.line() for o in outcomes if o.status != "passed"]
    # Our FMU replays its own recording to rounding (plants: their independent reference).
    assert max(o.worst for o in outcomes) < 1e-3


def test_plant_references_agree_with_each_other():
    """The closed form and solve_ivp give the same states where both apply."""
    for case in (c for c in CASES if isinstance(c, PlantCase) and c.reference == "closed form"):
        integrated = PlantCase(**{**case.__dict__, "reference": "solve_ivp"})
        _, _, exact = plant_reference(case)
        _, _, numeric = plant_reference(integrated)
        for name in exact:
            assert np.max(np.abs(exact[name] - numeric[name])) < 1e-9, (case.name, name)


def test_regenerate_writes_the_committed_cases(tmp_path, fmu_dir):
    models = ["Car", "CarTFL"]
    regenerate(tmp_path, models, fmu_dir)
    for case in (c for c in CASES if c.model in models):
        new = read_case(tmp_path / case.model / case.name)
        old = read_case(FMUS_CASES / case.model / case.name)
        assert (new.start_values, new.start_time, new.stop_time, new.step_size) == \
            (old.start_values, old.start_time, old.stop_time, old.step_size)
        for table in ("reference", "inputs"):
            a, b = getattr(new, table), getattr(old, table)
            assert a.dtype.names == b.dtype.names
            for name in a.dtype.names:
                scale = max(1.0, float(np.ptp(b[name])))
                assert np.max(np.abs(a[name] - b[name])) <= 1e-9 * scale, (case.name, name)


def _copy_case(tmp_path: Path, model: str, name: str) -> Path:
    root = tmp_path / "cases"
    shutil.copytree(FMUS_CASES / model / name, root / model / name)
    return root


def test_a_changed_reference_fails_at_its_variable_and_time(tmp_path, fmu_dir):
    root = _copy_case(tmp_path, "UnicycleTFL", "sine")
    ref = root / "UnicycleTFL" / "sine" / "UnicycleTFL_ref.csv"
    lines = ref.read_text().splitlines()
    names = [n.strip('"') for n in lines[0].split(",")]
    row, column = 120, names.index("omega")
    cells = lines[row + 1].split(",")
    cells[column] = repr(float(cells[column]) + 1e-4)
    lines[row + 1] = ",".join(cells)
    ref.write_text("\n".join(lines) + "\n")
    [outcome] = check_fmu(fmu_dir / "UnicycleTFL.fmu", root)
    assert (outcome.status, outcome.variable) == ("failed", "omega")
    assert outcome.time == pytest.approx(read_csv(str(ref))["time"][row], abs=1e-12)
    assert outcome.worst > 1


def test_check_command(tmp_path, fmu_dir, capsys):
    fmus = [fmu_dir / "Unicycle.fmu", fmu_dir / "UnicycleTracking.fmu"]
    assert main(["check", *map(str, fmus)]) == 0
    lines = capsys.readouterr().out.splitlines()
    cases = [c for c in CASES if c.model in ("Unicycle", "UnicycleTracking")]
    assert len(lines) == len(cases) + 1  # one per case, then the counts


def test_a_case_setting_a_variable_the_fmu_lacks_fails(tmp_path, fmu_dir):
    root = _copy_case(tmp_path, "UnicycleTFL", "sine")
    start = root / "UnicycleTFL" / "sine" / "UnicycleTFL_start.json"
    values = json.loads(start.read_text())
    values["no_such_parameter"] = 1.0
    start.write_text(json.dumps(values))
    [outcome] = check_fmu(fmu_dir / "UnicycleTFL.fmu", root)
    assert (outcome.status, outcome.variable) == ("failed", None)


def _edit(path: Path, change) -> None:
    path.write_text(change(path.read_text()))


def _set_start(root: Path, model: str, name: str, **values) -> None:
    path = root / model / name / f"{model}_start.json"
    path.write_text(json.dumps({**json.loads(path.read_text()), **values}))


def test_a_constant_reference_is_banded_by_its_value_not_fmpys_half(tmp_path, fmu_dir):
    """fmpy gives an output whose reference is 0 throughout a band of +-0.5; ours is
    AbsTol there, so a trailer 0.45 m off the axis fails at once."""
    root = _copy_case(tmp_path, "Trailer", "straight")
    _set_start(root, "Trailer", "straight", y0=0.45)
    [outcome] = check_fmu(fmu_dir / "Trailer.fmu", root)
    assert (outcome.status, outcome.variable, outcome.time) == ("failed", "y", 0.0)


@pytest.mark.parametrize("change", ["input column", "sets an output", "stops early"])
def test_a_case_the_fmu_cannot_run_fails_with_the_reason(change, tmp_path, fmu_dir):
    model, name = ("Unicycle", "arc") if change != "stops early" else ("UnicycleTFL", "sine")
    root = _copy_case(tmp_path, model, name)
    folder = root / model / name
    if change == "input column":  # no omega: fmpy would apply its default silently
        _edit(folder / f"{model}_in.csv",
              lambda text: "\n".join(",".join(r.split(",")[:2]) for r in text.splitlines()))
    elif change == "sets an output":
        _set_start(root, model, name, x=0.5)
    else:  # the FMU refuses the hold at initialization: no step is made
        _set_start(root, model, name, hold="bogus")
    [outcome] = check_fmu(fmu_dir / f"{model}.fmu", root)
    assert (outcome.status, outcome.variable) == ("failed", None)
    assert bool(outcome.log) == (change == "stops early")


BAD_CASES = {
    "no outputs": ("_ref.csv", lambda t: "\n".join(r.split(",")[0] for r in t.splitlines())),
    "tiny step": ("_ref.opt", lambda t: t.replace("StepSize, 0.01", "StepSize, 1e-300")),
    "other grid": ("_ref.opt", lambda t: t.replace("StepSize, 0.01", "StepSize, 0.02")),
    "inputs cut short": ("_in.csv", lambda t: "\n".join(t.splitlines()[:100])),
    "unknown entry": ("_ref.opt", lambda t: t + "AbsTolerance, 1\n"),
    "band too wide": ("_ref.opt", lambda t: t.replace("RelTol, 1e-06", "RelTol, 0.5")),
    "text for a Real": ("_start.json", lambda t: t.replace("0.5", '"abc"', 1)),
    "NaN": ("_start.json", lambda t: t.replace("0.5", "NaN", 1)),
    "a key twice": ("_start.json", lambda t: t.replace("{", '{"x0": 1, ', 1)),
    "a bool for a Real": ("_start.json", lambda t: t.replace("0.5", "true", 1)),
}


@pytest.mark.parametrize("problem", sorted(BAD_CASES))
def test_a_malformed_case_is_exit_2_in_one_line(problem, tmp_path, fmu_dir, capsys):
    root = _copy_case(tmp_path, "Unicycle", "arc")
    suffix, change = BAD_CASES[problem]
    _edit(root / "Unicycle" / "arc" / f"Unicycle{suffix}", change)
    assert main(["check", str(fmu_dir / "Unicycle.fmu"), "--cases", str(root)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_a_case_folder_name_cannot_forge_report_lines(tmp_path, fmu_dir, capsys):
    root = _copy_case(tmp_path, "Unicycle", "arc")
    (root / "Unicycle" / "arc").rename(root / "Unicycle" / "arc: failed\nUnicycle.fmu: x")
    assert main(["check", str(fmu_dir / "Unicycle.fmu"), "--cases", str(root)]) == 2
    assert capsys.readouterr().out == ""


@pytest.mark.parametrize("problem", ["no fmu", "missing fmu", "unknown model", "no model name",
                                     "no folder", "bad opt", "regenerate with fmu",
                                     "model without regenerate", "regenerate an unknown model"])
def test_check_refusals_are_one_line_and_exit_2(problem, tmp_path, fmu_dir, capsys):
    unicycle = str(fmu_dir / "Unicycle.fmu")
    if problem == "no fmu":
        argv = ["check"]
    elif problem == "missing fmu":
        argv = ["check", str(tmp_path / "Nothing.fmu")]
    elif problem == "unknown model":
        counter = native_fmus.build_fmu("Counter", tmp_path, native_fmus.require_compiler())
        argv = ["check", str(counter)]
    elif problem == "no model name":  # fmpy reads it unvalidated, as None
        nameless = tmp_path / "Nameless.fmu"
        with zipfile.ZipFile(unicycle) as source, zipfile.ZipFile(nameless, "w") as copy:
            for entry in source.infolist():
                data = source.read(entry)
                if entry.filename == "modelDescription.xml":
                    data, count = re.subn(rb'\smodelName="[^"]*"', b"", data)
                    assert count == 1
                copy.writestr(entry, data)
        argv = ["check", str(nameless)]
    elif problem == "no folder":
        argv = ["check", unicycle, "--cases", str(tmp_path / "none")]
    elif problem == "bad opt":
        root = _copy_case(tmp_path, "Unicycle", "arc")
        (root / "Unicycle" / "arc" / "Unicycle_ref.opt").write_text("StartTime, 0\nStopTime, 1\n")
        argv = ["check", unicycle, "--cases", str(root)]
    elif problem == "regenerate with fmu":
        argv = ["check", "--regenerate", unicycle]
    elif problem == "regenerate an unknown model":
        argv = ["check", "--regenerate", "--model", "Bogus", "--cases", str(tmp_path)]
    else:
        argv = ["check", "--model", "Unicycle", unicycle]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_a_singular_case_must_show_its_policy(fmu_dir, tmp_path):
    """Generation refuses a case whose run never reaches what it is for."""
    from pathfollow.check.generate import GenerationError, controller_reference
    case = next(c for c in CASES if c.name == "saturation" and c.model == "UnicycleTFL")
    calm = ControllerCase(**{**case.__dict__, "overrides": {}})
    with pytest.raises(GenerationError):
        controller_reference(calm, fmu_dir)


def test_check_input_error_for_a_file_that_is_no_fmu(tmp_path):
    bogus = tmp_path / "Bogus.fmu"
    bogus.write_text("not a zip")
    with pytest.raises(CheckInputError):
        check_fmu(bogus)
