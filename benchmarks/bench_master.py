"""Wall time of our SSP master against other engines and the in-process floor.

Usage::

    python benchmarks/bench_master.py [--steps 10000] [--step-size 0.01]
                                      [--build-dir DIR] [--no-ivp]

Builds the FMUs (``fmus.build.ensure_built``; into a temporary folder unless
``--build-dir`` is given), packs ``unicycle_tfl_circle`` into an ``.ssp`` and
times ``--steps`` communication steps (default 10,000 of h = 0.01, i.e. a
stop time of 100 s) of:

* our master, ``gauss-seidel`` (the default) and ``jacobi``, on the ``.ssp``
  (``open_target`` + ``simulate``; every output recorded every step);
* fmpy's ``simulate_ssp`` on the ``.ssp`` (String parameters dropped, as it
  cannot set them; the path is the controller's default unit circle, which is
  the scenario's path anyway);
* ecos (ecospy): ``step()`` + ``get_real`` of every output each step, and one
  ``step(n)`` call without recording;
* OSP libcosim (libcosimpy): one ``step(n)`` call with a time-series
  observer of every output, and one without recording (a last-value
  observer read at the end);
* the same sampled closed loop in-process without FMUs
  (:func:`pathfollow.studies.closed_loop.sampled_loop`: the plant's ``step_held``
  and the law's ``evaluate`` with the Gauss-Seidel sampling
  ``u_k = law(x_k)``, every output recorded). This is the floor: the FMU
  and master overhead is the difference to it;
* optionally the continuous closed loop
  (:func:`pathfollow.studies.closed_loop.continuous_loop`, DOP853, rtol 1e-11), the
  law applied continuously.

Every engine runs once for warm-up (a short run: imports, shared libraries,
caches) and then once for the measurement, timed with ``time.perf_counter``
(``--repeat N`` keeps the fastest of N timed runs instead). The totals
include each engine's own set-up (unpacking, instantiation, the controller's
symbolic set-up), which is also printed separately as measured by the
warm-up run. The in-process floor is timed twice as a noise indicator.
This is a script, not a test. ``--quick`` is a smoke run (300 steps, no
``solve_ivp``).
"""
from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import tempfile
import time
from pathlib import Path as FilePath
from typing import Callable

import numpy as np

ROOT = FilePath(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "integration"))  # the interop runners of the test suite

from pathfollow.controllers.tfl import UnicycleTFL  # noqa: E402
from pathfollow.fmus.build import ensure_built  # noqa: E402
from pathfollow.fmus.registry import plants
from pathfollow.studies.closed_loop import continuous_loop, sampled_loop  # noqa: E402
from pathfollow.ssp.packing import pack  # noqa: E402
from interop import run_ecos, run_libcosim, run_simulate_ssp  # noqa: E402
from pathfollow.ssp.master import RunOptions, simulate  # noqa: E402
from pathfollow.scenarios import component_parameters, open_target  # noqa: E402
from pathfollow.cli import end_process  # noqa: E402

PLANTS = plants()

SCENARIO = "unicycle_tfl_circle"
WARMUP_STEPS = 200


