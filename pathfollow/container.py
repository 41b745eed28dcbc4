"""The closed loop as one FMU: an SSP system inside fmpy's container FMU.

For importers that read FMUs but not SSP, :func:`build_container` turns a
system (a scenario name, an ``.ssd`` or a packed ``.ssp``) into one FMI 2.0
co-simulation FMU. The container is fmpy's (``fmpy.container_fmu``, a Rust
library since fmpy 0.3.28): its shared library runs the nested FMUs as
``resources/container.json`` says. We write that configuration and the
model description ourselves, because fmpy 0.3.32's own writer
(``fmpy.container_fmu.write_configuration``) labels the connections of FMI
2.0 components ``"Real"``, a type its library refuses to read.

What the container does, read from its source (``native/container-fmu``
in the FMPy repository) and checked by ``tests/integration/test_container.py``:

Stepping
    A fixed internal step ``h`` (``fixedStepSize``; ``DefaultExperiment/
    stepSize`` of the FMU). A ``doStep`` of the importer must last a whole
    multiple of ``h`` (another length is fmi2Error) and start where the last
    one ended (``t0 + n h``; a time accumulated as ``t += h`` is accepted).
    So ``h`` must divide the system's default experiment, or an importer
    could not reach its stop time (:func:`check_step_size` refuses it).
    Each internal step first steps *every* component from ``t`` to ``t + h``
    with the inputs it holds (a Jacobi step), then copies the connections
    one after the other in the order of the configuration. The coupling
    step is thus ``h`` whatever the importer's communication step.
Connection order
    We list the connections by source, in our master's dependency order
    (:func:`~pathfollow.ssp.ordering.dependency_order`: plants first, then
    the feedthrough controllers). A controller's inputs are thus set to the
    new plant state before its outputs are read, and our controllers
    recompute their outputs when an input changes: the plant holds
    ``u = law(x(t_k))`` over ``[t_k, t_k+1)``, the loop of
    ``pathfollow run --master gauss-seidel``. For the laws without internal
    states (TFL, ATFL, sliding mode, tracking) the container's run equals
    that one to rounding (1e-14). A law with internal states (the dynamic
    TFLs' extension, the speed loop of pure pursuit and Stanley) advances
    them in ``doStep`` with a rate fixed at the end of its previous
    ``doStep``; in the container that step comes before the new plant
    state arrives, so the rate is computed from the plant sample before:
    neither of our modes (``car_dtfl_sine`` over 20 s: the plant up to
    0.45 m from the Gauss-Seidel run, 0.05 m from the Jacobi one, its path
    and speed errors after the transient those of Gauss-Seidel).
Initialization
    ``fmi2ExitInitializationMode`` copies every connection once, in that
    same order, before the components leave initialization: the state at
    ``t0`` is consistent, as in our master.
Variables
    Every output of every component is an output ``<component>.<variable>``;
    every parameter is a parameter of that name, its start value the one our
    master would apply (FMU start, SSD binding, ``overrides``): the container
    sets it when it is instantiated, and an importer may set another before
    initialization. Inputs that no connection drives are container inputs.
    Enumerations are exchanged as Integers (what FMI 2.0 calls them with).
Limits of fmpy 0.3.32's library
    With pythonfmu components, a container instantiated with ``loggingOn =
    true`` crashes the importer (SIGSEGV) at the first message a component
    logs. The container instantiates each component with a pointer to a
    callback structure on its own stack; pythonfmu 0.7 keeps that pointer
    (its ``Fmi2Logger``) instead of a copy, and reads a logger from reused
    stack later. Native components (``pathfollow export``) copy the
    structure and may log (tested in fmpy and in the C host of
    ``tests/data/c_host``). The components' messages
    do not always reach the importer (never with logging off, not in the C
    host), and the container's own errors go to standard output. A
    component's fmi2Discard is the container's fmi2Error. No
    ``fmi2GetFMUstate``, no ``fmi2Get*Status``. The Linux library needs
    glibc 2.34 or newer.
"""
from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import math
import os
import re
import shutil
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping

import lxml.etree as etree  # pyright finds the compiled module in this form only
from fmpy import read_model_description

from . import __version__
from .scenarios import Target, component_parameters, open_target, preflight
from .ssp.archive import plain_names, safe_extract, write_entry
from .ssp.description import DefaultExperiment
from .ssp.errors import SystemDescriptionError
from .ssp.ordering import dependency_order, has_feedthrough
from .ssp.output_files import check_output, open_output
from .ssp.start_values import convert_value

if TYPE_CHECKING:  # the annotation only: the native export is imported when one is made
    from .export import ExportReport

__all__ = ["ContainerError", "build_container", "export_container", "check_step_size",
           "container_binaries", "MODEL_IDENTIFIER"]

MODEL_IDENTIFIER = "container_fmu"
"""The container's ``modelIdentifier``: the name of fmpy's shared library."""

_JSON_TYPES = {"Real": "Float64", "Integer": "Int32", "Enumeration": "Int32",
               "Boolean": "Boolean", "String": "String"}
"""FMI 2.0 type -> the container's variable type (``conf.rs``)."""

_FMI2_PLATFORMS = {"linux64": ("x86_64-linux", ".so"), "win64": ("x86_64-windows", ".dll"),
                   "darwin64": ("x86_64-darwin", ".dylib")}
"""FMI 2.0 platform folder -> fmpy's binary folder and library suffix."""

_LOG_CATEGORIES = (("logStatusError", "Errors of the container"),
                   ("logFMICalls", "FMI calls of the container to its components"),
                   ("logNested", "Messages of the components"))
_NAME_PART = r"[A-Za-z_][A-Za-z0-9_]*(\[[0-9]+(,[0-9]+)*\])?"
_STRUCTURED = re.compile(rf"{_NAME_PART}(\.{_NAME_PART})*")
"""A name valid under ``variableNamingConvention="structured"`` (no ``der()``, no quotes)."""


class ContainerError(SystemDescriptionError):
    """A system that cannot become a container FMU (exit status 2 in the CLI)."""


@dataclass(frozen=True)
class _Variable:
    """One variable of the container and the component variables it stands for."""

    name: str
    type: str                       # FMI 2.0 type in the container's model description
    causality: str
    variability: str
    start: str | None
    description: str | None
    component: int
    value_reference: int
    depends_on: tuple[str, ...] | None = None  # outputs: container inputs (None: unknown)


@dataclass(frozen=True)
class _Component:
    name: str
    fmu: Path
    folder: str
    model_description: Any


def container_binaries() -> dict[str, Path]:
    """fmpy's container libraries: FMI 2.0 platform folder -> file.

    Raises
    ------
    ContainerError
        When the installed fmpy has no container FMU (before 0.3.28).
    """
    try:
        import fmpy.container_fmu as container
    except ImportError:
        import fmpy
        raise ContainerError(f"fmpy {fmpy.__version__} has no container FMU "
                             "(fmpy.container_fmu, fmpy 0.3.28 or newer)") from None
    root = Path(container.__file__).resolve().parent / "binaries"
    found = {}
    for platform, (folder, suffix) in _FMI2_PLATFORMS.items():
        library = root / folder / f"{MODEL_IDENTIFIER}{suffix}"
        if library.is_file():
            found[platform] = library
    return found


def _container_version() -> str:
    import fmpy.container_fmu as container
    return container.__version__


def _literal(value: Any, type_name: str) -> str:
    """A typed value as the XML and the container's JSON write it."""
    if type_name == "Boolean":
        return "true" if value else "false"
    if type_name == "Real":
        return repr(float(value))
    if type_name in ("Integer", "Enumeration"):
        return str(int(value))
    return str(value)


def _binary_platforms(fmu: Path, identifier: str) -> set[str]:
    with zipfile.ZipFile(fmu) as archive:
        names = set(archive.namelist())
    return {p for p, (_, suffix) in _FMI2_PLATFORMS.items()
            if f"binaries/{p}/{identifier}{suffix}" in names}


