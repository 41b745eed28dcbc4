"""``pathfollow sweep``: rows against single runs, failures, resume, a Dask cluster, bad input.

Most sweeps run in-process through :func:`pathfollow.cli.main` on the
session's built FMUs (their workers are processes all the same); the
interrupt runs the command as a subprocess, as a user would press Ctrl-C.
The runs are short (2 s of ``unicycle_tfl_circle``) so the module stays
well under a minute.
"""
from __future__ import annotations

import csv
import dataclasses
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from pathfollow.cli import main
from pathfollow.metrics import compute_metrics
from pathfollow.results import read_csv
from pathfollow.scenarios import controller_path, open_target
from pathfollow.ssp.master import ReusableSimulation, RunOptions, simulate
import native_fmus
from pathfollow.sweep import SweepSettings, parse_vary, prepare, read_table
from pathfollow.sweep.engine import LocalBackend, execute
from pathfollow.sweep.specs import SpecError
from pathfollow.sweep.worker import Job, Task, _arm

pytestmark = pytest.mark.integration

SCENARIO = "unicycle_tfl_circle"
GRID = ["--vary", "plant.y0=0.5,1.5", "--vary", "controller.k1=-1,1,-2"]
"""Six runs; k1 = 1 does not stabilize the chain: the law refuses the first step."""
SHORT = ["--stop-time", "2"]


def sweep(*args: str, fmu_dir: Path, capsys) -> tuple[int, str, str]:
    status = main(["sweep", *args, "--build-dir", str(fmu_dir)])
    out, err = capsys.readouterr()
    return status, out, err


def rows_of(folder: Path) -> list[dict[str, str]]:
    with open(folder / "sweep.csv", newline="") as handle:
        return list(csv.DictReader(handle))


