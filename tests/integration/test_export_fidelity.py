"""``pathfollow export`` never changes the system it exports.

* A native ``.ssp`` exports again to itself: the values its FMUs hold as
  constants (path, hold, design strings) are the components' values, so the
  re-export writes the same FMUs and its run equals the first one exactly.
* Two components of one model with different values (a controller and an
  observer, both ``UnicycleTFL``) get one FMU each, and the native run equals
  the Python one.
* The archives are byte-reproducible: two exports of one scenario into
  different folders (and from different builds of the Python FMUs) are the
  same bytes, for the native ``.ssp``, ``pathfollow pack`` and the container.
* An output name of the wrong kind, a step size the container cannot offer
  or a container option without ``--container`` is refused in one line,
  exit 2, before any native FMU is built.
"""
from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from lxml import etree

import native_fmus
from pathfollow import export as export_module
from pathfollow.cli import main
from pathfollow.export import ExportError, export_system
from pathfollow.fmus.build import build_fmu
from pathfollow.scenarios import SCENARIO_DIR, open_target
from pathfollow.ssp.archive import ZIP_DATE
from pathfollow.ssp.master import RunOptions, simulate

pytestmark = pytest.mark.integration

DATA = Path(__file__).resolve().parents[1] / "data" / "ssd"
OBSERVER = DATA / "controller_observer.ssd"
"""A plant, its controller on the unit circle and an observer on the circle of
radius 2 (a second UnicycleTFL, hold "average") whose outputs are recorded only."""

TOLERANCE = 1e-9
NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}


@pytest.fixture(scope="module", autouse=True)
def compiler() -> str:
    return native_fmus.require_compiler()


def run(target: Path | str, fmu_dir: Path, mode: str = "gauss-seidel"):
    with open_target(str(target), fmu_dir) as opened:
        result = simulate(opened.system, opened.fmus, RunOptions(mode=mode))
    assert result.error is None, result.error
    return result


