"""The closed loop as one FMU: the native components and our master's loop, compiled together.

For importers that read FMUs but not SSP, :func:`build_container` turns a
system of native FMUs (an ``.ssp`` written by ``pathfollow export``) into
one FMI 2.0 co-simulation FMU; :func:`export_container` (``pathfollow
export TARGET --container``) exports the system natively first.

What is inside
    One shared library, built with the system compiler from the
    components' own C sources (each native FMU ships ``sources/model.c``
    and the runtime it includes) and a generated ``container.c``: the
    tables of this system (components, connections, the master's start
    values, the container's variables) and the loop of
    ``pathfollow/container_runtime/container_loop.c``. Each component is
    compiled as its own translation unit with its fmi2 functions renamed
    ``pfc<k>_fmi2...`` (the prefix of FMI 2.0's static linking; see
    ``container_runtime/container.h`` for why it is done by redefining
    ``fmi2FullName``); everything else of a native FMU's runtime is static,
    and the library exports the container's own fmi2 functions only. No
    inner FMU is unzipped or loaded: the container calls its components
    directly. The sources are in the FMU (``sources/``, listed in
    ``SourceFiles``), so another platform can rebuild it.
Stepping
    The loop of our master (``ssp/master.py``), call for call: the same
    ``fmi2Set*``, ``fmi2DoStep`` and ``fmi2Get*`` of every component in
    the same order with the same arguments, in the mode chosen at export
    (``gauss-seidel`` by default: in dependency order, each component takes
    the newest outputs, steps and is read; ``jacobi``: every input from the
    start of the step). One ``fmi2DoStep(t, h)`` of the container is one
    communication step of the loop over ``[t, t + h]``: there is no internal
    step, so an importer stepping by ``h`` runs ``pathfollow run --step-size
    h`` exactly, row for row and bit for bit (``fmpy.simulate_fmu(fmu,
    output_interval=h)``). The components accept any positive step, so the
    container does too (``canHandleVariableCommunicationStepSize``: an
    importer may shorten the last step to its stop time, as fmpy and our
    master do). ``DefaultExperiment/stepSize`` is only the step an importer
    is offered (``--step-size``, by default the 0.01 s of ``pathfollow
    run``); the start and stop times are the system's.
Initialization
    The master's exchange (``Simulation._initialize``): after
    ``fmi2Instantiate`` the container's components are instantiated and
    given the values the master sets then (the SSD's bindings and the
    overrides, one ``fmi2Set*`` per component and type); the importer may
    set other parameters before initialization. At
    ``fmi2ExitInitializationMode``, in dependency order, a component whose
    sources are all read takes its inputs and is read; then every component
    takes its inputs once more; then all leave initialization mode and are
    read: the row at the start time.
Variables
    Every output of every component is an output ``<component>.<variable>``
    (after initialization, the value read after the last step, as the
    master records it); every parameter a parameter of that name, its
    start the value our master would apply (FMU start, SSD binding,
    ``overrides``). Inputs that no connection drives are container inputs.
    Enumerations are exchanged as Integers (what FMI 2.0 calls them with).
Statuses and messages
    A call returns the worst status of the component calls it made: a
    component's fmi2Error is the container's (its error state), a discarded
    step leaves it in stepFailed at the step's start, where it can only be
    terminated or reset (the components cannot go back). A Real output that
    is not finite is fmi2Error, as it stops our master's run. The components
    log through the container to the importer's logger (a native FMU starts
    each message with its instance name, which is the component's name);
    the container adds a line naming a component whose call failed, and
    logs no routine call. It copies the importer's callback structure.
    ``fmi2Reset``, ``fmi2Terminate`` and ``fmi2FreeInstance`` do the same to
    every component. No FMU state, no directional derivatives.
Only native components
    A component without C sources (a pythonfmu FMU, another tool's FMU) is
    refused in one line naming it; ``pathfollow export`` refuses a law it
    cannot print before any container is built.
"""
from __future__ import annotations