def _plan(target: Target, overrides: Mapping[tuple[str, str], Any],
          parameter_set: str | None) -> tuple[list[_Component], list[_Variable], list[dict]]:
    """The container's components, variables and connections (JSON form)."""
    system = target.system
    where = system.file

    def refuse(reason: str) -> ContainerError:
        return ContainerError(reason, file=where)

    names = [c.name for c in system.components]
    if not names:
        raise refuse("the system has no components: nothing to put in a container")
    components = []
    for component, folder in zip(system.components, plain_names(names)):
        fmu = target.fmus[component.name]
        md = read_model_description(str(fmu), validate=False)
        if md.fmiVersion != "2.0":
            raise refuse(f"component '{component.name}': FMI {md.fmiVersion} FMU; the "
                         "container is built from FMI 2.0 components only")
        if md.coSimulation is None:
            raise refuse(f"component '{component.name}' is not a co-simulation FMU")
        for v in md.modelVariables:
            if v.type not in _JSON_TYPES and v.causality in ("input", "output", "parameter"):
                raise refuse(f"component '{component.name}': variable '{v.name}' has type "
                             f"{v.type}, which the container does not exchange")
        components.append(_Component(component.name, Path(fmu), folder, md))
    index = {c.name: i for i, c in enumerate(components)}
    variables = [{v.name: v for v in c.model_description.modelVariables} for c in components]

    links = []  # (source, source variable, target, target variable), SSD order
    for connection in system.connections:
        if connection.start_element is None or connection.end_element is None:
            raise refuse(f"connection {connection}: connections to the system's own "
                         "connectors cannot be containerized")
        s, t = index[connection.start_element], index[connection.end_element]
        links.append((s, variables[s][connection.start_connector],
                      t, variables[t][connection.end_connector]))
    order = dependency_order(names, [has_feedthrough(c.model_description) for c in components],
                             [(s, t) for s, _, t, _ in links], where)
    position = {component: k for k, component in enumerate(order)}
    # By source in dependency order (stable: SSD order within one source), then
    # the runs of one source, target and type merged into one copy.
    connections: list[dict] = []
    for s, sv, t, tv in sorted(links, key=lambda link: position[link[0]]):
        kind = _JSON_TYPES[sv.type]
        last = connections[-1] if connections else None
        if last and (last["srcComponent"], last["dstComponent"], last["variableType"]) \
                == (s, t, kind):
            last["srcValueReferences"].append(sv.valueReference)
            last["dstValueReferences"].append(tv.valueReference)
            last["size"] += 1
        else:
            connections.append({"variableType": kind, "srcComponent": s, "dstComponent": t,
                                "srcValueReferences": [sv.valueReference],
                                "dstValueReferences": [tv.valueReference], "size": 1})

    driven = {(t, tv.name) for _, _, t, tv in links}
    outputs: list[_Variable] = []
    inputs: list[_Variable] = []
    parameters: list[_Variable] = []
    for i, c in enumerate(components):
        values = component_parameters(target, c.name, overrides, parameter_set)
        md = c.model_description
        direct = {u.variable.name: u.dependencies for u in md.outputs}
        for v in md.modelVariables:
            name = f"{c.name}.{v.name}"
            type_name = "Integer" if v.type == "Enumeration" else v.type
            if v.causality == "output":
                deps = direct.get(v.name)
                exposed = None if deps is None else tuple(
                    f"{c.name}.{d.name}" for d in deps
                    if d.causality == "input" and (i, d.name) not in driven)
                outputs.append(_Variable(name, type_name, "output", v.variability, None,
                                         v.description, i, v.valueReference, exposed))
            elif v.causality == "input" and (i, v.name) not in driven:
                value = values.get(v.name)
                if value is None and v.start is not None:
                    value = convert_value(v.start, v.type, name)
                start = None if value is None else _literal(value, v.type)
                inputs.append(_Variable(name, type_name, "input", v.variability, start,
                                        v.description, i, v.valueReference))
            elif v.causality == "parameter" and v.name in values:
                parameters.append(_Variable(name, type_name, "parameter", v.variability,
                                            _literal(values[v.name], v.type), v.description,
                                            i, v.valueReference))
    if not outputs:
        raise refuse("nothing to expose: no component has an output")
    return components, [*outputs, *inputs, *parameters], connections


