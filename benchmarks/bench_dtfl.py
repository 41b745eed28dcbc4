"""Set-up and per-step cost of the car's dynamic TFL (CarDTFL), law and FMU.

Usage::

    python benchmarks/bench_dtfl.py [--steps 10000] [--step-size 0.01]
                                    [--cold-runs 3] [--build-dir DIR] [--no-fmu]

Two curves, with the parameters of their scenarios (read with
``ssp.scenarios.component_parameters`` from ``ssp/car_dtfl_sine.ssd`` and
``ssp/car_dtfl_poly.ssd``):

* ``sine``: sigma = (l, cos l), implicit ``y - cos(x)``, l in [-40, 10];
* ``quartic``: Example 3.4.1, sigma = (l**4 - l + 1, l**3 + l + 1), implicit
  ``-y**4 + x**3 + 7*y**3 + ... - 23``, l in [-2.5, 2.5].

It prints

1. the instantiation time of ``CarDTFL`` (parse + symbolic derivation +
   lambdify): cold, in fresh ``python -c`` processes (the import of
   ``controllers.dtfl`` timed separately from the construction), and warm
   (constructed again in this process); the split of the construction into
   ``Path(...)``, the ``speed_ref`` compile, the symbolic part of
   ``_derive`` and the lambdify calls (``time.perf_counter`` around the
   pieces, by monkeypatching them); and the cold set-up of the built FMU
   through fmpy (load, instantiate, exitInitializationMode);
2. the controller time per step along the closed loop (law + plant
   in-process, h = 0.01, from the scenario's start; the scenario is re-run
   from its start until ``--steps`` evaluations are collected, so the
   projection is warm-started as in a real run): ``CarDTFL.evaluate``
   alone; the ``ControllerSlave`` Python object (``set_real`` + ``do_step``
   + ``get_real`` of every output, the master's Gauss-Seidel sequence); and
   the built FMU through fmpy's typed C functions (as ``ssp.master`` calls
   them). Cold: the first 10 calls; warm: the median over all of them;
3. where the time of ``evaluate`` goes: each piece (projection, arc length,
   the lambdified law, the tangential law, the 2x2 solve) re-timed alone on
   the recorded trajectory, the rest by difference; and a cProfile of the
   same evaluations;
4. the targets: set-up under 2 s cold; under 50 us of controller time per
   step.

The machines are small shared VMs: figures move by 10-30 % between runs.
This is a script, not a test: nothing asserts a speed.
"""
from __future__ import annotations

import argparse
import cProfile
import importlib.util
import io
import json
import math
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
from typing import Any, Callable

ROOT = FilePath(__file__).resolve().parents[1]

SCENARIOS = {"sine": "car_dtfl_sine", "quartic": "car_dtfl_poly"}
COLD_CALLS = 10
REPLAY_REPEATS = 3
TARGET_SETUP_S = 2.0
TARGET_STEP_US = 50.0
REFERENCE_STEP_US = 120.0  # the issue: "a straightforward lambdified law with a Newton
#                            projection costs about 120"

# Monkeypatching timers around the pieces of CarDTFL.__init__. Executed in
# this process and, as source text, in the cold child processes.
INSTRUMENT = r'''
import time as _bench_time

def instrument():
    """Wrap the set-up pieces with timers; return (seconds by key, restore)."""
    import importlib
    import sympy
    cse_main = importlib.import_module("sympy.simplify.cse_main")  # sympy.simplify: a function
    import pathfollow.controllers.dtfl as dtfl
    import pathfollow.controllers.paths as paths
    acc, phase, undo, active = {}, ["other"], [], {}

    def timed(owner, attr, key, top=False):
        original = getattr(owner, attr)

        def wrapper(*args, **kwargs):
            if active.get(key):  # nested call of the same piece (cse calls cse): once
                return original(*args, **kwargs)
            name = key if top else phase[-1] + "." + key
            if top:
                phase.append(key)
            active[key] = True
            start = _bench_time.perf_counter()
            try:
                return original(*args, **kwargs)
            finally:
                acc[name] = acc.get(name, 0.0) + _bench_time.perf_counter() - start
                active[key] = False
                if top:
                    phase.pop()
        setattr(owner, attr, wrapper)
        undo.append((owner, attr, original))

    timed(paths.Path, "__init__", "path", top=True)
    timed(dtfl.DynamicTransverseLaw, "_gains", "gains", top=True)
    timed(dtfl.DynamicTransverseLaw, "_speed_reference", "speed_ref", top=True)
    timed(dtfl.DynamicTransverseLaw, "_derive", "derive", top=True)
    timed(sympy, "lambdify", "lambdify")
    timed(cse_main, "cse", "cse")          # lambdify(cse=True) imports it at call time
    for module in (paths, dtfl):
        timed(module, "parse_expression", "parse")
        timed(module, "differentiate", "diff")
    timed(dtfl, "lie_derivative", "lie")

    def restore():
        for owner, attr, original in reversed(undo):
            setattr(owner, attr, original)
    return acc, restore
'''

