"""Tests of reading and validating SSP 1.0 system descriptions."""

from __future__ import annotations

import dataclasses
import pathlib
import pickle
import re
import shutil
import zipfile

import fmpy
import pytest
from lxml import etree

from pathfollow.ssp import reader
from pathfollow.ssp.description import Connector, Parameter, SystemDescription
from pathfollow.ssp.errors import ArchiveError, SimulationError, SystemDescriptionError
from pathfollow.ssp.reader import read_ssd, read_ssv
from pathfollow.ssp.validation import FmuInterface, validate_system

DATA = pathlib.Path(__file__).parents[1] / "data" / "ssd"

# connection lines of good.ssd, as written there
PLANT_X = 'startElement="plant" startConnector="x" endElement="controller" endConnector="x"'
PLANT_Y = 'startElement="plant" startConnector="y" endElement="controller" endConnector="y"'
OMEGA = 'startElement="controller" startConnector="omega" endElement="plant" endConnector="omega"'


def write_scenario(folder: pathlib.Path, *edits: tuple[str, str], ssv: str | None = None) -> pathlib.Path:
    """Copy good.ssd (and tuning.ssv) into `folder`, applying edits."""
    text = (DATA / "good.ssd").read_text(encoding="utf-8")
    for old, new in edits:
        assert old in text, f"edit target not in good.ssd: {old}"
        text = text.replace(old, new, 1)
    path = folder / "good.ssd"
    path.write_text(text, encoding="utf-8")
    if ssv is None:
        shutil.copy(DATA / "tuning.ssv", folder / "tuning.ssv")
    else:
        (folder / "tuning.ssv").write_text(ssv, encoding="utf-8")
    return path


def add_resources(folder: pathlib.Path) -> None:
    """Create the (empty) FMU files that good.ssd refers to."""
    (folder / "resources").mkdir(exist_ok=True)
    for name in ("Unicycle.fmu", "UnicycleTFL.fmu"):
        (folder / "resources" / name).write_bytes(b"")


def make_fmu(path: pathlib.Path, model_name: str, variables: list[tuple[str, str, str]]) -> pathlib.Path:
    """Write a fake FMU holding only an FMI 2.0 modelDescription.xml."""
    rows = []
    for vr, (name, causality, type_) in enumerate(variables):
        start = {"Real": "0", "Integer": "0", "Boolean": "false", "String": ""}[type_]
        attrs = f'causality="{causality}" variability="continuous"' if type_ == "Real" else f'causality="{causality}" variability="discrete"'
        if causality == "parameter":
            attrs = 'causality="parameter" variability="fixed" initial="exact"'
        child = f'<{type_} start="{start}"/>' if causality in ("parameter", "input") else f"<{type_}/>"
        rows.append(f'<ScalarVariable name="{name}" valueReference="{vr}" {attrs}>{child}</ScalarVariable>')
    xml = (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        f'<fmiModelDescription fmiVersion="2.0" modelName="{model_name}" '
        'guid="{00000000-0000-0000-0000-000000000000}">\n'
        f'<CoSimulation modelIdentifier="{model_name}"/>\n'
        "<ModelVariables>\n" + "\n".join(rows) + "\n</ModelVariables>\n"
        "<ModelStructure/>\n</fmiModelDescription>\n"
    )
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("modelDescription.xml", xml)
    return path


PLANT_VARIABLES = [
    ("v", "input", "Real"),
    ("omega", "input", "Real"),
    ("x", "output", "Real"),
    ("y", "output", "Real"),
    ("theta", "output", "Real"),
    ("px", "output", "Real"),
    ("py", "output", "Real"),
    ("x0", "parameter", "Real"),
    ("y0", "parameter", "Real"),
    ("theta0", "parameter", "Real"),
    ("substeps", "parameter", "Integer"),
]
CONTROLLER_VARIABLES = [
    ("x", "input", "Real"),
    ("y", "input", "Real"),
    ("theta", "input", "Real"),
    ("v", "output", "Real"),
    ("omega", "output", "Real"),
    ("xi1", "output", "Real"),
    ("xi2", "output", "Real"),
    ("path_x", "parameter", "String"),
    ("path_y", "parameter", "String"),
    ("path_closed", "parameter", "Boolean"),
    ("k1", "parameter", "Real"),
    ("k2", "parameter", "Real"),
]