import hashlib
import io
import math
import os
import re
import subprocess
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, Mapping

import fmpy
import lxml.etree as etree  # pyright finds the compiled module in this form only
from fmpy import read_model_description

from . import __version__
from .scenarios import Target, component_parameters, open_target, preflight
from .ssp.archive import plain_names, write_entry
from .ssp.description import DefaultExperiment
from .ssp.errors import SystemDescriptionError
from .ssp.ordering import dependency_order, has_feedthrough
from .ssp.output_files import check_output, open_output
from .ssp.start_values import bound_values, convert_value

if TYPE_CHECKING:  # the annotation only: the native export is imported when one is made
    from .export import ExportReport

__all__ = ["ContainerError", "build_container", "export_container", "check_step_size",
           "MODES", "RUNTIME_DIR"]

Mode = Literal["gauss-seidel", "jacobi"]
MODES: tuple[str, ...] = ("gauss-seidel", "jacobi")
"""The stepping orders of our master, one of which a container runs (chosen at export)."""

RUNTIME_DIR = Path(__file__).resolve().parent / "container_runtime"
_RUNTIME = ("container.h", "container_loop.c")

_KIND = {"Real": 0, "Integer": 1, "Enumeration": 1, "Boolean": 2, "String": 3}
"""FMI 2.0 type -> the container's type code (what fmi2Get/Set<type> it goes through)."""
_KIND_NAMES = ("REAL", "INTEGER", "BOOLEAN")
_NAME_PART = r"[A-Za-z_][A-Za-z0-9_]*(\[[0-9]+(,[0-9]+)*\])?"
_STRUCTURED = re.compile(rf"{_NAME_PART}(\.{_NAME_PART})*")
"""A name valid under ``variableNamingConvention="structured"`` (no ``der()``, no quotes)."""


class ContainerError(SystemDescriptionError):
    """A system that cannot become a container FMU (exit status 2 in the CLI)."""


@dataclass(frozen=True)
class _Variable:
    """One variable of the container and the component variable it stands for."""

    name: str
    type: str                       # FMI 2.0 type in the container's model description
    causality: str
    variability: str
    start: str | None
    description: str | None
    component: int
    value_reference: int
    slot: int = -1                  # outputs: position in the buffer of their type
    depends_on: tuple[str, ...] | None = None  # outputs: container inputs (None: unknown)


@dataclass(frozen=True)
class _Component:
    name: str
    fmu: Path
    folder: str
    model_description: Any


def _literal(value: Any, type_name: str) -> str:
    """A typed value as the model description writes it."""
    if type_name == "Boolean":
        return "true" if value else "false"
    if type_name == "Real":
        return repr(float(value))
    if type_name in ("Integer", "Enumeration"):
        return str(int(value))
    return str(value)


def _c_double(value: float) -> str:
    """A double as C reads it back exactly."""
    if math.isnan(value):
        return "NAN"
    if math.isinf(value):
        return "INFINITY" if value > 0 else "-INFINITY"
    return f"{value:.17g}" if "e" in f"{value:.17g}" or "." in f"{value:.17g}" \
        else f"{value:.17g}.0"


def _c_array(ctype: str, name: str, items: list[str], default: str = "0") -> str:
    """A static array with at least one element (C has no empty arrays)."""
    body = ", ".join(items or [default])
    return f"static const {ctype} {name}[{max(len(items), 1)}] = {{{body}}};\n"


def _identifier(name: str) -> str:
    """The container's ``modelIdentifier``: the system's name as a C identifier."""
    stem = re.sub(r"[^A-Za-z0-9_]", "_", name) or "container"
    return stem if not stem[0].isdigit() else f"loop_{stem}"


