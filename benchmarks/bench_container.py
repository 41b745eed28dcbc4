"""Per-step cost of the container FMU against a plain C host stepping the native FMUs.

Usage::

    python benchmarks/bench_container.py [--scenarios car_dtfl_sine unicycle_tfl_circle]
                                         [--step-size 0.01] [--repeat 5] [--runs 200]
                                         [--quick] [--build-dir DIR]

For each scenario (``pathfollow export``, then
:func:`pathfollow.container.build_container`, Gauss-Seidel):

(a) the floor: the C host of ``tests/data/c_host`` (``loop`` mode, no
    ``--output``: it prints the time column only) stepping the scenario's
    two native FMUs in Gauss-Seidel order, as our master does;
(b) the container stepped from the same C host (one FMU, no connections);
(c) the container through ``fmpy.simulate_fmu`` (for reference: fmpy's
    Python loop and recorder around it).

Each cost is marginal: two stop times, the difference of the run times over
the difference of the step counts (start-up, unpacking and loading cancel),
each time the fastest of ``--repeat`` runs. Ratios are to the floor measured
in this run. Then the sweep throughput of the container as a Python user
would run one: ``--runs`` runs of the scenario with a varied start
(``plant.x0``) through ``fmpy.simulate_fmu`` on one instance, reset between
runs (``fmi2Reset``), in this one process: runs per second per core.

This is a script, not a test.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "integration"))  # the C host's runner of the tests

import c_host  # noqa: E402
from fmpy import read_model_description, simulate_fmu  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402

from pathfollow.container import build_container  # noqa: E402
from pathfollow.export import export_system  # noqa: E402
from pathfollow.scenarios import open_target  # noqa: E402


def _fastest(run, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        started = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - started)
    return best


def marginal(run, stops: tuple[float, float], h: float, repeat: int) -> float:
    """Seconds per step: (t(stop2) - t(stop1)) / (steps2 - steps1), each the fastest."""
    short, long = (_fastest(lambda: run(stop), repeat) for stop in stops)
    return (long - short) / ((stops[1] - stops[0]) / h)


def _wiring(ssp: Path) -> dict[str, str]:
    with open_target(str(ssp)) as target:
        return {f"{c.start_element}.{c.start_connector}": f"{c.end_element}.{c.end_connector}"
                for c in target.system.connections}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenarios", nargs="+", default=["car_dtfl_sine",
                                                           "unicycle_tfl_circle"])
    parser.add_argument("--step-size", type=float, default=0.01)
    parser.add_argument("--stops", type=float, nargs=2, default=(20.0, 220.0),
                        metavar=("T1", "T2"))
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--runs", type=int, default=200)
    parser.add_argument("--quick", action="store_true",
                        help="a smoke run: stop times 2 and 4 s, one repeat, 5 sweep runs")
    parser.add_argument("--build-dir", type=Path, default=None,
                        help="where the Python FMUs (the export's templates) are built")
    args = parser.parse_args(argv)
    if args.quick:
        args.stops, args.repeat, args.runs = (2.0, 4.0), 1, 5
    h = args.step_size
    stops = tuple(args.stops)
    with tempfile.TemporaryDirectory(prefix="bench-container-") as tmp:
        folder = Path(tmp)
        host = c_host.build_host(folder / "host")
        print(f"h = {h:g} s; marginal cost per step from stop times {stops[0]:g} and "
              f"{stops[1]:g} s, fastest of {args.repeat}")
        print(f"{'scenario':24s} {'(a) C host, 2 FMUs':>19s} {'(b) C host, container':>22s} "
              f"{'(c) fmpy, container':>20s} {'b/a':>6s} {'c/a':>6s}")
        sweeps = []
        for scenario in args.scenarios:
            ssp = export_system(scenario, folder / f"{scenario}.ssp",
                                build_dir=args.build_dir).output
            fmu = build_container(ssp, folder / f"{scenario}.fmu")
            components = []
            with zipfile.ZipFile(ssp) as archive:
                for name in ("plant", "controller"):
                    path = folder / scenario / f"{name}.fmu"
                    path.parent.mkdir(exist_ok=True)
                    path.write_bytes(archive.read(f"resources/{name}.fmu"))
                    components.append(c_host.unpack(path, folder / scenario, name))
            loop = c_host.unpack(fmu, folder / scenario, "loop")
            wiring = _wiring(ssp)

            def host_run(fmus, connections):
                def run(stop: float) -> None:
                    c_host.run_loop(host, fmus, connections, {}, step_size=h, stop_time=stop,
                                    outputs=[])
                return run

            floor = marginal(host_run(components, wiring), stops, h, args.repeat)
            hosted = marginal(host_run([loop], {}), stops, h, args.repeat)
            unzipped = str(loop.directory)
            md = read_model_description(unzipped)

            def fmpy_run(stop: float) -> None:
                simulate_fmu(unzipped, model_description=md, stop_time=stop,
                             output_interval=h)

            through_fmpy = marginal(fmpy_run, stops, h, args.repeat)
            print(f"{scenario:24s} {floor * 1e6:16.2f} us {hosted * 1e6:19.2f} us "
                  f"{through_fmpy * 1e6:17.2f} us {hosted / floor:6.2f} "
                  f"{through_fmpy / floor:6.2f}")

            slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                              modelIdentifier=md.coSimulation.modelIdentifier,
                              instanceName="sweep")
            slave.instantiate()
            stop = float(md.defaultExperiment.stopTime)
            x0 = float(next(v.start for v in md.modelVariables if v.name == "plant.x0"))
            started = time.perf_counter()
            for k in range(args.runs):
                if k:
                    slave.reset()
                simulate_fmu(unzipped, model_description=md, fmu_instance=slave,
                             stop_time=stop, output_interval=h,
                             start_values={"plant.x0": x0 + 0.5 * k / args.runs})
            seconds = time.perf_counter() - started
            slave.freeInstance()
            sweeps.append((scenario, stop, seconds))
        print(f"sweep: {args.runs} runs each, plant.x0 varied, fmpy.simulate_fmu on one "
              "container instance (fmi2Reset between runs), one process")
        for scenario, stop, seconds in sweeps:
            print(f"{scenario:24s} {stop:g} s at h = {h:g}: {args.runs / seconds:8.1f} runs/s "
                  "per core")
    return 0


if __name__ == "__main__":
    sys.exit(main())