def interfaces(folder: pathlib.Path, plant=PLANT_VARIABLES, controller=CONTROLLER_VARIABLES) -> dict[str, FmuInterface]:
    return {
        "plant": FmuInterface.from_fmu(make_fmu(folder / "Unicycle.fmu", "Unicycle", plant)),
        "controller": FmuInterface.from_fmu(make_fmu(folder / "UnicycleTFL.fmu", "UnicycleTFL", controller)),
    }


def replace_variable(variables, name, causality=None, type_=None, remove=False):
    result = []
    for v in variables:
        if v[0] == name:
            if remove:
                continue
            v = (name, causality or v[1], type_ or v[2])
        result.append(v)
    return result


# ---------------------------------------------------------------- reading


def test_read_good_file():
    desc = read_ssd(DATA / "good.ssd")
    assert desc.file == DATA / "good.ssd"
    assert (desc.name, desc.version, desc.system_name) == ("unicycle-circle", "1.0", "system")
    assert [c.name for c in desc.components] == ["plant", "controller"]
    plant = desc.component("plant")
    assert plant.source == "resources/Unicycle.fmu"
    assert plant.type == "application/x-fmu-sharedlibrary"
    assert plant.connectors[:2] == (Connector("v", "input", "Real"), Connector("omega", "input", "Real"))
    assert [c.name for c in plant.connectors if c.kind == "output"] == ["x", "y", "theta", "px", "py"]
    assert [str(c) for c in desc.connections] == [
        "plant.x -> controller.x",
        "plant.y -> controller.y",
        "plant.theta -> controller.theta",
        "controller.v -> plant.v",
        "controller.omega -> plant.omega",
    ]
    assert desc.connections[0].line == 62
    assert (desc.default_experiment.start_time, desc.default_experiment.stop_time) == (0.0, 20.0)
    assert desc.connectors == ()
    assert desc.parameter_sets() == ("scenario", "tuning", "plant-defaults")
    inline, external = desc.parameter_bindings
    assert (inline.source, inline.prefix) == (None, "")
    assert external.source == "tuning.ssv"
    assert external.parameter_set.parameters[1] == Parameter("controller.k2", "Real", 0.1)


def test_description_is_immutable():
    desc = read_ssd(DATA / "good.ssd")
    with pytest.raises(dataclasses.FrozenInstanceError):
        desc.name = "other"  # type: ignore[misc]
    assert isinstance(desc.components, tuple)
    assert isinstance(desc.components[0].connectors, tuple)
    with pytest.raises(ValueError, match="kind"):
        Connector("v", "sideways", "Real")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="bool value"):
        Parameter("b", "Boolean", 1)


def test_values_are_converted_by_type():
    desc = read_ssd(DATA / "good.ssd")
    controller = desc.parameters_for("controller")
    assert controller["path_x"] == Parameter("path_x", "String", "cos(l)")
    assert controller["path_closed"].value is True
    assert controller["k1"].value == 2.0 and isinstance(controller["k1"].value, float)
    substeps = desc.parameters_for("plant")["substeps"]
    assert substeps.value == 4 and type(substeps.value) is int


def test_parameters_for_precedence():
    desc = read_ssd(DATA / "good.ssd")
    plant = desc.parameters_for("plant")
    # system level beats component level (0.0); later tuning.ssv beats scenario
    assert {n: p.value for n, p in plant.items()} == {"x0": 1.5, "theta0": 0.5, "substeps": 4, "y0": 0.75}
    assert all(name == p.name for name, p in plant.items())


def test_parameters_for_one_set():
    desc = read_ssd(DATA / "good.ssd")
    assert {n: p.value for n, p in desc.parameters_for("plant", "scenario").items()} == {"x0": 1.5, "y0": -0.25}
    assert {n: p.value for n, p in desc.parameters_for("plant", "plant-defaults").items()} == {
        "x0": 0.0,
        "theta0": 0.5,
        "substeps": 4,
    }
    assert set(desc.parameters_for("controller", "tuning")) == {"k1", "k2"}
    assert desc.parameters_for("controller", "plant-defaults") == {}


def test_unknown_parameter_set_is_refused():
    desc = read_ssd(DATA / "good.ssd")
    with pytest.raises(SystemDescriptionError, match=r"^good\.ssd: <ssv:ParameterSet>: no parameter set named 'nominal' \(parameter sets: 'scenario', 'tuning', 'plant-defaults'\)$"):
        desc.parameters_for("plant", "nominal")


