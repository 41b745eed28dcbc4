"""Throughput of ``pathfollow sweep``: workers, speed-up, per-run overhead, memory, Dask.

Usage::

    python benchmarks/bench_sweep.py [--runs 24] [--stop-time 20] [--scenario NAME]
                                     [--native] [--build-dir DIR] [--quick]

One sweep of ``--runs`` runs of ``--scenario`` (default ``unicycle_tfl_circle``,
20 s at h = 0.01; the start ``plant.y0`` varied over ``lin:0.5:1.5:RUNS``, so
every run converges and every run differs) is timed:

1. **Reference**: one ``pathfollow run`` of the scenario as a command (a new
   process, as a user runs it; median of 3) and, in one warm process, the
   parts of a run: the co-simulation (``simulate``, median of 3) and the
   metrics a sweep computes for its row (:func:`pathfollow.sweep.measure`).
2. **Local workers**: the sweep with 1 and with 2 worker processes
   (:func:`pathfollow.sweep.run_sweep`, into a fresh folder each; the
   fastest of ``--repeat``, as the machines are shared). ``total``
   is the call's wall time (start-up of the workers, the first run's cold
   FMU load and law set-up, the table and plots included); ``steady`` is
   the rate from the first finished row to the last, the throughput of a
   long sweep. The speed-up is 2 workers over 1, steady and total.
3. **Overhead per run** inside the sweep (1 worker, steady: wall time per
   run) against the single ``pathfollow run`` (target: < 20 % more), and
   against the in-process simulate + metrics of one run (what the sweep's
   machinery adds: IPC, the row file, the worker's bookkeeping).
4. **Memory per worker**: the largest ``ru_maxrss`` a worker reported.
   Beside it, how busy the workers were (between a worker's first and last
   row, the share of the time it was running a run: the engine keeps them
   fed if this is near 100 %) and the machine's busy cores during the sweep
   (/proc/stat: well above the worker count means other processes competed).
5. **Dask**: the same sweep on a ``LocalCluster(n_workers=2, processes=True)``
   on loopback through ``--scheduler`` (cluster start-up timed apart).
6. With ``--native``, the same sweep with ``pathfollow sweep --native`` (the
   scenario exported once as native FMUs, each run stepping C code in our
   master).
7. Runs per second per core: the steady rate over the number of workers
   (one worker process per core), for each kind of FMUs.

The machines are shared 2-core VMs: timings move by 10-30 % between runs
(the load average is printed before and after). This is a script, not a
test; ``--quick`` (4 runs of 2 s) is the smoke run of the test suite.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from pathfollow.cli import end_process
from pathfollow.metrics import default_settle_time
from pathfollow.scenarios import controller_path, controller_speed_ref, open_target
from pathfollow.ssp.master import RunOptions, simulate
from pathfollow.sweep import SweepSettings, measure, parse_vary, run_sweep


def _load() -> str:
    return ", ".join(f"{v:.2f}" for v in os.getloadavg())


def _cpu() -> tuple[int, int]:
    """(busy, total) jiffies of the whole machine, from /proc/stat."""
    with open("/proc/stat") as handle:
        values = [int(v) for v in handle.readline().split()[1:]]
    idle = values[3] + values[4]
    return sum(values) - idle, sum(values)


def reference(scenario: str, stop: float, build_dir: Path | None, work: Path,
              repeat: int) -> dict[str, float]:
    """One ``pathfollow run`` as a command; simulate and metrics in-process (warm)."""
    command = [sys.executable, "-m", "pathfollow.cli", "run", scenario, "--stop-time",
               str(stop), "--output", str(work / "single.csv")]
    if build_dir is not None:
        command += ["--build-dir", str(build_dir)]
    walls = []
    for _ in range(repeat):
        started = time.perf_counter()
        subprocess.run(command, check=True, capture_output=True, cwd=work)
        walls.append(time.perf_counter() - started)
    sims, metrics = [], []
    with (open_target(scenario) if build_dir is None else open_target(scenario, build_dir)) \
            as target:
        path = controller_path(target, {})
        speed_ref = controller_speed_ref(target, {})
        for k in range(repeat + 1):
            started = time.perf_counter()
            result = simulate(target.system, target.fmus, RunOptions(stop_time=stop))
            middle = time.perf_counter()
            measure(result, path, speed_ref, default_settle_time(result.column("time")))
            done = time.perf_counter()
            if k:  # the first is the warm-up (imports, caches)
                sims.append(middle - started)
                metrics.append(done - middle)
    return {"command": statistics.median(walls), "simulate": statistics.median(sims),
            "metrics": statistics.median(metrics)}


def sweep(target: str, runs: int, stop: float, build_dir: Path | None, work: Path,
          label: str, repeat: int = 1, native: bool = False, **where) -> dict[str, float]:
    """The sweep ``repeat`` times, each into a fresh folder; the one of the best steady rate."""
    found = [_sweep(target, runs, stop, build_dir, work, f"{label}-{k}", native, **where)
             for k in range(repeat)]
    return max(found, key=lambda r: r["steady"])


def _sweep(target: str, runs: int, stop: float, build_dir: Path | None, work: Path,
           label: str, native: bool = False, **where) -> dict[str, float]:
    settings = SweepSettings(parse_vary([f"plant.y0=lin:0.5:1.5:{runs}"]), stop_time=stop,
                             build_dir=build_dir, native=native)
    started, cpu = time.perf_counter(), _cpu()
    report = run_sweep(target, settings, work / label, progress=False, **where)
    total = time.perf_counter() - started
    after = _cpu()
    busy_cores = (os.cpu_count() or 1) * (after[0] - cpu[0]) / max(1, after[1] - cpu[1])
    outcome = report.outcome
    assert outcome is not None and outcome.finished == runs, report.counts()
    statuses = report.counts()
    assert statuses == {"ok": runs}, statuses
    rows = list(report.rows.values())
    steady_time = outcome.elapsed - (outcome.first_row or 0.0)
    steady = (runs - 1) / steady_time if runs > 1 and steady_time > 0 else float("nan")
    memory: dict[str, float] = {}
    arrivals: dict[str, list[tuple[float, float]]] = {}
    for row in rows:
        memory[row["worker"]] = max(memory.get(row["worker"], 0.0), row["worker_maxrss_mb"])
        arrived = (work / label / "rows" / f"run-{row['run']:06d}.json").stat().st_mtime
        arrivals.setdefault(row["worker"], []).append((arrived, row["elapsed_s"]))
    # Per worker, between its first and its last row: the share of the time it ran a run.
    busy = []
    for found in arrivals.values():
        found.sort()
        span = found[-1][0] - found[0][0]
        if len(found) > 1 and span > 0:
            busy.append(min(1.0, sum(e for _, e in found[1:]) / span))
    return {"total": total, "rate_total": runs / total, "steady": steady,
            "first_row": outcome.first_row or 0.0, "workers": report.workers,
            "memory": max(memory.values()), "processes": len(memory),
            "busy": statistics.mean(busy) if busy else float("nan"), "cores": busy_cores,
            "sim": statistics.median(r["sim_s"] for r in rows),
            "metrics": statistics.median(r["metrics_s"] for r in rows)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="unicycle_tfl_circle")
    parser.add_argument("--runs", type=int, default=24)
    parser.add_argument("--stop-time", type=float, default=20.0)
    parser.add_argument("--repeat", type=int, default=3, help="of the reference runs, and of "
                        "each sweep (the fastest kept: the machines are shared)")
    parser.add_argument("--native", action="store_true", help="also the exported native FMUs")
    parser.add_argument("--no-dask", action="store_true")
    parser.add_argument("--build-dir", type=Path, default=None)
    parser.add_argument("--quick", action="store_true", help="smoke run: 4 runs of 2 s")
    args = parser.parse_args()
    if args.quick:
        args.runs, args.stop_time, args.repeat = 4, 2.0, 1
    work = Path(tempfile.mkdtemp(prefix="bench-sweep-"))
    print(f"== bench_sweep: {args.runs} runs of {args.scenario}, {args.stop_time:g} s at "
          f"h = 0.01, plant.y0 = lin:0.5:1.5:{args.runs} ==")
    print(f"{os.cpu_count()} CPUs, load average before: {_load()}")

    ref = reference(args.scenario, args.stop_time, args.build_dir, work, args.repeat)
    print("\n1. Reference: one run")
    print("| what | s |\n| --- | --- |")
    print(f"| `pathfollow run` (new process, median of {args.repeat}) | {ref['command']:.3f} |")
    print(f"| simulate, in-process, warm | {ref['simulate']:.3f} |")
    print(f"| metrics of its row (path error: global projection per row) | "
          f"{ref['metrics']:.3f} |")

    results: dict[str, dict[str, float]] = {}
    targets = [("python", False)] + ([("native", True)] if args.native else [])
    for kind, native in targets:
        for n in (1, 2):
            results[f"{kind} {n}"] = sweep(args.scenario, args.runs, args.stop_time,
                                           args.build_dir, work, f"{kind}-{n}", args.repeat,
                                           native, workers=n)
    cluster_start = None
    if not args.no_dask:
        from distributed import LocalCluster
        started = time.perf_counter()
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                          host="127.0.0.1", dashboard_address=None) as cluster:
            cluster_start = time.perf_counter() - started
            results["python dask 2"] = sweep(args.scenario, args.runs, args.stop_time,
                                             args.build_dir, work, "dask-2", args.repeat,
                                             scheduler=cluster.scheduler_address)

    print(f"\n2. Sweeps, fastest of {args.repeat} (total: the call's wall time; steady: first "
          "row to last)")
    print("| FMUs | workers | total s | runs/s total | runs/s steady | first row s | "
          "sim s/run | metrics s/run | max RSS per worker MB | worker busy | busy cores |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for label, r in results.items():
        kind, _, n = label.rpartition(" ")
        print(f"| {kind} | {n} | {r['total']:.2f} | {r['rate_total']:.2f} | "
              f"{r['steady']:.2f} | {r['first_row']:.2f} | {r['sim']:.3f} | "
              f"{r['metrics']:.3f} | {r['memory']:.0f} | {100 * r['busy']:.0f} % | "
              f"{r['cores']:.2f} |")
    if cluster_start is not None:
        print(f"LocalCluster(n_workers=2) start-up: {cluster_start:.2f} s (not in its total)")

    print("\n3. Speed-up and overhead")
    for kind, _ in targets:
        one, two = results[f"{kind} 1"], results[f"{kind} 2"]
        print(f"SPEEDUP {kind} 2 workers / 1: steady {two['steady'] / one['steady']:.2f}x, "
              f"total {two['rate_total'] / one['rate_total']:.2f}x (target >= 1.8x)")
    one = results["python 1"]
    per_run = 1.0 / one["steady"]
    print(f"OVERHEAD per run in a 1-worker sweep {per_run:.3f} s vs `pathfollow run` "
          f"{ref['command']:.3f} s: {100 * (per_run / ref['command'] - 1):+.0f} % "
          "(target < +20 %)")
    inside = ref["simulate"] + ref["metrics"]
    print(f"OVERHEAD vs in-process simulate + metrics {inside:.3f} s: "
          f"{100 * (per_run / inside - 1):+.0f} % (the sweep's machinery); vs simulate alone "
          f"{ref['simulate']:.3f} s: {100 * (per_run / ref['simulate'] - 1):+.0f} %")
    if "python dask 2" in results:
        d = results["python dask 2"]
        print(f"DASK LocalCluster 2 workers: steady {d['steady']:.2f} runs/s "
              f"({d['steady'] / results['python 2']['steady']:.2f}x the local 2 workers)")
    print("\n4. Runs per second per core (steady rate over the worker processes, one per "
          "core)")
    print("| FMUs | stepped by | 1 worker | 2 workers |\n| --- | --- | --- | --- |")
    for kind, _ in targets:
        print(f"| {kind} | our master | {results[f'{kind} 1']['steady']:.2f} | "
              f"{results[f'{kind} 2']['steady'] / 2:.2f} |")
    print(f"\nload average after: {_load()}")
    import shutil
    shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    end_process(main())
