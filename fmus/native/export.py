"""Native FMUs: one plant or control law as self-contained C, built with the system compiler.

:func:`export_fmu` writes, for one model of :data:`fmus.registry.FMUS` and
the parameter values of one component,

* ``sources/model.c`` (generated: the numbers the runtime shares with the
  Python, :mod:`fmus.native.constants`, the variable table, the parameter
  checks of the law's declarations, the symbolic pieces printed from SymPy
  and the tables, :mod:`fmus.native.components`) and the runtime it includes
  (``fmus/native/runtime``: hand-written C for what is not symbolic);
* ``binaries/linux64/<Model>.so``, compiled from those sources alone with
  the FMI 2.0 headers fmpy ships (no Python, numpy or libpython);
* ``modelDescription.xml``: the Python FMU's, variable for variable (same
  names, value references, units, descriptions, causalities), with
  ``SourceFiles``. The parameters whose values the derivation or the path
  tables depend on (strings, the path's interval and closure) are fixed at
  export: they become constants, listed in the FMU's description. Every
  other parameter stays a parameter, with the component's value as start.

The FMU is byte-reproducible: the same model, values, compiler and
Python FMU interface give the same bytes, wherever and whenever it is
written (no dates, no paths of the build folder, fixed zip entries).
"""
from __future__ import annotations

import hashlib
import math
import os
import shutil
import stat
import string
import subprocess
import tempfile
import uuid
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from typing import Any, Mapping

import fmpy

from ...controllers.law import ControlLaw, Relation
from ...plants.model import PlantModel
from .. import registry
from .codegen import ExportError, bound_function, c_string
from .components import Source, law_source, plant_source
from .constants import runtime_defines

__all__ = ["ExportError", "export_fmu", "fixed_at_export", "parameter_types", "compiler",
           "RUNTIME_DIR", "GENERATION_TOOL"]

RUNTIME_DIR = Path(__file__).resolve().parent / "runtime"
HEADERS = Path(fmpy.__file__).resolve().parent / "c-code"
GENERATION_TOOL = "pathfollow-fmu native export (SymPy C99 printer)"
_FIXED_NUMBERS = ("path_l0", "path_l1", "path_closed", "path_implicit_pieces")
_CFLAGS = ("-shared", "-fPIC", "-O2", "-std=c99", "-ffp-contract=off", "-Wall", "-Wextra",
           "-Werror=implicit-function-declaration")


def _build_failure(cc: str, done: subprocess.CompletedProcess) -> str:
    """What a failed compiler run said, in one line: its first error, or its status."""
    lines = [line.strip() for line in done.stderr.splitlines() if line.strip()]
    said = next((line for line in lines if "error" in line), lines[0] if lines else "")
    if done.returncode < 0:
        status = f"{cc} was killed by signal {-done.returncode}"
    else:
        status = f"{cc} exited with status {done.returncode}"
    return f"{said} ({status})" if said else f"{status} and printed nothing"


def compiler() -> str | None:
    """The C compiler: ``$CC``, else ``cc`` or ``gcc`` on the PATH (None if there is none)."""
    if os.environ.get("CC"):
        return shutil.which(os.environ["CC"]) or os.environ["CC"]
    return shutil.which("cc") or shutil.which("gcc")


def fixed_at_export(name: str, type_name: str) -> bool:
    """Whether a parameter is fixed at export (the model is derived or tabulated for it)."""
    return type_name == "String" or name in _FIXED_NUMBERS


def _python_description(model: str, build_dir: Path | str | None = None) -> ET.Element:
    from ..build import ensure_built

    fmu = ensure_built([model], build_dir)[model]
    with zipfile.ZipFile(fmu) as archive:
        return ET.fromstring(archive.read("modelDescription.xml"))


def parameter_types(model: str, build_dir: Path | str | None = None) -> dict[str, str]:
    """The parameters :func:`export_fmu` takes for ``model``: name -> FMI type.

    Those of the Python FMU, whose interface the native one copies: a
    native FMU holds the ones fixed at export as constants, so its own
    ``causality="parameter"`` variables are not all of them.

    Parameters
    ----------
    model : str
        A model of the registry.
    build_dir : path, optional
        Where the Python FMU is built on demand (default: the build cache).
    """
    return _parameters(_variables(_python_description(model, build_dir)))


def _parameters(variables: list[dict[str, Any]]) -> dict[str, str]:
    return {v["name"]: v["type"] for v in variables if v["causality"] == "parameter"}


def _typed(type_name: str, value: Any) -> Any:
    if type_name == "Real":
        return float(value)
    if type_name == "Integer":
        return int(value)
    if type_name == "Boolean":
        if isinstance(value, str):
            return value.strip().lower() in ("true", "1")
        return bool(value)
    return str(value)