def _is_native(fmu: Path) -> bool:
    from .fmus.native.export import GENERATION_TOOL

    with zipfile.ZipFile(fmu) as archive:
        if "sources/model.c" not in archive.namelist():
            return False
        md = etree.fromstring(archive.read("modelDescription.xml"))
    return md.get("generationTool") == GENERATION_TOOL


def _plan(target: Target, overrides: Mapping[tuple[str, str], Any],
          parameter_set: str | None, mode: str) -> tuple[list[_Component], list[_Variable], str]:
    """The container's components, its variables and the tables of its ``container.c``."""
    from .fmus.native.codegen import c_string

    system = target.system
    where = system.file

    def refuse(reason: str) -> ContainerError:
        return ContainerError(reason, file=where)

    names = [c.name for c in system.components]
    if not names:
        raise refuse("the system has no components: nothing to put in a container")
    components = []
    for component, folder in zip(system.components, plain_names(names)):
        fmu = Path(target.fmus[component.name])
        md = read_model_description(str(fmu), validate=False)
        if md.fmiVersion != "2.0" or md.coSimulation is None or not _is_native(fmu):
            raise refuse(f"component '{component.name}' ({md.modelName}) has no native "
                         "version: the container is compiled from the C sources of "
                         "pathfollow's native FMUs (pathfollow export writes them)")
        for v in md.modelVariables:
            if v.type not in _KIND and v.causality in ("input", "output", "parameter"):
                raise refuse(f"component '{component.name}': variable '{v.name}' has type "
                             f"{v.type}, which the container does not exchange")
        components.append(_Component(component.name, fmu, folder, md))
    index = {c.name: i for i, c in enumerate(components)}
    variables = [{v.name: v for v in c.model_description.modelVariables} for c in components]

    # Every output, per component and type, in model-description order (the master's reads).
    outputs: list[list[list[str]]] = [[[], [], [], []] for _ in components]
    for i, c in enumerate(components):
        for v in c.model_description.modelVariables:
            if v.causality == "output":
                outputs[i][_KIND[v.type]].append(v.name)
    offsets = [[0] * 3 for _ in components]
    totals = [0, 0, 0]
    for i in range(len(components)):
        for k in range(3):
            offsets[i][k] = totals[k]
            totals[k] += len(outputs[i][k])

    # Connections in SSD order, per target and type (the master's writes).
    inputs: list[list[list[tuple[int, int]]]] = [[[], [], []] for _ in components]
    edges = []
    driven = set()
    for connection in system.connections:
        if connection.start_element is None or connection.end_element is None:
            raise refuse(f"connection {connection}: connections to the system's own "
                         "connectors cannot be containerized")
        s, t = index[connection.start_element], index[connection.end_element]
        sv, tv = variables[s][connection.start_connector], variables[t][connection.end_connector]
        kind = _KIND[sv.type]
        if kind == 3:
            raise refuse(f"connection {connection}: a String connection, which the container "
                         "does not exchange")
        slot = offsets[s][kind] + outputs[s][kind].index(sv.name)
        inputs[t][kind].append((tv.valueReference, slot))
        edges.append((s, t))
        driven.add((t, tv.name))
    order = dependency_order(names, [has_feedthrough(c.model_description) for c in components],
                             edges, where)
    feeds = [{s for s, t in edges if t == i} for i in range(len(components))]
    done: set[int] = set()
    first_pass = []
    for i in order:
        first_pass.append(feeds[i] <= done)
        done.add(i)

    exposed: list[_Variable] = []
    free: list[_Variable] = []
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
                depends = None if deps is None else tuple(
                    f"{c.name}.{d.name}" for d in deps
                    if d.causality == "input" and (i, d.name) not in driven)
                kind = _KIND[v.type]
                slot = -1 if kind == 3 else offsets[i][kind] + outputs[i][kind].index(v.name)
                exposed.append(_Variable(name, type_name, "output", v.variability, None,
                                         v.description, i, v.valueReference, slot, depends))
            elif v.causality == "input" and (i, v.name) not in driven:
                value = values.get(v.name)
                if value is None and v.start is not None:
                    value = convert_value(v.start, v.type, name)
                start = None if value is None else _literal(value, v.type)
                free.append(_Variable(name, type_name, "input", v.variability, start,
                                      v.description, i, v.valueReference))
            elif v.causality == "parameter" and v.name in values:
                parameters.append(_Variable(name, type_name, "parameter", v.variability,
                                            _literal(values[v.name], v.type), v.description,
                                            i, v.valueReference))
    if not exposed:
        raise refuse("nothing to expose: no component has an output")
    every = [*exposed, *free, *parameters]

    # What the master sets after instantiation: per component one call per type, in the
    # order the types first appear among its values (Simulation._apply_parameters).
    groups, start_vr = [], []
    start_values: dict[int, list[str]] = {0: [], 1: [], 2: [], 3: []}
    for i, c in enumerate(components):
        bound = bound_values(system, c.name, variables[i], parameter_set, overrides)
        by_type: dict[str, list[tuple[int, Any]]] = {}
        for name, value in bound.items():
            v = variables[i][name]
            by_type.setdefault(v.type, []).append((v.valueReference, value))
        for type_name, entries in by_type.items():
            kind = _KIND[type_name]
            groups.append(f"{{{i}, {kind}, {len(start_vr)}, {len(entries)}}}")
            for vr, value in entries:
                start_vr.append(str(vr))
                shown = {0: lambda x: _c_double(float(x)), 1: lambda x: str(int(x)),
                         2: lambda x: "1" if bool(x) else "0",
                         3: lambda x: c_string(str(x))}
                for k in range(4):
                    start_values[k].append(shown[k](value) if k == kind else
                                           ('""' if k == 3 else "0"))

    lines = [
        "/* Generated by pathfollow-fmu's container export: do not edit; export again. */",
        '#include "container.h"', "",
        f"#define MODEL_NAME {c_string(system.name)}",
        f"#define N_COMPONENTS {len(components)}",
        f"#define N_VARIABLES {len(every)}",
        f"#define JACOBI {1 if mode == 'jacobi' else 0}",
        *(f"#define N_OUT_{k} {totals[n]}" for n, k in enumerate(_KIND_NAMES)),
        *(f"#define N_IN_{k} {sum(len(inputs[i][n]) for i in range(len(components)))}"
          for n, k in enumerate(_KIND_NAMES)),
        f"#define N_STARTS {len(groups)}", "",
    ]
    lines += [f"DECLARE_API(pfc{i}_)" for i in range(len(components))]
    lines.append("")
    code = "\n".join(lines) + "\n"
    code += ("static const ComponentInfo COMPONENTS[N_COMPONENTS] = {\n" + ",\n".join(
        f"    {{{c_string(c.name)}, {c_string(c.model_description.guid)}, API_OF(pfc{i}_)}}"
        for i, c in enumerate(components)) + "\n};\n")
    code += _c_array("int", "ORDER", [str(i) for i in order])
    code += _c_array("int", "FIRST_PASS", ["1" if f else "0" for f in first_pass])
    layout = []
    in_offsets = [0, 0, 0]
    in_vr: list[list[str]] = [[], [], []]
    in_source: list[list[str]] = [[], [], []]
    for i in range(len(components)):
        ins = []
        for k in range(3):
            ins.append(in_offsets[k])
            in_offsets[k] += len(inputs[i][k])
            in_vr[k] += [str(vr) for vr, _ in inputs[i][k]]
            in_source[k] += [str(slot) for _, slot in inputs[i][k]]
        layout.append("{{%s}, {%s}, {%s}, {%s}}" % (
            ", ".join(map(str, offsets[i])), ", ".join(str(len(outputs[i][k])) for k in range(3)),
            ", ".join(map(str, ins)), ", ".join(str(len(inputs[i][k])) for k in range(3))))
    code += ("static const Layout LAYOUT[N_COMPONENTS] = {\n    " + ",\n    ".join(layout)
             + "\n};\n")
    for n, k in enumerate(_KIND_NAMES):
        out_vr = [str(variables[i][name].valueReference)
                  for i in range(len(components)) for name in outputs[i][n]]
        code += _c_array("fmi2ValueReference", f"OUT_VR_{k}", out_vr)
        code += _c_array("fmi2ValueReference", f"IN_VR_{k}", in_vr[n])
        code += _c_array("int", f"IN_SOURCE_{k}", in_source[n])
    code += _c_array("char *const", "OUT_NAME_REAL",
                     [c_string(f"{components[i].name}.{name}")
                      for i in range(len(components)) for name in outputs[i][0]], "NULL")
    code += ("static const Variable VARIABLES[N_VARIABLES] = {\n" + ",\n".join(
        f"    {{{c_string(v.name)}, {_KIND[v.type]}, {v.component}, {v.value_reference}, "
        f"{v.slot}}}" for v in every) + "\n};\n")
    code += _c_array("StartGroup", "STARTS", groups, "{0, 0, 0, 0}")
    code += _c_array("fmi2ValueReference", "START_VR", start_vr)
    code += _c_array("fmi2Real", "START_REAL", start_values[0])
    code += _c_array("fmi2Integer", "START_INTEGER", start_values[1])
    code += _c_array("fmi2Boolean", "START_BOOLEAN", start_values[2])
    code += _c_array("fmi2String", "START_STRING", start_values[3], '""')
    return components, every, code


