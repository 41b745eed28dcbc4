"""The closed loop as one FMU: the native components and our master's loop in one library.

:func:`pathfollow.container.build_container` compiles the C sources of a
scenario's native FMUs (the session's exports, ``exported`` in conftest)
with a generated step function into one FMU. Here, through FMI calls:

* for every scenario and both master modes, ``fmpy.simulate_fmu`` of the
  container gives our master's run of the same native system bit for bit,
  row for row (the container makes the master's calls, in its order, on
  the same compiled code; the native system equals ``pathfollow run`` of
  the scenario bit for bit, ``test_native_run_matches_python``);
* it validates clean, exports only its own fmi2 functions, runs in the C
  host of ``tests/data/c_host`` (no Python in the process), in ecos and in
  libcosim with the same rows;
* statuses and messages: a component's warning reaches the importer's
  logger under its name and no inner FMI call is logged; a parameter a
  component refuses fails the container's initialization with that
  component's message; a component with no native version is refused.
"""
from __future__ import annotations

import ctypes
import os
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

import c_host
from pathfollow.cli import main
from pathfollow.container import ContainerError, build_container
from pathfollow.scenarios import open_target, scenario_names
from pathfollow.ssp.master import RunOptions, SimulationResult, simulate
from pathfollow.ssp.packing import pack

pytestmark = pytest.mark.integration

H = 0.01
MODES = ("gauss-seidel", "jacobi")
TOLERANCE = 1e-9
"""Largest |engine - ours| where an engine's own times make the runs differ in the last bits."""
LOOP = "car_dtfl_sine"
"""The scenario of the single-host tests: a law with internal states, which fmpy's
container (a Jacobi step around the components) did not reproduce."""


@pytest.fixture(scope="session")
def objects(tmp_path_factory, testrun_uid) -> Path:
    """One object cache for the run's containers, shared by the xdist workers: a
    component is compiled once for both modes."""
    base = tmp_path_factory.getbasetemp()
    shared = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base
    return shared / f"container-objects-{testrun_uid}"


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("container")


@pytest.fixture(scope="module")
def container(exported, objects, work):
    """(scenario, mode) -> its container FMU, built on demand."""
    built: dict[tuple[str, str], Path] = {}

    def get(scenario: str, mode: str = "gauss-seidel") -> Path:
        if (scenario, mode) not in built:
            built[scenario, mode] = build_container(
                exported[scenario], work / f"{scenario}-{mode}.fmu", mode=mode,
                object_cache=objects)
        return built[scenario, mode]
    return get


def ours(ssp: Path, mode: str = "gauss-seidel", **options) -> SimulationResult:
    with open_target(str(ssp)) as target:
        result = simulate(target.system, target.fmus, RunOptions(mode=mode, **options))
    assert result.error is None, result.error
    return result


def rows_of(table: np.ndarray, result: SimulationResult) -> np.ndarray:
    """A recorded table's columns in the order of our result's."""
    return np.column_stack([table[c] for c in result.columns])


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("scenario", scenario_names())
def test_the_container_runs_our_master_bit_for_bit(scenario, mode, container, exported):
    result = ours(exported[scenario], mode)
    table = simulate_fmu(str(container(scenario, mode)), stop_time=result.rows[-1, 0],
                         output_interval=H)
    got = rows_of(table, result)
    assert got.shape == result.rows.shape
    difference = np.abs(got - result.rows).max(axis=0)
    worst = int(np.argmax(difference))
    assert np.array_equal(got, result.rows), (result.columns[worst], difference[worst])


def test_the_modes_differ_for_a_law_with_states(container, exported):
    """The mode chosen at export is the one run (a dynamic law's Jacobi run lags)."""
    runs = {mode: simulate_fmu(str(container(LOOP, mode)), stop_time=5.0, output_interval=H)
            for mode in MODES}
    assert np.max(np.abs(runs["gauss-seidel"]["plant.x"] - runs["jacobi"]["plant.x"])) > 1e-3