def _child(parent: ET.Element, tag: str) -> ET.Element:
    """The ``tag`` child of the Python FMU's description (pythonfmu always writes it)."""
    found = parent.find(tag)
    if found is None:
        raise ExportError(f"the Python FMU's model description has no {tag} in {parent.tag}")
    return found


def _variables(root: ET.Element) -> list[dict[str, Any]]:
    out = []
    for sv in _child(root, "ModelVariables"):
        kind = next(child for child in sv if child.tag in ("Real", "Integer", "Boolean", "String"))
        reference = sv.get("valueReference")
        if reference is None:
            raise ExportError(f"the Python FMU's variable {sv.get('name')!r} has no "
                              "valueReference")
        out.append({"name": sv.get("name"), "vr": int(reference),
                    "causality": sv.get("causality"), "type": kind.tag,
                    "start": kind.get("start"), "element": sv, "value": kind})
    if [v["vr"] for v in out] != list(range(len(out))):
        raise ExportError("the Python FMU's value references are not 0..n-1 in order")
    return out


def _declared_checks(law: type[ControlLaw], vr: Mapping[str, int]) -> str:
    """``check_declared(v, error)``: the parameters' declarations, then the law's relations.

    As ControlLaw checks them, in the same order and with the same messages:
    each Real parameter finite, nonzero and in its bounds, each Integer one
    of its choices, then each :class:`~controllers.law.Relation` printed from
    its SymPy (``relation_k``, the operations Python evaluates).
    """
    functions = []
    lines = ["static int check_declared(const Values *v, Message *error)", "{"]
    for p in law.parameters:
        if fixed_at_export(p.name, p.type):
            continue
        name = c_string(p.name)
        if p.type == "Integer" and p.choices is not None:
            value = f"v->i[{vr[p.name]}]"
            allowed = " || ".join(f"{value} == {c}" for c in p.choices)
            text = " or ".join(str(c) for c in p.choices)
            lines += [f"    if (!({allowed}))",
                      f"        return failure(error, \"%s: %s must be {text}, got %d\", "
                      f"MODEL_NAME, {name}, {value});"]
        if p.type != "Real":
            continue
        value = f"v->r[{vr[p.name]}]"
        lines += [f"    if (!isfinite({value}))",
                  f"        return failure(error, \"%s: parameter %s = %g is not finite\", "
                  f"MODEL_NAME, {name}, {value});"]
        if p.nonzero is not None:
            lines += [f"    if ({value} == 0.0)",
                      f"        return failure(error, \"%s: %s must be nonzero (%s)\", MODEL_NAME, "
                      f"{name}, {c_string(p.nonzero)});"]
        b = p.bounds
        if b is not None:
            low = "1" if b.low == -math.inf else (
                f"{value} {'>=' if b.low_closed else '>'} {b.low:.17g}")
            high = "1" if b.high == math.inf else f"{value} < {b.high:.17g}"
            problem = b.problem(b.high + 1.0 if b.high < math.inf else b.low - 1.0) or ""
            text = problem.rsplit(", got", 1)[0]
            lines += [f"    if (!(({low}) && ({high})))",
                      f"        return failure(error, \"%s: %s %s, got %g\", MODEL_NAME, {name}, "
                      f"{c_string(text)}, {value});"]
    for k, relation in enumerate(law.relations):
        args, exprs = relation.symbolic
        outputs = [f"out[{j}]" for j in range(len(exprs))]
        functions.append(bound_function(
            f"static void relation_{k}(const Values *v, double *out)", args,
            [f"v->r[{vr[str(a)]}]" for a in args], list(exprs), outputs,
            f"{law.model_name}'s relation {relation.holds}", cse=False))
        shown = "".join(f", out[{j + 1}]" for j in range(len(relation.fields)))
        lines += ["    {",
                  f"        double out[{len(exprs)}];",
                  f"        relation_{k}(v, out);",
                  "        if (out[0] == 0.0)",
                  f"            return failure(error, \"%s: \" {c_string(_printf(relation))}, "
                  f"MODEL_NAME{shown});",
                  "    }"]
    lines += ["    (void)v;", "    (void)error;", "    return 0;", "}"]
    return "\n".join([*functions, "\n".join(lines) + "\n"])


def _printf(relation: Relation) -> str:
    """A relation's message as a printf format: each field ``%g``, each ``%`` doubled."""
    parts = []
    for literal, field, _, _ in string.Formatter().parse(relation.message):
        parts.append(literal.replace("%", "%%"))
        if field is not None:
            parts.append("%g")
    return "".join(parts)


_LITERAL_BYTES = 4095
"""Longest string literal every C99 compiler takes (5.2.4.1); MSVC refuses beyond 65535."""
_DESCRIBED_CHARACTERS = 200
"""Longest value the description lists whole (waypoints run to megabytes: the start has them)."""