# One fresh interpreter: import, construct once (cold), then the other curve.
CHILD = INSTRUMENT + r'''
import json, sys, time
t0 = time.perf_counter()
from pathfollow.controllers.dtfl import CarDTFL
t1 = time.perf_counter()
params, other, mode = json.loads(sys.argv[1]), json.loads(sys.argv[2]), sys.argv[3]
acc = None
if mode == "breakdown":
    acc, _ = instrument()
t2 = time.perf_counter()
CarDTFL(params)
t3 = time.perf_counter()
out = {"import": t1 - t0, "construct": t3 - t2, "breakdown": acc}
if mode == "plain":
    t4 = time.perf_counter()
    CarDTFL(other)
    out["other"] = time.perf_counter() - t4
print(json.dumps(out))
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
t4 = time.perf_counter()
slave.exitInitializationMode()
out = slave.getReal(spec["out_vrs"])
t5 = time.perf_counter()
slave.terminate()
slave.freeInstance()
print(json.dumps({"fmpy import": t1 - t0, "load": t2 - t1, "instantiate": t3 - t2,
                  "parameters": t4 - t3, "exit init": t5 - t4, "total": t5 - t0,
                  "v": out[0]}))
'''

_namespace: dict[str, Any] = {}
exec(INSTRUMENT, _namespace)  # the same instrument() as in the children  # noqa: S102
instrument = _namespace["instrument"]


# ---------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------
def med(values) -> float:
    return statistics.median(values)


def spread(values, fmt: str = "{:.2f}") -> str:
    """'median [min-max]' of a few runs."""
    if len(values) == 1:
        return fmt.format(values[0])
    return f"{fmt.format(med(values))} [{fmt.format(min(values))}-{fmt.format(max(values))}]"


def quantile(values, q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, int(q * len(s)))]