def _run_compiler(cc: str, command: list[str], cwd: Path) -> None:
    from .fmus.native.export import _build_failure

    try:
        done = subprocess.run(command, capture_output=True, text=True, cwd=cwd)
    except OSError as error:
        raise ContainerError(f"the C compiler {cc} cannot be run "
                             f"({error.strerror or error})") from None
    if done.returncode != 0:
        raise ContainerError(f"the container's C build failed: {_build_failure(cc, done)}")


def _compiled(cc: str, flags: list[str], stage: Path, source: str, inputs: list[Path],
              tmp: Path, cache: str | os.PathLike[str] | None) -> Path:
    """The object of the translation unit ``source`` of ``stage`` (from ``cache`` if there).

    Its key is the compiler, the flags, the FMI headers and ``inputs``
    (the unit and every file it can include): equal key, equal object.
    """
    from .fmus.native.export import HEADERS

    digest = hashlib.sha256("\0".join([cc, *flags, source]).encode())
    for path in [*sorted(HEADERS.glob("*.h")), *inputs]:
        digest.update(path.name.encode() + b"\0" + path.read_bytes())
    key = digest.hexdigest()
    if cache is not None and (Path(cache) / f"{key}.o").is_file():
        return Path(cache) / f"{key}.o"
    target = tmp / f"{key}.o"
    _run_compiler(cc, [cc, "-c", *flags, "-I", str(HEADERS), "-I", "sources", source,
                       "-o", str(target)], stage)
    if cache is None:
        return target
    Path(cache).mkdir(parents=True, exist_ok=True)
    partial = Path(cache) / f"{key}.{os.getpid()}.part"
    partial.write_bytes(target.read_bytes())
    os.replace(partial, Path(cache) / f"{key}.o")  # whole or absent, for concurrent builds
    return Path(cache) / f"{key}.o"


