"""Print the figures of every scenario: convergence, tail error, speed, margins.

Usage::

    python benchmarks/scenario_table.py [--step-size 0.01] [--stop-time T]
                                        [--build-dir DIR] [NAME ...]

For each scenario (all by default) it runs our master in both modes and
prints: the time at which the point-to-set distance to the path
(:func:`pathfollow.metrics.path_error`; for a trajectory tracker:
to its moving target) first falls below 1e-3,
the largest distance over the last 20 % of the run (Gauss-Seidel, and
Jacobi as ecos runs it), for the dynamic laws the largest speed error
|eta2 - eta2_ref| over the last 20 %, and the smallest singularity margins
met on the way. The README's scenario table is this script's output (at
each scenario's own stop time; ``--stop-time`` shortens every run, e.g.
for a smoke run of one scenario).
"""
from __future__ import annotations

import argparse
from pathlib import Path as FilePath

import numpy as np

from pathfollow.metrics import first_time_below, path_error, peak, settled
from pathfollow.ssp.master import RunOptions, simulate
from pathfollow.scenarios import (component_parameters, controller_path, open_target,
                                  scenario_names, speed_reference)
from pathfollow.cli import end_process


def figures(name: str, h: float, stop_time: float | None = None,
            build_dir: FilePath | None = None) -> dict[str, float]:
    """Run one scenario in both modes; return its figures."""
    out: dict[str, float] = {}
    for mode in ("gauss-seidel", "jacobi"):
        with open_target(name, build_dir) as target:
            result = simulate(target.system, target.fmus,
                              RunOptions(step_size=h, stop_time=stop_time, mode=mode))
            path = controller_path(target)
            params = component_parameters(target, "controller")
        if result.error:
            raise SystemExit(f"{name} ({mode}): {result.error}")
        t = result.column("time")
        if path is not None:  # point-to-set, as `pathfollow compare` measures it
            d = path_error(path, result.column("plant.px"), result.column("plant.py"))
        else:  # a trajectory tracker: the distance to its moving target
            d = np.hypot(result.column("controller.x_e"), result.column("controller.y_e"))
        tail = settled(t, t[int(0.8 * (len(t) - 1))])
        out[f"tail {mode}"] = peak(d[tail])
        if mode == "jacobi":
            continue
        out["reach"] = first_time_below(t, d, 1e-3)
        if "controller.margin" in result.columns:
            out["margin"] = float(result.column("controller.margin").min())
        if "controller.tube_margin" in result.columns:
            out["tube"] = float(result.column("controller.tube_margin").min())
        if "speed_ref" in params:  # the law's own eta2, against its reference
            eta1 = result.column("controller.eta1")
            reference = speed_reference(params["speed_ref"])(t, eta1)
            error = result.column("controller.eta2") - reference
            out["speed"] = peak(error[tail])
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help="scenarios (default: all)")
    parser.add_argument("--step-size", type=float, default=0.01)
    parser.add_argument("--stop-time", type=float, default=None,
                        help="stop every run here (default: each scenario's own)")
    parser.add_argument("--build-dir", type=FilePath, default=None,
                        help="where the FMUs are built on demand")
    args = parser.parse_args()
    print(f"step size {args.step_size}; distances in m, speed errors in m/s, margins in [0, 1]")
    print("| scenario | distance < 1e-3 after | max distance, last 20 % | (jacobi) "
          "| speed error, last 20 % | smallest margin | smallest tube margin |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for name in args.names or scenario_names():
        f = figures(name, args.step_size, args.stop_time, args.build_dir)
        speed = f"{f['speed']:.1e}" if "speed" in f else "-"
        tube = f"{f['tube']:.2f}" if "tube" in f else "-"
        margin = f"{f['margin']:.2f}" if "margin" in f else "-"
        print(f"| `{name}` | {f['reach']:.1f} s | {f['tail gauss-seidel']:.1e} "
              f"| {f['tail jacobi']:.1e} | {speed} | {margin} | {tube} |")


if __name__ == "__main__":
    end_process(main() or 0)  # past pythonfmu's heap corruption at exit (end_process)