class Bench:
    """The engines, each a function of the number of steps returning a final state."""

    def __init__(self, ssp: FilePath, build_dir: FilePath, h: float, work: FilePath) -> None:
        self.ssp, self.build_dir, self.h, self.work = ssp, build_dir, h, work
        with open_target(str(ssp), build_dir) as target:
            self.plant_params = component_parameters(target, "plant")
            self.law_params = component_parameters(target, "controller")
            result = simulate(target.system, target.fmus,
                              RunOptions(step_size=h, stop_time=2 * h))
            self.columns = result.columns
        self.plant = PLANTS["Unicycle"]

    def ours(self, mode: str) -> Callable[[int], np.ndarray]:
        def run(steps: int) -> np.ndarray:
            with open_target(str(self.ssp), self.build_dir) as target:
                result = simulate(target.system, target.fmus,
                                  RunOptions(step_size=self.h, stop_time=steps * self.h,
                                             mode=mode))
            if result.error is not None or len(result.rows) != steps + 1:
                raise RuntimeError(f"our master ({mode}) failed: {result.error}")
            return np.array([result.column(f"plant.{v}")[-1] for v in ("x", "y", "theta")])
        return run

    def fmpy(self, steps: int) -> np.ndarray:
        r = run_simulate_ssp(self.ssp, steps, self.h)
        if len(r) != steps:
            raise RuntimeError(f"simulate_ssp returned {len(r)} rows, not {steps}")
        return np.array([r[f"plant.{v}"][-1] for v in ("x", "y", "theta")])

    def ecos(self, record: bool) -> Callable[[int], np.ndarray]:
        def run(steps: int) -> np.ndarray:
            columns, rows = run_ecos(self.ssp, self.columns, steps, self.h, self.work,
                                     record=record)
            return np.array([rows[-1, columns.index(f"plant.{v}")] for v in ("x", "y", "theta")])
        return run

    def libcosim(self, record: bool) -> Callable[[int], np.ndarray]:
        def run(steps: int) -> np.ndarray:
            columns, rows = run_libcosim(self.ssp, self.columns, steps, self.h, self.work,
                                         record=record, log_level="error")
            return np.array([rows[-1, columns.index(f"plant.{v}")] for v in ("x", "y", "theta")])
        return run

    def floor(self, steps: int) -> np.ndarray:
        """The sampled closed loop in-process (pathfollow.studies.closed_loop): u_k = law(x_k)."""
        plant = self.plant
        physical = {p.name: self.plant_params[p.name] for p in plant.parameters}
        x0 = [float(self.plant_params[f"{s}0"]) for s in plant.states]
        loop = sampled_loop(plant, physical, x0, UnicycleTFL(self.law_params), self.h,
                            steps * self.h)
        if loop.failure:
            raise RuntimeError(f"in-process loop failed: {loop.failure}")
        return loop.states[-1]

    def ivp(self, steps: int) -> np.ndarray:
        plant = self.plant
        physical = {p.name: self.plant_params[p.name] for p in plant.parameters}
        x0 = [float(self.plant_params[f"{s}0"]) for s in plant.states]
        times = np.arange(steps + 1) * self.h
        return continuous_loop(plant, physical, x0, UnicycleTFL(self.law_params), times,
                               rtol=1e-11)[-1]


