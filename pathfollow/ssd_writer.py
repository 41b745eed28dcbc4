"""Write the scenario ``.ssd`` files from their specs (:mod:`pathfollow.scenario_specs`).

A spec names the plant and controller models and their parameter values;
everything else is derived from the FMU interfaces the registry describes:

* the plant's connectors are its inputs, then its states and ``px``, ``py``
  (outputs); the controller's are the law's inputs, then its outputs;
* every controller input is fed by the plant output of the same name, and
  the controller's ``v``, ``omega`` feed the plant's inputs;
* each component's values sit in one component-level inline
  ``ssv:ParameterSet`` named ``scenario`` (ecos selects it by name at init),
  typed as the FMU declares the variable.

Regenerate after editing a spec::

    python -m pathfollow.ssd_writer            # writes ssp/<name>.ssd
    python -m pathfollow.ssd_writer --check    # exit 1 naming stale files

The unit tests fail while a committed ``.ssd`` differs from its spec.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path as FilePath
from typing import Any, Sequence

import lxml.etree as etree  # pyright finds the compiled module in this form only

from .fmus import registry
from .scenario_specs import SCENARIOS, Scenario, ScenarioSpecError
from .scenarios import SCENARIO_DIR
from .ssp.reader import NAMESPACES

__all__ = ["PARAMETER_SET", "COMMENT_TAIL", "ssd_bytes", "write_all", "stale", "main"]

PARAMETER_SET = "scenario"
"""Name of the inline parameter set of every component."""

COMMENT_TAIL = ("Parameter values sit in the component-level inline parameter set "
                f"'{PARAMETER_SET}' (ecos: init(parameter_set='{PARAMETER_SET}')).")
"""Last sentence of every header comment: where the values are."""

_FMU_TYPE = "application/x-fmu-sharedlibrary"
_COMMANDS = ("v", "omega")  # controller outputs that drive the plant inputs


def _tag(prefix: str, local: str) -> str:
    return f"{{{NAMESPACES[prefix]}}}{local}"


def _interface(model: str, scenario: str) -> tuple[list[tuple[str, str]], dict[str, str]]:
    """Connectors ``(name, kind)`` in order, and parameter name -> type, of a model."""
    try:
        entry = registry.entry(model)
    except KeyError as error:
        raise ScenarioSpecError(f"scenario '{scenario}': {error.args[0]}") from None
    obj = entry.load()
    if entry.kind == "plant":
        connectors = [(n, "input") for n in obj.inputs]
        connectors += [(n, "output") for n in (*obj.states, "px", "py")]
        types = {f"{s}0": "Real" for s in obj.states}
        types.update({p.name: "Real" for p in obj.parameters})
    else:
        connectors = [(n, "input") for n in obj.inputs]
        connectors += [(o.name, "output") for o in obj.outputs]
        types = {p.name: p.type for p in obj.parameters}
    return connectors, types


def _value_text(value: Any, type_name: str, where: str) -> str:
    """The SSV ``value`` attribute of a spec value, checked against its type."""
    if type_name == "Real" and isinstance(value, (int, float)) and not isinstance(value, bool):
        if not math.isfinite(value):
            raise ScenarioSpecError(f"{where}: Real value {value!r} is not finite")
        return repr(float(value))  # shortest text that reads back to the same double
    if type_name == "Integer" and isinstance(value, int) and not isinstance(value, bool):
        return str(value)
    if type_name == "Boolean" and isinstance(value, bool):
        return "true" if value else "false"
    if type_name == "String" and isinstance(value, str):
        return value
    raise ScenarioSpecError(f"{where}: {value!r} is not a {type_name} value")


def _time_text(value: float) -> str:
    number = float(value)
    return str(int(number)) if number.is_integer() else repr(number)


def _comment_text(text: str) -> str:
    # "--" may not occur in an XML comment (the Cassini comment's "--set").
    body = " ".join(f"{text.strip()} {COMMENT_TAIL}".split())
    while "--" in body:
        body = body.replace("--", "- -")
    return f" {body} "


def _component(parent: etree._Element, scenario: Scenario, name: str, model: str,
               values: dict[str, Any]) -> list[tuple[str, str]]:
    connectors, types = _interface(model, scenario.name)
    element = etree.SubElement(parent, _tag("ssd", "Component"), name=name,
                               source=f"resources/{model}.fmu", type=_FMU_TYPE)
    block = etree.SubElement(element, _tag("ssd", "Connectors"))
    for connector, kind in connectors:
        item = etree.SubElement(block, _tag("ssd", "Connector"), name=connector, kind=kind)
        etree.SubElement(item, _tag("ssc", "Real"))
    if values:
        binding = etree.SubElement(etree.SubElement(element, _tag("ssd", "ParameterBindings")),
                                   _tag("ssd", "ParameterBinding"))
        pset = etree.SubElement(etree.SubElement(binding, _tag("ssd", "ParameterValues")),
                                _tag("ssv", "ParameterSet"), version="1.0", name=PARAMETER_SET)
        params = etree.SubElement(pset, _tag("ssv", "Parameters"))
        for parameter, value in values.items():
            where = f"scenario '{scenario.name}': {name} ({model}) parameter '{parameter}'"
            if parameter not in types:
                raise ScenarioSpecError(f"{where}: no such parameter (parameters: "
                                        f"{', '.join(types)})")
            item = etree.SubElement(params, _tag("ssv", "Parameter"), name=parameter)
            etree.SubElement(item, _tag("ssv", types[parameter]),
                             value=_value_text(value, types[parameter], where))
    return connectors


def ssd_bytes(scenario: Scenario) -> bytes:
    """Return the ``.ssd`` file of one scenario.

    Parameters
    ----------
    scenario : Scenario
        The spec.

    Returns
    -------
    bytes
        UTF-8 XML: declaration, header comment, the system description.

    Raises
    ------
    ScenarioSpecError
        For an unknown model, an unknown parameter or a value of the wrong
        type, naming the scenario, the component and the parameter.
    """
    root = etree.Element(_tag("ssd", "SystemStructureDescription"),
                         nsmap={p: NAMESPACES[p] for p in ("ssd", "ssc", "ssv")})
    root.set("version", "1.0")
    root.set("name", scenario.name)
    root.set("description", scenario.description)
    system = etree.SubElement(root, _tag("ssd", "System"), name=scenario.name)
    elements = etree.SubElement(system, _tag("ssd", "Elements"))
    plant = _component(elements, scenario, "plant", scenario.plant,
                       dict(scenario.plant_parameters))
    controller = _component(elements, scenario, "controller", scenario.controller,
                            dict(scenario.controller_parameters))
    plant_outputs = {n for n, kind in plant if kind == "output"}
    plant_inputs = {n for n, kind in plant if kind == "input"}
    links = []
    for name, kind in controller:
        if kind == "input":
            if name not in plant_outputs:
                raise ScenarioSpecError(f"scenario '{scenario.name}': controller input '{name}'"
                                        f" is no output of plant {scenario.plant}")
            links.append(("plant", name, "controller", name))
    for name in _COMMANDS:
        if name not in plant_inputs or (name, "output") not in controller:
            raise ScenarioSpecError(f"scenario '{scenario.name}': '{name}' must be an output "
                                    f"of {scenario.controller} and an input of "
                                    f"{scenario.plant}")
        links.append(("controller", name, "plant", name))
    connections = etree.SubElement(system, _tag("ssd", "Connections"))
    for start_element, start, end_element, end in links:
        etree.SubElement(connections, _tag("ssd", "Connection"), startElement=start_element,
                         startConnector=start, endElement=end_element, endConnector=end)
    etree.SubElement(root, _tag("ssd", "DefaultExperiment"),
                     startTime=_time_text(scenario.start_time),
                     stopTime=_time_text(scenario.stop_time))
    etree.indent(root, space="  ")
    # A connector and its type, a parameter and its value, on one line each.
    for wrapper in (*root.iter(_tag("ssd", "Connector")), *root.iter(_tag("ssv", "Parameter"))):
        wrapper.text = None
        wrapper[0].tail = None
    root.addprevious(etree.Comment(_comment_text(scenario.comment)))
    body = etree.tostring(root.getroottree(), encoding="UTF-8", pretty_print=True)
    # lxml writes the declaration with single quotes and the root's start tag
    # on one long line; ours keeps the usual declaration and one line per
    # namespace, then version and name, then the description.
    comment, start, rest = body.split(b"\n", 2)
    attributes = start[len(b"<ssd:SystemStructureDescription "):-1].split(b'" ')
    # lxml escapes '"' inside values, so '" ' only ends an attribute.
    attributes = [a if a.endswith(b'"') else a + b'"' for a in attributes]
    *namespaces, version, name, description = attributes
    lines = [b"<ssd:SystemStructureDescription", *(b"    " + a for a in namespaces),
             b"    " + version + b" " + name, b"    " + description + b">"]
    return b"\n".join([b'<?xml version="1.0" encoding="UTF-8"?>', comment, *lines, rest])


def write_all(folder: FilePath = SCENARIO_DIR,
              scenarios: Sequence[Scenario] = SCENARIOS) -> list[FilePath]:
    """Write every scenario's ``.ssd`` into ``folder``; return the files changed."""
    changed = []
    for scenario in scenarios:
        path = folder / f"{scenario.name}.ssd"
        data = ssd_bytes(scenario)
        if not path.is_file() or path.read_bytes() != data:
            path.write_bytes(data)
            changed.append(path)
    return changed