def snapshot(folder: Path) -> dict[str, tuple[bytes, int]]:
    return {str(p.relative_to(folder)): (p.read_bytes(), p.stat().st_mtime_ns)
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def grid(fmu_dir, tmp_path_factory):
    """The six-run grid, with its series kept and the progress bar drawn."""
    folder = tmp_path_factory.mktemp("sweep") / "grid"
    status = main(["sweep", SCENARIO, *GRID, *SHORT, "--keep-series", "--workers", "2",
                   "--output", str(folder), "--build-dir", str(fmu_dir)])
    return status, folder


def test_the_grid_is_one_row_per_run_in_run_order(grid):
    status, folder = grid
    assert status == 0
    rows = rows_of(folder)
    assert [r["run"] for r in rows] == ["0", "1", "2", "3", "4", "5"]
    assert [(r["plant.y0"], r["controller.k1"]) for r in rows] == [
        ("0.5", "-1.0"), ("0.5", "1.0"), ("0.5", "-2.0"),
        ("1.5", "-1.0"), ("1.5", "1.0"), ("1.5", "-2.0")]
    assert {r["seed"] for r in rows} == {"0"}
    assert [r["status"] for r in rows] == ["ok", "discarded", "ok"] * 2
    table = read_table(folder)
    assert table.num_rows == 6
    assert table.column("controller.k1").to_pylist() == [-1.0, 1.0, -2.0] * 2
    assert table.column("path_error_max").to_pylist()[0] == float(rows[0]["path_error_max"])
    for name in ("metrics_vs_plant_y0.png", "metrics_vs_controller_k1.png",
                 "map_plant_y0_controller_k1_settling_time.png"):
        assert (folder / "plots" / name).stat().st_size > 5_000, name
    assert sorted(p.name for p in (folder / "rows").iterdir()) == [
        f"run-{i:06d}.json" for i in range(6)]


def test_a_refused_run_is_recorded_and_the_sweep_goes_on(grid):
    _, folder = grid
    refused = rows_of(folder)[1]
    assert refused["status"] == "discarded" and refused["ended_early"] == "true"
    assert "k1 = 1" in refused["message"] and "stabilize" in refused["message"]
    assert float(refused["end_time"]) == 0.0
    assert (folder / "runs" / "run-000001.csv").is_file()   # its one row, kept too


@pytest.mark.parametrize("index, y0, k1", [(0, "0.5", "-1"), (5, "1.5", "-2")])
def test_a_run_of_the_sweep_is_the_run_of_pathfollow_run(grid, fmu_dir, tmp_path, capsys,
                                                          index, y0, k1):
    """Same rows bit for bit (the kept series is the run's CSV), same metrics."""
    _, folder = grid
    single = tmp_path / "single.csv"
    status = main(["run", SCENARIO, *SHORT, "--set", f"plant.y0={y0}", "--set",
                   f"controller.k1={k1}", "--output", str(single), "--build-dir", str(fmu_dir)])
    capsys.readouterr()
    assert status == 0
    assert (folder / "runs" / f"run-{index:06d}.csv").read_bytes() == single.read_bytes()
    columns, data = read_csv(single)
    col = {name: data[:, k] for k, name in enumerate(columns)}
    with open_target(SCENARIO, fmu_dir) as target:
        path = controller_path(target, {("controller", "k1"): k1})
    m = compute_metrics(col["time"], col["plant.px"], col["plant.py"], col["controller.v"],
                        col["controller.omega"], path, settle_time=1.0)
    row = rows_of(folder)[index]
    expected = {"path_error_rms": m.path_error_rms, "path_error_max": m.path_error_max,
                "time_below_0.01": m.time_below(1e-2), "time_below_0.001": m.time_below(1e-3),
                "omega_variation": m.omega_variation, "max_abs_v": m.max_abs_v,
                "max_abs_omega": m.max_abs_omega, "settle_time": 1.0, "end_time": 2.0,
                "max_abs_xi": max(np.max(np.abs(col["controller.xi1"])),
                                  np.max(np.abs(col["controller.xi2"])))}
    for name, value in expected.items():
        got = float(row[name])
        assert got == value or (math.isnan(got) and math.isnan(value)), name
    assert row["speed_error_rms"] == ""  # a fixed-speed law has no speed reference


def test_the_progress_bar_counts_runs_and_failures(fmu_dir, tmp_path, capsys):
    status, out, err = sweep(SCENARIO, "--vary", "controller.k1=-1,1", *SHORT, "--workers",
                             "1", "--output", str(tmp_path / "s"), fmu_dir=fmu_dir,
                             capsys=capsys)
    assert status == 0
    assert "2/2" in err and "failed=1" in err and ("run/s" in err or "s/run" in err)
    assert out.splitlines()[0].startswith("2 of 2 runs finished (1 discarded, 1 ok)")


def test_rerunning_the_same_sweep_runs_only_what_is_missing(grid, fmu_dir, tmp_path, capsys):
    _, folder = grid
    copy = tmp_path / "grid"
    shutil.copytree(folder, copy)
    for index in (2, 4):  # as if the sweep had been stopped before these finished
        (copy / "rows" / f"run-{index:06d}.json").unlink()
    kept = {k: v for k, v in snapshot(copy).items() if k.startswith("rows/")}
    status, out, err = sweep(SCENARIO, *GRID, *SHORT, "--keep-series", "--output", str(copy),
                             "--no-progress", fmu_dir=fmu_dir, capsys=capsys)
    assert status == 0, err
    assert "6 runs, 4 finished before, 2 to run" in err
    assert out.splitlines()[0].startswith("6 of 6 runs finished") and "; 2 in " in out
    after = snapshot(copy)
    assert all(after[name] == value for name, value in kept.items())  # not redone
    again = [{k: v for k, v in r.items() if k not in _DIAGNOSTICS} for r in rows_of(copy)]
    first = [{k: v for k, v in r.items() if k not in _DIAGNOSTICS} for r in rows_of(folder)]
    assert again == first


_DIAGNOSTICS = {"elapsed_s", "sim_s", "metrics_s", "worker", "worker_maxrss_mb"}


def test_an_interrupted_sweep_keeps_its_runs_and_resumes(fmu_dir, tmp_path, capsys):
    """SIGINT to the command: exit 130, finished rows kept, the rerun does the rest."""
    folder = tmp_path / "stopped"
    args = [SCENARIO, "--vary", "plant.y0=lin:0.2:1.8:16", "--stop-time", "6", "--workers",
            "2", "--no-progress", "--output", str(folder), "--build-dir", str(fmu_dir)]
    process = subprocess.Popen([sys.executable, "-m", "pathfollow.cli", "sweep", *args],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    rows = folder / "rows"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and process.poll() is None:
        if rows.is_dir() and len(list(rows.glob("run-*.json"))) >= 2:
            break
        time.sleep(0.02)
    process.send_signal(signal.SIGINT)
    out, err = process.communicate(timeout=60)
    kept = sorted(p.name for p in rows.glob("run-*.json"))
    assert process.returncode == 130, err
    assert 2 <= len(kept) < 16
    assert "interrupted (SIGINT)" in err.strip().splitlines()[-1]
    assert len(rows_of(folder)) == len(kept)            # the table of the runs kept
    before = {name: (rows / name).stat().st_mtime_ns for name in kept}
    status, out, err = sweep(*args[:-2], fmu_dir=fmu_dir, capsys=capsys)
    assert status == 0, err
    assert f"; {16 - len(kept)} in " in out
    assert {name: (rows / name).stat().st_mtime_ns for name in kept} == before
    assert [r["run"] for r in rows_of(folder)] == [str(i) for i in range(16)]


def test_the_same_sweep_on_a_local_dask_cluster(grid, fmu_dir, tmp_path, capsys):
    from distributed import LocalCluster

    _, local = grid
    folder = tmp_path / "dask"
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        status, out, err = sweep(SCENARIO, *GRID, *SHORT, "--scheduler",
                                 cluster.scheduler_address, "--no-progress", "--output",
                                 str(folder), fmu_dir=fmu_dir, capsys=capsys)
    assert status == 0, err
    assert "on 2 workers" in out
    strip = lambda rows: [{k: v for k, v in r.items() if k not in _DIAGNOSTICS}  # noqa: E731
                          for r in rows]
    assert strip(rows_of(folder)) == strip(rows_of(local))
    assert len({r["worker"] for r in rows_of(folder)}) == 2


def test_a_scheduler_that_does_not_answer_is_refused_within_10_s(fmu_dir, tmp_path, capsys):
    with socket.socket() as probe:  # a loopback port nobody listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    started = time.monotonic()
    status, out, err = sweep(SCENARIO, *GRID, *SHORT, "--scheduler", f"tcp://127.0.0.1:{port}",
                             "--output", str(tmp_path / "s"), fmu_dir=fmu_dir, capsys=capsys)
    assert time.monotonic() - started < 10
    assert status == 2 and len(err.strip().splitlines()) == 1 and "--scheduler" in err
    assert not (tmp_path / "s").exists()


BAD = {
    "unknown parameter": ["--vary", "plant.nope=1,2"],
    "unknown component": ["--vary", "robot.y0=1,2"],
    "empty range": ["--vary", "plant.y0=lin:0:1:0"],
    "zero samples": ["--vary", "plant.y0=uniform:0:1", "--samples", "0"],
    "malformed spec": ["--vary", "plant.y0=lin:0:1"],
    "unknown range": ["--vary", "plant.y0=normal:0:1"],
    "not a number": ["--vary", "plant.y0=1_0,2"],
    "continuous range without samples": ["--vary", "plant.y0=uniform:0:1"],
    "a connected input": ["--vary", "plant.v=1,2"],
    "varied and set": ["--vary", "plant.y0=1,2", "--set", "plant.y0=1"],
    "workers and scheduler": ["--vary", "plant.y0=1,2", "--workers", "2", "--scheduler",
                              "tcp://127.0.0.1:1"],
    "no workers": ["--vary", "plant.y0=1,2", "--workers", "0"],
    "timeout of 0": ["--vary", "plant.y0=1,2", "--timeout", "0"],
    "settle time after the stop": ["--vary", "plant.y0=1,2", "--settle-time", "5"],
    "a step below the resolution": ["--vary", "master.step_size=0,0.01"],
    "unknown metric": ["--vary", "plant.y0=1,2", "--metric", "speed"],
    "bad --set": ["--vary", "plant.y0=1,2", "--set", "controller.k1=soft"],
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_exits_2_with_one_line_and_writes_nothing(fmu_dir, tmp_path, capsys, case):
    status, out, err = sweep(SCENARIO, *BAD[case], *SHORT, "--output", str(tmp_path / "s"),
                             fmu_dir=fmu_dir, capsys=capsys)
    assert status == 2
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert out == "" and not (tmp_path / "s").exists()


def test_a_folder_of_another_sweep_is_refused_and_left_alone(grid, fmu_dir, tmp_path, capsys):
    _, folder = grid
    copy = tmp_path / "grid"
    shutil.copytree(folder, copy)
    before = snapshot(copy)
    for other in (["--vary", "plant.y0=0.5,1.6", "--vary", "controller.k1=-1,1,-2", *SHORT],
                  [*GRID, "--stop-time", "3"], [*GRID, *SHORT]):  # the last: no --keep-series
        status, out, err = sweep(SCENARIO, *other, "--output", str(copy), fmu_dir=fmu_dir,
                                 capsys=capsys)
        assert status == 2 and len(err.strip().splitlines()) == 1, err
    status, out, err = sweep("unicycle_tfl_line", *GRID, *SHORT, "--output", str(copy),
                             fmu_dir=fmu_dir, capsys=capsys)
    assert status == 2 and "another sweep" in err
    assert snapshot(copy) == before


def test_a_run_past_its_timeout_is_recorded_as_a_timeout(fmu_dir, tmp_path, capsys):
    status, out, err = sweep(SCENARIO, "--vary", "plant.y0=0.5,1.5", "--stop-time", "400",
                             "--timeout", "1.5", "--no-progress", "--output",
                             str(tmp_path / "s"), fmu_dir=fmu_dir, capsys=capsys)
    assert status == 0, err
    rows = rows_of(tmp_path / "s")
    assert [r["status"] for r in rows] == ["timeout", "timeout"]
    assert all(float(r["end_time"]) < 400 and "longer than 1.5 s" in r["message"]
               for r in rows)
    assert all(float(r["sim_s"]) < 2.5 for r in rows)  # stopped at the timeout


def test_a_sampled_sweep_of_an_exported_native_ssp(fmu_dir, tmp_path, capsys):
    native = tmp_path / "native.ssp"
    assert main(["export", SCENARIO, "--output", str(native), "--build-dir", str(fmu_dir)]) == 0
    capsys.readouterr()
    status, out, err = sweep(str(native), "--vary", "plant.y0=uniform:0.5:1.5", "--vary",
                             "master.step_size=0.01,0.02", "--samples", "4", "--seed", "7",
                             *SHORT, "--no-progress", "--output", str(tmp_path / "s"),
                             fmu_dir=fmu_dir, capsys=capsys)
    assert status == 0, err
    rows = rows_of(tmp_path / "s")
    assert [r["status"] for r in rows] == ["ok"] * 4 and {r["seed"] for r in rows} == {"7"}
    assert sorted(float(r["plant.y0"]) // 0.25 for r in rows) == [2.0, 3.0, 4.0, 5.0]  # LHS
    assert all(float(r["path_error_rms"]) > 0 for r in rows)



def test_a_native_sweep_runs_the_export_it_keeps_and_resumes(fmu_dir, tmp_path, capsys):
    """--native: the runs are those of the exported .ssp the folder keeps (the kept series
    are its CSVs byte for byte), and the same command again finds every run done."""
    folder = tmp_path / "s"
    args = [SCENARIO, "--native", "--vary", "plant.y0=0.5,1.5", "--set", "controller.k1=-2",
            *SHORT, "--keep-series", "--workers", "1", "--no-progress", "--output", str(folder)]
    status, out, err = sweep(*args, fmu_dir=fmu_dir, capsys=capsys)
    assert status == 0, err
    rows = rows_of(folder)
    assert [(r["status"], float(r["plant.y0"])) for r in rows] == [("ok", 0.5), ("ok", 1.5)]
    assert all(float(r["path_error_rms"]) > 0 for r in rows)
    exported = folder / "native.ssp"
    with open_target(str(exported), fmu_dir) as target:
        for component in ("plant", "controller"):
            with zipfile.ZipFile(target.fmus[component]) as fmu:
                assert "sources/model.c" in fmu.namelist()  # a native FMU, C inside
    for index, y0 in enumerate(("0.5", "1.5")):
        single = tmp_path / f"single{index}.csv"
        assert main(["run", str(exported), "--set", f"plant.y0={y0}", *SHORT, "--output",
                     str(single), "--build-dir", str(fmu_dir)]) == 0
        assert (folder / "runs" / f"run-{index:06d}.csv").read_bytes() == single.read_bytes()
    capsys.readouterr()
    kept = snapshot(folder)
    status, out, err = sweep(*args, fmu_dir=fmu_dir, capsys=capsys)
    assert status == 0, err
    after = snapshot(folder)  # the same export again: resumed, nothing run anew
    assert all(after[name] == kept[name] for name in kept if name.startswith(("rows/", "runs/")))


def test_a_native_sweep_refuses_to_vary_what_the_export_fixes(fmu_dir, tmp_path, capsys):
    status, out, err = sweep(SCENARIO, "--native", "--vary", "controller.path_x=cos(l),sin(l)",
                             *SHORT, "--output", str(tmp_path / "s"), fmu_dir=fmu_dir,
                             capsys=capsys)
    assert status == 2
    assert len(err.splitlines()) == 1 and "controller.path_x" in err and "--native" in err
    assert not (tmp_path / "s").exists()


# -- a worker's start-up: not the run's, bounded all the same -----------------------------

def _slowly_loading_system(folder: Path, c_fmus, load_seconds: int) -> Path:
    """``counter_gain.ssd`` of the C test FMUs, Counter's library ``load_seconds`` to load."""
    resources = folder / "resources"
    resources.mkdir(parents=True)
    native_fmus.build_fmu("Counter", resources, native_fmus.require_compiler(),
                          load_seconds=load_seconds)
    shutil.copy(c_fmus["Gain"], resources)
    ssd = folder / "counter_gain.ssd"
    shutil.copy(Path(__file__).resolve().parents[1] / "data" / "ssd" / ssd.name, ssd)
    return ssd


def test_a_workers_start_up_does_not_count_against_the_runs_timeout(fmu_dir, c_fmus, tmp_path,
                                                                     capsys):
    """Counter's library sleeps 2 s while a process loads it (once per worker); a run takes
    milliseconds. Under --timeout 1, shorter than the start-up and a run together, every
    run finishes: the first one too, whose worker started up before its clock started."""
    ssd = _slowly_loading_system(tmp_path / "system", c_fmus, load_seconds=2)
    status, out, err = sweep(str(ssd), "--vary", "gain.k=1,2,3", "--timeout", "1",
                             "--workers", "1", "--no-progress", "--output", str(tmp_path / "s"),
                             fmu_dir=fmu_dir, capsys=capsys)
    assert status == 0, err
    rows = rows_of(tmp_path / "s")
    assert [r["status"] for r in rows] == ["ok"] * 3
    assert all(float(r["end_time"]) == 0.5 for r in rows)
    assert len({r["worker"] for r in rows}) == 1  # one worker: one start-up, before run 0


def test_a_start_up_that_hangs_is_ended_at_its_bound_and_ends_the_sweep(c_fmus, tmp_path):
    """Counter's library takes 600 s to load: with a start-up bound of 2 s the worker is
    ended and the sweep stops with every run missing (none is to blame, none is re-run
    alone), long before the library would have loaded; no --timeout is needed for it."""
    ssd = _slowly_loading_system(tmp_path / "system", c_fmus, load_seconds=600)
    prepared = prepare(str(ssd), SweepSettings(dimensions=parse_vary(["gain.k=1,2,3,4"])))
    assert prepared.job.settings.timeout is None
    job = Job.of(prepared.job.payload,
                 dataclasses.replace(prepared.job.settings, startup_timeout=2.0))
    rows: list[dict] = []
    backend = LocalBackend(job, 2)
    began = time.monotonic()
    try:
        outcome = execute(backend, [Task(i, ((("gain", "k"), str(i)),)) for i in range(4)],
                          rows.append, progress=False)
    finally:
        backend.close()
    assert time.monotonic() - began < 120  # the bound's 2 s and the workers' own start
    assert rows == [] and outcome.finished == 0 and outcome.signum is None
    assert outcome.lost is not None and backend.restarts == 0


# -- the execution engine, with jobs that misbehave -------------------------------------

class _Misbehaving:
    """A job whose run ``crash`` kills its worker and run ``hang`` never returns."""

    def __init__(self, crash: int | None = None, hang: int | None = None) -> None:
        self.crash, self.hang = crash, hang

    def __call__(self, task: Task) -> dict:
        if task.index == self.crash:
            os._exit(3)
        if task.index == self.hang:
            _arm(task.index, 0.1, time.monotonic())  # the watchdog of a 0.1 s timeout
            time.sleep(60)
        time.sleep(0.05)
        return {"run": task.index, "status": "ok", "message": "", "ended_early": False,
                "worker": os.getpid()}


@pytest.mark.parametrize("job, status", [(_Misbehaving(crash=2), "crashed"),
                                         (_Misbehaving(hang=2), "timeout")])
def test_a_dying_worker_is_replaced_and_only_its_run_is_blamed(job, status):
    rows: list[dict] = []
    backend = LocalBackend(job, 2)
    try:
        outcome = execute(backend, [Task(i, ()) for i in range(6)], rows.append,
                          progress=False)
    finally:
        backend.close()
    by_index = {row["run"]: row for row in rows}
    assert sorted(by_index) == list(range(6)) and outcome.finished == 6
    assert by_index[2]["status"] == status and by_index[2]["ended_early"]
    assert [by_index[i]["status"] for i in (0, 1, 3, 4, 5)] == ["ok"] * 5
    assert backend.restarts >= 1  # a new executor, new worker processes


# -- the master's reusable simulation, on the real FMUs ---------------------------------

def test_a_reusable_simulation_runs_as_fresh_simulations_do(fmu_dir):
    sets = [{("plant", "y0"): "0.5"}, {("controller", "k1"): "1"}, {("plant", "y0"): "1.5"},
            {("plant", "y0"): "0.5"}]
    with open_target(SCENARIO, fmu_dir) as target:
        fresh = [simulate(target.system, target.fmus, RunOptions(stop_time=1.0, overrides=s))
                 for s in sets]
        with ReusableSimulation(target.system, target.fmus) as reused:
            again = [reused.run(RunOptions(stop_time=1.0, overrides=s)) for s in sets]
    for a, b in zip(fresh, again):
        assert a.columns == b.columns and np.array_equal(a.rows, b.rows)
        assert a.error == b.error
        assert [r.message for r in a.log] == [r.message for r in b.log]
    assert again[1].error and "k1 = 1" in again[1].error and len(again[1].rows) == 1


def test_a_stepping_order_the_master_does_not_know_is_refused_not_run_as_gauss_seidel():
    """The master steps every mode but ``jacobi`` as gauss-seidel: a sweep given
    another text (here a capitalised one) is refused before anything runs."""
    settings = SweepSettings(dimensions=parse_vary(["plant.y0=0.5,1.5"]),
                             mode="Jacobi")
    with pytest.raises(SpecError):
        prepare(SCENARIO, settings)
