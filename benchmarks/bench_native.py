"""Per-step cost of the native FMUs against the Python FMUs, in our master.

Usage::

    python benchmarks/bench_native.py [--scenarios car_dtfl_sine unicycle_tfl_circle]
                                      [--stop-time 20] [--repeat 3] [--quick]

For each scenario (default: car_dtfl_sine and unicycle_tfl_circle):

* ``pathfollow export`` time (:func:`pathfollow.export.export_system`);
* our master (``gauss-seidel``, every output recorded) on the scenario with
  the Python FMUs and on the exported ``.ssp`` with the native FMUs: the
  per-step cost is the time inside the master's communication steps over
  their number, the set-up (unpacking, instantiation, the Python law's
  symbolic set-up) the rest;
* the *floor* of the master with native FMUs: the cost of the FMI calls a
  master makes per step through fmpy's ctypes layer (fmi2SetReal,
  fmi2DoStep, fmi2GetReal per component on arrays built once, in a tight
  loop; the FMUs' own work included), i.e. what a step would cost if the
  master's Python were free.

The fastest of ``--repeat`` timed runs is kept (the machines are noisy);
ratios are of figures measured in this one run.

A second table compares whole processes, start-up excluded by taking
differences: the *C floor* is the C host of ``tests/data/c_host`` (its
``loop`` mode, Gauss-Seidel in the master's order, printing only the time
column: the FMUs' own work and the FMI calls, nothing recorded) stepping
the two native FMUs of the export; *ours* is ``pathfollow run X.ssp
--output X.csv`` as a user runs it (recording, CSV written). Each is run
as a subprocess at two stop times (``--short`` and ``--long``); the
marginal cost of a step is the difference of the wall times over the
difference of the step counts, the median over ``--repeat`` pairs. This
needs a C compiler. This is a script, not a test.
"""
from __future__ import annotations

import argparse
import ctypes
import statistics
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np

from pathfollow.export import export_system
from pathfollow.fmus.build import ensure_built
from pathfollow.scenarios import open_target
from pathfollow.cli import end_process
from pathfollow.ssp.master import RunOptions, Simulation, simulate


BUILD_DIR: Path | None = None
"""Where the Python FMUs are (``--build-dir``); None: :func:`pathfollow.fmus.build.build_dir`."""


def _open(target: str):
    return open_target(target) if BUILD_DIR is None else open_target(target, BUILD_DIR)


def _run(target: str, stop_time: float, h: float) -> tuple[float, float, int]:
    """``(stepping seconds, set-up seconds, steps)`` of one run of our master.

    The stepping is the time inside the master's communication steps
    (``Simulation._advance``: set inputs, doStep, get outputs for every
    component); the set-up is the rest (unpacking, instantiation, the
    Python law's symbolic set-up, initialization).
    """
    stepping = [0.0, 0]
    original = Simulation._advance

    def timed(self, t, t_next):
        started = time.perf_counter()
        original(self, t, t_next)
        stepping[0] += time.perf_counter() - started
        stepping[1] += 1

    Simulation._advance = timed
    try:
        with _open(target) as opened:
            started = time.perf_counter()
            result = simulate(opened.system, opened.fmus, RunOptions(step_size=h,
                                                                     stop_time=stop_time))
            elapsed = time.perf_counter() - started
    finally:
        Simulation._advance = original
    if result.error is not None:
        raise SystemExit(f"{target}: {result.error}")
    return stepping[0], elapsed - stepping[0], stepping[1]


def per_step(target: str, stop_time: float, h: float, repeat: int) -> tuple[float, float]:
    """``(per-step seconds, set-up seconds)`` of our master on ``target`` (fastest of ``repeat``)."""
    runs = [_run(target, stop_time, h) for _ in range(repeat)]
    return min(r[0] / r[2] for r in runs), min(r[1] for r in runs)


