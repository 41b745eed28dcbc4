"""The native FMUs: every scenario exports, validates and runs as the Python one.

``pathfollow export`` writes each component as C generated from the law's
SymPy derivation, built with the system compiler. Here, for every scenario:
the native and Python runs in our master give the same CSV bit for bit over
the whole run, in both master modes; the native FMUs validate clean in fmpy,
have the Python FMUs' variables, and no Python in their dependencies. The
C host (``tests/data/c_host``) runs a native loop with no Python in its
process and matches our master, and walks the FMU lifecycle; a path that
cannot be exported is one line and exit 2.
"""
from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

import c_host
import native_fmus
from pathfollow.cli import main
from pathfollow.check import CASES, FMUS_CASES, ControllerCase, check_fmu, read_case
from pathfollow.export import export_system
from pathfollow.fmus.native.export import export_fmu
from pathfollow.scenarios import controller_path, open_target, scenario_names
from pathfollow.ssp.master import RunOptions, simulate

pytestmark = pytest.mark.integration

TOLERANCE = 1e-9
"""Largest |native - Python| of any recorded value over a whole run, where a test does not
ask for them to be bitwise equal."""

MODES = ("gauss-seidel", "jacobi")

LOOP = "car_tfl_sine"
"""The scenario the C host runs (a plant with four states, a law with three chain states)."""


def _run(target: str, fmu_dir: Path, mode: str):
    with open_target(target, fmu_dir) as opened:
        result = simulate(opened.system, opened.fmus, RunOptions(mode=mode))
    assert result.error is None, result.error
    return result


def _numeric(result) -> tuple[list[str], np.ndarray]:
    rows = np.asarray(result.rows, dtype=object)
    keep = [k for k in range(len(result.columns))
            if all(isinstance(v, (int, float)) for v in rows[:, k])]
    return [result.columns[k] for k in keep], rows[:, keep].astype(float)


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("scenario", scenario_names())
def test_native_run_matches_python(scenario, mode, exported, fmu_dir):
    """Bit for bit: the native law evaluates the very compiled form of the Python law's
    expressions (controllers/compiled.py shared_form) with the same floating-point
    operations, and the hand-written runtime those of its Python twins (test_native_twins),
    compiled without fused multiply-adds; the C and Python math functions are one library's.
    (1e-9, the bar of the runs that cannot be bitwise, would hide a second source.)"""
    native = _numeric(_run(str(exported[scenario]), fmu_dir, mode))
    python = _numeric(_run(scenario, fmu_dir, mode))
    assert native[0] == python[0]
    assert native[1].shape == python[1].shape
    difference = np.abs(native[1] - python[1]).max(axis=0)
    worst = int(np.argmax(difference))
    assert np.array_equal(native[1], python[1]), (native[0][worst], difference[worst])


def test_native_trailer_atfl_switching_matches_python(fmu_dir, tmp_path):
    """TrailerATFL's switching mode (the scenario runs the approximate law) from 0.5 m off
    the circle: the exact law's printed command, the switch with its memory.

    The exact law divides by L_g L_f^2 alpha, which vanishes on the path: any last bit in
    which the C and the Python chains differed would grow to 0.1 within 8 s (it did while
    the Python law folded v_nominal and the lengths into its chain's coefficients and the
    native one took them as arguments). Bit for bit, as every scenario.
    """
    overrides = {("controller", "mode"): "switching", ("plant", "x0"): 1.5}
    ssp = tmp_path / "trailer_atfl_switching.ssp"
    export_system("trailer_atfl_circle", ssp, overrides=overrides, build_dir=fmu_dir)
    with open_target(str(ssp), fmu_dir) as opened:
        native = simulate(opened.system, opened.fmus, RunOptions(stop_time=8.0))
    with open_target("trailer_atfl_circle", fmu_dir) as opened:
        python = simulate(opened.system, opened.fmus,
                          RunOptions(stop_time=8.0, overrides=overrides))
    assert native.error is None and python.error is None, (native.error, python.error)
    (names, got), (_, expected) = _numeric(native), _numeric(python)
    used = names.index("controller.exact_law")
    assert got[:, used].max() == 1.0 and got[:, used].min() == 0.0  # both laws ran
    assert np.array_equal(got, expected)


