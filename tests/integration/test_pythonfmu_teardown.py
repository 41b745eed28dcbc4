"""Why our commands end with ``os._exit``: pythonfmu 0.7 corrupts the heap at exit.

pythonfmu's FMU library keeps its interpreter state in a namespace-scope
``std::shared_ptr<PyState>``. When the process exits, the C++ static
destructor releases it and frees the control block; then the library's
destructor function ``finalizePythonInterpreter`` resets the same
shared_ptr again, whose members the destructor left in place, and
decrements the use count inside the freed block (offset 8). glibc notices
only when that chunk is later merged, in some other library's teardown
(libgfortran's or OpenBLAS's, in our cores), as "corrupted double-linked
list": rarely, depending on the heap's layout. (``dlclose`` cannot avoid
it: the library's C++ unique symbols make the loader mark it NODELETE, so
it stays loaded until the exit.)

``tests/data/quarantine/quarantine.c``, preloaded, makes every use of a
deleted C++ object fault at once and names the function: the exit of a
process that ran a Python FMU then fails every time, in
``finalizePythonInterpreter``; the same process ended through
:func:`pathfollow.cli.end_process` (``os._exit`` after flushing, so no
exit handler runs) does not, nor one that ran only C FMUs.
"""
from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import native_fmus

pytestmark = pytest.mark.integration

SHIM = Path(__file__).resolve().parents[1] / "data" / "quarantine" / "quarantine.c"
USE_AFTER_DELETE = 86  # quarantine.c's exit status


@pytest.fixture(scope="module")
def quarantine(tmp_path_factory) -> Path:
    cc = native_fmus.require_compiler()
    out = tmp_path_factory.mktemp("quarantine") / "quarantine.so"
    done = subprocess.run([cc, "-shared", "-fPIC", "-O1", "-Wall", "-Wextra", "-Werror",
                           str(SHIM), "-o", str(out), "-ldl"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return out


def _run_fmu(fmu: Path, ending: str, quarantine: Path) -> subprocess.CompletedProcess:
    """Instantiate ``fmu``, step it, free the instance as our master does, then end."""
    script = textwrap.dedent(f"""
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave
        md = read_model_description({str(fmu)!r})
        slave = FMU2Slave(guid=md.guid, unzipDirectory=extract({str(fmu)!r}),
                          modelIdentifier=md.coSimulation.modelIdentifier, instanceName="x")
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        for k in range(5):
            slave.doStep(currentCommunicationPoint=0.1 * k, communicationStepSize=0.1)
        slave.terminate()
        slave.fmi2FreeInstance(slave.component)
        print("ran", flush=True)
        if {ending!r} == "end_process":
            from pathfollow.cli import end_process
            end_process(0)
    """)
    return subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=300, env={**os.environ, "LD_PRELOAD": str(quarantine)})


def test_a_normal_exit_after_a_python_fmu_uses_pythonfmus_freed_state(fmu_dir, quarantine):
    done = _run_fmu(fmu_dir / "Unicycle.fmu", "normal", quarantine)
    assert done.stdout == "ran\n"
    assert done.returncode == USE_AFTER_DELETE, done.stderr[-2000:]
    assert "finalizePythonInterpreter" in done.stderr


def test_end_process_skips_the_exit_handlers_that_would(fmu_dir, quarantine):
    done = _run_fmu(fmu_dir / "Unicycle.fmu", "end_process", quarantine)
    assert (done.returncode, done.stdout) == (0, "ran\n"), done.stderr[-2000:]


def test_c_fmus_exit_normally_under_the_quarantine(c_fmus, quarantine):
    done = _run_fmu(c_fmus["Counter"], "normal", quarantine)
    assert (done.returncode, done.stdout) == (0, "ran\n"), done.stderr[-2000:]
