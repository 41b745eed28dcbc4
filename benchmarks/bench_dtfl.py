"""Set-up and per-step cost of the dynamic laws (CarDTFL, the trailer's), law and FMU.

Usage::

    python benchmarks/bench_dtfl.py [--steps 10000] [--step-size 0.01] [--cold-runs 3]
                                    [--build-dir DIR] [--no-fmu] [--quick]

Scenarios, each with its law and parameters (``car_dtfl_sine``: CarDTFL on
sigma = (l, cos l); ``car_dtfl_poly``: the quartic of Example 3.4.1;
``trailer_adtfl_circle`` and ``trailer_atfl_circle``: the trailer's laws,
chapter 4). Only
public interfaces are used (the law's ``evaluate``, the closed loop of
:mod:`pathfollow.studies.closed_loop`, the built FMU through fmpy); where the time
goes inside is read from cProfile, by function name, so renaming a private
piece of the law changes a row label, not whether the script runs.

1. Set-up: ``Law(params)`` cold, in fresh processes (the import timed
   apart from the construction), and warm (again in this process); the
   construction's phases from a cProfile of one more cold construction; the
   import split (``python -X importtime``); the built FMU's cold set-up
   through fmpy in a fresh process (load, instantiate, exitInitialization).
2. Per step, warm: the closed loop (:func:`~pathfollow.studies.closed_loop.sampled_loop`,
   Gauss-Seidel, from the scenario's start, re-run until ``--steps`` rows)
   is recorded, then replayed row by row: ``evaluate`` on the recorded
   ``(t, x, zeta)`` (warm-started as in the run) and the built FMU through
   fmpy's typed C calls (``fmi2SetReal`` + ``fmi2DoStep`` + ``fmi2GetReal``,
   as :mod:`pathfollow.ssp.master` calls them) with the recorded states as
   inputs: the same loop, so its outputs must equal the recorded ones.
3. Where ``evaluate``'s time goes: a cProfile of the replayed calls, the
   phases by function name, and the top functions.
4. The targets: set-up under 2 s cold; under 50 us of controller time per
   step.

The machines are small shared VMs: figures move by 10-30 % between runs.
This is a script, not a test: nothing asserts a speed. ``--quick`` runs
every section at a tiny size (a smoke test).
"""
from __future__ import annotations

import argparse
import cProfile
import json
import os
import platform
import pstats
import statistics
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path as FilePath
from typing import Any

from pathfollow.cli import end_process

ROOT = FilePath(__file__).resolve().parents[1]
SCENARIOS = {"sine": "car_dtfl_sine", "quartic": "car_dtfl_poly",
             "trailer": "trailer_adtfl_circle", "trailer-atfl": "trailer_atfl_circle"}
"""Label -> scenario; each runs the law and plant its .ssd names (the registry's classes)."""
COLD_CALLS = 10
TARGET_SETUP_S, TARGET_STEP_US = 2.0, 50.0

# Phases by (file name suffix or "", function name). A profiled function
# counts once per phase however deeply it nests (cse calls cse).
SETUP_PHASES = {
    "Path(...)": [("paths.py", "__init__")],
    "parse_expression": [("", "parse_expression")],
    "differentiate": [("expressions.py", "differentiate")],
    "lie_derivative": [("", "lie_derivative")],
    "implicit form": [("", "implicit_form")],
    "lambdify": [("", "lambdify")],
    "  of which cse": [("", "cse")],
}
STEP_PHASES = {
    "projection": [("paths.py", "project"), ("paths.py", "project_global")],
    "arc length": [("paths.py", "arc_length")],
    "sigma .. sigma^(4)": [("paths.py", "curve_jet")],
    "jet of s": [("implicit_forms.py", ""), ("implicitization.py", "")],
    "lambdified law": [("", "_lambdifygenerated")],
}

