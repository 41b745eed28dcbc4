"""The ``pathfollow`` command: results, and bad input handled in one line.

Run as a subprocess, as a user would, so that a traceback would show.
"""
from __future__ import annotations

import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from pathfollow.results import read_csv
from pathfollow.scenarios import SCENARIO_DIR

pytestmark = pytest.mark.integration


def pathfollow(*args: str, cwd: Path, fmu_dir: Path,
               tmp: Path | None = None) -> subprocess.CompletedProcess:
    """Run the command; with ``tmp``, as its only temporary folder (TMPDIR)."""
    command = [sys.executable, "-m", "pathfollow.cli", *args]
    if args and args[0] in ("run", "pack", "validate", "demo"):
        command += ["--build-dir", str(fmu_dir)]
    env = dict(os.environ, TMPDIR=str(tmp)) if tmp is not None else None
    return subprocess.run(command, cwd=cwd, capture_output=True, text=True, timeout=300,
                          env=env)


def test_run_writes_the_csv_and_plot(tmp_path, fmu_dir):
    done = pathfollow("run", "unicycle_tfl_circle", "--stop-time", "2", "--output", "r.csv",
                      "--plot", "r.png", cwd=tmp_path, fmu_dir=fmu_dir)
    assert done.returncode == 0, done.stderr
    columns, rows = read_csv(tmp_path / "r.csv")
    assert columns[0] == "time" and "plant.px" in columns and "controller.omega" in columns
    assert rows.shape[0] == 201 and rows[0, 0] == 0.0 and rows[-1, 0] == pytest.approx(2.0)
    assert (tmp_path / "r.png").stat().st_size > 10_000


def test_list_names_every_scenario(tmp_path, fmu_dir):
    done = pathfollow("list", cwd=tmp_path, fmu_dir=fmu_dir)
    assert done.returncode == 0
    names = [line.split()[0] for line in done.stdout.splitlines()]
    assert names == sorted(p.stem for p in SCENARIO_DIR.glob("*.ssd"))


def test_validate_scenarios_and_fmus_clean(tmp_path, fmu_dir):
    files = [str(p) for p in sorted(SCENARIO_DIR.glob("*.ssd"))]
    files += [str(p) for p in sorted(fmu_dir.glob("*.fmu"))]
    done = pathfollow("validate", *files, cwd=tmp_path, fmu_dir=fmu_dir)
    assert done.returncode == 0, done.stdout
    assert done.stdout.strip() == "no problems found"


def _edited_scenario(tmp_path: Path, old: str, new: str) -> Path:
    text = (SCENARIO_DIR / "unicycle_tfl_circle.ssd").read_text()
    assert old in text
    path = tmp_path / "edited.ssd"
    path.write_text(text.replace(old, new, 1))
    return path


def _evil_archive(tmp_path: Path) -> Path:
    path = tmp_path / "evil.ssp"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("SystemStructure.ssd", (SCENARIO_DIR / "unicycle_tfl_line.ssd").read_text())
        archive.writestr("../escaped.txt", "gotcha")
    return path