def test_unknown_component_is_refused():
    desc = read_ssd(DATA / "good.ssd")
    with pytest.raises(SystemDescriptionError, match=r"no component named 'robot' \(components: 'plant', 'controller'\)"):
        desc.component("robot")
    with pytest.raises(SystemDescriptionError, match="no component named 'robot'"):
        desc.parameters_for("robot")


def test_prefix_is_prepended(tmp_path):
    bare = (DATA / "tuning.ssv").read_text().replace('"controller.', '"').replace('"plant.y0"', '"y0"')
    path = write_scenario(tmp_path, ('source="tuning.ssv"', 'source="tuning.ssv" prefix="controller."'), ssv=bare)
    desc = read_ssd(path)
    assert desc.parameter_bindings[1].prefix == "controller."
    assert {n: p.value for n, p in desc.parameters_for("controller", "tuning").items()} == {"k1": 2.0, "k2": 0.1, "y0": 0.75}
    assert desc.parameters_for("plant", "tuning") == {}


def test_external_ssv_is_read_alone():
    parameter_set = read_ssv(DATA / "tuning.ssv")
    assert parameter_set.name == "tuning"
    assert [p.name for p in parameter_set.parameters] == ["controller.k1", "controller.k2", "plant.y0"]


def test_schema_loads_and_rejects_an_invalid_file():
    schema = reader._load_schema("SystemStructureDescription.xsd")
    good = etree.parse(str(DATA / "good.ssd"))
    assert schema.validate(good)
    good.getroot().set("version", "2.0")
    assert not schema.validate(good)


def test_system_description_error_attributes():
    error = SystemDescriptionError("bad\nthing", file="/x/scenario.ssd", line=14, element="ssd:Connection")
    assert str(error) == "scenario.ssd:14: <ssd:Connection>: bad thing"
    assert (error.file, error.line, error.element) == (pathlib.Path("/x/scenario.ssd"), 14, "ssd:Connection")
    copy = pickle.loads(pickle.dumps(error))
    assert (str(copy), copy.line) == (str(error), 14)
    assert isinstance(error, ValueError)
    archive_error = pickle.loads(pickle.dumps(ArchiveError("no", file="a.ssp", entry="x")))
    assert (str(archive_error), archive_error.entry) == ("a.ssp: entry 'x': no", "x")
    # the master words some messages itself and gives no file
    bare = SystemDescriptionError("circle.ssd: no stop time")
    assert (str(bare), bare.file, bare.line) == ("circle.ssd: no stop time", None, None)
    assert str(SystemDescriptionError("bad", element="ssd:System")) == "<ssd:System>: bad"
    failure = pickle.loads(pickle.dumps(SimulationError("plant: doStep failed", component="plant", time=1.5)))
    assert failure.variable is None
    assert (str(failure), failure.component, failure.time) == ("plant: doStep failed", "plant", 1.5)