# A fresh interpreter: import, construct once (cold), optionally under cProfile.
CHILD = r'''
import cProfile, json, marshal, sys, time
t0 = time.perf_counter()
from pathfollow.fmus.registry import entry
law_class = entry(sys.argv[3]).load()
t1 = time.perf_counter()
params, profile_to = json.loads(sys.argv[1]), sys.argv[2]
profiler = cProfile.Profile() if profile_to else None
t2 = time.perf_counter()
if profiler:
    profiler.enable()
law_class(params)
if profiler:
    profiler.disable()
    profiler.dump_stats(profile_to)
print(json.dumps({"import": t1 - t0, "construct": time.perf_counter() - t2}))
'''

# The built FMU's cold set-up in a fresh interpreter, as fmpy (and ssp.master) do it.
FMU_CHILD = r'''
import json, sys, time
t0 = time.perf_counter()
from fmpy.fmi2 import FMU2Slave
t1 = time.perf_counter()
spec = json.loads(sys.argv[1])
slave = FMU2Slave(guid=spec["guid"], unzipDirectory=spec["dir"],
                  modelIdentifier=spec["model"], instanceName="bench")
t2 = time.perf_counter()
slave.instantiate(loggingOn=False)
slave.setupExperiment(startTime=spec["start"])
t3 = time.perf_counter()
for kind, (vrs, values) in spec["params"].items():
    getattr(slave, "set" + kind)(vrs, values)
slave.enterInitializationMode()
slave.setReal(spec["in_vrs"], spec["inputs"])
slave.exitInitializationMode()
t4 = time.perf_counter()
slave.terminate()
slave.freeInstance()
print(json.dumps({"fmpy import": t1 - t0, "load": t2 - t1, "instantiate": t3 - t2,
                  "init": t4 - t3, "total": t4 - t0}))
'''

IMPORT_MODULES = ("numpy", "sympy", "scipy.integrate", "scipy.optimize", "control",
                  "pathfollow.plants", "pathfollow.controllers.paths",
                  "pathfollow.controllers.dtfl")


def med(values) -> float:
    return statistics.median(values)


def spread(values, fmt: str = "{:.2f}") -> str:
    """'median [min-max]' of a few runs."""
    if len(values) == 1:
        return fmt.format(values[0])
    return f"{fmt.format(med(values))} [{fmt.format(min(values))}-{fmt.format(max(values))}]"


def child(script: str, argument: str, *extra: str, cwd: FilePath = ROOT) -> dict[str, Any]:
    """Run ``script`` in a fresh interpreter; its last stdout line (JSON) plus wall time."""
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", script, argument, *extra], cwd=str(cwd),
                          capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"child process failed:\n{proc.stderr}")
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    out["wall"] = time.perf_counter() - start
    return out


def phase_times(stats: pstats.Stats, phases: dict[str, list[tuple[str, str]]]
                ) -> dict[str, float | None]:
    """Cumulative seconds per phase from a profile; None where no function matched.

    A call counts only where its caller is outside the phase, so nested and
    recursive calls of a phase's functions are not counted twice.
    """
    out: dict[str, float | None] = {}
    for phase, patterns in phases.items():
        def matches(key) -> bool:
            filename, _, name = key
            return any(filename.endswith(suffix) and (not fn or name == fn)
                       for suffix, fn in patterns)
        keys = [k for k in stats.stats if matches(k)]
        if not keys:
            out[phase] = None
            continue
        total = 0.0
        for key in keys:
            callers = stats.stats[key][4]
            if not callers:  # called from the top level
                total += stats.stats[key][3]
            total += sum(c[3] for caller, c in callers.items() if not matches(caller))
        out[phase] = total
    return out


def top_functions(stats: pstats.Stats, rows: int) -> list[str]:
    """The ``rows`` functions with the most own time: 'tottime ncalls file:line(name)'."""
    entries = sorted(stats.stats.items(), key=lambda item: -item[1][2])[:rows]
    return [f"{tt * 1e3:9.1f} ms {nc:8d}  {FilePath(f).name}:{line}({name})"
            for (f, line, name), (_, nc, tt, _, _) in entries]