def members(archive: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(archive) as zf:
        return {name: zf.read(name) for name in zf.namelist()}


def constants(fmu: bytes, folder: Path) -> dict[str, str]:
    """The start values of an FMU's constants (the values fixed at export)."""
    path = folder / "fmu.fmu"
    path.write_bytes(fmu)
    return {v.name: v.start for v in read_model_description(str(path)).modelVariables
            if v.variability == "constant"}


def export(capsys, *args: str, fmu_dir: Path) -> tuple[int, str]:
    status = main(["export", *args, "--build-dir", str(fmu_dir)])
    return status, capsys.readouterr().err


# -- a re-export is the first export -----------------------------------------------------

@pytest.mark.parametrize("scenario", ["unicycle_tfl_sine", "car_dtfl_sine"])
def test_a_reexport_runs_exactly_as_the_first_export(scenario, fmu_dir, tmp_path, capsys):
    """unicycle_tfl_sine holds with "average" on y = sin(x) (the defaults: zoh, the unit
    circle); car_dtfl_sine has its gains from poles and a speed reference."""
    first, again = tmp_path / "first.ssp", tmp_path / "again.ssp"
    assert export(capsys, scenario, "--output", str(first), fmu_dir=fmu_dir)[0] == 0
    status, err = export(capsys, str(first), "--output", str(again), fmu_dir=fmu_dir)
    assert status == 0, err
    a, b = run(first, fmu_dir), run(again, fmu_dir)
    assert a.columns == b.columns
    assert np.array_equal(a.rows, b.rows)
    # the same FMUs, the same system: nothing of the first export was lost
    assert members(again) == members(first)
    # and the first export is the scenario
    python = run(scenario, fmu_dir)
    assert python.columns == a.columns
    assert np.abs(python.rows - a.rows).max() <= TOLERANCE


def test_a_reexport_with_a_new_constant_derives_the_law_anew(fmu_dir, tmp_path, capsys):
    """``--set`` of a value a native FMU holds as a constant: as if set on the scenario."""
    first, again, direct = (tmp_path / f"{n}.ssp" for n in ("first", "again", "direct"))
    hold = ("--set", "controller.hold=zoh")
    assert export(capsys, "unicycle_tfl_sine", "--output", str(first), fmu_dir=fmu_dir)[0] == 0
    assert export(capsys, str(first), *hold, "--output", str(again), fmu_dir=fmu_dir)[0] == 0
    assert export(capsys, "unicycle_tfl_sine", *hold, "--output", str(direct),
                  fmu_dir=fmu_dir)[0] == 0
    assert members(again) == members(direct) != members(first)
    assert constants(members(again)["resources/controller.fmu"], tmp_path)["hold"] == "zoh"


# -- two components of one model ---------------------------------------------------------

@pytest.fixture(scope="module")
def observed(fmu_dir, tmp_path_factory) -> Path:
    ssp = tmp_path_factory.mktemp("observer") / "observer.ssp"
    report = export_system(str(OBSERVER), ssp, build_dir=fmu_dir)
    assert report.resources == {"plant": "resources/plant.fmu",
                                "controller": "resources/controller.fmu",
                                "observer": "resources/observer.fmu"}
    return ssp


def test_two_components_of_one_model_get_their_own_fmus(observed, tmp_path):
    files = members(observed)
    assert sorted(files) == ["SystemStructure.ssd", "resources/controller.fmu",
                             "resources/observer.fmu", "resources/plant.fmu"]
    ssd = etree.fromstring(files["SystemStructure.ssd"])
    sources = {c.get("name"): c.get("source") for c in ssd.iterfind(".//ssd:Component", NS)}
    assert sources == {"plant": "resources/plant.fmu", "controller": "resources/controller.fmu",
                       "observer": "resources/observer.fmu"}
    controller = constants(files["resources/controller.fmu"], tmp_path)
    observer = constants(files["resources/observer.fmu"], tmp_path)
    assert (controller["path_x"], controller["path_implicit"], controller["hold"]) == \
        ("cos(l)", "x**2 + y**2 - 1", "zoh")
    assert (observer["path_x"], observer["path_implicit"], observer["hold"]) == \
        ("2*cos(l)", "x**2 + y**2 - 4", "average")


@pytest.mark.parametrize("mode", ["gauss-seidel", "jacobi"])
def test_the_native_run_of_two_components_of_one_model_is_the_python_run(
        mode, observed, fmu_dir):
    native, python = run(observed, fmu_dir, mode), run(OBSERVER, fmu_dir, mode)
    assert native.columns == python.columns
    assert np.abs(native.rows - python.rows).max() <= TOLERANCE
    # the plant follows the controller's unit circle, the observer sees it at
    # s = x^2 + y^2 - 4 = 1 - 4 from its own circle
    end = native.rows[-1]
    px, py = (end[native.columns.index(f"plant.{n}")] for n in ("px", "py"))
    assert abs(np.hypot(px, py) - 1.0) < 1e-6
    assert abs(end[native.columns.index("observer.xi1")] + 3.0) < 1e-6


# -- byte-reproducible archives ----------------------------------------------------------

def zip_dates(archive: Path, inner: bool = True) -> set[tuple]:
    """The dates of every entry, also of the FMUs inside if ``inner``."""
    dates = set()
    with zipfile.ZipFile(archive) as zf:
        for info in zf.infolist():
            dates.add(info.date_time)
            if inner and info.filename.endswith(".fmu"):
                with zipfile.ZipFile(zf.open(info)) as inner:
                    dates |= {i.date_time for i in inner.infolist()}
    return dates


def test_native_exports_are_byte_identical_across_folders_and_builds(fmu_dir, tmp_path):
    """Also from another build of the Python FMUs (pythonfmu writes its build time and a
    random guid into them): nothing of it reaches the native FMUs."""
    rebuilt = tmp_path / "rebuilt"
    for model in ("Unicycle", "UnicycleTFL"):
        build_fmu(model, rebuilt)
    assert (rebuilt / "UnicycleTFL.fmu").read_bytes() != (fmu_dir / "UnicycleTFL.fmu").read_bytes()
    one, two = tmp_path / "a" / "x.ssp", tmp_path / "b" / "c" / "x.ssp"
    export_system("unicycle_tfl_circle", one, build_dir=fmu_dir)
    export_system("unicycle_tfl_circle", two, build_dir=rebuilt)
    assert one.read_bytes() == two.read_bytes()
    assert zip_dates(one) == {ZIP_DATE}
    for name, data in members(one).items():
        if not name.endswith(".fmu"):
            continue
        inner = members_of(data, tmp_path)
        model = read_model_description(str(tmp_path / "inner.fmu")).modelName
        assert "generationDateAndTime" not in inner["modelDescription.xml"].decode()
        for content in inner.values():  # no trace of the folders it was built in
            for folder in (str(tmp_path), "pathfollow-export-", f"native-{model}-"):
                assert folder.encode() not in content, (name, folder)


def members_of(fmu: bytes, folder: Path) -> dict[str, bytes]:
    path = folder / "inner.fmu"
    path.write_bytes(fmu)
    return members(path)


def test_pack_and_container_exports_are_byte_identical_across_folders(fmu_dir, tmp_path,
                                                                      capsys):
    """``pack`` copies the Python FMUs as built (with their build dates inside); the
    container holds native FMUs, all ours."""
    outputs = {}
    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        packed = tmp_path / folder / "packed.ssp"
        loop = tmp_path / folder / "loop.fmu"
        assert main(["pack", "unicycle_tfl_circle", "--output", str(packed),
                     "--build-dir", str(fmu_dir)]) == 0
        assert export(capsys, "unicycle_tfl_circle", "--container", "--output", str(loop),
                      fmu_dir=fmu_dir)[0] == 0
        outputs[folder] = (packed.read_bytes(), loop.read_bytes())
        assert zip_dates(packed, inner=False) == zip_dates(loop) == {ZIP_DATE}
    capsys.readouterr()
    assert outputs["a"] == outputs["b"]


# -- parameter values at system level ----------------------------------------------------

def system_level(folder: Path, external: bool = False) -> Path:
    """unicycle_tfl_sine with the controller's values in a system-level binding
    (``controller.path_x``, ...), inline or in an external ``.ssv``."""
    tree = etree.parse(str(SCENARIO_DIR / "unicycle_tfl_sine.ssd"))
    system = tree.find("ssd:System", NS)
    controller = system.find("ssd:Elements/ssd:Component[@name='controller']", NS)
    bindings = controller.find("ssd:ParameterBindings", NS)
    controller.remove(bindings)
    for parameter in bindings.iterfind(".//ssv:Parameter", NS):
        parameter.set("name", "controller." + parameter.get("name"))
    if external:
        parameter_set = bindings.find(".//ssv:ParameterSet", NS)
        etree.ElementTree(parameter_set).write(str(folder / "values.ssv"),
                                               xml_declaration=True, encoding="UTF-8")
        binding = bindings.find("ssd:ParameterBinding", NS)
        binding.remove(binding.find("ssd:ParameterValues", NS))
        binding.set("source", "values.ssv")
    system.insert(0, bindings)
    path = folder / "system_level.ssd"
    tree.write(str(path), xml_declaration=True, encoding="UTF-8")
    return path


def test_system_level_values_are_fixed_and_rewritten(fmu_dir, tmp_path):
    ssd = system_level(tmp_path)
    ssp = tmp_path / "system_level.ssp"
    report = export_system(str(ssd), ssp, build_dir=fmu_dir)
    assert {"path_x", "path_y", "path_implicit", "hold"} <= set(report.fixed["controller"])
    written = etree.fromstring(members(ssp)["SystemStructure.ssd"])
    names = {p.get("name") for p in written.iterfind(".//ssv:Parameter", NS)}
    assert "controller.v_nominal" in names and "controller.path_x" not in names
    native, python = run(ssp, fmu_dir), run(ssd, fmu_dir)
    assert np.abs(native.rows - python.rows).max() <= TOLERANCE


def test_external_parameter_files_are_refused(fmu_dir, tmp_path, capsys, monkeypatch):
    ssd = system_level(tmp_path, external=True)
    built = []
    monkeypatch.setattr(export_module, "export_fmu", lambda *a, **k: built.append(a))
    with pytest.raises(ExportError) as error:
        export_system(str(ssd), tmp_path / "x.ssp", build_dir=fmu_dir)
    assert "values.ssv" in str(error.value) and "\n" not in str(error.value)
    status, err = export(capsys, str(ssd), "--output", str(tmp_path / "x.ssp"), fmu_dir=fmu_dir)
    assert status == 2 and len(err.strip().splitlines()) == 1
    assert built == [] and not (tmp_path / "x.ssp").exists()


def test_a_set_input_is_refused_not_dropped(fmu_dir, tmp_path, capsys):
    """An export has parameter values only: a free input's --set value would vanish."""
    ssd = tmp_path / "free_input.ssd"
    ssd.write_text("".join(line for line in OBSERVER.read_text().splitlines(keepends=True)
                           if 'endElement="observer" endConnector="theta"' not in line))
    overrides = ("--set", "observer.theta=0.5")
    with open_target(str(ssd), fmu_dir) as opened:  # our master takes it
        result = simulate(opened.system, opened.fmus,
                          RunOptions(stop_time=0.1, overrides={("observer", "theta"): "0.5"}))
    assert result.error is None
    status, err = export(capsys, str(ssd), *overrides, "--output", str(tmp_path / "x.ssp"),
                         fmu_dir=fmu_dir)
    assert status == 2 and len(err.strip().splitlines()) == 1 and "observer.theta" in err
    assert not (tmp_path / "x.ssp").exists()


# -- refusals before anything is built ---------------------------------------------------

REFUSED = {
    "container into .ssp": (["--container"], "x.ssp", "--container"),
    "ssp into .fmu": ([], "x.fmu", "x.fmu"),
    "step size without --container": (["--step-size", "0.02"], "x.ssp", "--step-size"),
    "step size nan": (["--container", "--step-size", "nan"], "x.fmu", "--step-size"),
    "step size inf": (["--container", "--step-size", "inf"], "x.fmu", "--step-size"),
    "step size zero": (["--container", "--step-size", "0"], "x.fmu", "--step-size"),
    "step size negative": (["--container", "--step-size=-0.01"], "x.fmu", "--step-size"),
    "master without --container": (["--master", "jacobi"], "x.ssp", "--master"),
    # more steps over the 20 s than our master runs
    "step size too small": (["--container", "--step-size", "1e-9"], "x.fmu", "--step-size"),
}


@pytest.mark.parametrize("case", REFUSED)
def test_refused_in_one_line_before_any_build(case, fmu_dir, tmp_path, capsys, monkeypatch):
    options, name, named = REFUSED[case]
    built = []
    monkeypatch.setattr(export_module, "export_fmu", lambda *a, **k: built.append(a))
    status, err = export(capsys, "unicycle_tfl_circle", *options, "--output",
                         str(tmp_path / name), fmu_dir=fmu_dir)
    assert status == 2
    assert len(err.strip().splitlines()) == 1 and named in err
    assert built == [] and list(tmp_path.iterdir()) == []


def test_the_step_size_is_the_containers_default_experiment(fmu_dir, tmp_path, capsys):
    """Any step is offered, dividing the experiment or not: the container steps by whatever
    its importer asks, and fmpy shortens the last step to the stop time (20 s / 0.03 s)."""
    from fmpy import simulate_fmu

    loop = tmp_path / "loop.fmu"
    status, err = export(capsys, "unicycle_tfl_circle", "--container", "--step-size", "0.03",
                         "--output", str(loop), fmu_dir=fmu_dir)
    assert status == 0, err
    md = read_model_description(str(loop))
    assert md.defaultExperiment.stepSize == "0.03"
    times = simulate_fmu(str(loop), output_interval=0.03)["time"]
    assert times[-1] == float(md.defaultExperiment.stopTime)
    assert np.allclose(np.diff(times)[:-1], 0.03, rtol=0, atol=1e-12)