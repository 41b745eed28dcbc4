"""Paths from waypoints: convergence to the true curve, invariance, cost per step.

Usage::

    python benchmarks/bench_waypoints.py [--quick] [--build-dir DIR] [--no-native]

Convergence
    A known smooth curve sampled at N points (the ellipse x = 2 cos t,
    y = sin t, closed, sampled evenly in t and so unevenly in arc length,
    N = 20 to 160; and the open y = sin x on [0, 30], sampled evenly in x,
    N = 40 to 320), its spline followed by UnicycleTFL (hold average, h =
    0.01, from 0.2 m off, 20 s). Two figures per N: the spline's own
    largest distance from the true curve (the fit, with the slope of
    log(fit) against log(N) fitted by least squares: the order), and the
    closed loop's tail distance to the true curve (last 25 % of the run),
    beside the same law's on the true curve given as expressions: the
    floor that the sampled loop itself leaves.
Invariance
    Started on the spline of ``ssp/waypoints/track.csv`` (heading along it),
    the tail distance to the spline under each hold, beside the same figure
    on the expression ellipse; and the same on points of a straight line,
    where the spline is the line.
Cost per step
    UnicycleTFL on the unit circle as expressions and as 100, 1,000 and
    10,000 points. Python: the in-process sampled loop of 2,000 steps (the
    controller's evaluation, warm-started projection included, and the
    plant's closed-form step), per step, median of 3; and the law's set-up
    (parsing, the fit, the tables). Native, unless ``--no-native``: the
    exported ``.ssp`` under ``pathfollow run``, the marginal cost of a step,
    (whole process of 200 s - whole process of 20 s) / 18,000 steps
    (median of 3 each), so that start-up is not counted per step.

The convergence and invariance figures come from the in-process sampled
loop (:func:`pathfollow.studies.closed_loop.sampled_loop`), which the FMUs under our
master reproduce to rounding (``tests/integration/test_fmus.py``). This is a
script, not a test: it prints figures; ``--quick`` is a smoke run (the
ellipse at two N, the line, 3 s runs, 100 points, one repeat).
"""
from __future__ import annotations

import argparse
import math
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path as FilePath

import numpy as np

from pathfollow.cli import end_process
from pathfollow.studies.closed_loop import sampled_loop
from pathfollow.controllers.paths import Path, PathSpec
from pathfollow.controllers.tfl import UnicycleTFL
from pathfollow.controllers.waypoints import format_points, parse_points_csv
from pathfollow.metrics import path_error
from pathfollow.plants import UNICYCLE

ROOT = FilePath(__file__).resolve().parents[1]
TRUE = {
    "ellipse (closed)": (PathSpec("2*cos(l)", "sin(l)", l0=0.0, l1=2 * math.pi, closed=True),
                         lambda n: np.linspace(0.0, 2 * math.pi, n + 1)[:-1]),
    "y = sin x (open)": (PathSpec("l", "sin(l)", l0=0.0, l1=30.0, closed=False),
                         lambda n: np.linspace(0.0, 30.0, n)),
}
COUNTS = {"ellipse (closed)": (20, 40, 80, 160), "y = sin x (open)": (40, 80, 160, 320)}


def law_on(spec: PathSpec, hold: str = "average", **extra) -> UnicycleTFL:
    """UnicycleTFL with its scenario's gains on the path of ``spec``."""
    params = {p.name: p.default for p in UnicycleTFL.parameters}
    params.update(path_x=spec.x, path_y=spec.y, path_implicit="", path_l0=spec.l0,
                  path_l1=spec.l1, path_closed=spec.closed, path_points=spec.points,
                  path_smoothing=spec.smoothing, hold=hold, v_nominal=1.0, **extra)
    return UnicycleTFL(params)


def follow(law: UnicycleTFL, start_l: float, offset: float, stop: float, h: float = 0.01):
    """The sampled loop from ``offset`` to the left of sigma(start_l), heading along it."""
    path = law.path
    (x, y), d1 = path.point(start_l), path.derivatives(start_l)[1]
    heading = math.atan2(d1[1], d1[0])
    x0 = [x - offset * math.sin(heading), y + offset * math.cos(heading), heading]
    result = sampled_loop(UNICYCLE, {}, x0, law, h, stop)
    if result.failure:
        raise RuntimeError(result.failure)
    return result


def fitted_order(counts, values) -> float:
    return -float(np.polyfit(np.log(counts), np.log(values), 1)[0])


def convergence(quick: bool, stop: float) -> None:
    print("## Convergence to the true curve (UnicycleTFL, hold average, h = 0.01)\n")
    print("| curve | N | spline - true curve, max [m] | closed loop tail - true curve [m] |")
    print("|---|---:|---:|---:|")
    for name, (spec, sample) in list(TRUE.items())[:1 if quick else None]:
        true = Path(spec)
        counts = COUNTS[name][:2] if quick else COUNTS[name]
        fits = []
        for n in counts:
            points = true.points(sample(n)).T
            law = law_on(PathSpec("", "", closed=spec.closed, points=format_points(points)))
            dense = law.path.sample(40 * n)
            fits.append(float(path_error(true, dense[:, 0], dense[:, 1]).max()))
            print(f"| {name} | {n} | {fits[-1]:.2e} | {_tail(law, true, stop):.2e} |")
        print(f"| {name} | expressions | - | {_tail(law_on(spec), true, stop):.2e} |")
        print(f"| {name} | order | {fitted_order(counts, fits):.1f} | |")
    print()