# Each case: edits of good.ssd (or the replacement tuning.ssv) and the
# message read_ssd must give.
READ_ERRORS = {
    "malformed XML": (
        [("</ssd:Elements>", "</ssd:Element>")],
        None,
        r"^good\.ssd:60: malformed XML: Opening and ending tag mismatch: Elements line 24 and Element$",
    ),
    "DOCTYPE": (
        [('<?xml version="1.0" encoding="UTF-8"?>', '<?xml version="1.0"?><!DOCTYPE x [<!ENTITY e "boom">]>')],
        None,
        r"^good\.ssd: DOCTYPE declarations are not allowed$",
    ),
    "unknown attribute": (
        [('<ssd:System name="system">', '<ssd:System name="system" colour="red">')],
        None,
        r"^good\.ssd:7: <ssd:System>: attribute 'colour': The attribute 'colour' is not allowed\.$",
    ),
    "unknown element": (
        [("<ssd:Connections>", "<ssd:Connections><ssd:Wire/>")],
        None,
        r"^good\.ssd:61: <ssd:Wire>: This element is not expected\. Expected is \( ssd:Connection \)\.$",
    ),
    "bad connector kind": (
        [('<ssd:Connector name="v" kind="input">', '<ssd:Connector name="v" kind="in">')],
        None,
        r"^good\.ssd:27: <ssd:Connector>: attribute 'kind': \[facet 'enumeration'\] The value 'in' is not an element of the set",
    ),
    "missing attribute": (
        [(' source="resources/UnicycleTFL.fmu"', "")],
        None,
        r"^good\.ssd:49: <ssd:Component>: The attribute 'source' is required but missing\.$",
    ),
    "bad Boolean": (
        [('<ssv:Boolean value="true"/>', '<ssv:Boolean value="yes"/>')],
        None,
        r"^good\.ssd:17: <ssv:Boolean>: parameter 'controller\.path_closed': attribute 'value': 'yes' is not a valid value of the atomic type 'xs:boolean'\.$",
    ),
    "unknown element in parameter set": (
        [('<ssv:Parameter name="plant.x0">', '<ssv:Parameter name="plant.x0"><ssv:Unit/>')],
        None,
        r"^good\.ssd:13: <ssv:Unit>: parameter 'plant\.x0': This element is not expected\.",
    ),
    "Enumeration parameter": (
        [('<ssv:Real value="1.5"/>', '<ssv:Enumeration value="fast"/>')],
        None,
        r"^good\.ssd:13: <ssv:Enumeration>: Enumeration parameters are not supported by this master$",
    ),
    "bad value in external ssv": (
        [],
        (DATA / "tuning.ssv").read_text().replace('value="2.0"', 'value="two"'),
        r"^tuning\.ssv:5: <ssv:Real>: parameter 'controller\.k1': attribute 'value': 'two' is not a valid value of the atomic type 'xs:double'\.$",
    ),
    "external ssv with ..": (
        [('source="tuning.ssv"', 'source="../tuning.ssv"')],
        None,
        r"^good\.ssd:22: <ssd:ParameterBinding>: source '\.\./tuning\.ssv': '\.\.' is not allowed$",
    ),
    "external ssv absolute": (
        [('source="tuning.ssv"', 'source="/etc/tuning.ssv"')],
        None,
        r"^good\.ssd:22: <ssd:ParameterBinding>: source '/etc/tuning\.ssv': must be a relative path$",
    ),
    "external ssv URI": (
        [('source="tuning.ssv"', 'source="file:///etc/tuning.ssv"')],
        None,
        r"source 'file:///etc/tuning\.ssv': only relative file references are supported$",
    ),
    "missing ssv": (
        [('source="tuning.ssv"', 'source="nominal.ssv"')],
        None,
        r"^good\.ssd:22: <ssd:ParameterBinding>: parameter source 'nominal\.ssv' does not exist$",
    ),
    "ssv with wrong root": (
        [],
        '<?xml version="1.0"?>\n<ParameterSet version="1.0" name="x"/>\n',
        r"^tuning\.ssv:2: root element is <ParameterSet>, expected <ssv:ParameterSet>$",
    ),
    "nested system": (
        [("<ssd:Elements>", '<ssd:Elements><ssd:System name="sub"/>')],
        None,
        r"^good\.ssd:24: <ssd:System>: nested systems are not supported by this master$",
    ),
    "transformation": (
        [(f"<ssd:Connection {OMEGA}/>", f'<ssd:Connection {OMEGA}><ssc:LinearTransformation factor="2"/></ssd:Connection>')],
        None,
        r"^good\.ssd:66: <ssc:LinearTransformation>: connection transformations are not supported by this master$",
    ),
    "parameter mapping": (
        [('<ssd:ParameterBinding source="tuning.ssv"/>', '<ssd:ParameterBinding source="tuning.ssv"><ssd:ParameterMapping/></ssd:ParameterBinding>')],
        None,
        r"^good\.ssd:22: <ssd:ParameterMapping>: parameter mappings are not supported by this master$",
    ),
}


@pytest.mark.parametrize("edits, ssv, message", READ_ERRORS.values(), ids=READ_ERRORS.keys())
def test_bad_file_is_refused(tmp_path, edits, ssv, message):
    path = write_scenario(tmp_path, *edits, ssv=ssv)
    with pytest.raises(SystemDescriptionError, match=message) as info:
        read_ssd(path)
    assert "\n" not in str(info.value)
    assert info.value.file.name in ("good.ssd", "tuning.ssv")