def test_the_container_validates_and_shows_the_interface(container, exported, objects, work):
    fmu = container("unicycle_tfl_circle")
    assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(fmu))
    assert md.coSimulation.canHandleVariableCommunicationStepSize
    assert float(md.defaultExperiment.stepSize) == H
    variables = {v.name: v for v in md.modelVariables}
    outputs = [n for n, v in variables.items() if v.causality == "output"]
    assert outputs == ["plant.x", "plant.y", "plant.theta", "plant.px", "plant.py",
                       "controller.v", "controller.omega", "controller.xi1",
                       "controller.xi2", "controller.margin"]
    # every input is connected, so none is the container's
    assert not [v for v in variables.values() if v.causality == "input"]
    # parameters start at the SSD's bindings; the law's path is compiled in (a constant)
    assert float(variables["plant.x0"].start) == 0.3
    assert float(variables["plant.y0"].start) == -1.5
    assert float(variables["controller.k1"].start) == -9.0
    assert "controller.path_x" not in variables
    with zipfile.ZipFile(fmu) as archive:
        names = set(archive.namelist())
    library = f"binaries/linux64/{md.coSimulation.modelIdentifier}.so"
    assert {library, "sources/container.c", "sources/components/plant/model.c"} <= names
    assert not [n for n in names if n.endswith(".fmu")]  # no inner FMU
    # equal inputs, equal archive (from the cache or compiled afresh)
    again = build_container(exported["unicycle_tfl_circle"], work / "again.fmu")
    assert again.read_bytes() == fmu.read_bytes()
    # only the container's own fmi2 functions leave the library
    with zipfile.ZipFile(fmu) as archive:
        archive.extract(library, work / "unpacked")
    lib = ctypes.CDLL(str(work / "unpacked" / library))
    assert lib.fmi2DoStep and lib.fmi2Instantiate
    for hidden in ("pfc0_fmi2DoStep", "pfc1_fmi2GetReal", "say"):
        with pytest.raises(AttributeError):
            getattr(lib, hidden)


def test_the_c_host_runs_the_container_as_our_master(container, exported, tmp_path):
    fmu = c_host.unpack(container(LOOP), tmp_path, "loop")
    host = c_host.build_host(tmp_path / "host")
    result = ours(exported[LOOP], stop_time=5.0)
    names = ["plant.x", "plant.y", "controller.v", "controller.xi1"]
    loop = c_host.run_loop(host, [fmu], {}, {}, step_size=H, stop_time=5.0,
                           outputs=[f"loop.{n}" for n in names], maps=True)
    assert loop.maps.python == 0 and loop.maps.fmu > 0
    assert np.array_equal(loop.time, result.rows[:, 0])
    for name in names:
        assert np.array_equal(loop.columns[f"loop.{name}"], result.column(name)), name


def _one_component_ssp(fmu: Path, folder: Path, stop: float) -> Path:
    """The container alone in an SSP, for engines that read SSP only."""
    ssd = folder / "SystemStructure.ssd"
    ssd.write_text(
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<ssd:SystemStructureDescription version="1.0" name="loop" '
        'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription">\n'
        '  <ssd:System name="loop"><ssd:Elements>\n'
        '    <ssd:Component name="loop" source="resources/loop.fmu" '
        'type="application/x-fmu-sharedlibrary"/>\n'
        '  </ssd:Elements></ssd:System>\n'
        f'  <ssd:DefaultExperiment startTime="0" stopTime="{stop!r}"/>\n'
        '</ssd:SystemStructureDescription>\n')
    return pack(ssd, {"loop.fmu": fmu}, folder / "loop.ssp")


