"""Order of accuracy and cost of the controllers' ``hold`` schemes.

Usage::

    python benchmarks/bench_hold.py [--cases NAME ...] [--steps 0.001,0.002,...]
                                    [--stop-time T] [--plot PNG] [--no-native]
                                    [--cost-only] [--repeat N] [--build-dir DIR]
                                    [--quick]

For each case (a scenario, or a scenario's set-up with another law) and
each ``hold`` (:data:`pathfollow.controllers.path_law.HOLDS`), in both master
modes, the sampled closed loop is run in-process
(:func:`pathfollow.studies.closed_loop.sampled_loop`, which the FMUs under our master
reproduce to rounding) at every step ``h``; the figure is the tail path
error, the largest point-to-set distance of the output point to the path
(:func:`pathfollow.metrics.path_error`) over the last 20 % of the run. The
table gives it for every ``h`` and the slope of ``log(error)`` against
``log(h)`` fitted by least squares over ``h`` in ``[0.002, 0.02]`` (2: second
order). Gauss-Seidel runs ``zoh``, ``midpoint``, ``average``; Jacobi (one step
of delay) those and the ``*-delayed`` variants, which predict over the delay.

Cost per step: the time inside the controller's evaluation, Python
(``law.evaluate`` in the in-process loop at ``h = 0.01``) and native (the
controller's ``fmi2DoStep`` in our master on the exported ``.ssp``: the
extension's advance and the evaluation, through fmpy's ctypes layer), for
each scheme, the fastest of ``--repeat`` runs. ``--no-native`` skips the
export, ``--cost-only`` the sweep.

The plot (``--plot``, default ``benchmarks/hold_order.png``): one log-log
panel per case, the tail error against ``h``, one line per scheme and mode.
This is a script, not a test; ``--quick`` is a smoke run (two cases, two
steps, 10 s, one native export pair).
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path as FilePath
from typing import Any

import numpy as np

from pathfollow.cli import end_process
from pathfollow.studies.closed_loop import sampled_loop
from pathfollow.fmus import registry
from pathfollow.metrics import path_error
from pathfollow.scenario_specs import scenario_spec

ROOT = FilePath(__file__).resolve().parents[1]
STEPS = (0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1)
FIT = (0.002, 0.02)
"""The range of ``h`` the slope is fitted over (the asymptotic regime)."""

SCHEMES = {
    "gauss-seidel": ("zoh", "midpoint", "average"),
    "jacobi": ("zoh", "midpoint", "average", "zoh-delayed", "midpoint-delayed",
               "average-delayed"),
}


@dataclass(frozen=True)
class Case:
    """A closed loop: a scenario's plant and start, a controller and its parameters."""

    name: str
    scenario: str
    controller: str | None = None           # another law on the scenario's set-up
    parameters: dict[str, Any] = field(default_factory=dict)   # added or changed

    def build(self, hold: str) -> tuple[Any, dict, list, Any, float]:
        """``(plant, plant parameters, start state, law, stop time)`` for ``hold``."""
        spec = scenario_spec(self.scenario)
        plant = registry.entry(spec.plant).load()
        law_class = registry.entry(self.controller or spec.controller).load()
        known = {p.name for p in law_class.parameters}
        params = {k: v for k, v in {**spec.controller_parameters, **self.parameters}.items()
                  if k in known}
        params["hold"] = hold
        physical = {p.name: float(spec.plant_parameters.get(p.name, p.default))
                    for p in plant.parameters}
        x0 = [float(spec.plant_parameters.get(f"{s}0", 0.0)) for s in plant.states]
        return plant, physical, x0, law_class(params), float(spec.stop_time)


CASES = (
    Case("unicycle_tfl_sine", "unicycle_tfl_sine"),
    # No scenario: UnicycleDTFL on unicycle_tfl_sine's path and start, at 1 m/s.
    Case("unicycle_dtfl_sine", "unicycle_tfl_sine", "UnicycleDTFL",
         {"speed_ref": "1", "zeta1_0": 0.0}),
    Case("car_tfl_sine", "car_tfl_sine"),
    Case("car_dtfl_sine", "car_dtfl_sine"),
    Case("car_dtfl_sine_pathspeed", "car_dtfl_sine_pathspeed"),
    Case("car_dtfl_poly", "car_dtfl_poly"),
)