# ---------------------------------------------------------------------------
class Scenario:
    """Parameters, start and FMU of one scenario; its recorded closed loop."""

    def __init__(self, label: str, name: str, build_dir: FilePath) -> None:
        from fmpy import read_model_description

        from pathfollow.fmus import registry
        from pathfollow.scenarios import component_parameters, open_target

        self.label, self.name = label, name
        with open_target(name, build_dir) as target:
            self.law_params = component_parameters(target, "controller")
            plant_params = component_parameters(target, "plant")
            self.fmu = target.fmus["controller"]
            models = {c: read_model_description(str(target.fmus[c]), validate=False).modelName
                      for c in ("plant", "controller")}
            experiment = target.system.default_experiment
            self.start = float(experiment.start_time or 0.0)
            self.stop = float(experiment.stop_time)
        self.model = models["controller"]
        self.law_class = registry.entry(self.model).load()
        self.plant = registry.entry(models["plant"]).load()
        self.physical = {p.name: float(plant_params[p.name]) for p in self.plant.parameters}
        self.x0 = [float(plant_params[f"{s}0"]) for s in self.plant.states]

    def record(self, steps: int, h: float) -> list:
        """Closed-loop runs from the start until ``steps`` rows: [(LoopResult, rows)]."""
        from pathfollow.studies.closed_loop import sampled_loop

        runs, left = [], steps
        while left > 0:
            n = min(left, round((self.stop - self.start) / h))
            loop = sampled_loop(self.plant, self.physical, self.x0, self.law_class(self.law_params),
                                h, self.start + n * h, start_time=self.start)
            if loop.failure:
                raise RuntimeError(f"{self.label}: {loop.failure}")
            runs.append((loop, n))
            left -= n
        return runs

    def replay_law(self, runs, profiler: cProfile.Profile | None = None) -> list[float]:
        """evaluate on the recorded rows, in order, one fresh law per run [us per call]."""
        us, clock = [], time.perf_counter_ns
        for loop, n in runs:
            law = self.law_class(self.law_params)
            for k in range(n):
                t, x, z = loop.time[k], list(loop.states[k]), list(loop.law_states[k])
                if profiler:
                    profiler.enable()
                a = clock()
                law.evaluate(t, x, z)
                b = clock()
                if profiler:
                    profiler.disable()
                us.append((b - a) / 1e3)
        return us

    def fmu_spec(self, unzip: FilePath) -> dict[str, Any]:
        from fmpy import read_model_description

        md = read_model_description(str(self.fmu), validate=False)
        variables = {v.name: v for v in md.modelVariables}
        params: dict[str, tuple[list[int], list[Any]]] = {}
        for name, value in self.law_params.items():
            vrs, values = params.setdefault(variables[name].type, ([], []))
            vrs.append(variables[name].valueReference)
            values.append(value)
        return {"guid": md.guid, "dir": str(unzip), "model": md.coSimulation.modelIdentifier,
                "start": self.start, "params": params, "inputs": self.x0,
                "in_vrs": [variables[s].valueReference for s in self.plant.states],
                "out_vrs": [v.valueReference for v in md.modelVariables
                            if v.causality == "output"]}

    def replay_fmu(self, spec: dict[str, Any], runs) -> tuple[list[float], float]:
        """The FMU fed the recorded states (the same Gauss-Seidel loop): us per step,
        and the largest difference of its outputs to the recorded law outputs."""
        from fmpy.fmi2 import FMU2Slave, fmi2Real, fmi2ValueReference

        n_in, n_out = len(spec["in_vrs"]), len(spec["out_vrs"])
        in_vr = (fmi2ValueReference * n_in)(*spec["in_vrs"])
        out_vr = (fmi2ValueReference * n_out)(*spec["out_vrs"])
        buffer, out = (fmi2Real * n_in)(), (fmi2Real * n_out)()
        us, gap, clock = [], 0.0, time.perf_counter_ns
        for loop, n in runs:
            slave = FMU2Slave(guid=spec["guid"], unzipDirectory=spec["dir"],
                              modelIdentifier=spec["model"], instanceName="bench")
            slave.instantiate(loggingOn=False)
            try:
                slave.setupExperiment(startTime=self.start)
                for kind, (vrs, values) in spec["params"].items():
                    getattr(slave, "set" + kind)(vrs, values)
                slave.enterInitializationMode()
                slave.setReal(spec["in_vrs"], self.x0)
                slave.exitInitializationMode()
                dll, comp = slave.dll, slave.component
                c_set, c_step, c_get = dll.fmi2SetReal, dll.fmi2DoStep, dll.fmi2GetReal
                for k in range(n - 1):
                    t, h = loop.time[k], loop.time[k + 1] - loop.time[k]
                    a = clock()
                    buffer[:] = list(loop.states[k + 1])
                    status = c_set(comp, in_vr, n_in, buffer)
                    status |= c_step(comp, t, h, 1)
                    status |= c_get(comp, out_vr, n_out, out)
                    b = clock()
                    if status > 1:
                        raise RuntimeError(f"{self.label}: FMU step failed at t = {t}")
                    us.append((b - a) / 1e3)
                    gap = max(gap, max(abs(o - r) for o, r in zip(out, loop.outputs[k + 1])))
                slave.terminate()
            finally:
                slave.freeInstance()
        return us, gap