def _model_description(system_name: str, description: str, guid: str, step_size: float,
                       start_time: float, stop_time: float | None,
                       components: list[_Component], variables: list[_Variable]) -> bytes:
    structured = all(_STRUCTURED.fullmatch(v.name) for v in variables)
    root = etree.Element("fmiModelDescription", fmiVersion="2.0", modelName=system_name,
                         guid=guid, description=description,
                         generationTool=f"pathfollow-fmu {__version__} (fmpy container_fmu "
                                        f"{_container_version()})",
                         variableNamingConvention="structured" if structured else "flat",
                         numberOfEventIndicators="0")
    once = any(c.model_description.coSimulation.canBeInstantiatedOnlyOncePerProcess
               for c in components)
    etree.SubElement(root, "CoSimulation", modelIdentifier=MODEL_IDENTIFIER,
                     needsExecutionTool="false",
                     canHandleVariableCommunicationStepSize="false",
                     canInterpolateInputs="false",
                     canBeInstantiatedOnlyOncePerProcess="true" if once else "false",
                     canNotUseMemoryManagementFunctions="true",
                     canGetAndSetFMUstate="false", canSerializeFMUstate="false")
    categories = etree.SubElement(root, "LogCategories")
    for name, text in _LOG_CATEGORIES:
        etree.SubElement(categories, "Category", name=name, description=text)
    experiment = etree.SubElement(root, "DefaultExperiment", startTime=repr(start_time),
                                  stepSize=repr(step_size))
    if stop_time is not None:
        experiment.set("stopTime", repr(stop_time))
    model_variables = etree.SubElement(root, "ModelVariables")
    for vr, v in enumerate(variables, start=1):  # value reference 0 is the container's time
        element = etree.SubElement(model_variables, "ScalarVariable", name=v.name,
                                   valueReference=str(vr))
        if v.description:
            element.set("description", v.description)
        element.set("causality", v.causality)
        element.set("variability", v.variability)
        if v.causality == "output":
            element.set("initial", "calculated")
        elif v.causality == "parameter":
            element.set("initial", "exact")
        typed = etree.SubElement(element, v.type)
        if v.start is not None:
            typed.set("start", v.start)
    structure = etree.SubElement(root, "ModelStructure")
    index = {v.name: str(k) for k, v in enumerate(variables, start=1)}
    output_list = etree.SubElement(structure, "Outputs")
    initial = etree.SubElement(structure, "InitialUnknowns")
    for v in variables:
        if v.causality != "output":
            continue
        unknown = etree.SubElement(output_list, "Unknown", index=index[v.name])
        if v.depends_on is not None:
            unknown.set("dependencies", " ".join(index[d] for d in v.depends_on))
        etree.SubElement(initial, "Unknown", index=index[v.name])
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def check_step_size(step_size: Any, experiment: DefaultExperiment | None = None,
                    file: Path | None = None, what: str = "step size") -> None:
    """Refuse an internal step the container (or our master) could not run with.

    Positive and finite; with the system's default experiment also what
    our master needs of that run (:func:`~pathfollow.ssp.master.time_grid`:
    not too many steps, longer than the time resolution there) and a whole
    number of steps in it, as the container's steps all last ``h`` (an
    importer stepping by ``h`` would otherwise stop short of the stop time).

    Parameters
    ----------
    step_size : float
        The internal step ``h`` [s].
    experiment : DefaultExperiment, optional
        The system's; without a stop time only the first check applies.
    file : path, optional
        The system's file, named in the message.
    what : str
        How the message names the step (``--step-size`` in the CLI).

    Raises
    ------
    ContainerError
        One line naming the step, its value and the reason.
    """
    if isinstance(step_size, bool) or not isinstance(step_size, (int, float)) \
            or not (math.isfinite(step_size) and step_size > 0):
        raise ContainerError(f"{what} must be positive and finite, not {step_size!r}")
    if experiment is None or experiment.stop_time is None:
        return
    from .ssp.master import time_grid

    start, stop = float(experiment.start_time), float(experiment.stop_time)
    where = f"the DefaultExperiment, {start:g} to {stop:g} s"
    try:
        time_grid(start, stop, float(step_size))
    except SystemDescriptionError as error:
        raise ContainerError(f"{what} {step_size!r}: {error.reason} ({where})",
                             file=file) from None
    steps = (stop - start) / step_size
    if abs(steps - round(steps)) > 1e-9 * max(1.0, steps):
        raise ContainerError(f"{what} {step_size!r} does not divide {where} ({steps:.6g} "
                             "steps): the container's steps all last the step size, so it "
                             "could not end at the stop time", file=file)