def load_slave_class():
    """The CarDTFL slave class from its FMU script (as tests/unit/test_adapter.py)."""
    script = ROOT / "fmus" / "scripts" / "pathfollow_car_dtfl.py"
    spec = importlib.util.spec_from_file_location("_bench_dtfl_slave", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.CarDTFL


class Scenario:
    """Parameters and start of one scenario, and the closed loops on it."""

    def __init__(self, label: str, name: str, build_dir: FilePath) -> None:
        from pathfollow.scenarios import component_parameters, open_target

        self.label, self.name = label, name
        with open_target(name, build_dir) as target:
            self.law_params = component_parameters(target, "controller")
            self.plant_params = component_parameters(target, "plant")
            self.fmu = target.fmus["controller"]
            experiment = target.system.default_experiment
            self.start = float(experiment.start_time or 0.0)
            self.stop = float(experiment.stop_time)
        from pathfollow.plants import CAR

        self.plant = CAR
        self.physical = {p.name: float(self.plant_params[p.name]) for p in CAR.parameters}
        self.x0 = [float(self.plant_params[f"{s}0"]) for s in CAR.states]

    def episodes(self, steps: int, h: float):
        """Lengths of the runs from the start that give ``steps`` evaluations."""
        per_run = int(round((self.stop - self.start) / h))
        while steps > 0:
            yield min(per_run, steps)
            steps -= per_run

    # -- the law alone ------------------------------------------------------------
    def run_law(self, steps: int, h: float):
        """Closed loop u_k = law(x_k): times of evaluate (ns), the trajectory, final x."""
        from pathfollow.controllers.dtfl import CarDTFL
        from pathfollow.plants import step_held

        ns, records, finals = [], [], []
        clock = time.perf_counter_ns
        for n in self.episodes(steps, h):
            law = CarDTFL(self.law_params)
            x, z = list(self.x0), law.initial_state()
            for k in range(n):
                t = self.start + k * h
                guess = law._guess
                a = clock()
                ev = law.evaluate(t, x, z)
                b = clock()
                ns.append(b - a)
                records.append((t, tuple(x), tuple(z), guess))
                z = law.advance(z, ev.hold, h)
                x = step_held(self.plant, t, x, ev.values[:2], self.physical, h)
            finals.append(x)
        return ns, records, finals[0]

    # -- the ControllerSlave object in-process ---------------------------------
    def run_slave(self, slave_class, steps: int, h: float, resources: str):
        """set_real + do_step + get_real per step (ns), exit_initialization_mode (s)."""
        from pythonfmu import Boolean, Integer, Real, String

        from pathfollow.plants import step_held

        ns, inits, finals = [], [], []
        clock = time.perf_counter_ns
        for n in self.episodes(steps, h):
            slave = slave_class(instance_name="bench", resources=resources)
            refs = {v.name: vr for vr, v in slave.vars.items()}
            inputs = [refs[s] for s in self.plant.states]
            outputs = [vr for vr, v in slave.vars.items() if v.causality.name == "output"]
            setters = {Real: slave.set_real, Integer: slave.set_integer,
                       Boolean: slave.set_boolean, String: slave.set_string}
            for name, value in self.law_params.items():
                var = slave.vars[refs[name]]
                setters[type(var)]([refs[name]], [value])
            slave.setup_experiment(self.start, self.stop, None)
            slave.enter_initialization_mode()
            slave.set_real(inputs, self.x0)
            a = time.perf_counter()
            slave.exit_initialization_mode()
            out = slave.get_real(outputs)
            inits.append(time.perf_counter() - a)
            x = list(self.x0)
            for k in range(n):
                t = self.start + k * h
                x = step_held(self.plant, t, x, out[:2], self.physical, h)
                a = clock()
                slave.set_real(inputs, x)
                if not slave.do_step(t, h):
                    raise RuntimeError(f"{self.label}: ControllerSlave.do_step failed at t = {t}")
                out = slave.get_real(outputs)
                b = clock()
                ns.append(b - a)
            slave.terminate()
            finals.append(x)
        return ns, inits, finals[0]

    # -- the built FMU through fmpy --------------------------------------------------
    def fmu_spec(self, unzip: FilePath) -> dict[str, Any]:
        from fmpy import read_model_description

        md = read_model_description(str(self.fmu), validate=False)
        variables = {v.name: v for v in md.modelVariables}
        params: dict[str, tuple[list[int], list[Any]]] = {}
        for name, value in self.law_params.items():
            var = variables[name]
            vrs, values = params.setdefault(var.type, ([], []))
            vrs.append(var.valueReference)
            values.append(value)
        return {"guid": md.guid, "dir": str(unzip), "model": md.coSimulation.modelIdentifier,
                "start": self.start, "params": params, "inputs": self.x0,
                "in_vrs": [variables[s].valueReference for s in self.plant.states],
                "out_vrs": [v.valueReference for v in md.modelVariables
                            if v.causality == "output"]}

    def run_fmu(self, spec: dict[str, Any], steps: int, h: float):
        """fmi2SetReal + fmi2DoStep + fmi2GetReal per step (ns), typed C calls."""
        from fmpy.fmi2 import FMU2Slave, fmi2Real, fmi2ValueReference

        from pathfollow.plants import step_held

        ns, inits, finals = [], [], []
        clock = time.perf_counter_ns
        n_in, n_out = len(spec["in_vrs"]), len(spec["out_vrs"])
        in_vr = (fmi2ValueReference * n_in)(*spec["in_vrs"])
        out_vr = (fmi2ValueReference * n_out)(*spec["out_vrs"])
        buffer, out = (fmi2Real * n_in)(), (fmi2Real * n_out)()
        for n in self.episodes(steps, h):
            slave = FMU2Slave(guid=spec["guid"], unzipDirectory=spec["dir"],
                              modelIdentifier=spec["model"], instanceName="bench")
            slave.instantiate(loggingOn=False)
            slave.setupExperiment(startTime=self.start)
            for kind, (vrs, values) in spec["params"].items():
                getattr(slave, "set" + kind)(vrs, values)
            slave.enterInitializationMode()
            slave.setReal(spec["in_vrs"], self.x0)
            a = time.perf_counter()
            slave.exitInitializationMode()
            inits.append(time.perf_counter() - a)
            dll, comp = slave.dll, slave.component
            c_set, c_step, c_get = dll.fmi2SetReal, dll.fmi2DoStep, dll.fmi2GetReal
            c_get(comp, out_vr, n_out, out)
            x = list(self.x0)
            for k in range(n):
                t = self.start + k * h
                x = step_held(self.plant, t, x, out[:2], self.physical, h)
                a = clock()
                buffer[:] = x
                status = c_set(comp, in_vr, n_in, buffer)
                status |= c_step(comp, t, h, 1)
                status |= c_get(comp, out_vr, n_out, out)
                b = clock()
                if status > 1:
                    raise RuntimeError(f"{self.label}: FMU step failed at t = {t}")
                ns.append(b - a)
            slave.terminate()
            slave.freeInstance()
            finals.append(x)
        return ns, inits, finals[0]


# ---------------------------------------------------------------------------
# 1. set-up
# ---------------------------------------------------------------------------
def cold_child(params: dict, other: dict, mode: str) -> dict[str, Any]:
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", CHILD, json.dumps(params), json.dumps(other),
                           mode], cwd=str(ROOT), capture_output=True, text=True, check=False)
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        raise RuntimeError(f"cold child failed:\n{proc.stderr}")
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    out["wall"] = wall
    return out