def fmi_call_floor(ssp: Path, calls: int = 20000) -> float:
    """Seconds per master step spent in fmpy's ctypes calls alone, for the native FMUs."""
    import zipfile

    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    total = 0.0
    with tempfile.TemporaryDirectory() as tmp, zipfile.ZipFile(ssp) as archive:
        members = [n for n in archive.namelist() if n.endswith(".fmu")]
        for name in members:
            path = Path(tmp) / Path(name).name
            path.write_bytes(archive.read(name))
            md = read_model_description(str(path))
            unzipped = extract(str(path), str(Path(tmp) / path.stem))
            fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                            modelIdentifier=md.coSimulation.modelIdentifier,
                            instanceName=path.stem)
            fmu.instantiate()
            fmu.setupExperiment(startTime=0.0)
            fmu.enterInitializationMode()
            fmu.exitInitializationMode()
            inputs = [v.valueReference for v in md.modelVariables if v.causality == "input"]
            outputs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
            # The lowest fmpy allows: its ctypes functions on arrays built once.
            vr_in = (ctypes.c_uint * len(inputs))(*inputs)
            vr_out = (ctypes.c_uint * len(outputs))(*outputs)
            u = (ctypes.c_double * len(inputs))(*fmu.getReal(inputs))
            y = (ctypes.c_double * len(outputs))()
            set_real, get_real, do_step = fmu.fmi2SetReal, fmu.fmi2GetReal, fmu.fmi2DoStep
            component = fmu.component
            started = time.perf_counter()
            t = 0.0
            for _ in range(calls):
                set_real(component, vr_in, len(inputs), u)
                do_step(component, t, 1e-6, 1)
                t += 1e-6
                get_real(component, vr_out, len(outputs), y)
            total += (time.perf_counter() - started) / calls
            fmu.terminate()
            fmu.freeInstance()
    return total


def _wall(command: list[str], **kwargs) -> float:
    """Wall seconds of one subprocess run (it must succeed)."""
    started = time.perf_counter()
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                   **kwargs)
    return time.perf_counter() - started


def marginal(commands: tuple[list[str], list[str]], steps: tuple[int, int], repeat: int,
             **kwargs) -> float:
    """Seconds per step of a command: the median over ``repeat`` pairs of runs
    (short, long) of the difference of their wall times over that of their steps."""
    short, long = commands
    return statistics.median((_wall(long, **kwargs) - _wall(short, **kwargs))
                             / (steps[1] - steps[0]) for _ in range(repeat))


def c_host_commands(ssp: Path, folder: Path, h: float, stops: tuple[float, float]
                    ) -> tuple[list[str], list[str]]:
    """The C host's ``loop`` commands stepping the native FMUs of ``ssp`` to each stop time.

    The FMUs come in the master's dependency order and are wired as the
    SSD connects them; the host sets no start value (the export's are the
    scenario's) and records nothing but the time.
    """
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "integration"))
    import c_host  # the test fixture's driver: compiles host.c, unpacks, builds the arguments

    from pathfollow.ssp.ordering import dependency_order, has_feedthrough

    host = c_host.build_host(folder / "host")
    with _open(str(ssp)) as opened:
        system = opened.system
        fmus = {}
        for component in system.components:
            fmus[component.name] = c_host.unpack(Path(opened.fmus[component.name]), folder,
                                                 component.name)
    names = list(fmus)
    edges = [(names.index(c.start_element), names.index(c.end_element))
             for c in system.connections]
    order = dependency_order(names, [has_feedthrough(fmus[n].description) for n in names],
                             edges)
    wiring = [(f"{c.start_element}.{c.start_connector}", f"{c.end_element}.{c.end_connector}")
              for c in system.connections]
    commands = []
    for stop in stops:
        args, _ = c_host.loop_args([fmus[names[i]] for i in order], wiring, {}, h, stop,
                                   outputs=[])
        commands.append([str(host), *args])
    return commands[0], commands[1]