def _long_string(name: str, text: str) -> str:
    """``static const char name[]`` holding ``text`` as bytes: no literal's length limit."""
    data = [*text.encode("utf-8"), 0]
    lines = (", ".join(str(b) for b in data[k:k + 24]) for k in range(0, len(data), 24))
    return f"static const char {name}[] = {{\n    " + ",\n    ".join(lines) + "\n};\n"


def _variable_table(variables: list[dict[str, Any]], values: Mapping[str, Any]) -> str:
    causality = {"input": "CAUSALITY_INPUT", "output": "CAUSALITY_OUTPUT",
                 "parameter": "CAUSALITY_PARAMETER"}
    rows = []
    strings = []
    for v in variables:
        kind = causality[v["causality"]]
        if v["causality"] == "parameter" and fixed_at_export(v["name"], v["type"]):
            kind = "CAUSALITY_CONSTANT"
        value = values.get(v["name"], v["start"])
        text = "NULL"
        number = 0.0
        if v["type"] == "String":
            text = str(value if value is not None else "")
            if len(text.encode("utf-8")) > _LITERAL_BYTES:
                strings.append(_long_string(f"STRING_{v['vr']}", text))
                text = f"STRING_{v['vr']}"
            else:
                text = c_string(text)
        elif value is not None:
            number = float(_typed(v["type"], value))
        rows.append(f"    {{{c_string(v['name'])}, TYPE_{v['type'].upper()}, {kind}, "
                    f"{number:.17g}, {text}}}")
    return ("".join(strings) + "static const VariableInfo VARIABLES[N_VARIABLES] = {\n"
            + ",\n".join(rows) + "\n};\n")


def _native_description(root: ET.Element, variables: list[dict[str, Any]],
                        values: Mapping[str, Any], guid: str) -> bytes:
    fixed = []
    for v in variables:
        if v["causality"] != "parameter":
            continue
        value = values.get(v["name"])
        if value is not None:
            shown = _typed(v["type"], value)
            v["value"].set("start", ("true" if shown else "false") if v["type"] == "Boolean"
                           else repr(shown) if v["type"] == "Real" else str(shown))
        if fixed_at_export(v["name"], v["type"]):
            v["element"].set("causality", "local")
            v["element"].set("variability", "constant")
            start = v["value"].get("start")
            fixed.append(f"{v['name']} = {start!r}" if len(str(start)) <= _DESCRIBED_CHARACTERS
                         else f"{v['name']} = its start value ({len(start)} characters)")
    description = root.get("description", "")
    if fixed:
        description += (" [native FMU; fixed at export, the law is derived for them: "
                        + "; ".join(fixed) + "]")
    root.set("description", description)
    root.set("guid", guid)
    root.set("generationTool", GENERATION_TOOL)
    # The Python FMU's build time is not this FMU's, and a date would make
    # two exports of the same law differ (the attribute is optional).
    root.attrib.pop("generationDateAndTime", None)
    cosim = _child(root, "CoSimulation")
    for key in list(cosim.attrib):
        if key not in ("modelIdentifier",):
            del cosim.attrib[key]
    cosim.set("needsExecutionTool", "false")
    cosim.set("canHandleVariableCommunicationStepSize", "true")
    cosim.set("canBeInstantiatedOnlyOncePerProcess", "false")
    cosim.set("canNotUseMemoryManagementFunctions", "false")
    cosim.set("canGetAndSetFMUstate", "false")
    cosim.set("canSerializeFMUstate", "false")
    for child in list(cosim):
        cosim.remove(child)
    files = ET.SubElement(cosim, "SourceFiles")
    ET.SubElement(files, "File", name="model.c")
    constants = {str(v["vr"] + 1) for v in variables
                 if v["element"].get("variability") == "constant"}
    for unknown in root.iter("Unknown"):
        deps = [d for d in (unknown.get("dependencies") or "").split() if d not in constants]
        unknown.set("dependencies", " ".join(deps))
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def _source(entry: registry.FmuEntry, params: Mapping[str, Any],
            vr: Mapping[str, int]) -> tuple[Source, str]:
    """``model.c``'s part for the model and, for a law, its :func:`_declared_checks`."""
    if entry.kind == "plant":
        plant: PlantModel = entry.load()
        return plant_source(plant, vr), ""
    law: type[ControlLaw] = entry.load()
    return law_source(law, params, vr), _declared_checks(law, vr)