def _wrapper(component: _Component, k: int) -> str:
    """``components/<folder>.c``: the component's model.c, its fmi2 functions prefixed."""
    return (f"/* Generated by pathfollow-fmu's container export: component '{component.name}' "
            f"({component.model_description.modelName}), the sources of its native FMU under "
            f"the prefix pfc{k}_ (container.h says why fmi2FullName is redefined). */\n"
            '#include "fmi2Functions.h"\n'
            "#undef fmi2FullName\n"
            f"#define fmi2FullName(name) pfc{k}_##name\n"
            f'#include "{component.folder}/model.c"\n')


def _log_categories(components: list[_Component]) -> list[tuple[str, str]]:
    """The components' log categories, each once, in the order they first appear."""
    seen: dict[str, str] = {}
    for c in components:
        with zipfile.ZipFile(c.fmu) as archive:
            root = etree.fromstring(archive.read("modelDescription.xml"))
        for category in root.iterfind("LogCategories/Category"):
            seen.setdefault(category.get("name"), category.get("description") or "")
    return list(seen.items())


def _model_description(system_name: str, identifier: str, description: str, guid: str,
                       step_size: float, start_time: float, stop_time: float | None,
                       components: list[_Component], variables: list[_Variable],
                       sources: list[str]) -> bytes:
    structured = all(_STRUCTURED.fullmatch(v.name) for v in variables)
    root = etree.Element("fmiModelDescription", fmiVersion="2.0", modelName=system_name,
                         guid=guid, description=description,
                         generationTool=f"pathfollow-fmu {__version__} (container of native "
                                        "FMUs)",
                         variableNamingConvention="structured" if structured else "flat",
                         numberOfEventIndicators="0")
    cosim = etree.SubElement(root, "CoSimulation", modelIdentifier=identifier,
                             needsExecutionTool="false",
                             canHandleVariableCommunicationStepSize="true",
                             canInterpolateInputs="false",
                             canBeInstantiatedOnlyOncePerProcess="false",
                             canNotUseMemoryManagementFunctions="false",
                             canGetAndSetFMUstate="false", canSerializeFMUstate="false")
    files = etree.SubElement(cosim, "SourceFiles")
    for name in sources:
        etree.SubElement(files, "File", name=name)
    categories = etree.SubElement(root, "LogCategories")
    for name, text in _log_categories(components):
        etree.SubElement(categories, "Category", name=name, description=text)
    experiment = etree.SubElement(root, "DefaultExperiment", startTime=repr(start_time),
                                  stepSize=repr(step_size))
    if stop_time is not None:
        experiment.set("stopTime", repr(stop_time))
    model_variables = etree.SubElement(root, "ModelVariables")
    for vr, v in enumerate(variables):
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
    """Refuse a default step the container's importers (or our master) could not run with.

    Positive and finite; with the system's default experiment also what
    our master needs of that run (:func:`~pathfollow.ssp.master.time_grid`:
    not too many steps, longer than the time resolution there). It need not
    divide the experiment: the container takes any step, so an importer can
    shorten the last one, as our master does.

    Parameters
    ----------
    step_size : float
        The step the container offers its importers [s].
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
    try:
        time_grid(start, stop, float(step_size))
    except SystemDescriptionError as error:
        raise ContainerError(f"{what} {step_size!r}: {error.reason} (the DefaultExperiment, "
                             f"{start:g} to {stop:g} s)", file=file) from None


def _check_mode(mode: Any) -> None:
    if mode not in MODES:
        raise ContainerError(f"master mode must be one of {', '.join(MODES)}, not {mode!r}")


def export_container(target: str | os.PathLike[str], output: str | os.PathLike[str], *,
                     mode: Mode = "gauss-seidel", step_size: float = 0.01,
                     overrides: Mapping[tuple[str, str], Any] | None = None,
                     build_dir: str | os.PathLike[str] | None = None,
                     what: str = "step size") -> ExportReport:
    """``pathfollow export --container``: the native FMUs of ``target`` as one FMU.

    The mode, the step size and the destination are checked first, then the
    target's default experiment (:func:`check_step_size`), all before the
    native FMUs are built; then the system is exported natively
    (:func:`~pathfollow.export.export_system`, which refuses a law it cannot
    print, naming its component) and compiled into a container
    (:func:`build_container`).

    Parameters
    ----------
    target, output, mode, step_size, overrides, build_dir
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
    _check_mode(mode)
    check_step_size(step_size, what=what)
    check_output(output)
    with open_target(str(target), build_dir) as opened:
        check_step_size(step_size, opened.system.default_experiment, opened.system.file, what)
    with tempfile.TemporaryDirectory(prefix="pathfollow-container-") as tmp:
        ssp = Path(tmp) / "native.ssp"
        report = export_system(str(target), ssp, overrides, build_dir)
        report.output = build_container(ssp, output, mode=mode, step_size=step_size,
                                        build_dir=build_dir)
    return report