def whole_process(ssp: Path, folder: Path, h: float, stops: tuple[float, float],
                  repeat: int) -> tuple[float, float]:
    """``(C floor, ours)``: marginal seconds per step of the two whole processes."""
    steps = (round(stops[0] / h), round(stops[1] / h))
    floor = marginal(c_host_commands(ssp, folder, h, stops), steps, repeat)
    ours = [[sys.executable, "-m", "pathfollow.cli", "run", str(ssp), "--step-size", repr(h),
             "--stop-time", repr(stop), "--output", str(folder / "run.csv")] for stop in stops]
    return floor, marginal((ours[0], ours[1]), steps, repeat, cwd=folder)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", nargs="+",
                        default=["car_dtfl_sine", "unicycle_tfl_circle"])
    parser.add_argument("--stop-time", type=float, default=20.0)
    parser.add_argument("--step-size", type=float, default=0.01)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--quick", action="store_true",
                        help="smoke run: 2 s, one repeat; whole processes of the first "
                             "scenario only, to 1 and 3 s")
    parser.add_argument("--short", type=float, default=20.0,
                        help="whole processes: the shorter stop time (default 20 s)")
    parser.add_argument("--long", type=float, default=420.0,
                        help="whole processes: the longer stop time (default 420 s)")
    parser.add_argument("--build-dir", type=Path, default=None,
                        help="where the Python FMUs are built (default: fmus.build.build_dir())")
    args = parser.parse_args(argv)
    if args.quick:
        args.stop_time, args.repeat, args.short, args.long = 2.0, 1, 1.0, 3.0
    global BUILD_DIR
    BUILD_DIR = args.build_dir
    if BUILD_DIR is None:
        ensure_built()
    print(f"stop time {args.stop_time:g} s, h = {args.step_size:g} s, fastest of "
          f"{args.repeat}; per-step costs in microseconds")
    print("| scenario | export [s] | Python FMUs | native FMUs | ratio | FMI-call floor "
          "| native set-up [s] | Python set-up [s] |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    native_figures = {}
    whole: dict[str, tuple[float, float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        # Every native figure before any Python FMU is loaded: the native timings then
        # share the process with no Python FMU's interpreter state or garbage.
        for scenario in args.scenarios:
            ssp = Path(tmp) / f"{scenario}.ssp"
            started = time.perf_counter()
            export_system(scenario, ssp, build_dir=BUILD_DIR)
            export_seconds = time.perf_counter() - started
            native, native_setup = per_step(str(ssp), args.stop_time, args.step_size,
                                            args.repeat)
            floor = fmi_call_floor(ssp, 2000 if args.quick else 20000)
            native_figures[scenario] = export_seconds, native, native_setup, floor
            if not args.quick or scenario == args.scenarios[0]:
                whole[scenario] = whole_process(ssp, Path(tmp) / scenario, args.step_size,
                                                (args.short, args.long), args.repeat)
    for scenario in args.scenarios:
        export_seconds, native, native_setup, floor = native_figures[scenario]
        python, python_setup = per_step(scenario, args.stop_time, args.step_size, args.repeat)
        print(f"| {scenario} | {export_seconds:.2f} | {python * 1e6:.1f} | "
              f"{native * 1e6:.1f} | {python / native:.1f} | {floor * 1e6:.1f} | "
              f"{native_setup:.3f} | {python_setup:.3f} |")
    print(f"\nwhole processes, native FMUs: marginal cost of a step in microseconds (stop "
          f"times {args.short:g} and {args.long:g} s, median of {args.repeat} pairs)")
    print("| scenario | C floor (C host, nothing recorded) | `pathfollow run X.ssp` (CSV "
          "written) | ratio |")
    print("| --- | --- | --- | --- |")
    for scenario, (floor, ours) in whole.items():
        print(f"| {scenario} | {floor * 1e6:.2f} | {ours * 1e6:.2f} | {ours / floor:.2f} |")
    sys.stdout.flush()
    return 0


if __name__ == "__main__":
    end_process(main() or 0)  # past pythonfmu's heap corruption at exit (end_process)