def export_fmu(model: str, values: Mapping[str, Any], output: Path | str,
               cc: str | None = None, build_dir: Path | str | None = None) -> Path:
    """Write the native FMU of ``model`` for parameter ``values`` to ``output``.

    Parameters
    ----------
    model : str
        A model of the registry (``Unicycle``, ``CarDTFL``, ...).
    values : mapping
        Parameter values by name (strings as in an SSP parameter set); the
        others keep the Python FMU's start values.
    output : path
        The ``.fmu`` to write.
    cc : str, optional
        The C compiler (default: :func:`compiler`).
    build_dir : path, optional
        Where the Python FMU (the interface's template) is built on demand
        (default: the build cache).

    Returns
    -------
    Path
        ``output``.

    Raises
    ------
    ExportError
        One line: an unknown model or parameter, a parameter the law
        refuses, a form with no native version, no compiler, a failed build.
    """
    try:
        entry = registry.entry(model)
    except (KeyError, ValueError):
        raise ExportError(f"unknown model {model!r}") from None
    cc = cc or compiler()
    if cc is None:
        raise ExportError("no C compiler (cc, gcc or $CC) to build the native FMU")
    root = _python_description(model, build_dir)
    variables = _variables(root)
    vr = {v["name"]: v["vr"] for v in variables}
    types = _parameters(variables)
    unknown = sorted(set(values) - set(types))
    if unknown:
        raise ExportError(f"{model}: unknown parameter {unknown[0]!r}")
    typed = {name: _typed(types[name], value) for name, value in values.items()}
    source, checks = _source(entry, typed, vr)
    typed.update(source.start_values)
    head = "".join([
        "/* Generated by pathfollow-fmu's native export: do not edit; export again. */\n",
        f"#define N_VARIABLES {len(variables)}\n", '#include "base.h"\n',
        f"#define MODEL_NAME {c_string(model)}\n", runtime_defines(),
    ])
    body = _variable_table(variables, typed) + source.code + checks
    includes = "".join(f'#include "{name}"\n' for name in (*source.runtime, "slave.c"))
    digest = hashlib.sha256((head + body + includes).encode()).hexdigest()
    guid = str(uuid.uuid5(uuid.NAMESPACE_URL, f"pathfollow-native:{model}:{digest}"))
    code = head + f"#define MODEL_GUID {c_string('{' + guid + '}')}\n" + body + includes
    description = _native_description(root, variables, typed, "{" + guid + "}")
    output = Path(output)
    with tempfile.TemporaryDirectory(prefix=f"native-{model}-") as tmp:
        stage = Path(tmp)
        sources = stage / "sources"
        sources.mkdir()
        (sources / "model.c").write_text(code)
        for name in ("base.h", *source.runtime, "slave.c",
                     *_shared_runtime(source.runtime, source.code)):
            shutil.copy(RUNTIME_DIR / name, sources / name)
        binary = stage / "binaries" / fmpy.platform / f"{model}{fmpy.sharedLibraryExtension}"
        binary.parent.mkdir(parents=True)
        # Run in the stage with relative names: no path of the temporary
        # folder can reach the library.
        command = [cc, *_CFLAGS, "-I", str(HEADERS), "-I", "sources", "sources/model.c",
                   "-o", binary.relative_to(stage).as_posix(), "-lm"]
        try:
            done = subprocess.run(command, capture_output=True, text=True, cwd=stage)
        except OSError as error:  # not there, not executable
            raise ExportError(f"{model}: the C compiler {cc} cannot be run "
                              f"({error.strerror or error})") from None
        if done.returncode != 0:
            raise ExportError(f"{model}: the C build failed: {_build_failure(cc, done)}")
        (stage / "modelDescription.xml").write_bytes(description)
        output.parent.mkdir(parents=True, exist_ok=True)
        partial = output.with_name(output.name + ".part")
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as archive:
            for path in sorted(stage.rglob("*")):
                if path.is_file():
                    _write_entry(archive, path.relative_to(stage).as_posix(),
                                 path.read_bytes(), executable=path == binary)
        partial.replace(output)
    return output


def _write_entry(archive: zipfile.ZipFile, entry: str, data: bytes, executable: bool) -> None:
    """An entry with a fixed date and mode: equal contents, equal FMUs.

    As ``ssp.archive.write_entry`` writes the archives of the SSP layer,
    which this layer does not import.
    """
    info = zipfile.ZipInfo(entry, date_time=(1980, 1, 1, 0, 0, 0))
    info.compress_type = zipfile.ZIP_DEFLATED
    info.external_attr = (stat.S_IFREG | (0o755 if executable else 0o644)) << 16
    archive.writestr(info, data)


def _shared_runtime(runtime: list[str], code: str = "") -> list[str]:
    """Runtime files included by the generated ``code`` or by other runtime files.

    (law_tfl.c includes path_law.c; a waypoint path's tables include spline.c,
    whose type they fill in.)
    """
    extra = []
    for text in (code, *((RUNTIME_DIR / name).read_text() for name in runtime)):
        for line in text.splitlines():
            if line.startswith('#include "') and line.endswith('"'):
                included = line[len('#include "'):-1]
                if included not in runtime and included not in extra and included != "base.h":
                    extra.append(included)
    return extra