def test_wrong_root_is_refused(tmp_path):
    path = tmp_path / "model.ssd"
    path.write_text('<?xml version="1.0"?>\n<fmiModelDescription fmiVersion="2.0"/>\n')
    with pytest.raises(SystemDescriptionError, match=r"^model\.ssd:2: root element is <fmiModelDescription>, expected <ssd:SystemStructureDescription>$") as info:
        read_ssd(path)
    assert info.value.line == 2


def test_missing_file_is_refused(tmp_path):
    with pytest.raises(SystemDescriptionError, match=r"^nothing\.ssd: file does not exist$"):
        read_ssd(tmp_path / "nothing.ssd")


def test_oversized_file_is_refused(tmp_path, monkeypatch):
    monkeypatch.setattr(reader, "MAX_XML_SIZE", 1024)
    with pytest.raises(SystemDescriptionError, match=r"^good\.ssd: larger than 0\.000976562 MiB$"):
        read_ssd(write_scenario(tmp_path))


def test_error_names_line_and_element(tmp_path):
    path = write_scenario(tmp_path, ('<ssd:System name="system">', '<ssd:System name="system" colour="red">'))
    with pytest.raises(SystemDescriptionError) as info:
        read_ssd(path)
    assert (info.value.file, info.value.line, info.value.element) == (path, 7, "ssd:System")


# -------------------------------------------------------------- validation


def test_good_system_is_valid(tmp_path):
    path = write_scenario(tmp_path)
    add_resources(tmp_path)
    assert validate_system(read_ssd(path)) == []


def test_missing_resources_are_reported(tmp_path):
    problems = validate_system(read_ssd(write_scenario(tmp_path)))
    assert problems == [
        "good.ssd:25: component 'plant': source 'resources/Unicycle.fmu' does not exist",
        "good.ssd:49: component 'controller': source 'resources/UnicycleTFL.fmu' does not exist",
    ]


SYSTEM_CONNECTORS = (
    '<ssd:System name="system">',
    '<ssd:System name="system"><ssd:Connectors>'
    '<ssd:Connector name="v_max" kind="input"><ssc:Real/></ssd:Connector>'
    '<ssd:Connector name="px" kind="output"><ssc:Real/></ssd:Connector>'
    "</ssd:Connectors>",
)

# Each case: edits of good.ssd and a message validate_system must report.
VALIDATION_ERRORS = {
    "duplicate component names": (
        [('name="controller"', 'name="plant"')],
        r"^good\.ssd:49: component 'plant': duplicate component name \(first on line 25\)$",
    ),
    "duplicate connector names": (
        [('name="xi2"', 'name="xi1"')],
        r"^good\.ssd:57: component 'controller': duplicate connector 'xi1' \(first on line 56\)$",
    ),
    "connection to a missing element": (
        [(PLANT_X, PLANT_X.replace('endElement="controller"', 'endElement="ctrl"'))],
        r"^good\.ssd:62: connection plant\.x -> ctrl\.x: endElement 'ctrl' does not exist$",
    ),
    "connection to a missing connector": (
        [(OMEGA, OMEGA.replace('endConnector="omega"', 'endConnector="omegaa"'))],
        r"^good\.ssd:66: connection controller\.omega -> plant\.omegaa: endConnector 'omegaa' of 'plant' does not exist$",
    ),
    "connection from a missing system connector": (
        [(PLANT_X, 'startConnector="x_ref" endElement="controller" endConnector="x"')],
        r"^good\.ssd:62: connection x_ref -> controller\.x: startConnector 'x_ref' of the system does not exist$",
    ),
    "output to output": (
        [(PLANT_X, PLANT_X.replace('endConnector="x"', 'endConnector="xi1"'))],
        r"^good\.ssd:62: connection plant\.x -> controller\.xi1: end 'xi1' of 'controller' is an output, expected an input$",
    ),
    "input to input": (
        [(PLANT_X, PLANT_X.replace('startConnector="x"', 'startConnector="v"'))],
        r"^good\.ssd:62: connection plant\.v -> controller\.x: start 'v' of 'plant' is an input, expected an output$",
    ),
    "system output as start": (
        [SYSTEM_CONNECTORS, (PLANT_X, 'startConnector="px" endElement="controller" endConnector="x"')],
        r"^good\.ssd:62: connection px -> controller\.x: start 'px' of the system is an output, expected an input$",
    ),
    "type mismatch": (
        [('<ssd:Connector name="x" kind="input"><ssc:Real/>', '<ssd:Connector name="x" kind="input"><ssc:Integer/>')],
        r"^good\.ssd:62: connection plant\.x -> controller\.x: type mismatch, Real -> Integer$",
    ),
    "input connected twice": (
        [(PLANT_Y, PLANT_Y.replace('endConnector="y"', 'endConnector="x"'))],
        r"^good\.ssd:63: connection plant\.y -> controller\.x: 'x' is connected more than once$",
    ),
    "unsupported component type": (
        [('source="resources/UnicycleTFL.fmu" type="application/x-fmu-sharedlibrary"', 'source="resources/UnicycleTFL.fmu" type="application/x-ssp-package"')],
        r"^good\.ssd:49: component 'controller': type 'application/x-ssp-package' is not supported, only FMUs$",
    ),
    "source outside the folder": (
        [('source="resources/Unicycle.fmu"', 'source="../Unicycle.fmu"')],
        r"^good\.ssd:25: component 'plant': source '\.\./Unicycle\.fmu': '\.\.' is not allowed$",
    ),
    "parameter for no component": (
        [('name="plant.x0"', 'name="plnt.x0"')],
        r"^good\.ssd: parameter set 'scenario': parameter 'plnt\.x0' applies to no component or system connector$",
    ),
}


