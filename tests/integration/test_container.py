"""The closed loop as one FMU: fmpy's container FMU around a packed scenario.

:func:`pathfollow.container.build_container` writes the container; fmpy
validates it and simulates it (its ``container_fmu`` library loads our
pythonfmu FMUs inside the test process), and the result is compared with
our master at the same step ``H``:

* a static law (``unicycle_tfl_circle``) equals ``--master gauss-seidel``
  to rounding: the container steps every component, then copies the
  connections plant first, and the controller recomputes its outputs when
  its inputs change;
* a dynamic law (``car_dtfl_sine``) equals that scheme, run by our master
  (:class:`ContainerScheme`), to rounding, but neither of our modes: its
  extension states advance with a rate fixed at the end of its ``doStep``,
  which in the container comes before the new plant state;
* around the native FMUs of ``pathfollow export`` the container runs in the
  C host of ``tests/data/c_host``, with no Python in the process.
"""
from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

from pathfollow.container import ContainerError, build_container
from pathfollow.scenarios import open_target
from pathfollow.ssp.errors import SystemDescriptionError
from pathfollow.ssp.master import RunOptions, Simulation, SimulationResult
from pathfollow.ssp.packing import pack

pytestmark = pytest.mark.integration

H = 0.01
STOP = 2.0
STATIC, DYNAMIC = "unicycle_tfl_circle", "car_dtfl_sine"


class ContainerScheme(Simulation):
    """Our master stepping as the container does (documented in pathfollow.container).

    Every component steps with the inputs it holds, then each component in
    dependency order gets its inputs from the newest outputs and is read.
    Initialization is the master's own (an exchange in dependency order).
    """

    def _advance(self, t: float, t_next: float) -> None:
        for i in self._order:
            self._write(i, t, "doStep")
        for i in self._order:
            self._step(i, t, t_next - t)
        for i in self._order:
            self._write(i, t_next, "doStep")
            self._read(i, t_next, "doStep")


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("container")


@pytest.fixture(scope="module")
def ssp(fmu_dir, work) -> dict[str, Path]:
    """The two scenarios packed, as ``pathfollow pack`` writes them."""
    archives = {}
    for name in (STATIC, DYNAMIC):
        with open_target(name, fmu_dir) as target:
            archives[name] = pack(target.system.file, target.resources, work / f"{name}.ssp")
    return archives


@pytest.fixture(scope="module")
def container(ssp, work) -> dict[str, Path]:
    return {name: build_container(path, work / f"{name}.fmu", step_size=H)
            for name, path in ssp.items()}


def ours(ssp_path: Path, mode: str = "gauss-seidel", stop: float = STOP, overrides=None,
         scheme: type[Simulation] = Simulation) -> SimulationResult:
    with open_target(str(ssp_path)) as target:
        result = scheme(target.system, target.fmus,
                        RunOptions(step_size=H, stop_time=stop, mode=mode,
                                   overrides=overrides or {})).run()
    assert result.error is None, result.error
    return result


def simulate(fmu: Path, stop: float = STOP, interval: float = H, **options) -> np.ndarray:
    return simulate_fmu(str(fmu), stop_time=stop, output_interval=interval, **options)


def largest_difference(result: SimulationResult, rows: np.ndarray, every: int = 1) -> dict:
    """Per output column: max |ours - container| over the common rows."""
    ours_rows = result.rows[::every]
    assert len(ours_rows) == len(rows)
    assert np.allclose(ours_rows[:, 0], rows["time"], rtol=0, atol=1e-12)
    return {c: float(np.max(np.abs(result.column(c)[::every] - rows[c])))
            for c in result.columns[1:]}


def test_the_container_validates_and_exposes_outputs_and_parameters(container, ssp, work):
    for fmu in container.values():
        assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(container[STATIC]))
    assert md.coSimulation.modelIdentifier == "container_fmu"
    assert md.defaultExperiment.stepSize == str(H)  # fmpy keeps the attribute's text
    variables = {v.name: v for v in md.modelVariables}
    outputs = [n for n, v in variables.items() if v.causality == "output"]
    assert outputs == ["plant.x", "plant.y", "plant.theta", "plant.px", "plant.py",
                       "controller.v", "controller.omega", "controller.xi1",
                       "controller.xi2", "controller.margin"]
    # every input is connected, so none is the container's
    assert not [v for v in variables.values() if v.causality == "input"]
    # parameters start at the SSD's bindings (else the FMU's start values)
    assert variables["plant.x0"].start == "0.3" and variables["plant.y0"].start == "-1.5"
    assert variables["controller.path_x"].start == "cos(l)"
    assert variables["controller.path_closed"].start == "true"
    assert variables["controller.k1"].start == "-9.0"
    with zipfile.ZipFile(container[STATIC]) as archive:
        names = set(archive.namelist())
        config = json.loads(archive.read("resources/container.json"))
    assert {"binaries/linux64/container_fmu.so", "binaries/win64/container_fmu.dll"} <= names
    assert "resources/plant/modelDescription.xml" in names
    assert config["fixedStepSize"] == H and config["parallelDoStep"] is False
    # plant -> controller first (one copy of x, y, theta), then controller -> plant
    assert [(c["srcComponent"], c["dstComponent"], c["size"])
            for c in config["connections"]] == [(0, 1, 3), (1, 0, 2)]
    assert "controller.margin" in {v.name for v in read_model_description(
        str(container[DYNAMIC])).modelVariables if v.causality == "output"}
    # equal inputs, equal archive
    again = build_container(ssp[STATIC], work / "again.fmu", step_size=H)
    assert again.read_bytes() == container[STATIC].read_bytes()


