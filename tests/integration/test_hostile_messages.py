"""Limits every command agrees on, and refusals that name what was wrong.

Each case runs the command as a subprocess, as a user would, and checks
the structured outcome: the exit status, one line on stderr naming the
file, parameter, command or limit at fault, no traceback, no temporary
file left behind. Before this work a 5000-character component name passed
``validate`` and ``export`` and failed ``run`` naming a temporary path; a
full disk named no file; a C compiler that failed silently was reported as
``the C build failed:`` and nothing more; ``path_l1=1e308`` was "too
complex to derive"; a step beyond the car's integrator blamed the model;
and ``--stop-time 1e300`` printed a 300-digit step count.
"""
from __future__ import annotations

import os
import re
import resource
import subprocess
import sys
from pathlib import Path

import pytest

from pathfollow.controllers.paths import MAX_PARAMETER
from pathfollow.plants.integrate import MAX_STEP
from pathfollow.scenarios import SCENARIO_DIR
from pathfollow.ssp.master import MAX_STEPS
from pathfollow.ssp.validation import MAX_NAME_BYTES
from support import one_line, place  # noqa: F401 - place is a fixture

pytestmark = pytest.mark.integration

LINE = "unicycle_tfl_line"
SHORT = ["--stop-time", "0.05"]


def pathfollow(*args: str, cwd: Path, fmu_dir: Path, tmp: Path, env: dict | None = None,
               **popen) -> subprocess.CompletedProcess:
    command = [sys.executable, "-m", "pathfollow.cli", *args]
    if args and args[0] in ("run", "validate", "export", "pack"):
        command += ["--build-dir", str(fmu_dir)]
    environment = dict(os.environ, TMPDIR=str(tmp), **(env or {}))
    return subprocess.run(command, cwd=cwd, capture_output=True, text=True, timeout=300,
                          env=environment, **popen)


def renamed(folder: Path, name: str) -> Path:
    """``unicycle_tfl_line`` with its controller component called ``name``."""
    text = (SCENARIO_DIR / f"{LINE}.ssd").read_text()
    for attribute in ("name", "startElement", "endElement"):
        assert f'{attribute}="controller"' in text
        text = text.replace(f'{attribute}="controller"', f'{attribute}="{name}"')
    path = folder / "renamed.ssd"
    path.write_text(text, encoding="utf-8")
    return path


# -- a component name: one limit for validate, run and export -------------------------
@pytest.mark.parametrize("name", ["c" * 5000, "\u00e9" * 126])
def test_a_name_beyond_the_limit_is_refused_by_every_command(place, fmu_dir, name):
    work, scratch = place
    assert len(name.encode("utf-8")) > MAX_NAME_BYTES
    ssd = renamed(work.parent, name)
    done = pathfollow("validate", str(ssd), cwd=work, fmu_dir=fmu_dir, tmp=scratch)
    assert done.returncode == 1 and "Traceback" not in done.stderr
    assert re.search(rf"renamed\.ssd:\d+: .*\b{MAX_NAME_BYTES}\b", done.stdout), done.stdout
    for command in (["run", str(ssd), *SHORT, "--output", "r.csv"],
                    ["export", str(ssd), "--output", "e.ssp"]):
        line = one_line(pathfollow(*command, cwd=work, fmu_dir=fmu_dir, tmp=scratch), 2,
                        rf"renamed\.ssd:\d+: .*\b{MAX_NAME_BYTES}\b")
        assert "pathfollow-" not in line              # no temporary path
    assert list(work.iterdir()) == []


def test_a_name_at_the_limit_runs_and_exports(place, fmu_dir):
    work, scratch = place
    name = "\u00e9" * 125 + "c"                        # 251 bytes in 126 characters
    assert len(name.encode("utf-8")) == MAX_NAME_BYTES
    ssd = renamed(work.parent, name)
    done = pathfollow("validate", str(ssd), cwd=work, fmu_dir=fmu_dir, tmp=scratch)
    assert done.returncode == 0, done.stdout
    done = pathfollow("run", str(ssd), *SHORT, "--output", "r.csv", cwd=work,
                      fmu_dir=fmu_dir, tmp=scratch)
    assert done.returncode == 0, done.stderr
    assert f"{name}.omega" in (work / "r.csv").read_text(encoding="utf-8").splitlines()[0]
    done = pathfollow("export", str(ssd), "--output", "e.ssp", cwd=work, fmu_dir=fmu_dir,
                      tmp=scratch)
    assert done.returncode == 0, done.stderr
    done = pathfollow("run", "e.ssp", *SHORT, "--output", "n.csv", cwd=work,
                      fmu_dir=fmu_dir, tmp=scratch)
    assert done.returncode == 0, done.stderr