@pytest.mark.parametrize("edits, message", VALIDATION_ERRORS.values(), ids=VALIDATION_ERRORS.keys())
def test_inconsistent_system_is_reported(tmp_path, edits, message):
    path = write_scenario(tmp_path, *edits)
    add_resources(tmp_path)
    problems = validate_system(read_ssd(path))
    assert any(re.search(message, p) for p in problems), problems


def test_system_connectors_are_valid(tmp_path):
    path = write_scenario(
        tmp_path,
        SYSTEM_CONNECTORS,
        ("</ssd:Connections>", '<ssd:Connection startElement="plant" startConnector="px" endConnector="px"/></ssd:Connections>'),
    )
    add_resources(tmp_path)
    desc = read_ssd(path)
    assert [c.name for c in desc.connectors] == ["v_max", "px"]
    assert validate_system(desc) == []


def test_all_problems_are_collected(tmp_path):
    path = write_scenario(
        tmp_path,
        ('name="xi2"', 'name="xi1"'),
        (OMEGA, OMEGA.replace('endConnector="omega"', 'endConnector="omegaa"')),
        (PLANT_Y, PLANT_Y.replace('endConnector="y"', 'endConnector="x"')),
    )
    problems = validate_system(read_ssd(path))
    assert len(problems) == 5, problems  # the three above and two missing sources
    assert all("\n" not in p and p.startswith("good.ssd") for p in problems)


# ------------------------------------------------------ validation vs FMUs


def test_fmu_interface_from_fake_fmu(tmp_path):
    interface = FmuInterface.from_fmu(make_fmu(tmp_path / "Unicycle.fmu", "Unicycle", PLANT_VARIABLES))
    assert interface.model_name == "Unicycle"
    assert interface.variables["omega"] == ("input", "Real")
    assert interface.variables["substeps"] == ("parameter", "Integer")
    with pytest.raises(TypeError):
        interface.variables["omega"] = ("output", "Real")  # type: ignore[index]


def test_good_system_matches_its_fmus(tmp_path):
    # no resources/ folder: the interfaces stand in for the FMU files
    desc = read_ssd(write_scenario(tmp_path))
    assert validate_system(desc, interfaces(tmp_path)) == []