def _tail(law: UnicycleTFL, true: Path, stop: float) -> float:
    result = follow(law, 0.05 * law.path.l1, 0.2, stop)
    tail = result.points[int(0.75 * len(result.points)):]
    return float(path_error(true, tail[:, 0], tail[:, 1]).max())


def invariance(quick: bool, stop: float) -> None:
    print("## Invariance: started on the path, tail distance to it (UnicycleTFL, h = 0.01)\n")
    track = parse_points_csv((ROOT / "ssp/waypoints/track.csv").read_text(), "track.csv")
    rng = np.random.default_rng(7)
    s = np.concatenate(([0.0], np.cumsum(rng.uniform(0.3, 3.0, 30))))
    line = np.c_[s * math.cos(0.4), s * math.sin(0.4)]
    cases = {
        "track.csv (spline, closed)": PathSpec("", "", closed=True, points=format_points(track)),
        "ellipse 8 x 5 (expression)": PathSpec("8*cos(l)", "5*sin(l)", l0=0.0,
                                                l1=2 * math.pi, closed=True),
        "a line of 31 uneven points (spline)": PathSpec("", "", closed=False,
                                                        points=format_points(line)),
    }
    print("| path | zoh | midpoint | average |")
    print("|---|---:|---:|---:|")
    for name, spec in list(cases.items())[-1 if quick else 0:]:
        cells = []
        for hold in ("zoh", "midpoint", "average"):
            law = law_on(spec, hold)
            result = follow(law, 0.1 * law.path.l1, 0.0, stop)
            tail = result.points[int(0.75 * len(result.points)):]
            cells.append(f"{path_error(law.path, tail[:, 0], tail[:, 1]).max():.1e}")
        print(f"| {name} | {' | '.join(cells)} |")
    print()


def _timed(command: list[str], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        started = time.perf_counter()
        subprocess.run(command, check=True, capture_output=True)
        times.append(time.perf_counter() - started)
    return statistics.median(times)


def cost(build_dir: FilePath, native: bool, repeat: int, counts) -> None:
    print(f"## Cost per step: UnicycleTFL on the unit circle (median of {repeat})\n")
    print("| path | set-up [s] | Python, per step [us] |"
          + (" native, per step [us] |" if native else ""))
    print("|---|---:|---:|" + ("---:|" if native else ""))
    cli = [sys.executable, "-m", "pathfollow.cli"]
    circle = PathSpec("cos(l)", "sin(l)", l0=0.0, l1=2 * math.pi, closed=True)
    with tempfile.TemporaryDirectory() as tmp:
        folder = FilePath(tmp)
        cases: dict[str, tuple[PathSpec, list[str]]] = {"expressions": (circle, [])}
        for n in counts:
            theta = np.linspace(0.0, 2 * math.pi, n + 1)[:-1]
            points = np.c_[np.cos(theta), np.sin(theta)]
            file = folder / f"circle{n}.csv"
            file.write_text("x,y\n" + "".join(f"{float(x)!r},{float(y)!r}\n"
                                              for x, y in points))
            cases[f"{n} points"] = (PathSpec("", "", closed=True, points=format_points(points)),
                                    ["--path", str(file), "--path-closed"])
        for name, (spec, extra) in cases.items():
            setups, steps = [], []
            for _ in range(repeat):
                started = time.perf_counter()
                law = law_on(spec)
                setups.append(time.perf_counter() - started)
                started = time.perf_counter()
                follow(law, 0.0, 0.2, 20.0)
                steps.append((time.perf_counter() - started) / 2000)
            row = (f"| {name} | {statistics.median(setups):.2f} | "
                   f"{statistics.median(steps) * 1e6:.0f} |")
            if native:
                ssp = folder / "native.ssp"
                subprocess.run([*cli, "export", "unicycle_tfl_circle", *extra, "--output",
                                str(ssp), "--build-dir", str(build_dir)], check=True,
                               capture_output=True)
                short, long = (_timed([*cli, "run", str(ssp), "--stop-time", str(stop),
                                       "--output", str(folder / "n.csv")], repeat)
                               for stop in (20, 200))
                row += f" {(long - short) / 18000 * 1e6:.1f} |"
            print(row)
    print()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a smoke run")
    parser.add_argument("--build-dir", type=FilePath, default=ROOT / "fmus" / "build")
    parser.add_argument("--no-native", action="store_true", help="skip the native exports")
    args = parser.parse_args()
    stop = 3.0 if args.quick else 20.0
    convergence(args.quick, stop)
    invariance(args.quick, stop)
    cost(args.build_dir, not args.no_native, 1 if args.quick else 3,
         (100,) if args.quick else (100, 1000, 10000))
    return 0


if __name__ == "__main__":
    end_process(main())