def stale(folder: FilePath = SCENARIO_DIR,
          scenarios: Sequence[Scenario] = SCENARIOS) -> list[str]:
    """Return one line per ``.ssd`` that differs from its spec, is missing, or has none.

    Parameters
    ----------
    folder : pathlib.Path
        The scenario folder.
    scenarios : sequence of Scenario
        The specs.

    Returns
    -------
    list of str
        Empty when every file equals what its spec generates.
    """
    problems = []
    names = {s.name for s in scenarios}
    for scenario in scenarios:
        path = folder / f"{scenario.name}.ssd"
        if not path.is_file():
            problems.append(f"{path.name}: missing (regenerate: python -m pathfollow.ssd_writer)")
        elif path.read_bytes() != ssd_bytes(scenario):
            problems.append(f"{path.name}: differs from its spec in pathfollow/scenario_specs.py"
                            " (regenerate: python -m pathfollow.ssd_writer)")
    for path in sorted(folder.glob("*.ssd")):
        if path.stem not in names:
            problems.append(f"{path.name}: no spec in pathfollow/scenario_specs.py")
    return problems


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: write the ``.ssd`` files, or ``--check`` them; return the exit status."""
    # python -OO strips the docstring
    parser = argparse.ArgumentParser(prog="python -m pathfollow.ssd_writer",
                                     description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--check", action="store_true",
                        help="write nothing; exit 1 if a file differs from its spec")
    parser.add_argument("--out", type=FilePath, default=SCENARIO_DIR,
                        help="folder of the .ssd files (default: the package's ssp/)")
    args = parser.parse_args(argv)
    try:
        if args.check:
            problems = stale(args.out)
            for line in problems:
                print(line)
            return 1 if problems else 0
        for path in write_all(args.out):
            print(f"wrote {path}")
    except ScenarioSpecError as error:
        print(f"pathfollow.ssd_writer: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