def fmu_child(spec: dict[str, Any], cwd: FilePath) -> dict[str, Any]:
    # Not from ROOT: the FMU must import the copy of the packages it carries.
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", FMU_CHILD, json.dumps(spec)], cwd=str(cwd),
                          capture_output=True, text=True, check=False)
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        raise RuntimeError(f"FMU child failed:\n{proc.stderr}")
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    out["wall"] = wall
    return out


IMPORT_MODULES = ("numpy", "sympy", "scipy.integrate", "scipy.optimize", "control",
                  "matplotlib.pyplot", "scipy.signal", "pathfollow.plants", "pathfollow.controllers.paths",
                  "pathfollow.controllers.gains", "pathfollow.controllers.dtfl")


def import_split() -> dict[str, float]:
    """Cumulative import time [s] of some modules, at their first import (-X importtime)."""
    proc = subprocess.run([sys.executable, "-X", "importtime", "-c",
                           "from pathfollow.controllers.dtfl import CarDTFL"], cwd=str(ROOT),
                          capture_output=True, text=True, check=False)
    out = {}
    for line in proc.stderr.splitlines():
        if not line.startswith("import time:") or "|" not in line:
            continue
        _, cumulative, name = (part.strip() for part in line[len("import time:"):].split("|"))
        if name in IMPORT_MODULES and cumulative.isdigit():
            out[name] = int(cumulative) / 1e6
    return out


def warm_breakdown(params: dict) -> tuple[float, dict[str, float]]:
    from pathfollow.controllers.dtfl import CarDTFL

    acc, restore = instrument()
    try:
        start = time.perf_counter()
        CarDTFL(params)
        total = time.perf_counter() - start
    finally:
        restore()
    return total, acc


BREAKDOWN_ROWS = [
    ("Path(...)", "path", None),
    ("  parse", "path.parse", None),
    ("  differentiate", "path.diff", None),
    ("  lambdify (5 calls)", "path.lambdify", None),
    ("    of which cse", "path.cse", None),
    ("  grid, checks, arc table", None, lambda b: b.get("path", 0.0) - b.get("path.parse", 0.0)
     - b.get("path.diff", 0.0) - b.get("path.lambdify", 0.0)),
    ("gains", "gains", None),
    ("speed_ref compile", "speed_ref", None),
    ("  parse + differentiate", None, lambda b: b.get("speed_ref.parse", 0.0)
     + b.get("speed_ref.diff", 0.0)),
    ("  lambdify", "speed_ref.lambdify", None),
    ("_derive symbolic", None, lambda b: b.get("derive", 0.0) - b.get("derive.lambdify", 0.0)),
    ("  lie_derivative", "derive.lie", None),
    ("_derive lambdify", "derive.lambdify", None),
    ("  of which cse", "derive.cse", None),
    ("other (__init__ rest)", None, lambda b: b["total"] - b.get("path", 0.0)
     - b.get("gains", 0.0) - b.get("speed_ref", 0.0) - b.get("derive", 0.0)),
    ("total construction", "total", None),
]