def timed(fn: Callable[[int], np.ndarray], steps: int) -> tuple[float, np.ndarray]:
    start = time.perf_counter()
    state = fn(steps)
    return time.perf_counter() - start, state


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=10_000, help="communication steps")
    parser.add_argument("--step-size", type=float, default=0.01, help="h [s]")
    parser.add_argument("--build-dir", type=FilePath, default=None,
                        help="where to build the FMUs (default: a temporary folder)")
    parser.add_argument("--no-ivp", action="store_true", help="skip the solve_ivp loop")
    parser.add_argument("--repeat", type=int, default=1,
                        help="time each engine this many times, keep the fastest (default 1)")
    parser.add_argument("--quick", action="store_true",
                        help="smoke run: 300 steps, no solve_ivp")
    args = parser.parse_args(argv)
    if args.quick:
        args.steps, args.no_ivp, args.repeat = 300, True, 1
    steps, h = args.steps, args.step_size
    if steps <= WARMUP_STEPS:
        parser.error(f"--steps must exceed the warm-up's {WARMUP_STEPS}")

    with tempfile.TemporaryDirectory(prefix="pathfollow-bench-") as tmp:
        work = FilePath(tmp)
        build_dir = args.build_dir or work / "fmus"
        t0 = time.perf_counter()
        ensure_built(["Unicycle", "UnicycleTFL"], build_dir)
        build_time = time.perf_counter() - t0
        with open_target(SCENARIO, build_dir) as target:
            ssp = pack(target.system.file, target.resources, work / f"{SCENARIO}.ssp")
        bench = Bench(ssp, build_dir, h, work)

        engines: list[tuple[str, Callable[[int], np.ndarray]]] = [
            ("our master, gauss-seidel", bench.ours("gauss-seidel")),
            ("our master, jacobi", bench.ours("jacobi")),
            ("fmpy simulate_ssp", bench.fmpy),
            ("ecos, step() + get_real", bench.ecos(record=True)),
            ("ecos, step(n), no recording", bench.ecos(record=False)),
            ("libcosim, step(n) + series", bench.libcosim(record=True)),
            ("libcosim, step(n), no record", bench.libcosim(record=False)),
            ("in-process loop (floor)", bench.floor),
        ]
        if not args.no_ivp:
            engines.append(("solve_ivp, continuous law", bench.ivp))

        print(f"{SCENARIO}: {steps} steps of h = {h:g} (stop {steps * h:g} s); "
              f"FMUs ready in {build_time:.2f} s; each engine timed "
              f"{'once' if args.repeat <= 1 else f'{args.repeat} times (fastest kept)'} "
              "after a warm-up")
        print(f"python {platform.python_version()}, {platform.machine()}, "
              f"{os.cpu_count()} CPUs, load average before: "
              f"{', '.join(f'{v:.2f}' for v in os.getloadavg())}")
        results: dict[str, tuple[float, float, np.ndarray]] = {}
        for name, fn in engines:
            warm, _ = timed(fn, WARMUP_STEPS)
            total, state = min(timed(fn, steps) for _ in range(max(1, args.repeat)))
            results[name] = (total, warm, state)
        floor_again, _ = timed(bench.floor, steps)

        ours_total = results["our master, gauss-seidel"][0]
        print()
        header = (f"{'engine':30s} {'total s':>9s} {'us/step':>9s} {'ratio':>7s} "
                  f"{'warm-up s':>10s} {'marginal us/step':>17s}")
        print(header)
        print("-" * len(header))
        for name, (total, warm, _) in results.items():
            # per-step cost without the set-up: from the two run lengths
            marginal = (total - warm) / (steps - WARMUP_STEPS) * 1e6
            print(f"{name:30s} {total:9.3f} {total / steps * 1e6:9.1f} "
                  f"{total / ours_total:7.2f} {warm:10.3f} {marginal:17.1f}")
        print("-" * len(header))
        print("ratio: total / our master (gauss-seidel) total; warm-up: the same engine "
              f"for {WARMUP_STEPS} steps (mostly set-up);\nmarginal: (total - warm-up) / "
              f"{steps - WARMUP_STEPS} steps, the per-step cost without set-up.")

        fmpy_total, fmpy_warm, _ = results["fmpy simulate_ssp"]
        gs_total, gs_warm, _ = results["our master, gauss-seidel"]
        jac_total, jac_warm, _ = results["our master, jacobi"]
        floor_total = results["in-process loop (floor)"][0]
        print()
        print(f"HEADLINE our master per step / simulate_ssp per step = "
              f"{gs_total / fmpy_total:.2f} (gauss-seidel), {jac_total / fmpy_total:.2f} "
              f"(jacobi); target <= 0.5")
        print(f"         marginal (set-up excluded): "
              f"{(gs_total - gs_warm) / (fmpy_total - fmpy_warm):.2f} (gauss-seidel), "
              f"{(jac_total - jac_warm) / (fmpy_total - fmpy_warm):.2f} (jacobi)")
        print(f"FMU + master overhead over the floor: "
              f"{(gs_total - floor_total) / steps * 1e6:.1f} us/step (gauss-seidel), "
              f"{(jac_total - floor_total) / steps * 1e6:.1f} us/step (jacobi)")
        print(f"noise: the floor timed twice: {floor_total:.3f} s and {floor_again:.3f} s "
              f"({abs(floor_again - floor_total) / floor_total * 100:.1f} % apart); "
              f"load average after: {', '.join(f'{v:.2f}' for v in os.getloadavg())}")

        # the engines compute the same loop: a sanity check of what was timed
        gs = results["our master, gauss-seidel"][2]
        checks = {
            "floor vs our gauss-seidel": results["in-process loop (floor)"][2] - gs,
            "ecos vs our jacobi": results["ecos, step() + get_real"][2] - results[
                "our master, jacobi"][2],
            "ecos step(n) vs our jacobi": results["ecos, step(n), no recording"][2] - results[
                "our master, jacobi"][2],
            "libcosim vs our jacobi": results["libcosim, step(n) + series"][2] - results[
                "our master, jacobi"][2],
            "libcosim step(n) vs our jacobi": results["libcosim, step(n), no record"][2]
            - results["our master, jacobi"][2],
        }
        print("same computation, max |final (x, y, theta) difference|: " + "; ".join(
            f"{k} {np.abs(v).max():.1e}" for k, v in checks.items()))
        fmpy_state = results["fmpy simulate_ssp"][2]
        print(f"  (simulate_ssp starts from zero inputs, so it differs: "
              f"{np.abs(fmpy_state - results['our master, jacobi'][2])[:2].max():.1e} in x, y; "
              f"its final distance to the circle "
              f"{abs(math.hypot(fmpy_state[0], fmpy_state[1]) - 1.0):.1e})")
    return 0


if __name__ == "__main__":
    end_process(main() or 0)  # past pythonfmu's heap corruption at exit (end_process)
