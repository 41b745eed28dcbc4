"""One process-wide FMI logger: no FMU message ever reaches a freed callback.

fmpy's C logger proxy keeps one process-wide pointer to the Python logger
registered last, and FMUs instantiated with fmpy's default callbacks log
through it too (``pathfollow.ssp.fmi_logger`` explains it). Each case of
``logger_lifetime.py`` frees what once was registered there and then makes
such an FMU log; before the fix each died with SIGSEGV every time (the
``native`` case is the crash of ``benchmarks/bench_native.py``). They run
in subprocesses because the failure is the death of the process.
"""
from __future__ import annotations

import gc
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import native_fmus
from pathfollow.ssp import fmi_logger

pytestmark = pytest.mark.integration

HERE = Path(__file__).resolve().parent
SSD = HERE.parent / "data" / "ssd" / "counter_gain.ssd"


@pytest.fixture(scope="module")
def system(c_fmus, tmp_path_factory) -> Path:
    """counter_gain.ssd beside its resources/ (Counter and Gain, in C)."""
    folder = tmp_path_factory.mktemp("system")
    (folder / "resources").mkdir()
    for fmu in c_fmus.values():
        shutil.copy(fmu, folder / "resources" / fmu.name)
    return Path(shutil.copy(SSD, folder / SSD.name))


def _survives(*args: str | Path) -> None:
    done = subprocess.run([sys.executable, str(HERE / "logger_lifetime.py"), *map(str, args)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, (done.returncode, done.stderr[-2000:])
    assert done.stdout.splitlines()[-1] == "survived"


def test_an_fmu_on_default_callbacks_logs_after_the_masters_instances_are_freed(
        system, c_fmus):
    _survives("master", system, c_fmus["Counter"])


def test_an_fmu_on_default_callbacks_logs_after_pathfollow_check(fmu_dir, c_fmus):
    _survives("check", fmu_dir / "Unicycle.fmu", c_fmus["Counter"])


def test_the_master_takes_the_pointer_back_from_fmpys_simulate_fmu_logger(system, c_fmus):
    _survives("foreign", c_fmus["Counter"], system)


def test_a_native_controller_warns_from_the_circles_centre_after_a_native_run(fmu_dir,
                                                                              tmp_path):
    native_fmus.require_compiler()
    from pathfollow.export import export_system

    ssp = tmp_path / "native.ssp"
    export_system("unicycle_tfl_circle", ssp, build_dir=fmu_dir)
    controller = tmp_path / "UnicycleTFL.fmu"
    with zipfile.ZipFile(ssp) as archive:
        controller.write_bytes(archive.read("resources/controller.fmu"))
    _survives("native", ssp, controller)


def test_two_live_instances_of_one_name_keep_their_own_messages(c_fmus, tmp_path):
    """Routing is by instance (its componentEnvironment), not by name."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    fmu = str(c_fmus["Counter"])
    md = read_model_description(fmu)
    sinks, slaves = [_Sink(), _Sink()], []
    for k, sink in enumerate(sinks):
        slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu, str(tmp_path / str(k))),
                          modelIdentifier=md.coSimulation.modelIdentifier, instanceName="same")
        slave.instantiate(callbacks=fmi_logger.callbacks(sink), loggingOn=True)
        slaves.append(slave)
    # Only the second one is called illegally (a step before initialization).
    from fmpy.fmi1 import FMICallException

    with pytest.raises(FMICallException):
        slaves[1].doStep(currentCommunicationPoint=0.0, communicationStepSize=0.1)
    for slave in slaves:
        slave.freeInstance()
    assert [s for s, _ in sinks[0].records] == [0]  # "instantiated", fmi2OK
    assert [s for s, _ in sinks[1].records][0] == 0
    assert max(s for s, _ in sinks[1].records) >= 3  # its fmi2Error line, and only its


def test_simulate_fmu_refuses_an_fmu_without_co_simulation_naming_it(tmp_path):
    fmu = tmp_path / "OnlyME.fmu"
    with zipfile.ZipFile(fmu, "w") as archive:
        archive.writestr("modelDescription.xml", (
            '<?xml version="1.0" encoding="UTF-8"?>\n'
            '<fmiModelDescription fmiVersion="2.0" modelName="OnlyME" '
            'guid="{00000000-0000-0000-0000-000000000000}">\n'
            '<ModelExchange modelIdentifier="OnlyME"/>\n'
            '<ModelVariables/>\n<ModelStructure/>\n</fmiModelDescription>\n'))
    with pytest.raises(ValueError, match=r"OnlyME\.fmu: not a co-simulation FMU"):
        fmi_logger.simulate_fmu(str(fmu), _Sink(), stop_time=0.1)


class _Sink:
    def __init__(self) -> None:
        self.records: list[tuple[int, bytes | None]] = []

    def record(self, status: int, category: bytes | None, message: bytes | None) -> None:
        self.records.append((status, message))


def test_a_sink_is_held_weakly_and_unknown_environments_are_printed(capsys):
    sink = _Sink()
    functions = fmi_logger.callbacks(sink)
    token = functions.componentEnvironment
    fmi_logger._route(token, b"x", 1, b"logEvents", b"to the sink")
    assert sink.records == [(1, b"to the sink")]
    del sink
    gc.collect()
    fmi_logger._route(token, b"x", 1, b"logEvents", b"nobody listens")
    fmi_logger._route(None, b"x", 0, b"logEvents", b"no environment")
    assert capsys.readouterr().out.splitlines() == ["[WARNING] nobody listens",
                                                     "[OK] no environment"]