def print_breakdown(columns: dict[str, dict[str, float]]) -> None:
    header = f"  {'piece [s]':28s}" + "".join(f"{name:>14s}" for name in columns)
    print(header)
    for label, key, fn in BREAKDOWN_ROWS:
        cells = []
        for b in columns.values():
            value = fn(b) if fn is not None else b.get(key, 0.0)
            cells.append(f"{value:14.3f}")
        print(f"  {label:28s}" + "".join(cells))


# ---------------------------------------------------------------------------
# 3. where the time goes
# ---------------------------------------------------------------------------
def replay_split(scenario: Scenario, records) -> list[tuple[str, float, str]]:
    """Re-time each piece of evaluate alone on the recorded trajectory (median us)."""
    from pathfollow.controllers.dtfl import CarDTFL

    law = CarDTFL(scenario.law_params)
    path, r = law.path, law.relative_degree
    clock = time.perf_counter_ns
    rows = [rec for rec in records if rec[3] is not None]  # warm-started calls only

    def each(fn: Callable[[tuple], Any]) -> float:
        best = math.inf
        for _ in range(REPLAY_REPEATS):  # best of a few medians: less noise from the VM
            ns = []
            for rec in rows:
                a = clock()
                fn(rec)
                ns.append(clock() - a)
            best = min(best, med(ns) / 1e3)
        return best

    # the per-call inputs of the pieces, computed once
    inputs = []
    for t, y, z, guess in rows:
        point = scenario.plant.output(y, law._model_params)
        proj = path.project(point, guess)
        eta1 = path.arc_length(proj.l)
        jet = law._jet(point[0], point[1], proj.l)
        curve = path.curve_jet(proj.l)
        values = law._law(*y, *z, proj.l, *jet, *curve)
        b_pi, b_alpha, d11, d12, d21, d22 = values[2 * r - 1:2 * r + 5]
        w = (law._tangential(t, eta1, values[r:2 * r - 1]) - b_pi,
             sum(k * e for k, e in zip(law.k_transversal, values[:r])) - b_alpha)
        inputs.append((point, proj.l, eta1, values, ((d11, d12), (d21, d22)), w, jet, curve))
    by_rec = dict(zip((id(rec) for rec in rows), inputs))

    def full(rec):
        law._guess = rec[3]
        law.evaluate(rec[0], rec[1], rec[2])

    def project(rec):
        path.project(by_rec[id(rec)][0], rec[3])

    def arc(rec):
        path.arc_length(by_rec[id(rec)][1])

    def jet(rec):
        v = by_rec[id(rec)]
        law._jet(v[0][0], v[0][1], v[1])

    def lambdified(rec):
        v = by_rec[id(rec)]
        law._law(*rec[1], *rec[2], v[1], *v[6], *v[7])

    def curve_values(rec):
        path._jet4_last = (math.nan, ())  # measure the evaluation, not the memo
        path.curve_jet(by_rec[id(rec)][1])

    def tangential(rec):
        v = by_rec[id(rec)]
        law._tangential(rec[0], v[2], v[3][r:2 * r - 1])

    def solve(rec):
        v = by_rec[id(rec)]
        law._solve(v[4], v[5])

    # counts: _eval calls per projection (Newton iterations + final), |sigma'| per arc length
    counts = {"eval": 0, "speed": 0, "global": 0}
    f, speed_f, global_search = path._f, path._speed_f, path._global

    def counted_global(*args):
        counts["global"] += 1
        return global_search(*args)

    def counted_f(l):
        counts["eval"] += 1
        return f(l)

    def counted_speed(l):
        counts["speed"] += 1
        return speed_f(l)

    path._f, path._speed_f, path._global = counted_f, counted_speed, counted_global
    for rec in rows:
        project(rec)
    evals = counts["eval"] / len(rows)
    fallbacks = counts["global"]
    del path._global  # the class's method again
    for rec in rows:
        arc(rec)
    speeds = counts["speed"] / len(rows)
    path._f, path._speed_f = f, speed_f
    one_eval = each(lambda rec: path._eval(by_rec[id(rec)][1]))
    one_f = each(lambda rec: f(by_rec[id(rec)][1]))

    total = each(full)
    pieces = [("projection  Path.project", each(project),
               f"{evals:.2f} _eval per call, {one_eval:.2f} us each ({one_f:.2f} raw "
               f"lambdified); {fallbacks} fell back to the global search"),
              ("arc length  Path.arc_length", each(arc),
               f"{speeds:.1f} |sigma'| per call (8-point Gauss)"),
              ("jet of s", each(jet), f"{len(law._jet(0.0, 0.0, 0.0))} partials of the "
               f"implicit form ({law.form.name})"),
              ("sigma to sigma^(4)", each(curve_values), "Path.curve_jet (the law takes "
               "the path opaque)"),
              ("lambdified law  (13 values)", each(lambdified), ""),
              ("tangential law", each(tangential), "speed_ref lambdified + feedforward"),
              ("2x2 solve", each(solve), "")]
    rest = total - sum(p[1] for p in pieces)
    pieces.append(("rest of evaluate", rest, "finite checks, slicing, clamps, Evaluation, "
                   "tuple(float(..))"))
    pieces.append(("evaluate (replayed)", total,
                   f"{len(rows)} warm-started calls, best of {REPLAY_REPEATS} medians"))
    return pieces