def export_container(target: str | os.PathLike[str], output: str | os.PathLike[str], *,
                     step_size: float = 0.01,
                     overrides: Mapping[tuple[str, str], Any] | None = None,
                     build_dir: str | os.PathLike[str] | None = None,
                     what: str = "step size") -> ExportReport:
    """``pathfollow export --container``: the native FMUs of ``target`` as one FMU.

    The step size and the destination are checked first, then the
    target's default experiment (:func:`check_step_size`), all before the
    native FMUs are built; then the system is exported natively
    (:func:`~pathfollow.export.export_system`) and its loop put in a
    container (:func:`build_container`).

    Parameters
    ----------
    target, output, step_size, overrides, build_dir
        As for :func:`build_container` (``overrides`` are exported with).
    what : str
        How messages name the step size.

    Returns
    -------
    ExportReport
        Of the native export, its ``output`` the container.
    """
    from .export import export_system

    output = Path(output)
    build_dir = None if build_dir is None else Path(build_dir)
    check_step_size(step_size, what=what)
    check_output(output)
    with open_target(str(target), build_dir) as opened:
        check_step_size(step_size, opened.system.default_experiment, opened.system.file, what)
    with tempfile.TemporaryDirectory(prefix="pathfollow-container-") as tmp:
        ssp = Path(tmp) / "native.ssp"
        report = export_system(str(target), ssp, overrides, build_dir)
        report.output = build_container(ssp, output, step_size=step_size, build_dir=build_dir)
    return report