def tail_error(case: Case, hold: str, h: float, mode: str, stop_time: float | None,
               timed: bool = False) -> tuple[float, float]:
    """``(tail path error, seconds per evaluation or nan)`` of one in-process run."""
    plant, physical, x0, law, stop = case.build(hold)
    spent = [0.0, 0]
    if timed:
        evaluate = law.evaluate

        def timed_evaluate(*args, **kwargs):
            started = time.perf_counter()
            try:
                return evaluate(*args, **kwargs)
            finally:
                spent[0] += time.perf_counter() - started
                spent[1] += 1
        law.evaluate = timed_evaluate
    loop = sampled_loop(plant, physical, x0, law, h, stop_time or stop, order=mode)
    if loop.failure:
        return math.inf, math.nan
    d = path_error(law.path, loop.points[:, 0], loop.points[:, 1])
    tail = d[int(0.8 * (len(d) - 1)):]
    return float(tail.max()), (spent[0] / spent[1] if spent[1] else math.nan)


def slope(steps: list[float], errors: list[float]) -> float:
    """Least-squares slope of log(error) against log(h) over :data:`FIT`."""
    pairs = [(math.log(h), math.log(e)) for h, e in zip(steps, errors)
             if FIT[0] <= h <= FIT[1] and 0.0 < e < math.inf]
    if len(pairs) < 2:
        return math.nan
    x, y = np.array(pairs).T
    return float(np.polyfit(x, y, 1)[0])


def native_costs(case: Case, holds: list[str], h: float, stop_time: float | None,
                 build_dir: FilePath | None, repeat: int = 1) -> dict[str, float]:
    """Seconds per native controller fmi2DoStep in our master, per hold (exported .ssp)."""
    from pathfollow.export import export_system
    from pathfollow.scenarios import open_target
    from pathfollow.ssp.master import RunOptions, Simulation, simulate

    if case.controller is not None:
        return {}
    out = {}
    with tempfile.TemporaryDirectory() as work:
        for hold in holds:
            ssp = FilePath(work) / f"{case.name}-{hold}.ssp"
            kwargs = {} if build_dir is None else {"build_dir": build_dir}
            export_system(case.scenario, ssp, overrides={("controller", "hold"): hold},
                          **kwargs)
            best = math.inf
            for _ in range(repeat):
                spent = [0.0, 0]
                original = Simulation._step

                def step(self, i, t, dt, spent=spent, original=original):
                    started = time.perf_counter()
                    original(self, i, t, dt)
                    if self.instances[i].name == "controller":
                        spent[0] += time.perf_counter() - started
                        spent[1] += 1
                Simulation._step = step
                try:
                    with open_target(str(ssp)) as opened:
                        result = simulate(opened.system, opened.fmus,
                                          RunOptions(step_size=h, stop_time=stop_time))
                finally:
                    Simulation._step = original
                if result.error:
                    raise SystemExit(f"{case.name} native, hold = {hold}: {result.error}")
                best = min(best, spent[0] / spent[1])
            out[hold] = best
    return out


