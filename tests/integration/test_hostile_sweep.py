"""``pathfollow sweep`` against a hostile folder or seed, and the modes of what it writes.

Each case runs the command in-process (:func:`pathfollow.cli.main`, as
``tests/integration/test_sweep.py`` does) on a copy of one finished two-run
sweep and checks the structured outcome: the exit status, the one line on
stderr naming the file or parameter, the rows kept and the files left.
Before this work a ``--seed`` of 2**63 or more ran every run and then failed
writing the table (on every resume too), a manifest or row holding JSON
that is not an object raised ``AttributeError``, a row file that is a folder
lost its run's result after running it, the manifest, rows and table
were created 0600 whatever the umask, and a second sweep into the folder of
one still running resumed it alongside, each writing rows and table over
the other's.
"""
from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pathfollow.cli import main
from pathfollow.sweep import read_table
from pathfollow.sweep.specs import MAX_SEED

pytestmark = pytest.mark.integration

SWEEP = ["unicycle_tfl_circle", "--vary", "plant.y0=0.5,1.0", "--stop-time", "1",
         "--keep-series", "--workers", "1", "--no-progress"]
"""Two runs of 1 s, with their series kept (a run done again rewrites its CSV)."""
TIMING = ("elapsed_s", "sim_s", "metrics_s", "worker", "worker_maxrss_mb")
"""What a run's row holds that is not its result."""
UMASK = 0o027
"""Not the usual 022, so that neither mkstemp's 0600 nor a fixed 0644 passes."""


def sweep(folder: Path, *extra: str, fmu_dir: Path, capsys) -> tuple[int, str]:
    status = main(["sweep", *SWEEP, *extra, "--output", str(folder),
                   "--build-dir", str(fmu_dir)])
    return status, capsys.readouterr().err


def snapshot(folder: Path) -> dict[str, tuple[bytes, int]]:
    return {str(p.relative_to(folder)): (p.read_bytes(), p.stat().st_mtime_ns)
            for p in sorted(folder.rglob("*")) if p.is_file()}


def result(row: dict) -> str:
    """A row without its timing, as text (NaN equal to NaN)."""
    return json.dumps({k: v for k, v in row.items() if k not in TIMING}, sort_keys=True)


def refused_line(status: int, err: str, folder: Path) -> str:
    """The one line of a refused sweep, without the folder's own path."""
    lines = err.splitlines()
    assert status == 2 and len(lines) == 1 and "Traceback" not in err, (status, err)
    return lines[0].replace(str(folder), "DIR")


@pytest.fixture(scope="module")
def finished(fmu_dir, tmp_path_factory):
    """A finished two-run sweep, written under :data:`UMASK`."""
    folder = tmp_path_factory.mktemp("hostile-sweep") / "done"
    old = os.umask(UMASK)
    try:
        status = main(["sweep", *SWEEP, "--output", str(folder), "--build-dir", str(fmu_dir)])
    finally:
        os.umask(old)
    assert status == 0
    return folder


def test_every_file_of_a_sweep_follows_the_umask(finished):
    files = sorted(p for p in finished.rglob("*") if p.is_file())
    names = {str(p.relative_to(finished)) for p in files}
    assert {"manifest.json", "sweep.csv", "sweep.parquet", "rows/run-000000.json",
            "rows/run-000001.json", "runs/run-000000.csv"} <= names
    assert any(name.startswith("plots/") for name in names)
    modes = {str(p.relative_to(finished)): stat.S_IMODE(p.stat().st_mode) for p in files}
    assert modes == {name: 0o666 & ~UMASK for name in names}
    assert not [name for name in names if Path(name).name.startswith(".")]  # no temporaries


def test_a_seed_beyond_64_bits_is_refused_before_anything_runs(tmp_path, fmu_dir, capsys):
    folder = tmp_path / "seed"
    status, err = sweep(folder, "--seed", str(2**63), fmu_dir=fmu_dir, capsys=capsys)
    assert "--seed" in refused_line(status, err, folder)
    assert not folder.exists()                                   # nothing written


def test_the_largest_seed_is_kept_in_the_table(tmp_path, fmu_dir, capsys):
    folder = tmp_path / "seed"
    status = main(["sweep", "unicycle_tfl_circle", "--vary", "plant.y0=0.5", "--stop-time",
                   "1", "--workers", "1", "--no-progress", "--seed", str(MAX_SEED),
                   "--output", str(folder), "--build-dir", str(fmu_dir)])
    assert status == 0, capsys.readouterr().err
    assert read_table(folder).column("seed").to_pylist() == [MAX_SEED]


