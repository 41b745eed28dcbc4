"""Without the ``sweep`` extra: ``sweep`` names it, every other command runs.

The command runs as a subprocess whose ``sitecustomize`` hides the
extra's packages behind a meta-path finder: importing one raises
``ModuleNotFoundError``, as if it were not installed, and is written
down, so that the test also sees an attempt some code caught.
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from pathfollow.results import read_csv

pytestmark = pytest.mark.integration

EXTRA = ("dask", "distributed", "pyarrow", "tqdm", "psutil")
"""The top-level modules of the ``sweep`` extra's packages."""

SITECUSTOMIZE = '''
import os
import sys

HIDDEN = {hidden!r}
RECORD = os.environ["PATHFOLLOW_TEST_IMPORTS"]


class Hide:
    @staticmethod
    def find_spec(name, path=None, target=None):
        if name.partition(".")[0] in HIDDEN:
            with open(RECORD, "a") as handle:
                handle.write(name + "\\n")
            raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
        return None


sys.meta_path.insert(0, Hide)
'''


def pathfollow(*args: str, cwd: Path) -> tuple[subprocess.CompletedProcess, list[str]]:
    """Run the command without the extra; return it and the imports it tried."""
    hider = cwd / "hide-extra"
    hider.mkdir(exist_ok=True)
    (hider / "sitecustomize.py").write_text(SITECUSTOMIZE.format(hidden=EXTRA))
    record = cwd / "imports.txt"
    record.write_text("")
    env = dict(os.environ, PYTHONPATH=str(hider), PATHFOLLOW_TEST_IMPORTS=str(record))
    done = subprocess.run([sys.executable, "-m", "pathfollow.cli", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)
    return done, record.read_text().split()


def test_the_hider_hides(tmp_path):
    """The finder works: without it the other tests would prove nothing."""
    done, tried = pathfollow("list", cwd=tmp_path)
    assert done.returncode == 0 and tried == [], done.stderr
    probe = subprocess.run([sys.executable, "-c", "import pyarrow"], cwd=tmp_path,
                           env=dict(os.environ, PYTHONPATH=str(tmp_path / "hide-extra"),
                                    PATHFOLLOW_TEST_IMPORTS=str(tmp_path / "imports.txt")),
                           capture_output=True, text=True)
    assert probe.returncode == 1 and "ModuleNotFoundError" in probe.stderr
    assert (tmp_path / "imports.txt").read_text().split() == ["pyarrow"]


@pytest.mark.parametrize("where", [[], ["--scheduler", "tcp://127.0.0.1:1"]],
                         ids=["local", "cluster"])
def test_sweep_without_the_extra_names_it(tmp_path, fmu_dir, where):
    done, tried = pathfollow("sweep", "unicycle_tfl_circle", "--vary", "controller.k1=-1,-2",
                             "--stop-time", "1", "--no-progress", *where,
                             "--output", "sweep", "--build-dir", str(fmu_dir), cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert "pathfollow-fmu[sweep]" in done.stderr
    assert len(done.stderr.splitlines()) == 1 and "Traceback" not in done.stderr
    assert done.stdout == ""
    assert tried  # it did look for them
    assert not (tmp_path / "sweep").exists()  # refused before anything was written


@pytest.mark.parametrize("command", [
    ["run", "unicycle_tfl_circle", "--stop-time", "1", "--output", "r.csv"],
    ["demo", "--stop-time", "1", "--out", "."],
], ids=["run", "demo"])
def test_other_commands_run_without_the_extra_and_never_import_it(tmp_path, fmu_dir, command):
    done, tried = pathfollow(*command, "--build-dir", str(fmu_dir), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert tried == []
    csv = tmp_path / ("r.csv" if command[0] == "run" else "car_dtfl_sine.csv")
    _, rows = read_csv(csv)
    assert rows.shape[0] == 101 and rows[-1, 0] == pytest.approx(1.0)


def test_export_and_validate_never_import_the_extra(tmp_path, fmu_dir):
    done, tried = pathfollow("export", "unicycle_tfl_circle", "--output", "n.ssp",
                             "--build-dir", str(fmu_dir), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    done, more = pathfollow("validate", "n.ssp", "--build-dir", str(fmu_dir), cwd=tmp_path)
    assert done.returncode == 0, done.stdout
    assert tried == more == []
