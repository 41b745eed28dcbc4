"""Drive FMUs so that a freed logger callback would be called; run as a script.

usage: python logger_lifetime.py CASE FMU_OR_SSD...

fmpy's C logger proxy forwards every FMU message to one process-wide
pointer. Each case first lets something register a logger and then frees
it, as the code of this repository once did, collects garbage, and then
makes an FMU instantiated with fmpy's *default* callbacks log: the message
goes through that pointer. If it dangled, the process dies here with
SIGSEGV or SIGILL; otherwise the script prints ``survived`` and exits 0.
The test runs it in a subprocess because the failure is the death of the
process.

Cases
-----
master SSD COUNTER_FMU
    A run of our master (its instances registered their callbacks), then
    the garbage collector frees the instances.
check FMU COUNTER_FMU
    ``pathfollow check`` of one FMU (one instance per reference case).
foreign COUNTER_FMU SSD
    fmpy's ``simulate_fmu(logger=...)`` moves the pointer to a callback
    freed on return; then our master runs and must have taken the pointer
    back before any FMU logs.
native SSP CONTROLLER_FMU
    A native ``.ssp`` through the master, then a native controller driven
    from the centre of its circle, where the law warns at
    ``fmi2ExitInitializationMode``: the crash of the native benchmark.
"""
from __future__ import annotations

import gc
import sys
from pathlib import Path

from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Slave


def _default_callbacks_fmu(fmu: str, inputs: dict[str, float] | None = None) -> None:
    """Instantiate ``fmu`` with fmpy's default callbacks and initialize it (it logs)."""
    md = read_model_description(fmu)
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="probe")
    slave.instantiate(loggingOn=True)  # callbacks=None: fmpy's defaultCallbacks
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    if inputs:
        vr = {v.name: v.valueReference for v in md.modelVariables}
        slave.setReal([vr[n] for n in inputs], list(inputs.values()))
    slave.exitInitializationMode()
    slave.terminate()
    slave.freeInstance()


def _run_master(target: str) -> None:
    from pathfollow.scenarios import open_target
    from pathfollow.ssp.master import RunOptions, simulate

    with open_target(target) as opened:
        result = simulate(opened.system, opened.fmus, RunOptions(step_size=0.1, stop_time=0.3))
    if result.error is not None:
        raise SystemExit(f"the master's run failed: {result.error}")


def main(case: str, *paths: str) -> None:
    if case == "master":
        _run_master(paths[0])
        gc.collect()
        _default_callbacks_fmu(paths[1])
    elif case == "check":
        from pathfollow.check.verify import check_fmu

        check_fmu(Path(paths[0]))
        gc.collect()
        _default_callbacks_fmu(paths[1])
    elif case == "foreign":
        simulate_fmu(paths[0], stop_time=0.2, debug_logging=True, logger=lambda *_: None)
        gc.collect()
        _run_master(paths[1])
        gc.collect()
        _default_callbacks_fmu(paths[0])
    elif case == "native":
        _run_master(paths[0])
        gc.collect()
        _default_callbacks_fmu(paths[1], {"x": 0.0, "y": 0.0, "theta": 0.0})
    else:
        raise SystemExit(f"unknown case {case!r}")
    print("survived", flush=True)


if __name__ == "__main__":
    from pathfollow.cli import end_process

    main(*sys.argv[1:])
    end_process(0)  # past pythonfmu 0.7's heap corruption at exit (test_pythonfmu_teardown)