def build_container(target: str | os.PathLike[str], output: str | os.PathLike[str], *,
                    mode: Mode = "gauss-seidel", step_size: float = 0.01,
                    parameter_set: str | None = None,
                    overrides: Mapping[tuple[str, str], Any] | None = None,
                    build_dir: str | os.PathLike[str] | None = None,
                    cc: str | None = None,
                    object_cache: str | os.PathLike[str] | None = None) -> Path:
    """Compile the system ``target`` of native FMUs into one FMI 2.0 co-simulation FMU.

    Parameters
    ----------
    target : str or path-like
        An ``.ssp`` (or ``.ssd``) whose components are native FMUs, as
        ``pathfollow export`` writes them.
    output : str or path-like
        The ``.fmu`` to write (replaced if it exists; written to a temporary
        file and renamed, see :func:`~pathfollow.ssp.output_files.open_output`).
    mode : {"gauss-seidel", "jacobi"}
        The master's stepping order the container runs (``pathfollow run
        --master``).
    step_size : float
        The FMU's ``DefaultExperiment/stepSize`` [s], the step an importer
        is offered (default 0.01, ``pathfollow run``'s); the container
        steps by whatever its importer asks (:func:`check_step_size`).
    parameter_set : str, optional
        Apply only the SSD's bindings of this parameter set (all when None).
    overrides : mapping, optional
        ``(component, variable) -> value`` as ``--set`` gives them: the
        container sets them as our master would (and shows them as the start
        values of its parameters and free inputs).
    build_dir : path-like, optional
        Where our FMUs are built on demand for a scenario name or ``.ssd``.
    cc : str, optional
        The C compiler (default: :func:`pathfollow.fmus.native.export.compiler`).
    object_cache : path-like, optional
        A folder keeping each compiled translation unit under the hash of
        its sources, compiler and flags: a component compiled once (for
        another mode, another container of the same FMU) is linked again,
        not recompiled. None (default): everything is compiled.

    Returns
    -------
    pathlib.Path
        ``output``.

    Raises
    ------
    ContainerError
        (a :class:`~pathfollow.ssp.errors.SystemDescriptionError`) for a
        system the container cannot hold: a component with no native
        version, a connection to the system's own connectors or of Strings,
        no output to expose, a bad mode or step size, no compiler, a failed
        build.
    SystemDescriptionError, ArchiveError, ParameterError, PathError, ...
        What ``pathfollow run`` refuses the same target with (bad SSD or
        archive, bad parameter values, an algebraic loop).
    OSError
        When ``output`` cannot be written.
    """
    from .fmus.native.codegen import c_string
    from .fmus.native.export import _CFLAGS, compiler

    output = Path(output)
    build_dir = None if build_dir is None else Path(build_dir)
    _check_mode(mode)
    check_step_size(step_size)
    check_output(output)  # before any work: a bad destination costs nothing
    cc = cc or compiler()
    if cc is None:
        raise ContainerError("no C compiler (cc, gcc or $CC) to build the container")
    overrides = dict(overrides or {})
    with open_target(str(target), build_dir) as opened:
        system = opened.system
        check_step_size(step_size, system.default_experiment, system.file)
        preflight(opened, overrides, parameter_set)  # validation and our laws' parameters
        components, variables, code = _plan(opened, overrides, parameter_set, mode)
        guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, "pathfollow-container:" + hashlib.sha256(
            (code + "".join(c.model_description.guid for c in components)).encode()
        ).hexdigest())) + "}"
        code = code.replace('#include "container.h"\n',
                            f'#include "container.h"\n#define MODEL_GUID {c_string(guid)}\n', 1)
        code += '\n#include "container_loop.c"\n'
        identifier = _identifier(system.name)
        sources = ["container.c", *(f"components/{c.folder}.c" for c in components)]
        with tempfile.TemporaryDirectory(prefix="pathfollow-container-") as tmp:
            stage = Path(tmp) / "fmu"
            (stage / "sources" / "components").mkdir(parents=True)
            (stage / "sources" / "container.c").write_text(code)
            for name in _RUNTIME:
                (stage / "sources" / name).write_bytes((RUNTIME_DIR / name).read_bytes())
            for k, c in enumerate(components):
                folder = stage / "sources" / "components" / c.folder
                with zipfile.ZipFile(c.fmu) as archive:
                    for entry in archive.namelist():
                        if entry.startswith("sources/") and not entry.endswith("/"):
                            relative = Path(entry).relative_to("sources")
                            if ".." in relative.parts:
                                raise ContainerError(f"component '{c.name}': source entry "
                                                     f"{entry!r} leaves its folder")
                            (folder / relative).parent.mkdir(parents=True, exist_ok=True)
                            (folder / relative).write_bytes(archive.read(entry))
                (stage / "sources" / "components" / f"{c.folder}.c").write_text(_wrapper(c, k))
            binary = Path("binaries") / fmpy.platform / f"{identifier}{fmpy.sharedLibraryExtension}"
            (stage / binary).parent.mkdir(parents=True)
            flags = [f for f in _CFLAGS if f != "-shared"]
            units = {"container.c": [stage / "sources" / n for n in ("container.c", *_RUNTIME)]}
            for c in components:
                folder = stage / "sources" / "components" / c.folder
                units[f"components/{c.folder}.c"] = [
                    folder.with_suffix(".c"), *sorted(p for p in folder.rglob("*") if p.is_file())]
            objects = [_compiled(cc, flags, stage, f"sources/{name}", files, Path(tmp),
                                 object_cache) for name, files in units.items()]
            command = [cc, "-shared", *flags, *map(str, objects), "-o", binary.as_posix(),
                       "-lm"]
            if fmpy.platform.startswith("linux"):
                # Only the container's own fmi2 functions leave the library.
                exports = Path(tmp) / "exports.map"
                exports.write_text("{ global: fmi2*; local: *; };\n")
                command.append(f"-Wl,--version-script={exports}")
            _run_compiler(cc, command, stage)
            experiment = system.default_experiment
            names = ", ".join(f"{c.name} ({c.model_description.modelName})" for c in components)
            description = (f"{system.name}: {names}, native, stepped in one library as "
                           f"pathfollow run --master {mode} steps them; one doStep is one "
                           "communication step of the loop")
            md = _model_description(system.name, identifier, description, guid,
                                    float(step_size), float(experiment.start_time),
                                    experiment.stop_time, components, variables, sources)
            with open_output(output, binary=True) as f:
                spool = None if f.seekable() else io.BytesIO()  # a FIFO or device: one write
                with zipfile.ZipFile(f if spool is None else spool, "w",
                                     zipfile.ZIP_DEFLATED) as zf:
                    write_entry(zf, "modelDescription.xml", md)
                    write_entry(zf, binary.as_posix(), stage / binary, executable=True)
                    for path in sorted((stage / "sources").rglob("*")):
                        if path.is_file():
                            write_entry(zf, path.relative_to(stage).as_posix(), path)
                if spool is not None:
                    f.write(spool.getvalue())
    return output