def profile(scenario: Scenario, records, rows: int) -> str:
    from pathfollow.controllers.dtfl import CarDTFL

    law = CarDTFL(scenario.law_params)
    prof = cProfile.Profile()
    for t, y, z, guess in records:
        law._guess = guess
        prof.enable()
        law.evaluate(t, y, z)
        prof.disable()
    stream = io.StringIO()
    stats = pstats.Stats(prof, stream=stream)
    stats.sort_stats("tottime").print_stats(rows)
    lines = [ln for ln in stream.getvalue().splitlines() if ln.strip()]
    start = next(i for i, ln in enumerate(lines) if ln.lstrip().startswith("ncalls"))
    out = [lines[0].strip()]
    for ln in lines[start:]:
        out.append("  " + ln.replace(str(ROOT) + os.sep, "").rstrip())
    return "\n".join(out)


# ---------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=10_000,
                        help="evaluations per curve and engine (default 10,000)")
    parser.add_argument("--step-size", type=float, default=0.01, help="h [s]")
    parser.add_argument("--cold-runs", type=int, default=3,
                        help="fresh processes per curve for the cold set-up (default 3)")
    parser.add_argument("--warm-runs", type=int, default=3,
                        help="constructions in this process per curve (default 3)")
    parser.add_argument("--build-dir", type=FilePath, default=None,
                        help="where to build the FMUs (default: a temporary folder)")
    parser.add_argument("--no-fmu", action="store_true",
                        help="skip the built FMU (fmpy) runs")
    parser.add_argument("--profile-rows", type=int, default=14, help="cProfile rows shown")
    args = parser.parse_args(argv)
    steps, h = args.steps, args.step_size
    if steps <= COLD_CALLS:
        parser.error(f"--steps must exceed {COLD_CALLS}")

    with tempfile.TemporaryDirectory(prefix="pathfollow-bench-dtfl-") as tmp:
        work = FilePath(tmp)
        build_dir = args.build_dir or work / "fmus"
        t0 = time.perf_counter()
        scenarios = {label: Scenario(label, name, build_dir) for label, name in SCENARIOS.items()}
        ready = time.perf_counter() - t0
        print(f"CarDTFL benchmark: curves {', '.join(f'{k} ({v})' for k, v in SCENARIOS.items())}; "
              f"FMUs ready in {ready:.1f} s")
        print(f"python {platform.python_version()}, {platform.machine()}, {os.cpu_count()} CPUs, "
              f"load average before: {', '.join(f'{v:.2f}' for v in os.getloadavg())}")

        # -- 1. set-up -------------------------------------------------------------
        print("\n1. CarDTFL set-up (parse + symbolic derivation + lambdify) [s]")
        cold: dict[str, list[dict]] = {}
        cold_break: dict[str, dict] = {}
        labels = list(scenarios)
        for label, sc in scenarios.items():
            other = scenarios[labels[(labels.index(label) + 1) % len(labels)]].law_params
            cold[label] = [cold_child(sc.law_params, other, "plain")
                           for _ in range(max(1, args.cold_runs))]
            run = cold_child(sc.law_params, other, "breakdown")
            cold_break[label] = dict(run["breakdown"], total=run["construct"])
        from pathfollow.controllers.dtfl import CarDTFL

        warm: dict[str, list[float]] = {}
        warm_break: dict[str, dict] = {}
        for label, sc in scenarios.items():
            CarDTFL(sc.law_params)  # this process's first build of the curve
            warm[label] = []
            for _ in range(max(1, args.warm_runs)):
                start = time.perf_counter()
                CarDTFL(sc.law_params)
                warm[label].append(time.perf_counter() - start)
            total, acc = warm_breakdown(sc.law_params)
            warm_break[label] = dict(acc, total=total)
        n = max(1, args.cold_runs)
        print(f"  cold: {n} fresh `python -c` processes per curve, median [min-max]; "
              "warm: constructed again in this process")
        header = (f"  {'curve':8s} {'import':>18s} {'construct cold':>18s} "
                  f"{'import+construct':>18s} {'process wall':>18s} {'2nd curve':>7s} "
                  f"{'warm':>7s}")
        print(header)
        for label in scenarios:
            runs = cold[label]
            print(f"  {label:8s} {spread([r['import'] for r in runs]):>18s} "
                  f"{spread([r['construct'] for r in runs]):>18s} "
                  f"{spread([r['import'] + r['construct'] for r in runs]):>18s} "
                  f"{spread([r['wall'] for r in runs]):>18s} "
                  f"{med([r['other'] for r in runs]):7.2f} {med(warm[label]):7.3f}")
        print("  import: `from pathfollow.controllers.dtfl import CarDTFL` (sympy, scipy, python-control);"
              " process wall: the child's\n  whole life (interpreter start, import, both "
              "constructions); 2nd curve: the other curve built next in the\n  same child "
              "(a fresh expression in a warm process); warm: same parameters again (sympy's "
              "cache helps)")
        split = import_split()
        print("  import split (python -X importtime, one more fresh process; cumulative s at "
              "first import, nested\n  modules count where first imported):")
        print("   " + ", ".join(f"{name} {split[name]:.2f}" for name in IMPORT_MODULES
                                if name in split))
        print("\n  breakdown (perf_counter around the pieces; cold = one more fresh process)")
        print_breakdown({f"{label} cold": cold_break[label] for label in scenarios}
                        | {f"{label} warm": warm_break[label] for label in scenarios})

        fmu_cold: dict[str, dict] = {}
        specs: dict[str, dict] = {}
        if not args.no_fmu:
            for label, sc in scenarios.items():
                unzip = work / f"unzip-{label}"
                with zipfile.ZipFile(sc.fmu) as archive:
                    archive.extractall(unzip)
                specs[label] = sc.fmu_spec(unzip)
                fmu_cold[label] = fmu_child(specs[label], work)
            print("\n  built FMU, cold, fmpy in a fresh process (instantiate imports the "
                  "packages; exitInitializationMode builds the law)")
            keys = ["fmpy import", "load", "instantiate", "parameters", "exit init", "total",
                    "wall"]
            print(f"  {'curve':8s}" + "".join(f"{k:>13s}" for k in keys))
            for label, r in fmu_cold.items():
                print(f"  {label:8s}" + "".join(f"{r[k]:13.3f}" for k in keys))

        # -- 2. per step -------------------------------------------------------------
        print(f"\n2. Controller time per step [us]: closed loop from the scenario start, "
              f"h = {h:g}, {steps} evaluations per row\n   (scenario re-run from its start "
              f"until {steps}; cold = first {COLD_CALLS} calls, warm = median of all)")
        slave_class = load_slave_class()
        loops: dict[str, dict[str, tuple]] = {}
        for label, sc in scenarios.items():
            loops[label] = {"law": sc.run_law(steps, h)}
            loops[label]["slave"] = sc.run_slave(slave_class, steps, h, str(work))
            if not args.no_fmu:
                loops[label]["fmu"] = sc.run_fmu(specs[label], steps, h)
        names = {"law": "CarDTFL.evaluate", "slave": "ControllerSlave set+do_step+get",
                 "fmu": "built FMU (fmpy C calls)"}
        print(f"  {'curve':8s} {'engine':33s} {'warm median':>11s} {'mean':>7s} {'p90':>7s} "
              f"{'p99':>7s}  cold: first {COLD_CALLS} calls")
        warm_step: dict[tuple[str, str], float] = {}
        for label, runs in loops.items():
            for engine, result in runs.items():
                ns = result[0]
                us = [v / 1e3 for v in ns]
                warm_step[(label, engine)] = med(us)
                print(f"  {label:8s} {names[engine]:33s} {med(us):11.1f} "
                      f"{statistics.fmean(us):7.1f} {quantile(us, 0.9):7.1f} "
                      f"{quantile(us, 0.99):7.1f}  "
                      + " ".join(f"{v:.0f}" for v in us[:COLD_CALLS]))
        print("  law cold call 1 is the global projection (no guess; see 3. for later "
              "fallbacks to it); the slave's first\n  evaluation happens in "
              "exit_initialization_mode, so its do_step calls are all warm-started:")
        for label, runs in loops.items():
            parts = [f"ControllerSlave {med(runs['slave'][1]):.3f} s"]
            if "fmu" in runs:
                parts.append(f"built FMU {med(runs['fmu'][1]):.3f} s")
            print(f"    {label}: exit_initialization_mode (law built in this warm process): "
                  + ", ".join(parts))
        print("  adapter share of the warm median: " + "; ".join(
            f"{label} slave +{warm_step[(label, 'slave')] - warm_step[(label, 'law')]:.1f} us"
            + (f", built FMU +{warm_step[(label, 'fmu')] - warm_step[(label, 'law')]:.1f} us"
               if (label, "fmu") in warm_step else "")
            for label in loops))
        diffs = []
        for label, runs in loops.items():
            ref = runs["law"][2]
            for engine in ("slave", "fmu"):
                if engine in runs:
                    d = max(abs(a - b) for a, b in zip(runs[engine][2], ref))
                    diffs.append(f"{label} {engine} {d:.1e}")
        print("  same loop, max |final state difference| to the law loop (first run): "
              + "; ".join(diffs))

        # -- 3. where the time goes --------------------------------------------------
        print("\n3. Where evaluate's time goes (each piece re-timed alone on the recorded "
              f"trajectory: best of {REPLAY_REPEATS} medians, us;\n   rest = evaluate - "
              "pieces; replayed back to back, the calls run hotter than in the loop of 2.)")
        splits = {label: replay_split(sc, loops[label]["law"][1])
                  for label, sc in scenarios.items()}
        print(f"  {'piece':30s}" + "".join(f"{label:>9s} {'%':>4s}" for label in splits)
              + "  notes (" + labels[0] + ")")
        for i, (name, _, note) in enumerate(splits[labels[0]]):
            cells = ""
            for label, rows in splits.items():
                total = rows[-1][1]
                cells += f"{rows[i][1]:9.2f} {rows[i][1] / total * 100:4.0f}"
            print(f"  {name:30s}{cells}  {note}")
        print(f"  notes ({labels[1]}): " + "; ".join(
            f"{name.split()[0]} {note}" for name, _, note in splits[labels[1]][:2]))
        for label, sc in scenarios.items():
            print(f"\n  cProfile, {label}, {steps} evaluations (its overhead inflates the "
                  "many small calls):")
            print(profile(sc, loops[label]["law"][1], args.profile_rows))

        # -- 4. targets ----------------------------------------------------------------
        print(f"\n4. Targets (issue): set-up < {TARGET_SETUP_S:g} s cold; controller time "
              f"< {TARGET_STEP_US:g} us per step (reference: lambdified law + Newton "
              f"projection ~{REFERENCE_STEP_US:g} us)")

        def verdict(ok: bool) -> str:
            return "MET" if ok else "MISSED"

        for label in scenarios:
            runs = cold[label]
            construct = med([r["construct"] for r in runs])
            both = med([r["import"] + r["construct"] for r in runs])
            line = (f"  {label:8s} set-up cold: construction {construct:.2f} s "
                    f"{verdict(construct < TARGET_SETUP_S)}; import + construction "
                    f"{both:.2f} s {verdict(both < TARGET_SETUP_S)}")
            if label in fmu_cold:
                total = fmu_cold[label]["total"]
                line += f"; FMU load..exitInit {total:.2f} s {verdict(total < TARGET_SETUP_S)}"
            print(line)
        for label in scenarios:
            law_us = warm_step[(label, "law")]
            line = (f"  {label:8s} per step warm: evaluate {law_us:.1f} us "
                    f"{verdict(law_us < TARGET_STEP_US)} ({REFERENCE_STEP_US / law_us:.1f}x "
                    f"below the reference); ControllerSlave {warm_step[(label, 'slave')]:.1f} us "
                    f"{verdict(warm_step[(label, 'slave')] < TARGET_STEP_US)}")
            if (label, "fmu") in warm_step:
                line += (f"; built FMU {warm_step[(label, 'fmu')]:.1f} us "
                         f"{verdict(warm_step[(label, 'fmu')] < TARGET_STEP_US)}")
            print(line)
        print(f"  load average after: {', '.join(f'{v:.2f}' for v in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