def _members(ssp: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(ssp) as archive:
        return {name: archive.read(name) for name in archive.namelist()
                if name.endswith(".fmu")}


@pytest.mark.parametrize("scenario", scenario_names())
def test_native_fmus_validate_and_keep_the_interface(scenario, exported, fmu_dir, tmp_path):
    for name, data in _members(exported[scenario]).items():
        native = tmp_path / Path(name).name
        native.write_bytes(data)
        assert validate_fmu(str(native)) == [], name
        md = read_model_description(str(native))
        python = read_model_description(str(fmu_dir / f"{md.modelName}.fmu"))
        assert md.guid != python.guid
        assert [(v.name, v.valueReference, v.type, v.description, v.unit)
                for v in md.modelVariables] == [
            (v.name, v.valueReference, v.type, v.description, v.unit)
            for v in python.modelVariables]
        for mine, theirs in zip(md.modelVariables, python.modelVariables):
            if mine.variability == "constant":  # fixed at export
                assert (theirs.causality, mine.causality) == ("parameter", "local")
            else:
                assert mine.causality == theirs.causality
        with zipfile.ZipFile(native) as archive:
            names = archive.namelist()
            xml = archive.read("modelDescription.xml").decode()
        assert "sources/model.c" in names
        # A source FMU: sources/ alone builds, warning-free, with the FMI headers.
        sources = tmp_path / f"{md.modelName}-sources"
        with zipfile.ZipFile(native) as archive:
            archive.extractall(sources, [n for n in names if n.startswith("sources/")])
        built = subprocess.run(
            [native_fmus.require_compiler(), "-c", "-std=c99", "-O1", "-Wall", "-Wextra",
             "-pedantic", "-Werror", "-I", str(native_fmus.HEADERS),
             str(sources / "sources" / "model.c"), "-o", str(sources / "model.o")],
            capture_output=True, text=True)
        assert built.returncode == 0, built.stderr[-2000:]
        assert '<File name="model.c"' in xml  # a source FMU


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    return c_host.build_host(tmp_path_factory.mktemp("host"))


@pytest.fixture(scope="module")
def car_loop(exported, tmp_path_factory) -> dict[str, c_host.UnpackedFmu]:
    folder = tmp_path_factory.mktemp("car_loop")
    members = _members(exported[LOOP])
    unpacked = {}
    for component, model in (("plant", "Car"), ("controller", "CarTFL")):
        fmu = folder / f"{model}.fmu"
        fmu.write_bytes(members[f"resources/{component}.fmu"])
        unpacked[component] = c_host.unpack(fmu, folder, component)
    return unpacked


def test_native_libraries_need_no_python(car_loop):
    for fmu in car_loop.values():
        library = next((fmu.directory / "binaries").rglob("*.so"))
        linked = subprocess.run(["ldd", str(library)], capture_output=True, text=True).stdout
        assert "python" not in linked.lower()
        assert "libm" in linked


def test_c_host_runs_the_native_loop_without_python(host, car_loop, exported, fmu_dir):
    plant, controller = car_loop["plant"], car_loop["controller"]
    wiring = {**{f"plant.{s}": f"controller.{s}" for s in ("x", "y", "theta", "phi")},
              "controller.v": "plant.v", "controller.omega": "plant.omega"}
    ours = _run(str(exported[LOOP]), fmu_dir, "gauss-seidel")
    loop = c_host.run_loop(host, [plant, controller], wiring, {}, step_size=0.01,
                           stop_time=5.0, outputs=["plant.x", "plant.y", "controller.xi1"],
                           maps=True)
    assert loop.maps.python == 0 and loop.maps.fmu > 0
    # The SSP's parameter set is the native FMUs' start values: no --set needed.
    steps = len(loop.time)
    assert np.allclose(loop.time, ours.rows[:steps, 0], rtol=0, atol=1e-12)
    for name in ("plant.x", "plant.y", "controller.xi1"):
        expected = ours.rows[:steps, ours.columns.index(name)]
        assert np.max(np.abs(loop.columns[name] - expected)) <= TOLERANCE, name


@pytest.mark.parametrize("component,input_name,parameter", [
    ("plant", "v", "x0"), ("controller", "x", "k1")])
def test_native_lifecycle(host, car_loop, component, input_name, parameter):
    values = (8.0, 6.0) if parameter == "k1" else None
    # The controller at h = 0.01: at 0.1 the steering limit's time constant (4 h = 0.4 s)
    # caps omega at (phi_max - phi) / 0.4 = 3 rad/s for both gains, and A equals B.
    step = 0.01 if component == "controller" else 0.1
    result = c_host.run_lifecycle(host, car_loop[component], input_name, parameter,
                                  parameter_values=values, step_size=step)
    assert not result.failed(), result.failed()
    assert result.checks["get_real_bad_vr"].status == c_host.ERROR
    assert result.checks["nan_input_step"].status in (c_host.DISCARD, c_host.ERROR)


def test_designed_gains_are_exported_as_the_gains_start_values(tmp_path, fmu_dir):
    """Poles are fixed at export; the gains they give are the native law's (tunable) gains."""
    design = {("controller", "transversal_poles"): "-1, -4"}
    ssp = tmp_path / "poles.ssp"
    report = export_system("unicycle_tfl_circle", ssp, design, build_dir=fmu_dir)
    assert "transversal_poles" in report.fixed["controller"]
    native = _numeric(_run(str(ssp), fmu_dir, "gauss-seidel"))
    with open_target("unicycle_tfl_circle", fmu_dir) as opened:
        python = simulate(opened.system, opened.fmus, RunOptions(overrides=design))
    assert np.abs(native[1] - _numeric(python)[1]).max() <= TOLERANCE


def test_resultant_forms_are_refused_in_one_line(tmp_path, capsys, fmu_dir):
    status = main(["export", "unicycle_tfl_sine", "--set", "controller.path_implicit=",
                   "--set", "controller.path_implicit_method=chebyshev",
                   "--output", str(tmp_path / "x.ssp"), "--build-dir", str(fmu_dir)])
    err = capsys.readouterr().err
    assert status == 2
    assert len(err.strip().splitlines()) == 1 and "native" in err
    assert not (tmp_path / "x.ssp").exists()


@pytest.mark.parametrize("engine", ["ecos", "libcosim"])
def test_native_ssp_runs_in_other_engines(engine, exported, fmu_dir, tmp_path):
    """The exported .ssp runs unchanged in ecos and libcosim: plant outputs as our jacobi run."""
    from interop import run_libcosim
    from support import run_ecos

    ssp = exported[LOOP]
    ours = _run(str(ssp), fmu_dir, "jacobi")
    steps = len(ours.rows) - 1
    plant = [c for c in ours.columns if c.startswith("plant.")]
    if engine == "ecos":
        table = run_ecos(ssp, ours.columns[1:], steps, 0.01, tmp_path)
        columns, rows = table.columns, table.rows
    else:
        columns, rows = run_libcosim(ssp, ours.columns[1:], steps, 0.01, tmp_path)
    assert rows.shape[0] == steps + 1
    for name in plant:
        gap = np.abs(rows[:, columns.index(name)] - ours.rows[:, ours.columns.index(name)])
        assert gap.max() <= TOLERANCE, (name, gap.max())


def test_export_container_is_one_native_fmu(tmp_path, capsys, fmu_dir):
    """``export --container``: the loop of native FMUs as one FMU that validates and runs."""
    from fmpy import simulate_fmu

    loop = tmp_path / "loop.fmu"
    status = main(["export", "unicycle_tfl_circle", "--container", "--output", str(loop),
                   "--build-dir", str(fmu_dir)])
    capsys.readouterr()
    assert status == 0
    assert validate_fmu(str(loop)) == []
    result = simulate_fmu(str(loop), stop_time=1.0, output_interval=0.01)
    assert {"plant.px", "plant.py", "controller.margin"} <= set(result.dtype.names)
    ours = _run(str(exported_path(tmp_path, fmu_dir)), fmu_dir, "gauss-seidel")
    column = ours.columns.index("plant.px")
    assert abs(result["plant.px"][-1] - ours.rows[100, column]) <= TOLERANCE


def exported_path(folder: Path, fmu_dir: Path) -> Path:
    path = folder / "circle.ssp"
    export_system("unicycle_tfl_circle", path, build_dir=fmu_dir)
    return path


def _unpack_fmus(ssp: Path, folder: Path) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, data in _members(ssp).items():
        paths.append(folder / Path(name).name)
        paths[-1].write_bytes(data)
    return paths


def test_native_fmus_pass_the_reference_cases(exported, tmp_path):
    """Each reference case passes on a native FMU (the scenarios' exports, else one
    exported with the case's own start values); none fails where it applies."""
    passed: set[str] = set()
    scenarios = sorted({c.scenario for c in CASES if isinstance(c, ControllerCase)})
    for scenario in scenarios:
        for fmu in _unpack_fmus(exported[scenario], tmp_path / scenario):
            for outcome in check_fmu(fmu):
                assert outcome.status != "failed", outcome.line()
                if outcome.status == "passed":
                    passed.add(outcome.case)
    for case in (c for c in CASES if f"{c.model}/{c.name}" not in passed):
        values = read_case(FMUS_CASES / case.model / case.name).start_values
        fmu = export_fmu(case.model, values, tmp_path / case.name / f"{case.model}.fmu")
        outcomes = {o.case: o for o in check_fmu(fmu)}
        assert outcomes[f"{case.model}/{case.name}"].status == "passed", \
            outcomes[f"{case.model}/{case.name}"].line()
        passed.add(f"{case.model}/{case.name}")
    assert passed == {f"{c.model}/{c.name}" for c in CASES}


def test_a_native_fmu_with_a_changed_gain_fails_its_cases(tmp_path):
    values = read_case(FMUS_CASES / "CarTFL" / "sine").start_values
    fmu = export_fmu("CarTFL", {**values, "k1": 8.0 * 1.01}, tmp_path / "CarTFL.fmu")
    outcomes = {o.case: o for o in check_fmu(fmu)}
    sine = outcomes["CarTFL/sine"]
    assert sine.status == "failed"
    assert sine.variable in read_case(FMUS_CASES / "CarTFL" / "sine").outputs
    assert 0 <= sine.time <= 4 and abs(sine.value - sine.expected) > sine.band
    assert outcomes["CarTFL/steering_limit"].status == "failed"
    assert outcomes["CarTFL/centre"].status == "skipped"  # its path is fixed otherwise here
    only_centre = tmp_path / "cases"
    shutil.copytree(FMUS_CASES / "CarTFL" / "centre", only_centre / "CarTFL" / "centre")
    assert [o.status for o in check_fmu(fmu, only_centre)] == ["skipped", "failed"]


@pytest.mark.parametrize("scenario", ["car_dtfl_sine", "trailer_adtfl_circle"])
def test_tools_see_the_native_controllers_path(scenario, exported, fmu_dir):
    """`pathfollow run --plot` and `compare` build the path from the start values; a native
    FMU's path strings are constants, and must be read, not replaced by the defaults."""
    paths = []
    for target in (str(exported[scenario]), scenario):
        with open_target(target, fmu_dir) as opened:
            paths.append(controller_path(opened))
    native, python = paths
    assert np.array_equal(native.sample(50), python.sample(50))


@pytest.mark.parametrize("scenario, model, fast, within", [
    ("car_tfl_sine", "CarTFL", {"k1": 8e18, "k2": 12e12, "k3": 6e6},          # (s + 2e6)^3
     {"k1": 7.29e17, "k2": 2.43e12, "k3": 2.7e6}),                            # (s + 0.9e6)^3
    ("unicycle_dtfl_circle", "UnicycleDTFL", {"k1": -4e12, "k2": -4e6},       # (s + 2e6)^2
     {"k1": -0.81e12, "k2": -1.8e6}),                                         # (s + 0.9e6)^2
])
def test_native_gains_are_refused_beyond_the_fastest_pole_as_in_python(
        scenario, model, fast, within, exported, fmu_dir, tmp_path):
    """Both FMUs refuse stable gains with a pole beyond MAX_POLE = 1e6 (an fmi2Error in
    the log; the native FMU's fmi2ExitInitializationMode returns it, the Python one
    refuses every step) and accept them just within."""
    from fmpy.fmi1 import FMICallException

    from pathfollow.ssp.fmi_logger import simulate_fmu
    from support import LogStatuses
    from fmpy.fmi2 import fmi2Error

    def errors(fmu: Path, gains: dict) -> list[int]:
        sink = LogStatuses()
        try:
            simulate_fmu(str(fmu), sink, stop_time=0.02, step_size=0.01, start_values=gains)
        except FMICallException as error:
            assert (error.function, error.status) == ("fmi2ExitInitializationMode", fmi2Error)
        return [s for s in sink.statuses if s >= fmi2Error]

    native = next(p for p in _unpack_fmus(exported[scenario], tmp_path)
                  if p.name == "controller.fmu")
    for fmu in (native, fmu_dir / f"{model}.fmu"):
        assert errors(fmu, within) == [], fmu
        assert errors(fmu, fast) != [], fmu


@pytest.mark.parametrize("poles, refused", [
    ("-1e6, -1e6", True),                   # on the bound itself
    ("-999900, -999900", False),            # 1e-4 within
])
def test_a_pole_design_at_the_bound_gets_one_verdict(poles, refused, fmu_dir, tmp_path):
    """Poles designed exactly at -MAX_POLE are refused by the Python FMU (the poles as
    given) and by the export, which derives the law for them; within, the Python FMU and
    the native one (Schur-Cohn on the designed gains, on the open disk) both accept. Within
    means by more than rounding can decide: a double pole at (1 - e) MAX_POLE is refused by
    the test on the coefficients up to about e = 4e-6."""
    from pathfollow.fmus.native.codegen import ExportError
    from pathfollow.ssp.fmi_logger import simulate_fmu
    from support import LogStatuses
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import fmi2Error

    def refuses(fmu: Path, start: dict) -> bool:
        sink = LogStatuses()
        try:
            simulate_fmu(str(fmu), sink, stop_time=0.02, step_size=0.01, start_values=start)
        except FMICallException as error:
            assert (error.function, error.status) == ("fmi2ExitInitializationMode", fmi2Error)
        return any(s >= fmi2Error for s in sink.statuses)

    design = {"transversal_poles": poles}
    assert refuses(fmu_dir / "UnicycleTFL.fmu", design) == refused
    if refused:
        with pytest.raises(ExportError):
            export_fmu("UnicycleTFL", design, tmp_path / "native.fmu", build_dir=fmu_dir)
    else:
        native = export_fmu("UnicycleTFL", design, tmp_path / "native.fmu", build_dir=fmu_dir)
        assert not refuses(native, {})