def test_a_static_law_equals_our_gauss_seidel_run(container, ssp):
    rows = simulate(container[STATIC])
    difference = largest_difference(ours(ssp[STATIC]), rows)
    assert max(difference.values()) < 1e-9, difference  # measured 1.7e-14 (omega)
    # and not our Jacobi run: a connection there delays by one step
    jacobi = largest_difference(ours(ssp[STATIC], "jacobi"), rows)
    assert jacobi["plant.px"] > 1e-3


def test_a_dynamic_law_equals_the_documented_scheme(container, ssp):
    rows = simulate(container[DYNAMIC])
    scheme = largest_difference(ours(ssp[DYNAMIC], scheme=ContainerScheme), rows)
    assert max(scheme.values()) < 1e-9, scheme
    # Our Gauss-Seidel run: the same first step, then the held rate of the
    # extension states lags one plant sample (documented in pathfollow.container).
    gauss_seidel = ours(ssp[DYNAMIC])
    first = {c: abs(gauss_seidel.column(c)[1] - rows[c][1]) for c in gauss_seidel.columns[1:]}
    assert max(first.values()) < 1e-12, first
    assert largest_difference(gauss_seidel, rows)["plant.px"] > 1e-3


def test_parameters_of_the_container_reach_the_components(container, ssp, work):
    changed = {("plant", "y0"): "-1.3", ("controller", "v_nominal"): "0.8"}
    reference = ours(ssp[STATIC], overrides=changed)
    rows = simulate(container[STATIC], start_values={"plant.y0": -1.3,
                                                     "controller.v_nominal": 0.8})
    assert max(largest_difference(reference, rows).values()) < 1e-9
    # the same values as the container's own start values
    built = build_container(ssp[STATIC], work / "changed.fmu", step_size=H, overrides=changed)
    starts = {v.name: v.start for v in read_model_description(str(built)).modelVariables}
    assert starts["plant.y0"] == "-1.3" and starts["controller.v_nominal"] == "0.8"
    assert max(largest_difference(reference, simulate(built)).values()) < 1e-9


def test_the_communication_step_is_a_multiple_of_the_internal_step(container, ssp):
    reference = ours(ssp[STATIC])
    rows = simulate(container[STATIC], interval=5 * H)
    assert max(largest_difference(reference, rows, every=5).values()) < 1e-9
    with pytest.raises(FMICallException, match="fmi2DoStep"):
        simulate(container[STATIC], stop=0.1, interval=1.5 * H)


def test_a_plain_importer_loop_that_accumulates_time(container):
    """``t += h`` (as ecos does) is accepted; the values are fmpy's."""
    fmu = container[STATIC]
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu)),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="loop")
    slave.instantiate(loggingOn=False)
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    t, px = 0.0, []
    for _ in range(round(STOP / H)):
        slave.doStep(currentCommunicationPoint=t, communicationStepSize=H)
        t += H
        px.append(slave.getReal([vr["plant.px"]])[0])
    slave.terminate()
    slave.freeInstance()
    assert t != STOP  # the sum drifted from 2.0
    assert np.max(np.abs(np.array(px) - simulate(fmu)["plant.px"][1:])) < 1e-12


@pytest.mark.xfail(strict=True, reason="fmpy 0.3.32's container passes each component a "
                   "pointer to callbacks on its stack; pythonfmu 0.7 keeps the pointer, so the "
                   "first message it logs calls garbage (SIGSEGV)")