BAD_INPUTS = {
    "malformed XML": (lambda d: ["run", str(_edited_scenario(d, "</ssd:Elements>", ""))],
                      r"edited\.ssd:\d+"),
    "unknown connector": (lambda d: ["run", str(_edited_scenario(
        d, 'startConnector="omega" endElement="plant"', 'startConnector="omegaa" endElement="plant"'))],
        r"omegaa"),
    "missing FMU": (lambda d: ["run", str(_edited_scenario(d, "resources/Unicycle.fmu",
                                                           "resources/Nowhere.fmu"))],
                    r"Nowhere\.fmu"),
    "hostile expression": (lambda d: ["run", "unicycle_tfl_circle", "--set",
                                      "controller.path_x=__import__('os').system('touch pwned')"],
                           r"path_x: .*column 1"),
    # refused in the preflight, in one line naming the parameter
    "speed_ref not real": (lambda d: ["run", "car_dtfl_sine", "--set",
                                      "controller.speed_ref=sqrt(-1)"], r"speed_ref"),
    "over-complex speed_ref": (lambda d: ["run", "car_dtfl_sine", "--set", "controller.speed_ref="
                                          + "*".join(f"cos(t+{k}*eta1)" for k in range(1, 61))],
                               r"speed_ref"),
    "over-complex path_x": (lambda d: ["run", "unicycle_tfl_circle", "--set", "controller.path_x="
                                       + "*".join(f"sin(l+{k})" for k in range(1, 101))],
                            r"path_x"),
    "archive escaping its folder": (lambda d: ["run", str(_evil_archive(d))], r"\.\./escaped\.txt"),
    "unknown scenario": (lambda d: ["run", "no_such_scenario"], r"no_such_scenario"),
    "bad --set": (lambda d: ["run", "unicycle_tfl_circle", "--set", "x0=1"],
                  r"COMPONENT\.VARIABLE=VALUE"),
    "unknown variable": (lambda d: ["run", "unicycle_tfl_circle", "--set", "plant.nope=1"],
                         r"'nope' is not a variable of component 'plant'"),
    # Law parameters outside their domain: these once ran to exit 0 with
    # "u1 = -inf, omega = nan" in the log, or ended in a traceback.
    "extreme poles": (lambda d: ["run", "car_dtfl_sine", "--set",
                                 "controller.transversal_poles=-1e200, -1, -1"],
                      r"transversal_poles"),
    "LQR weights the design cannot use": (lambda d: ["run", "car_tfl_sine", "--set",
                                                     "controller.transversal_lqr=1e300, 1, 1, 1"],
                                          r"transversal_lqr"),
    "controller wheelbase": (lambda d: ["run", "car_tfl_sine", "--set", "controller.wheelbase=0"],
                             r"wheelbase"),
    "overflowing trailer speed": (lambda d: ["run", "trailer_atfl_circle", "--set",
                                             "controller.v_nominal=1e200"], r"v_nominal"),
}


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_bad_input_exits_2_with_one_line(tmp_path, fmu_dir, case):
    make_args, pattern = BAD_INPUTS[case]
    inputs = tmp_path / "inputs"
    inputs.mkdir()
    args = make_args(inputs)
    work = tmp_path / "work"
    work.mkdir()
    scratch = tmp_path / "tmp"  # the run's own TMPDIR: other processes share /tmp
    scratch.mkdir()
    done = pathfollow(*args, cwd=work, fmu_dir=fmu_dir, tmp=scratch)
    assert done.returncode == 2, (done.stdout, done.stderr)
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    assert re.search(pattern, lines[0]), lines[0]
    assert list(work.iterdir()) == []                       # nothing written, no results
    assert {p.name for p in inputs.iterdir()} <= {"edited.ssd", "evil.ssp"}
    assert not (tmp_path / "escaped.txt").exists()
    assert list(scratch.iterdir()) == []                    # temporary folders removed


def test_failure_mid_run_keeps_the_rows_and_exits_1(tmp_path, fmu_dir):
    """Driving off the domain of s (log of x <= 0): Discard, named, rows kept."""
    overrides = ["controller.path_x=l", "controller.path_y=log(l)",
                 "controller.path_implicit=y - log(x)", "controller.path_l0=0.1",
                 "controller.path_l1=40", "controller.path_closed=false",
                 "plant.x0=0.05", "plant.y0=-3.0", "plant.theta0=3.14159"]
    args = ["run", "unicycle_tfl_circle", "--stop-time", "5", "--output", "r.csv"]
    for item in overrides:
        args += ["--set", item]
    done = pathfollow(*args, cwd=tmp_path, fmu_dir=fmu_dir)
    assert done.returncode == 1, done.stderr
    assert "component 'controller'" in done.stderr and "path_implicit: cannot evaluate" in done.stderr
    columns, rows = read_csv(tmp_path / "r.csv")
    assert 1 < len(rows) < 501            # the rows before the failure are kept
    assert rows[-1, columns.index("plant.x")] > 0.0


def test_plant_failure_names_the_plant_and_its_reason(tmp_path, fmu_dir):
    """A plant whose heading rate is beyond integration (wheelbase 1e-6 m):
    the plant fails its first step; the message carries the plant's own log
    line (routed to the plant, not to the component instantiated last)."""
    done = pathfollow("run", "car_tfl_sine", "--set", "plant.wheelbase=1e-6", "--set",
                      "plant.phi0=0.5", "--stop-time", "5", "--output", "r.csv",
                      cwd=tmp_path, fmu_dir=fmu_dir)
    assert done.returncode == 1, done.stderr
    last = done.stderr.strip().splitlines()[-1]
    assert "component 'plant'" in last and "grow without bound" in last, last
    columns, rows = read_csv(tmp_path / "r.csv")
    assert len(rows) >= 1


def test_archive_without_its_fmus_is_refused(tmp_path, fmu_dir):
    """An .ssp is self-contained: a missing resource is not replaced by our build."""
    path = tmp_path / "nofmu.ssp"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("SystemStructure.ssd",
                         (SCENARIO_DIR / "unicycle_tfl_line.ssd").read_text())
    done = pathfollow("run", str(path), cwd=tmp_path, fmu_dir=fmu_dir)
    assert done.returncode == 2 and "resources/Unicycle.fmu" in done.stderr, done.stderr
