"""The trailer laws from the thesis's starts, through the built FMUs: the issue-9 table.

Usage::

    python benchmarks/trailer_runs.py [--build-dir DIR] [--quick]

Runs the trailer scenarios under our master (h = 0.01) from x01, x02, 1 m
off the path and on the sinusoid, with the approximate and the switching
law, and prints per run the largest distance to the path after the
transient, the largest |xi_i| at the end, the speed error of the dynamic
law (t in [15, 20) and t >= 35, away from the reference's step) and how long
the switching law used the exact one. ``docs/trailer.md`` quotes it.
"""
from __future__ import annotations

import argparse
from pathlib import Path as FilePath

import numpy as np

from pathfollow.cli import end_process
from pathfollow.results import path_distance
from pathfollow.scenarios import controller_path, open_target
from pathfollow.ssp.master import RunOptions, simulate


def start(**values: float) -> dict:
    return {("plant", name): repr(value) for name, value in values.items()}


SWITCHING = {("controller", "mode"): "switching"}
ONE_METRE_OFF = start(x0=2.0, y0=0.0, theta0=1.57, phi0=0.0)
SINE = {("controller", "path_x"): "l", ("controller", "path_y"): "cos(l)",
        ("controller", "path_implicit"): "y - cos(x)", ("controller", "path_closed"): "false",
        ("controller", "path_l0"): "-10", ("controller", "path_l1"): "60",
        ("controller", "v_nominal"): "0.3",
        **start(x0=0.1, y0=0.9, theta0=0.0, phi0=0.0, theta_trailer0=0.0)}
CIRCLE_REF = (lambda t: np.where(t < 20.0, -0.2, -0.4))

RUNS = [  # label, scenario, overrides, transient [s], speed reference
    ("ATFL x01", "trailer_atfl_circle", {}, 10.0, None),
    ("ATFL switching x01", "trailer_atfl_circle", SWITCHING, 10.0, None),
    ("ATFL x02", "trailer_atfl_circle", start(x0=1.2), 10.0, None),
    ("ATFL switching x02", "trailer_atfl_circle", {**start(x0=1.2), **SWITCHING}, 10.0, None),
    ("ATFL 1 m off", "trailer_atfl_circle", ONE_METRE_OFF, 20.0, None),
    ("ATFL switching 1 m off", "trailer_atfl_circle", {**ONE_METRE_OFF, **SWITCHING}, 20.0,
     None),
    ("ADTFL x01", "trailer_adtfl_circle", {}, 10.0, CIRCLE_REF),
    ("ADTFL x02", "trailer_adtfl_circle", start(x0=1.1), 10.0, CIRCLE_REF),
    ("ADTFL literal reading (sigma counterclockwise)", "trailer_adtfl_circle",
     {("controller", "path_y"): "sin(l)"}, 10.0, CIRCLE_REF),
    ("ADTFL sinusoid", "trailer_adtfl_sine", {}, 10.0, lambda t: 0.3 + 0.0 * t),
    ("ATFL sinusoid (v = 0.3)", "trailer_atfl_circle", SINE, 10.0, None),
    ("ATFL switching sinusoid (v = 0.3)", "trailer_atfl_circle", {**SINE, **SWITCHING}, 10.0,
     None),
]


def row(label: str, scenario: str, overrides: dict, transient: float, reference,
        build_dir: FilePath | None, stop_time: float | None) -> str:
    with open_target(scenario, build_dir) as target:
        result = simulate(target.system, target.fmus,
                          RunOptions(overrides=overrides, stop_time=stop_time))
        path = controller_path(target, overrides)
    t = result.column("time")
    d = path_distance(path, result.column("plant.px"), result.column("plant.py"))
    xi = max(abs(result.column(f"controller.xi{i + 1}")[-1]) for i in range(4))
    speed = "-"
    if reference is not None:
        window = ((t >= 15.0) & (t < 20.0)) | (t >= 35.0)
        if window.any():
            speed = f"{np.abs(result.column('controller.eta2') - reference(t))[window].max():.1e}"
    notes = result.error or ""
    if "controller.exact_law" in result.columns:
        exact = result.column("controller.exact_law")
        notes += (f"exact law for {exact.sum() * (t[1] - t[0]):.2f} s, "
                  f"{int(np.abs(np.diff(exact)).sum())} switches")
    after = t >= min(transient, 0.5 * t[-1])
    return f"| {label} | {d[after].max():.1e} | {xi:.1e} | {speed} | {notes} |"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--build-dir", type=FilePath, default=None)
    parser.add_argument("--quick", action="store_true",
                        help="two runs of 2 s (a smoke test)")
    args = parser.parse_args(argv)
    runs, stop = (RUNS[:1] + RUNS[6:7], 2.0) if args.quick else (RUNS, None)
    print("| run | max distance after the transient [m] | max abs xi at the end | "
          "speed error, t in [15, 20) and t >= 35 [m/s] | notes |")
    print("| --- | --- | --- | --- | --- |")
    for spec in runs:
        print(row(*spec, args.build_dir, stop), flush=True)
    return 0


if __name__ == "__main__":
    end_process(main())  # past pythonfmu's heap corruption at exit (end_process)
