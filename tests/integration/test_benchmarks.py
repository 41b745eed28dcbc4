"""Smoke runs of every benchmark script at its tiny size.

Each benchmark runs as a subprocess with its tiny option against the
session's built FMUs; the test asserts exit status 0, that it printed its
tables, and the figures that are not timings (the engines that compute the
same loop agree). Nothing asserts a speed. The scripts run concurrently
(each is one Python process), so the whole module takes about as long as
the slowest of them.

A script killed by a signal fails its test; the scripts run with
PYTHONFAULTHANDLER, so a crash leaves every thread's stack in the failure.
(bench_native once died so on CI, in a native FMU's logging from
``fmi_call_floor``: the master had left fmpy's process-wide logger pointer
on a freed callback; ``tests/integration/test_fmi_logger.py`` pins the fix.)
"""
from __future__ import annotations

import math
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"
TIMEOUT = 300  # s, for all of them together

ENV = {**os.environ, "PYTHONFAULTHANDLER": "1"}  # a crash prints every thread's stack

RUNS = {
    "bench_container": ["--quick", "--build-dir", "{fmus}"],
    "bench_dtfl": ["--quick", "--build-dir", "{fmus}"],
    "bench_hold": ["--quick", "--build-dir", "{fmus}"],
    "bench_expression_budget": ["--quick"],
    "bench_master": ["--quick", "--build-dir", "{fmus}"],
    "bench_native": ["--quick", "--build-dir", "{fmus}"],
    "bench_sweep": ["--quick", "--build-dir", "{fmus}"],
    "bench_implicit_forms": ["--quick"],
    "scenario_table": ["--stop-time", "1", "--build-dir", "{fmus}", "unicycle_tfl_circle"],
    "chapter5_tables": ["--samples", "401"],
    "robustness_study": ["--quick", "--build-dir", "{fmus}", "--out", "{work}/robustness"],
    "trailer_neglected_term": ["--quick", "--out", "{work}"],
    "trailer_runs": ["--quick", "--build-dir", "{fmus}"],
    "bench_waypoints": ["--quick", "--build-dir", "{fmus}"],
}


@pytest.fixture(scope="module")
def runs(fmu_dir, tmp_path_factory) -> dict[str, subprocess.CompletedProcess]:
    """Every benchmark's finished process, all started at once."""
    work = tmp_path_factory.mktemp("benchmarks")
    started = {}
    for name, options in RUNS.items():
        command = [sys.executable, str(BENCHMARKS / f"{name}.py"),
                   *(o.format(fmus=fmu_dir, work=work) for o in options)]
        started[name] = (command, subprocess.Popen(command, cwd=work, stdout=subprocess.PIPE,
                                                   stderr=subprocess.PIPE, text=True, env=ENV))
    done = {}
    try:
        for name, (command, proc) in started.items():
            out, err = proc.communicate(timeout=TIMEOUT)
            done[name] = subprocess.CompletedProcess(command, proc.returncode, out, err)
    finally:
        for _, proc in started.values():
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
    return done


def finished(runs, name: str) -> str:
    run = runs[name]
    assert run.returncode == 0, f"{name} exited {run.returncode}:\n{run.stderr[-3000:]}"
    assert "Traceback" not in run.stderr
    return run.stdout


def test_every_benchmark_script_has_a_smoke_run():
    assert sorted(p.stem for p in BENCHMARKS.glob("*.py")) == sorted(RUNS)


def test_bench_native(runs):
    out = finished(runs, "bench_native")
    for scenario in ("car_dtfl_sine", "unicycle_tfl_circle"):
        row = re.search(rf"^\| {scenario} \| ([\d.]+) \| ([\d.]+) \| ([\d.]+) \| ([\d.]+) \|",
                        out, re.M)
        assert row, scenario
        assert all(float(v) > 0 for v in row.groups())


def test_bench_container(runs):
    out = finished(runs, "bench_container")
    for scenario in ("car_dtfl_sine", "unicycle_tfl_circle"):
        # the quick run's differences of two short runs on a loaded machine: any sign
        assert re.search(rf"^{scenario} +[\d.-]+ us +[\d.-]+ us +[\d.-]+ us", out, re.M), scenario
        assert re.search(rf"^{scenario} .* ([\d.]+) runs/s per core", out, re.M), scenario