FMU_ERRORS = {
    "connector not in FMU": (
        dict(plant=replace_variable(PLANT_VARIABLES, "py", remove=True)),
        r"^good\.ssd:33: component 'plant': connector 'py' is not a variable of Unicycle\.fmu$",
    ),
    "wrong causality": (
        dict(plant=replace_variable(PLANT_VARIABLES, "px", causality="local")),
        r"^good\.ssd:32: component 'plant': connector 'px' is an output in the SSD but a local of Unicycle\.fmu$",
    ),
    "input is a parameter in the FMU": (
        dict(controller=replace_variable(CONTROLLER_VARIABLES, "theta", causality="parameter")),
        r"^good\.ssd:53: component 'controller': connector 'theta' is an input in the SSD but a parameter of UnicycleTFL\.fmu$",
    ),
    "connector type differs": (
        dict(plant=replace_variable(PLANT_VARIABLES, "theta", type_="Integer")),
        r"^good\.ssd:31: component 'plant': connector 'theta' is Real in the SSD but Integer in Unicycle\.fmu$",
    ),
    "parameter not in FMU": (
        dict(plant=replace_variable(PLANT_VARIABLES, "substeps", remove=True)),
        r"^good\.ssd:25: component 'plant': parameter 'substeps' is not a variable of Unicycle\.fmu$",
    ),
    "parameter is an output": (
        dict(controller=replace_variable(CONTROLLER_VARIABLES, "k1", causality="output")),
        r"^good\.ssd:49: component 'controller': parameter 'k1' is an output of UnicycleTFL\.fmu, expected a parameter or input$",
    ),
    "parameter type differs": (
        dict(controller=replace_variable(CONTROLLER_VARIABLES, "path_closed", type_="Integer")),
        r"^good\.ssd:49: component 'controller': parameter 'path_closed' is Boolean in the SSD but Integer in UnicycleTFL\.fmu$",
    ),
}


@pytest.mark.parametrize("variables, message", FMU_ERRORS.values(), ids=FMU_ERRORS.keys())
def test_mismatch_with_fmu_is_reported(tmp_path, variables, message):
    desc = read_ssd(write_scenario(tmp_path))
    problems = validate_system(desc, interfaces(tmp_path, **variables))
    assert len(problems) == 1 and re.search(message, problems[0]), problems


def test_untyped_connector_takes_the_fmu_type(tmp_path):
    path = write_scenario(tmp_path, ('<ssd:Connector name="x" kind="input"><ssc:Real/></ssd:Connector>', '<ssd:Connector name="x" kind="input"/>'))
    desc = read_ssd(path)
    assert desc.component("controller").connector("x").type is None
    assert validate_system(desc, interfaces(tmp_path)) == []
    controller = replace_variable(CONTROLLER_VARIABLES, "x", type_="Integer")
    problems = validate_system(desc, interfaces(tmp_path, controller=controller))
    assert problems == ["good.ssd:62: connection plant.x -> controller.x: type mismatch, Real -> Integer"]


def runnable(found: dict[str, FmuInterface], **changes) -> dict[str, FmuInterface]:
    """The fake FMUs' interfaces as if they had a binary (and ``changes``)."""
    return {name: dataclasses.replace(i, binary=True, **changes.get(name, {}))
            for name, i in found.items()}


def test_the_master_checks_are_only_made_for_the_master(tmp_path):
    desc = read_ssd(write_scenario(tmp_path))
    found = interfaces(tmp_path)  # fake FMUs: a model description, no binary
    assert validate_system(desc, found) == []
    binaries = f"binaries/{fmpy.platform}"
    assert validate_system(desc, found, for_master=True) == [
        "good.ssd:25: component 'plant': Unicycle.fmu has no binary for this platform "
        f"({binaries}/Unicycle{fmpy.sharedLibraryExtension})",
        "good.ssd:49: component 'controller': UnicycleTFL.fmu has no binary for this platform "
        f"({binaries}/UnicycleTFL{fmpy.sharedLibraryExtension})",
    ]
    assert validate_system(desc, runnable(found), for_master=True) == []


def test_an_fmu_without_co_simulation_is_not_for_the_master(tmp_path):
    desc = read_ssd(write_scenario(tmp_path))
    found = runnable(interfaces(tmp_path), plant={"co_simulation": None})
    assert validate_system(desc, found, for_master=True) == [
        "good.ssd:25: component 'plant': Unicycle.fmu is not a co-simulation FMU"]


def test_an_algebraic_loop_is_refused_as_the_master_refuses_it(tmp_path):
    desc = read_ssd(write_scenario(tmp_path))
    both = {"feedthrough": True}
    found = runnable(interfaces(tmp_path), plant=both, controller=both)
    assert validate_system(desc, found) == []
    assert validate_system(desc, found, for_master=True) == [
        "good.ssd: algebraic loop between components plant, controller"]
    found = runnable(interfaces(tmp_path), controller=both)  # the plant breaks the loop
    assert validate_system(desc, found, for_master=True) == []