# -- a write that fails: the file named ------------------------------------------------
def _file_size_limit(limit: int):
    def limited() -> None:  # Python ignores SIGXFSZ: a write beyond it fails with EFBIG
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return limited


@pytest.mark.parametrize("command, limit", [
    (["run", LINE, "--stop-time", "200", "--output", "r.csv"], 1_000_000),
    (["pack", LINE, "--output", "r.ssp"], 300_000)])
def test_a_write_that_fails_names_the_file_and_leaves_nothing(place, fmu_dir, command, limit):
    """A file-size limit stands in for a full disk: the write fails mid-file with an
    error that carries no file name (EFBIG here, ENOSPC there). The limit is above
    every file the command unpacks and below its result (3 MB of CSV, 0.6 MB of
    archive)."""
    work, scratch = place
    done = pathfollow(*command, cwd=work, fmu_dir=fmu_dir, tmp=scratch,
                      preexec_fn=_file_size_limit(limit))
    one_line(done, 2, rf"(^|\W){re.escape(command[-1])}\b")
    assert list(work.iterdir()) == []                   # no partial file, no temporary


# -- a compiler that fails: which one, and how -----------------------------------------
@pytest.mark.parametrize("cc", ["/bin/false", "/nonexistent/cc"])
def test_a_failing_compiler_is_named(place, fmu_dir, cc):
    work, scratch = place
    done = pathfollow("export", LINE, "--output", "e.ssp", cwd=work, fmu_dir=fmu_dir,
                      tmp=scratch, env={"CC": cc})
    one_line(done, 2, re.escape(cc))
    assert list(work.iterdir()) == []


def test_a_compiler_that_fails_says_its_status(place, fmu_dir):
    work, scratch = place
    script = work.parent / "cc-exits-3"
    script.write_text("#!/bin/sh\nexit 3\n")
    script.chmod(0o755)
    done = pathfollow("export", LINE, "--output", "e.ssp", cwd=work, fmu_dir=fmu_dir,
                      tmp=scratch, env={"CC": str(script)})
    one_line(done, 2, rf"cc-exits-3.*\b3\b")


# -- numbers beyond what the method can use --------------------------------------------
@pytest.mark.parametrize("setting", ["controller.path_l1=1e308", "controller.path_l0=-1e308",
                                     "controller.path_l1=2e12"])
def test_a_path_interval_beyond_sampling_names_the_interval(place, fmu_dir, setting):
    work, scratch = place
    done = pathfollow("run", "unicycle_tfl_sine", "--set", setting, "--output", "r.csv",
                      cwd=work, fmu_dir=fmu_dir, tmp=scratch)
    one_line(done, 2, rf"path_l0.*path_l1.*{MAX_PARAMETER:g}".replace("+", r"\+"))
    assert list(work.iterdir()) == []


@pytest.mark.parametrize("target", ["car_tfl_sine", "native"])
def test_a_step_beyond_the_plants_integrator_names_its_limit(place, fmu_dir, target):
    """Python and native plants alike: the step is refused with the integrator's limit;
    the first row (the start) is kept."""
    work, scratch = place
    if target == "native":
        done = pathfollow("export", "car_tfl_sine", "--output", "car.ssp", cwd=work.parent,
                          fmu_dir=fmu_dir, tmp=scratch)
        assert done.returncode == 0, done.stderr
        target = str(work.parent / "car.ssp")
    step = 2 * MAX_STEP
    done = pathfollow("run", target, "--step-size", f"{step:g}", "--stop-time", f"{2 * step:g}",
                      "--output", "r.csv", cwd=work, fmu_dir=fmu_dir, tmp=scratch)
    assert done.returncode == 1 and "Traceback" not in done.stderr, done.stderr
    line = done.stderr.strip().splitlines()[-1]          # the master's; the plant logged too
    assert re.search(rf"component 'plant'.*\b{step:g}\b.*\b{MAX_STEP:g}\b", line), line
    rows = (work / "r.csv").read_text().splitlines()
    assert len(rows) == 2                                 # the header and t = 0


@pytest.mark.parametrize("stop", ["1e300", "1e308"])
def test_a_grid_beyond_the_step_limit_is_refused_in_a_few_characters(place, fmu_dir, stop):
    work, scratch = place
    done = pathfollow("run", LINE, "--stop-time", stop, "--output", "r.csv", cwd=work,
                      fmu_dir=fmu_dir, tmp=scratch)
    line = one_line(done, 2, rf"\b{MAX_STEPS}\b")
    assert len(line) < 150 and not re.search(r"\d{20}", line)
    assert list(work.iterdir()) == []