def plot(results: dict, steps: list[float], path: FilePath) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cases = list(results)
    columns = min(3, len(cases))
    rows = math.ceil(len(cases) / columns)
    fig, axes = plt.subplots(rows, columns, figsize=(5.2 * columns, 4.2 * rows), squeeze=False)
    for ax, name in zip(axes.flat, cases):
        colours = {"zoh": "C3", "midpoint": "C1", "average": "C2"}
        for (mode, hold), errors in results[name].items():
            good = [(h, e) for h, e in zip(steps, errors) if 0.0 < e < math.inf]
            if not good:
                continue
            hs, es = zip(*good)
            scheme = hold.removesuffix("-delayed")
            if mode == "gauss-seidel":  # wide and pale: the delayed Jacobi lines lie on them
                ax.loglog(hs, es, "-", color=colours[scheme], lw=5, alpha=0.3,
                          label=f"{hold}, Gauss-Seidel")
            else:
                ax.loglog(hs, es, "o--" if hold.endswith("-delayed") else "s:",
                          color=colours[scheme], ms=3, lw=1, label=f"{hold}, Jacobi")
        ref = np.array([min(steps), max(steps)])
        middle = min(steps, key=lambda h: abs(math.log(h / 0.01)))
        for order, hold in ((1, "zoh"), (2, "average")):  # guides a third below the lines
            errors = results[name].get(("gauss-seidel", hold))
            value = errors[steps.index(middle)] if errors else math.inf
            if not 0.0 < value < math.inf:
                continue
            at = value / 3 / (middle / 0.01) ** order
            ax.loglog(ref, at * (ref / 0.01) ** order, "-", color="grey", lw=0.6)
            ax.text(ref[-1], at * (ref[-1] / 0.01) ** order, f" slope {order}", fontsize=7,
                    color="grey", va="center")
        ax.set_title(name)
        ax.set_xlabel("h [s]")
        ax.set_ylabel("tail path error [m]")
        ax.grid(True, which="both", lw=0.3)
    for ax in list(axes.flat)[len(cases):]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=6, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=130)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="*", default=None, help="default: all")
    parser.add_argument("--steps", default=",".join(map(str, STEPS)))
    parser.add_argument("--stop-time", type=float, default=None,
                        help="default: each scenario's own")
    parser.add_argument("--plot", type=FilePath, default=ROOT / "benchmarks" / "hold_order.png")
    parser.add_argument("--no-native", action="store_true")
    parser.add_argument("--build-dir", type=FilePath, default=None)
    parser.add_argument("--cost-only", action="store_true",
                        help="only the cost per step (no sweep, no plot)")
    parser.add_argument("--repeat", type=int, default=1,
                        help="the fastest of N timed runs per cost figure")
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(argv)
    steps = [float(s) for s in args.steps.split(",")]
    cases = [c for c in CASES if args.cases is None or c.name in args.cases]
    native_cases = cases
    if args.quick:
        steps, args.stop_time = [0.02, 0.05], 10.0
        cases = [c for c in CASES if c.name in ("unicycle_tfl_sine", "car_dtfl_sine")]
        native_cases = cases[:1]
    print(f"tail path error [m], max over the last 20 % of the run; slope fitted over h in "
          f"[{FIT[0]}, {FIT[1]}]")
    header = " | ".join(f"h = {h:g}" for h in steps)
    print(f"| case | master | hold | {header} | slope |")
    print("| --- | --- | --- |" + " --- |" * len(steps) + " --- |")
    results: dict[str, dict] = {}
    for case in cases if not args.cost_only else ():
        results[case.name] = {}
        for mode, holds in SCHEMES.items():
            for hold in holds:
                errors = [tail_error(case, hold, h, mode, args.stop_time)[0] for h in steps]
                results[case.name][(mode, hold)] = errors
                cells = " | ".join("failed" if e == math.inf else f"{e:.2e}" for e in errors)
                print(f"| {case.name} | {mode} | {hold} | {cells} | {slope(steps, errors):.2f} |",
                      flush=True)
    print()
    h = 0.01 if 0.01 in steps else steps[0]
    print("cost per step [us]: the controller's evaluation (Python: law.evaluate in-process; "
          f"native: the controller's fmi2DoStep in our master), Gauss-Seidel, h = {h:g}")
    holds = list(SCHEMES["jacobi"])
    print("| case | engine | " + " | ".join(holds) + " |")
    print("| --- | --- |" + " --- |" * len(holds))
    for case in cases:
        python = [min(tail_error(case, hold, h, "gauss-seidel", args.stop_time, timed=True)[1]
                      for _ in range(args.repeat)) for hold in holds]
        print(f"| {case.name} | Python | " + " | ".join(f"{1e6 * c:.0f}" for c in python)
              + " |", flush=True)
        if not args.no_native and case in native_cases:
            native = native_costs(case, holds if not args.quick else ["zoh", "average"], h,
                                  args.stop_time, args.build_dir, args.repeat)
            if native:
                print(f"| {case.name} | native | "
                      + " | ".join(f"{1e6 * native[k]:.1f}" if k in native else "-"
                                   for k in holds) + " |", flush=True)
    if args.plot and not args.quick and not args.cost_only:
        plot(results, steps, args.plot)
        print(f"\nplot: {args.plot}")
    return 0


if __name__ == "__main__":
    end_process(main())