def test_logging_on_with_python_components(container):
    """Pins the crash of a pythonfmu component logging inside fmpy's container.

    Not the process-wide logger of ``ssp.fmi_logger``: nothing but fmpy
    runs in this process. Under gdb, fmi2Instantiate of both components
    receives the same stack address as ``functions``; the fault is the
    call through the logger that pythonfmu read from it after that frame
    was reused. Native components copy the structure (next test).
    """
    script = textwrap.dedent(f"""
        from fmpy import simulate_fmu
        simulate_fmu({str(container[DYNAMIC])!r}, stop_time=0.05, output_interval={H},
                     debug_logging=True, fmi_call_logger=None, logger=None)
        print("done")
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.returncode


def test_native_components_run_without_python_and_may_log(fmu_dir, tmp_path):
    """``pathfollow export``'s native FMUs in the container, in the C host (no Python).

    The host instantiates with ``loggingOn = true``, and the controller logs
    a warning at t = 0 (its turn rate is limited): native components may
    log without the crash of the pythonfmu ones (the container does not
    pass the message on to this host, though).
    """
    import c_host
    from pathfollow.export import export_system

    host = c_host.build_host(tmp_path / "host")  # skips without a C compiler
    native = tmp_path / "native.ssp"
    export_system("car_tfl_sine", native, {("controller", "omega_max"): "0.1"},
                  build_dir=fmu_dir)
    fmu = build_container(native, tmp_path / "native.fmu", step_size=H)
    assert validate_fmu(str(fmu)) == []
    reference = ours(native)
    assert any("command limited" in r.message for r in reference.log)
    names = ["plant.px", "plant.py", "controller.margin"]
    loop = c_host.run_loop(host, [c_host.unpack(fmu, tmp_path, "loop")], {}, {},
                           step_size=H, stop_time=STOP, outputs=[f"loop.{n}" for n in names],
                           maps=True)
    assert loop.maps.python == 0 and loop.maps.fmu > 0
    assert len(loop.time) == len(reference.rows)
    for name in names:
        assert np.max(np.abs(loop.columns[f"loop.{name}"] - reference.column(name))) < 1e-9


# -- what cannot be a container --------------------------------------------------

def fake_fmu(path: Path, variables: str) -> Path:
    """An FMU that only has to pass the checks (it is never loaded)."""
    md = ('<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription fmiVersion="2.0" '
          'modelName="Fake" guid="{0}">\n<CoSimulation modelIdentifier="Fake"/>\n'
          f'<ModelVariables>{variables}</ModelVariables>\n<ModelStructure/>\n'
          '</fmiModelDescription>\n')
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("modelDescription.xml", md)
        archive.writestr("binaries/linux64/Fake.so", b"")
        archive.writestr("binaries/win64/Fake.dll", b"")
    return path


def one_component_ssd(folder: Path, connectors: str = "", system_connectors: str = "",
                      connections: str = "") -> Path:
    """A system of one component ``only``, the FMU ``resources/Fake.fmu``."""
    ssd = folder / "system.ssd"
    ssd.write_text(
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<ssd:SystemStructureDescription'
        ' xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"'
        ' xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"'
        ' version="1.0" name="fake">\n'
        f'<ssd:System name="fake">{system_connectors}<ssd:Elements>'
        f'<ssd:Component name="only" source="resources/Fake.fmu">{connectors}'
        f'</ssd:Component></ssd:Elements>{connections}</ssd:System>\n'
        '</ssd:SystemStructureDescription>\n')
    return ssd


def refusal(error: pytest.ExceptionInfo) -> str:
    message = str(error.value)
    assert "\n" not in message
    return message


def test_nothing_to_expose(tmp_path):
    (tmp_path / "resources").mkdir()
    fake_fmu(tmp_path / "resources" / "Fake.fmu",
             '<ScalarVariable name="k" valueReference="0" causality="parameter" '
             'variability="fixed"><Real start="1"/></ScalarVariable>')
    with pytest.raises(ContainerError) as error:
        build_container(one_component_ssd(tmp_path), tmp_path / "out.fmu")
    assert refusal(error) == "system.ssd: nothing to expose: no component has an output"
    assert not (tmp_path / "out.fmu").exists()


def test_a_connection_to_the_system_itself(tmp_path):
    (tmp_path / "resources").mkdir()
    fake_fmu(tmp_path / "resources" / "Fake.fmu",
             '<ScalarVariable name="y" valueReference="0" causality="output" '
             'variability="continuous"><Real/></ScalarVariable>')
    ssd = one_component_ssd(
        tmp_path, '<ssd:Connectors><ssd:Connector name="y" kind="output"><ssc:Real/>'
                  '</ssd:Connector></ssd:Connectors>',
        system_connectors='<ssd:Connectors><ssd:Connector name="out" kind="output">'
                          '<ssc:Real/></ssd:Connector></ssd:Connectors>',
        connections='<ssd:Connections><ssd:Connection startElement="only" '
                    'startConnector="y" endConnector="out"/></ssd:Connections>')
    with pytest.raises(SystemDescriptionError) as error:
        build_container(ssd, tmp_path / "out.fmu")
    assert "connections to the system's own connectors" in refusal(error)


@pytest.mark.parametrize("step", [0.0, -0.01, float("nan"), float("inf")])
def test_a_step_size_that_is_not_positive_and_finite(step, ssp, tmp_path):
    with pytest.raises(ContainerError, match="step size must be positive and finite"):
        build_container(ssp[STATIC], tmp_path / "out.fmu", step_size=step)


def test_bad_parameters_are_refused_before_anything_is_written(ssp, tmp_path):
    with pytest.raises(SystemDescriptionError) as error:
        build_container(ssp[STATIC], tmp_path / "out.fmu",
                        overrides={("controller", "no_such"): "1"})
    assert "'no_such' is not a variable of component 'controller'" in refusal(error)
    with pytest.raises(ValueError) as error:  # a law that does not stabilize
        build_container(ssp[STATIC], tmp_path / "out.fmu",
                        overrides={("controller", "k1"): "1"})
    assert "k1" in refusal(error)
    assert not list(tmp_path.iterdir())