def _as_folder(path: Path) -> None:
    path.unlink()
    path.mkdir()
    (path / "mine.txt").write_text("kept")


HOSTILE = {
    "manifest holding a list": ("manifest.json",
                                lambda d: (d / "manifest.json").write_text("[1]\n")),
    "manifest holding a number": ("manifest.json",
                                  lambda d: (d / "manifest.json").write_text("7\n")),
    "row file that is a folder": ("rows/run-000001.json",
                                  lambda d: _as_folder(d / "rows" / "run-000001.json")),
    "table that is a folder": ("sweep.csv", lambda d: _as_folder(d / "sweep.csv")),
    "plot that is a folder": ("plots/metrics_vs_plant_y0.png",
                              lambda d: _as_folder(d / "plots" / "metrics_vs_plant_y0.png")),
    "rows that is a file": ("rows", lambda d: (shutil.rmtree(d / "rows"),
                                               (d / "rows").write_text("x"))),
}


@pytest.mark.parametrize("case", sorted(HOSTILE))
def test_a_malformed_file_is_refused_naming_it_with_nothing_run(finished, tmp_path, fmu_dir,
                                                                capsys, case):
    name, spoil = HOSTILE[case]
    folder = tmp_path / "copy"
    shutil.copytree(finished, folder)
    spoil(folder)
    before = snapshot(folder)
    status, err = sweep(folder, fmu_dir=fmu_dir, capsys=capsys)
    line = refused_line(status, err, folder)
    assert f"DIR: {name} " in line or f"DIR: its {name} " in line, line
    assert snapshot(folder) == before                  # nothing run again, nothing rewritten
    assert sorted(folder.rglob(".*")) == []            # no temporary left behind


@pytest.mark.parametrize("content", [
    "[1]\n",
    '{"run": 1, "plant.y0": 1.0}\n',                                   # no status
    '{"run": 1, "plant.y0": 1.0, "status": "ok", "warnings": "many"}\n',  # not the table's
])
def test_a_row_that_is_not_a_row_is_run_again(finished, tmp_path, fmu_dir, capsys, content):
    folder = tmp_path / "copy"
    shutil.copytree(finished, folder)
    (folder / "rows" / "run-000001.json").write_text(content)
    kept = {k: v for k, v in snapshot(folder).items() if k.endswith("run-000000.json")}
    status, err = sweep(folder, fmu_dir=fmu_dir, capsys=capsys)
    assert status == 0, err
    assert all(snapshot(folder)[k] == v for k, v in kept.items())   # run 0 not redone
    row = json.loads((folder / "rows" / "run-000001.json").read_text())
    first = json.loads((finished / "rows" / "run-000001.json").read_text())
    assert result(row) == result(first)                           # the same run, again
    with open(folder / "sweep.csv", newline="") as handle:
        assert [r["run"] for r in csv.DictReader(handle)] == ["0", "1"]
    assert read_table(folder).column("run").to_pylist() == [0, 1]


# -- one sweep at a time in a folder ---------------------------------------------------
def test_a_second_sweep_into_a_running_sweeps_folder_is_refused(tmp_path, fmu_dir, capsys):
    """The first sweep is stopped (SIGSTOP) once its first row is written, so the second
    certainly starts while the first holds the folder; nothing depends on timing."""
    folder = tmp_path / "shared"
    runs = ["--vary", "plant.y0=lin:0.2:1.8:8", "--stop-time", "1", "--workers", "1",
            "--no-progress"]
    first = subprocess.Popen([sys.executable, "-m", "pathfollow.cli", "sweep",
                              "unicycle_tfl_circle", *runs, "--output", str(folder),
                              "--build-dir", str(fmu_dir)],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 240
        while not list((folder / "rows").glob("run-*.json")):
            assert first.poll() is None and time.monotonic() < deadline, first.communicate()
            time.sleep(0.05)
        first.send_signal(signal.SIGSTOP)
        before = snapshot(folder)
        status = main(["sweep", "unicycle_tfl_circle", *runs, "--output", str(folder),
                       "--build-dir", str(fmu_dir)])
        line = refused_line(status, capsys.readouterr().err, folder)
        assert "DIR" in line
        assert snapshot(folder) == before                 # the refused sweep wrote nothing
    finally:
        first.send_signal(signal.SIGCONT)
    out, err = first.communicate(timeout=240)
    assert first.returncode == 0, err
    assert len(list((folder / "rows").glob("run-*.json"))) == 8
    table = read_table(folder)
    assert sorted(table.column("run").to_pylist()) == list(range(8))