def test_bench_sweep(runs):
    out = finished(runs, "bench_sweep")
    for label in ("python | 1", "python | 2", "python dask | 2"):
        row = re.search(rf"^\| {re.escape(label)} \| ([\d.]+) \| ([\d.]+) \| ([\d.]+) \|", out,
                        re.M)
        assert row, label
        assert all(float(v) > 0 for v in row.groups())
    assert re.search(r"^SPEEDUP python 2 workers / 1: steady [\d.]+x, total [\d.]+x", out, re.M)
    assert re.search(r"^OVERHEAD per run in a 1-worker sweep [\d.]+ s vs `pathfollow run`", out,
                     re.M)
    assert re.search(r"^DASK LocalCluster 2 workers: steady [\d.]+ runs/s", out, re.M)


def test_bench_hold(runs):
    """Every scheme's row with a finite error at both steps; the average hold 5 times
    below zoh or more; a cost row per engine."""
    out = finished(runs, "bench_hold")
    rows = {}
    for line in out.splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if len(cells) == 6 and cells[1] in ("gauss-seidel", "jacobi"):
            rows[tuple(cells[:3])] = [float(c) for c in cells[3:5]]
    assert len(rows) == 2 * 9, sorted(rows)
    for case in ("unicycle_tfl_sine", "car_dtfl_sine"):
        zoh = rows[(case, "gauss-seidel", "zoh")]
        average = rows[(case, "gauss-seidel", "average")]
        assert all(5 * a < z for a, z in zip(average, zoh)), (case, average, zoh)
        assert rows[(case, "jacobi", "average-delayed")] == average
    assert re.search(r"^\| unicycle_tfl_sine \| Python \|( \d+ \|){6}$", out, re.M)
    assert re.search(r"^\| unicycle_tfl_sine \| native \| [\d.]+ \| - \| [\d.]+ \|", out, re.M)


def test_bench_dtfl(runs):
    out = finished(runs, "bench_dtfl")
    for section in ("1. Controller set-up", "import split", "construction phases",
                    "built FMU, cold", "2. Controller time per step",
                    "3. Where evaluate's time goes", "top functions by own time", "4. Targets"):
        assert section in out, section
    assert re.search(r"^  quartic +CarDTFL\.evaluate +[\d.]+", out, re.M)
    assert re.search(r"^  quartic +built FMU \(fmpy C calls\) +[\d.]+", out, re.M)
    for phase in ("Path(...)", "lambdify", "projection", "lambdified law"):
        assert re.search(rf"^  {re.escape(phase)} +[\d.e+-]+ \(\d+ %\)", out, re.M), phase
    # the built FMU fed the recorded states reproduces the in-process loop
    gap = re.search(r"outputs against the recorded loop's, max \|difference\|: quartic (\S+)",
                    out)
    assert gap and float(gap.group(1)) < 1e-9, gap


def test_bench_expression_budget(runs):
    """Every hostile expression of the catalogue refused, naming its parameter."""
    out = finished(runs, "bench_expression_budget")
    assert "== 1. Refusals of hostile expressions ==" in out
    rows = [line.split(" | ") for line in out.splitlines()
            if line.startswith("| ") and not line.startswith(("| case", "| ---"))]
    assert len(rows) >= 20
    for row in rows:
        parameter, exception, message = row[1], row[5], row[7]
        assert exception == "ExpressionError", row
        assert message.startswith(f"{parameter}: "), row
    assert re.search(r"^slowest refusal: [\d.]+ s$", out, re.M)


def test_bench_master(runs):
    out = finished(runs, "bench_master")
    for engine in ("our master, gauss-seidel", "our master, jacobi", "fmpy simulate_ssp",
                   "ecos, step() + get_real", "in-process loop (floor)"):
        assert re.search(rf"^{re.escape(engine)} +[\d.]+ +[\d.]+", out, re.M), engine
    assert "HEADLINE our master per step / simulate_ssp per step" in out
    same = re.search(r"floor vs our gauss-seidel (\S+); ecos vs our jacobi (\S+);", out)
    assert same, out
    assert float(same.group(1)) < 1e-9 and float(same.group(2)) < 1e-9


def test_bench_implicit_forms(runs):
    out = finished(runs, "bench_implicit_forms")
    assert "| curve | form | pieces |" in out
    rows = [line for line in out.splitlines() if line.startswith("| sine |")]
    assert [row.split("|")[2].strip() for row in rows] == ["distance", "chebyshev"]
    assert all(row.count("|") == 17 for row in rows), rows  # no failed form