def test_connections_to_system_connectors_are_not_for_the_master(tmp_path):
    path = write_scenario(
        tmp_path,
        SYSTEM_CONNECTORS,
        ("</ssd:Connections>", '<ssd:Connection startElement="plant" startConnector="px" endConnector="px"/></ssd:Connections>'),
    )
    desc = read_ssd(path)
    found = runnable(interfaces(tmp_path))
    assert validate_system(desc, found) == []
    assert validate_system(desc, found, for_master=True) == [
        "good.ssd:67: connection plant.px -> px: connections to the system's own connectors "
        "are not supported"]


@pytest.mark.parametrize("experiment, problem", [
    ('startTime="0" stopTime="0"', "stopTime 0.0 is not after startTime 0.0"),
    ('startTime="5" stopTime="2"', "stopTime 2.0 is not after startTime 5.0"),
    ('startTime="0" stopTime="INF"', "stopTime inf is not after startTime 0.0"),
    ('startTime="NaN" stopTime="1"', "startTime nan is not finite"),
])
def test_a_default_experiment_that_cannot_run_is_reported(tmp_path, experiment, problem):
    path = write_scenario(tmp_path, ('startTime="0" stopTime="20"', experiment))
    add_resources(tmp_path)
    assert validate_system(read_ssd(path)) == [f"good.ssd: DefaultExperiment: {problem}"]


def test_interfaces_that_cannot_be_read_name_the_component(tmp_path):
    from pathfollow.ssp.validation import read_interfaces
    desc = read_ssd(write_scenario(tmp_path))
    broken = tmp_path / "Broken.fmu"
    with zipfile.ZipFile(broken, "w") as zf:
        zf.writestr("modelDescription.xml", "<fmiModelDescription")
    fmus = {"plant": make_fmu(tmp_path / "Unicycle.fmu", "Unicycle", PLANT_VARIABLES),
            "controller": broken, "other": broken}
    with pytest.raises(SystemDescriptionError, match=r"^good\.ssd: component 'controller': "
                                                     r"cannot read the model description of "
                                                     r"Broken\.fmu: "):
        read_interfaces(desc, fmus)
    del fmus["controller"]
    assert list(read_interfaces(desc, fmus)) == ["plant"]  # 'other' is no component


def test_an_fmu_without_a_model_name_is_refused_naming_the_component(tmp_path):
    from pathfollow.ssp.validation import read_interfaces
    desc = read_ssd(write_scenario(tmp_path))
    fmu = make_fmu(tmp_path / "Unicycle.fmu", "Unicycle", PLANT_VARIABLES)
    with zipfile.ZipFile(fmu) as zf:
        xml = zf.read("modelDescription.xml").decode()
    nameless = tmp_path / "Nameless.fmu"
    with zipfile.ZipFile(nameless, "w") as zf:  # modelName is required by FMI 2.0
        zf.writestr("modelDescription.xml", xml.replace(' modelName="Unicycle"', "", 1))
    with pytest.raises(SystemDescriptionError, match=r"^good\.ssd: component 'plant': "
                                                     r"cannot read the model description of "
                                                     r"Nameless\.fmu: .*modelName"):
        read_interfaces(desc, {"plant": nameless})


def test_the_interface_tells_co_simulation_feedthrough_and_binary(tmp_path):
    found = FmuInterface.from_fmu(make_fmu(tmp_path / "Unicycle.fmu", "Unicycle", PLANT_VARIABLES))
    assert (found.co_simulation, found.feedthrough, found.binary) == ("Unicycle", False, False)
    with zipfile.ZipFile(tmp_path / "Unicycle.fmu", "a") as zf:
        zf.writestr(f"binaries/{fmpy.platform}/Unicycle{fmpy.sharedLibraryExtension}", b"")
    assert FmuInterface.from_fmu(tmp_path / "Unicycle.fmu").binary is True


def test_open_system_on_ssd_file():
    with reader.open_system(DATA / "good.ssd") as desc:
        assert isinstance(desc, SystemDescription)
        assert desc == read_ssd(DATA / "good.ssd")


def test_open_system_refuses_other_files(tmp_path):
    with pytest.raises(SystemDescriptionError, match=r"^notes\.txt: expected a \.ssd file or an \.ssp archive$"):
        with reader.open_system(tmp_path / "notes.txt"):
            pass