def build_container(target: str | os.PathLike[str], output: str | os.PathLike[str], *,
                    step_size: float = 0.01, parameter_set: str | None = None,
                    overrides: Mapping[tuple[str, str], Any] | None = None,
                    build_dir: str | os.PathLike[str] | None = None) -> Path:
    """Write the system ``target`` as one FMI 2.0 co-simulation container FMU.

    Parameters
    ----------
    target : str or path-like
        A scenario name, an ``.ssd`` file or a packed ``.ssp`` archive (as
        ``pathfollow run`` takes; an ``.ssp`` brings its own FMUs).
    output : str or path-like
        The ``.fmu`` to write (replaced if it exists; written to a temporary
        file and renamed, see :func:`~pathfollow.ssp.output_files.open_output`).
    step_size : float
        The container's fixed internal step ``h`` [s], the step at which its
        components exchange values (``pathfollow run``'s ``--step-size``,
        default 0.01). The importer's communication step must be a whole
        multiple of it; it is the FMU's ``DefaultExperiment/stepSize``, and
        must divide the system's default experiment (:func:`check_step_size`).
    parameter_set : str, optional
        Apply only the SSD's bindings of this parameter set (all when None).
    overrides : mapping, optional
        ``(component, variable) -> value`` as ``--set`` gives them: they become
        the start values of the container's parameters (and free inputs).
    build_dir : path-like, optional
        Where our FMUs are built on demand for a scenario name or ``.ssd``
        (:func:`pathfollow.fmus.build.build_dir` by default).

    Returns
    -------
    pathlib.Path
        ``output``.

    Raises
    ------
    ContainerError
        (a :class:`~pathfollow.ssp.errors.SystemDescriptionError`) for a
        system the container cannot hold: a component that is not an FMI 2.0
        co-simulation FMU, a connection to the system's own connectors, no
        output to expose, no platform on which every component and fmpy's
        container have a binary, a step size :func:`check_step_size` refuses.
    SystemDescriptionError, ArchiveError, ParameterError, PathError, ...
        What ``pathfollow run`` refuses the same target with (bad SSD or
        archive, bad parameter values, an algebraic loop).
    OSError
        When ``output`` cannot be written.
    """
    output = Path(output)
    build_dir = None if build_dir is None else Path(build_dir)
    check_step_size(step_size)
    check_output(output)  # before any work: a bad destination costs nothing
    binaries = container_binaries()
    overrides = dict(overrides or {})
    with open_target(str(target), build_dir) as opened:
        check_step_size(step_size, opened.system.default_experiment, opened.system.file)
        preflight(opened, overrides, parameter_set)  # validation and our laws' parameters
        components, variables, connections = _plan(opened, overrides, parameter_set)
        platforms = set(binaries)
        for c in components:
            platforms &= _binary_platforms(c.fmu, c.model_description.coSimulation
                                           .modelIdentifier)
        if not platforms:
            raise ContainerError(
                "no platform on which every component and fmpy's container have a binary "
                f"(container: {', '.join(sorted(binaries)) or 'none'})",
                file=opened.system.file)
        system = opened.system
        config = {
            "containerVersion": _container_version(),
            "instantiationToken": "",
            "fixedStepSize": float(step_size),
            "parallelDoStep": False,  # pythonfmu components share one interpreter
            "components": [{"fmiMajorVersion": "2", "name": c.name,
                            "instantiationToken": c.model_description.guid,
                            "modelIdentifier": c.model_description.coSimulation.modelIdentifier,
                            "path": c.folder} for c in components],
            "variables": [{"variableType": _JSON_TYPES[v.type],
                           "mappings": [{"component": v.component,
                                         "valueReference": v.value_reference}],
                           **({"start": [v.start]} if v.start is not None else {})}
                          for v in variables],
            "connections": connections,
        }
        digest = hashlib.sha256(json.dumps(
            [config, [dataclasses.astuple(v) for v in variables], sorted(platforms),
             system.name], sort_keys=True, default=str).encode()).hexdigest()
        guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"pathfollow-container:{digest}")) + "}"
        config["instantiationToken"] = guid
        experiment = system.default_experiment
        names = ", ".join(f"{c.name} ({c.model_description.modelName})" for c in components)
        description = (f"{system.name}: {names} in fmpy's container FMU; internal step "
                       f"{step_size!r} s (the communication step must be a multiple of it), "
                       "connections copied after each step in dependency order")
        md = _model_description(system.name, description, guid, float(step_size),
                                float(experiment.start_time), experiment.stop_time,
                                components, variables)

        stage = Path(tempfile.mkdtemp(prefix="pathfollow-container-"))
        try:
            for c in components:
                safe_extract(c.fmu, stage / c.folder)
            with open_output(output, binary=True) as f:
                spool = None if f.seekable() else io.BytesIO()  # a FIFO or device: one write
                with zipfile.ZipFile(f if spool is None else spool, "w",
                                     zipfile.ZIP_DEFLATED) as zf:
                    write_entry(zf, "modelDescription.xml", md)
                    for platform in sorted(platforms):
                        library = binaries[platform]
                        write_entry(zf, f"binaries/{platform}/{library.name}", library)
                    write_entry(zf, "resources/container.json",
                                json.dumps(config, indent=2).encode())
                    for c in components:
                        root = stage / c.folder
                        for path in sorted(root.rglob("*")):
                            if path.is_file():
                                rel = path.relative_to(root).as_posix()
                                write_entry(zf, f"resources/{c.folder}/{rel}", path)
                if spool is not None:
                    f.write(spool.getvalue())
        finally:
            shutil.rmtree(stage, ignore_errors=True)
    return output