def import_split() -> dict[str, float]:
    """Cumulative import time [s] of some modules at their first import (-X importtime)."""
    proc = subprocess.run([sys.executable, "-X", "importtime", "-c",
                           "import pathfollow.controllers.dtfl"], cwd=str(ROOT),
                          capture_output=True, text=True, check=False)
    out = {}
    for line in proc.stderr.splitlines():
        if line.startswith("import time:") and line.count("|") == 2:
            _, cumulative, name = (part.strip() for part in line[12:].split("|"))
            if name in IMPORT_MODULES and cumulative.isdigit():
                out[name] = int(cumulative) / 1e6
    return out


def print_phases(columns: dict[str, dict[str, float | None]], totals: dict[str, float],
                 unit: str, scale: float) -> None:
    print(f"  {'phase [' + unit + ']':24s}" + "".join(f"{c:>16s}" for c in columns))
    for phase in next(iter(columns.values())):
        cells = [("-" if c[phase] is None else
                  f"{c[phase] * scale:.3g} ({c[phase] / totals[label] * 100:.0f} %)")
                 for label, c in columns.items()]
        print(f"  {phase:24s}" + "".join(f"{cell:>16s}" for cell in cells))
    print(f"  {'total (profiled)':24s}" + "".join(f"{totals[c] * scale:>16.3g}" for c in columns))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=10_000,
                        help="evaluations per curve and engine (default 10,000)")
    parser.add_argument("--step-size", type=float, default=0.01, help="h [s]")
    parser.add_argument("--cold-runs", type=int, default=3,
                        help="fresh processes per curve for the cold set-up (default 3)")
    parser.add_argument("--build-dir", type=FilePath, default=None,
                        help="where the FMUs are (built if missing or stale; default: a "
                             "temporary folder)")
    parser.add_argument("--no-fmu", action="store_true", help="skip the built FMU (fmpy)")
    parser.add_argument("--profile-rows", type=int, default=12, help="top functions shown")
    parser.add_argument("--curves", nargs="+", choices=tuple(SCENARIOS), default=list(SCENARIOS))
    parser.add_argument("--quick", action="store_true",
                        help="tiny sizes (the quartic, 30 steps, only the profiled cold "
                             "process): a smoke test")
    args = parser.parse_args(argv)
    if args.quick:
        args.steps, args.cold_runs, args.profile_rows, args.curves = 30, 0, 5, ["quartic"]
    steps, h = args.steps, args.step_size
    if steps <= COLD_CALLS:
        parser.error(f"--steps must exceed {COLD_CALLS}")

    with tempfile.TemporaryDirectory(prefix="pathfollow-bench-dtfl-") as tmp:
        work = FilePath(tmp)
        build_dir = args.build_dir or work / "fmus"
        t0 = time.perf_counter()
        scenarios = {label: Scenario(label, SCENARIOS[label], build_dir)
                     for label in args.curves}
        print(f"Controller benchmark: {', '.join(f'{k} ({SCENARIOS[k]})' for k in scenarios)}; "
              f"FMUs ready in {time.perf_counter() - t0:.1f} s")
        print(f"python {platform.python_version()}, {platform.machine()}, {os.cpu_count()} "
              f"CPUs, load average before: {', '.join(f'{v:.2f}' for v in os.getloadavg())}")

        # -- 1. set-up ---------------------------------------------------------------
        print(f"\n1. Controller set-up [s]: cold = {args.cold_runs or 'no'} fresh processes per "
              "curve, median [min-max]" + ("" if args.cold_runs else " (only the profiled one, "
                                            "its construction inflated by cProfile)")
              + "; warm = again in this process")
        cold, setup_phases, setup_totals = {}, {}, {}
        for label, sc in scenarios.items():
            arg = json.dumps(sc.law_params)
            cold[label] = [child(CHILD, arg, "", sc.model) for _ in range(args.cold_runs)]
            dump = work / f"setup-{label}.prof"
            profiled = child(CHILD, arg, str(dump), sc.model)
            cold[label] = cold[label] or [profiled]
            stats = pstats.Stats(str(dump))
            setup_phases[label] = phase_times(stats, SETUP_PHASES)
            setup_totals[label] = stats.total_tt
        warm = {}
        for label, sc in scenarios.items():
            sc.law_class(sc.law_params)  # this process's first build of the curve
            start = time.perf_counter()
            sc.law_class(sc.law_params)
            warm[label] = time.perf_counter() - start
        print(f"  {'curve':8s} {'import':>18s} {'construct':>18s} {'process wall':>18s} "
              f"{'warm':>7s}")
        for label, runs in cold.items():
            print(f"  {label:8s} {spread([r['import'] for r in runs]):>18s} "
                  f"{spread([r['construct'] for r in runs]):>18s} "
                  f"{spread([r['wall'] for r in runs]):>18s} {warm[label]:7.3f}")
        split = import_split()
        print("  import split (-X importtime, cumulative s at first import): "
              + ", ".join(f"{m} {split[m]:.2f}" for m in IMPORT_MODULES if m in split))
        print("  construction phases (cProfile of one more cold construction, by function "
              "name; they nest: Path and\n  lie_derivative differentiate; cProfile's overhead "
              "inflates sympy's many small calls):")
        print_phases(setup_phases, setup_totals, "s", 1.0)

        specs, fmu_cold = {}, {}
        if not args.no_fmu:
            for label, sc in scenarios.items():
                unzip = work / f"unzip-{label}"
                with zipfile.ZipFile(sc.fmu) as archive:
                    archive.extractall(unzip)
                specs[label] = sc.fmu_spec(unzip)
                # Not from ROOT: the FMU must import the copy of the packages it carries.
                fmu_cold[label] = child(FMU_CHILD, json.dumps(specs[label]), cwd=work)
            keys = ["fmpy import", "load", "instantiate", "init", "total", "wall"]
            print("\n  built FMU, cold, fmpy in a fresh process (instantiate imports the "
                  "packages; init builds the law) [s]")
            print(f"  {'curve':8s}" + "".join(f"{k:>13s}" for k in keys))
            for label, r in fmu_cold.items():
                print(f"  {label:8s}" + "".join(f"{r[k]:13.3f}" for k in keys))

        # -- 2. per step -------------------------------------------------------------
        print(f"\n2. Controller time per step [us], h = {h:g}, {steps} rows of the closed "
              f"loop per curve replayed; cold = first {COLD_CALLS} calls, warm = median")
        print(f"  {'curve':8s} {'engine':28s} {'warm':>8s} {'mean':>8s} {'p90':>8s}  cold")
        warm_step: dict[tuple[str, str], float] = {}
        records, checks = {}, []
        for label, sc in scenarios.items():
            records[label] = sc.record(steps, h)
            timings = {f"{sc.model}.evaluate": sc.replay_law(records[label])}
            if label in specs:
                timings["built FMU (fmpy C calls)"], gap = sc.replay_fmu(specs[label],
                                                                         records[label])
                checks.append(f"{label} {gap:.1e}")
            for engine, us in timings.items():
                warm_step[(label, engine)] = med(us)
                ordered = sorted(us)
                print(f"  {label:8s} {engine:28s} {med(us):8.1f} {statistics.fmean(us):8.1f} "
                      f"{ordered[int(0.9 * (len(us) - 1))]:8.1f}  "
                      + " ".join(f"{v:.0f}" for v in us[:COLD_CALLS]))
        if checks:
            print("  the FMU's outputs against the recorded loop's, max |difference|: "
                  + "; ".join(checks))

        # -- 3. where evaluate's time goes ---------------------------------------------
        print("\n3. Where evaluate's time goes (cProfile of the replayed calls, by function "
              "name; per call)")
        step_phases, step_totals, profiles = {}, {}, {}
        for label, sc in scenarios.items():
            profiler = cProfile.Profile()
            calls = len(sc.replay_law(records[label], profiler))
            stats = pstats.Stats(profiler)
            step_phases[label] = {k: (None if v is None else v / calls)
                                  for k, v in phase_times(stats, STEP_PHASES).items()}
            step_totals[label] = stats.total_tt / calls
            profiles[label] = stats
        print_phases(step_phases, step_totals, "us", 1e6)
        for label, stats in profiles.items():
            print(f"  top functions by own time, {label} (ms over all calls, calls):")
            for line in top_functions(stats, args.profile_rows):
                print("    " + line)

        # -- 4. targets ------------------------------------------------------------------
        print(f"\n4. Targets: set-up < {TARGET_SETUP_S:g} s cold; controller < "
              f"{TARGET_STEP_US:g} us per step")
        for label, runs in cold.items():
            construct = med([r["construct"] for r in runs])
            both = med([r["import"] + r["construct"] for r in runs])
            line = (f"  {label:8s} construction {construct:.2f} s "
                    f"{'MET' if construct < TARGET_SETUP_S else 'MISSED'}; import + "
                    f"construction {both:.2f} s {'MET' if both < TARGET_SETUP_S else 'MISSED'}")
            if label in fmu_cold:
                total = fmu_cold[label]["total"]
                line += f"; FMU {total:.2f} s {'MET' if total < TARGET_SETUP_S else 'MISSED'}"
            print(line)
            for (curve, engine), us in warm_step.items():
                if curve == label:
                    print(f"  {'':8s} {engine} {us:.1f} us "
                          f"{'MET' if us < TARGET_STEP_US else 'MISSED'}")
        # The trailer issue's targets, as ratios within this one run (the machines are noisy).
        car = {e.split(".")[0]: us for (c, e), us in warm_step.items() if c == "sine"}
        trailer = {e.split(".")[0]: us for (c, e), us in warm_step.items() if c == "trailer"}
        if car and trailer:
            for engine in ("CarDTFL", "built FMU (fmpy C calls)"):
                other = "TrailerADTFL" if engine == "CarDTFL" else engine
                if engine in car and other in trailer:
                    ratio = trailer[other] / car[engine]
                    print(f"  trailer/car per step ({engine if engine != 'CarDTFL' else 'evaluate'}"
                          f"): {ratio:.2f} {'MET' if ratio <= 1.5 else 'MISSED'} (target <= 1.5)")
        for label in ("trailer", "trailer-atfl"):
            if label in cold:
                both = med([r["import"] + r["construct"] for r in cold[label]])
                print(f"  {label} import + construction {both:.2f} s cold "
                      f"{'MET' if both < 3.0 else 'MISSED'} (target < 3 s)")
        print(f"  load average after: {', '.join(f'{v:.2f}' for v in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    end_process(main() or 0)  # past pythonfmu's heap corruption at exit (end_process)