def test_scenario_table(runs):
    out = finished(runs, "scenario_table")
    assert "| scenario | distance < 1e-3 after |" in out
    assert re.search(r"^\| `unicycle_tfl_circle` \| .* \|$", out, re.M)


def test_chapter5_tables(runs):
    out = finished(runs, "chapter5_tables")
    assert "== Tables 5.1-5.9" in out and "== Methods side by side ==" in out
    assert re.search(r"^Table 5\.1: curve \(5\.8\)", out, re.M)
    assert re.search(r"^   1  \[ 0\.0000,  6\.2832\] +0\.24160 +14 +0\.2416 +14  =$", out, re.M)


def test_trailer_neglected_term(runs):
    """The symbolic facts of docs/trailer.md, as the script checks them."""
    out = finished(runs, "trailer_neglected_term")
    for fact in ("L_g L_f^2 alpha == c(x) L_f alpha, c = -(v/l) sec^2 x4 tan(x3-x5): True",
                 "det D(4.18) (pi row first) == 0 identically, for any s and q: True"):
        assert fact in out, fact
    assert "locally exponentially stable" in out


def test_trailer_runs(runs):
    out = finished(runs, "trailer_runs")
    rows = [line for line in out.splitlines() if line.startswith("| ATFL x01 |")
            or line.startswith("| ADTFL x01 |")]
    assert len(rows) == 2, out
    assert all(float(r.split("|")[2]) < 1e-3 for r in rows), rows  # on the circle


def test_robustness_study(runs):
    """Measured beside predicted on the circle and the sinusoids, the closed-form offsets, the
    thesis's qualitative result, Fig. 3.9 and the Markdown table written."""
    out = finished(runs, "robustness_study")
    for scenario in ("car_tfl_circle", "car_tfl_sine", "car_dtfl_sine"):
        assert f": `{scenario}`" in out, scenario
    assert out.count("Thesis's qualitative result (3.6):") == 3
    assert out.count("| delta | status | max \\|xi\\| (t >= Ts) |") == 3
    assert "residual |PA + A^T P + I| = " in out
    circle = out.split(": `car_tfl_sine`")[0]
    rows = {line.split(" | ")[0][2:]: line.split(" | ") for line in circle.splitlines()
            if re.match(r"^\| [\d.]+ \| ", line)}
    assert sorted(rows, key=float) == ["0", "0.002", "0.1", "0.5", "1", "50"]
    assert rows["0.002"][9] == "yes"  # the lemma applies to the tiny error, not the thesis's
    assert all(rows[d][9].startswith("no: (3.37) fails") for d in ("0.1", "0.5", "1", "50"))
    for delta in ("0.1", "0.5"):  # closed-form d, measured d, |diff|
        assert float(rows[delta][12]) < 1e-8, rows[delta]
    assert rows["50"][1] == "growing"
    work = Path(runs["robustness_study"].args[-1])
    for scenario in ("car_tfl_circle", "car_tfl_sine", "car_dtfl_sine"):
        assert (work / f"figure_3_9_{scenario}.png").stat().st_size > 10_000
    assert "Thesis's qualitative result" in (work / "robustness.md").read_text()


def test_bench_waypoints(runs):
    """The spline's error falls as points are added; on a line's points the robot stays on
    the line to rounding (the spline is the line)."""
    out = finished(runs, "bench_waypoints")
    fits = [float(v) for v in re.findall(r"^\| ellipse \(closed\) \| \d+ \| ([\d.e+-]+) \|",
                                         out, re.M)]
    assert len(fits) == 2 and fits[1] < fits[0] / 10
    line = re.search(r"^\| a line of .* \| ([\d.e+-]+) \| ([\d.e+-]+) \| ([\d.e+-]+) \|$",
                     out, re.M)
    assert line and max(float(v) for v in line.groups()) < 1e-12
    # The native figure is printed, whatever it is: in the quick run it is the difference of
    # two single whole-process runs, 18,000 steps of a few microseconds apart, which the
    # noise of a loaded machine can make negative (a time, not what this test checks).
    native = re.search(r"^\| 100 points \| [\d.]+ \| \d+ \| (-?[\d.]+) \|$", out, re.M)
    assert native and math.isfinite(float(native.group(1)))