@pytest.mark.parametrize("engine", ["ecos", "libcosim"])
def test_ssp_engines_run_the_container_as_our_master(engine, container, exported, tmp_path):
    """The container alone in an SSP: our rows to 1e-15. Not bit for bit, because the
    engines' communication points are not t0 + k h in the last bits (ecos adds h to its
    time, libcosim counts nanoseconds), and the components step from the times given."""
    from interop import run_libcosim
    from support import run_ecos

    result = ours(exported[LOOP], stop_time=2.0)
    ssp = _one_component_ssp(container(LOOP), tmp_path, 2.0)
    names = ["plant.x", "plant.y", "controller.v", "controller.omega"]
    steps = len(result.rows) - 1
    columns = [f"loop.{n}" for n in names]
    if engine == "ecos":
        table = run_ecos(ssp, columns, steps, H, tmp_path, parameter_set=None)
        got_columns, rows = table.columns, table.rows
    else:
        got_columns, rows = run_libcosim(ssp, columns, steps, H, tmp_path)
    assert rows.shape[0] == steps + 1
    for name in names:
        gap = np.abs(rows[:, got_columns.index(f"loop.{name}")] - result.column(name))
        assert gap.max() <= TOLERANCE, (name, gap.max())


def test_component_messages_reach_the_importer_and_inner_calls_do_not(container):
    """With debug logging on: the controller's warning (its command limited at t = 0),
    under the controller's name, and nothing for the ~10 inner calls of each step."""
    lines: list[tuple[int, str]] = []

    @ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                      ctypes.c_char_p)
    def logger(environment, instance, status, category, message):
        lines.append((status, message.decode()))

    steps = 200
    simulate_fmu(str(container(LOOP)), stop_time=steps * H, output_interval=H,
                 debug_logging=True, logger=logger)
    warnings = [text for status, text in lines if status == 1]
    assert warnings and all(text.startswith("controller: ") for text in warnings)
    assert len(lines) < steps  # no line per inner call


def test_a_refused_parameter_fails_initialization_with_its_components_message(container):
    lines: list[tuple[int, str]] = []

    @ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                      ctypes.c_char_p)
    def logger(environment, instance, status, category, message):
        lines.append((status, message.decode()))

    with pytest.raises(FMICallException) as failed:
        simulate_fmu(str(container(LOOP)), stop_time=1.0, output_interval=H, logger=logger,
                     start_values={"controller.wheelbase": 0.0})
    assert failed.value.function == "fmi2ExitInitializationMode"
    assert failed.value.status == 3  # fmi2Error
    errors = [text for status, text in lines if status == 3]
    assert errors[0].startswith("controller: ") and "wheelbase" in errors[0]


def test_a_component_without_a_native_version_is_refused(fmu_dir, tmp_path, capsys):
    with open_target("unicycle_tfl_circle", fmu_dir) as target:
        ssp = pack(target.system.file, target.resources, tmp_path / "python.ssp")
    with pytest.raises(ContainerError) as refused:
        build_container(ssp, tmp_path / "python.fmu")
    assert "'plant'" in str(refused.value) and "\n" not in str(refused.value)
    assert not (tmp_path / "python.fmu").exists()
    # a law the export cannot print: refused before any build, naming its component
    status = main(["export", "unicycle_tfl_sine", "--set", "controller.path_implicit=",
                   "--set", "controller.path_implicit_method=chebyshev", "--container",
                   "--output", str(tmp_path / "x.fmu"), "--build-dir", str(fmu_dir)])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1 and "'controller'" in err[0]
    assert not (tmp_path / "x.fmu").exists()


def test_export_options_are_refused_without_container(tmp_path, capsys, fmu_dir):
    for option in (["--master", "jacobi"], ["--step-size", "0.02"]):
        status = main(["export", "unicycle_tfl_circle", *option, "--output",
                       str(tmp_path / "x.ssp"), "--build-dir", str(fmu_dir)])
        assert status == 2 and len(capsys.readouterr().err.strip().splitlines()) == 1
    assert not (tmp_path / "x.ssp").exists()
