"""Consistency checks of a system, optionally against FMUs.

Like ``fmpy.validation.validate_fmu``, the validators collect every
problem they find and return them as one-line messages; an empty
list means the system is usable by our master.
"""

from __future__ import annotations

import collections
import os
import posixpath
import types
from collections.abc import Mapping
from dataclasses import dataclass

import fmpy

from .description import Component, Connection, Connector, SystemDescription
from .errors import SystemDescriptionError

__all__ = ["FmuInterface", "validate_system"]

_FMU_TYPE = "application/x-fmu-sharedlibrary"


@dataclass(frozen=True)
class FmuInterface:
    """The variables of an FMU, as far as the SSD checks need them.

    Attributes
    ----------
    model_name : str
        ``modelName`` of the model description.
    variables : Mapping of str to (str, str)
        Variable name to ``(causality, type)``, e.g.
        ``("input", "Real")``; read-only.
    """

    model_name: str
    variables: Mapping[str, tuple[str, str]]

    @classmethod
    def from_fmu(cls, path: str | os.PathLike[str]) -> FmuInterface:
        """Read the interface from an FMU's ``modelDescription.xml``.

        Parameters
        ----------
        path : str or os.PathLike
            The ``.fmu`` file (or an extracted FMU folder).

        Returns
        -------
        FmuInterface
        """
        md = fmpy.read_model_description(os.fspath(path), validate=False)
        variables = {v.name: (v.causality, v.type) for v in md.modelVariables}
        return cls(model_name=md.modelName, variables=types.MappingProxyType(variables))


def _where(desc: SystemDescription, line: int | None) -> str:
    return desc.file.name if line is None else f"{desc.file.name}:{line}"


def validate_system(
    desc: SystemDescription, interfaces: Mapping[str, FmuInterface] | None = None
) -> list[str]:
    """Check a system description; return every problem found.

    Checks that names are unique, that every connection joins
    existing connectors in the right direction (from a component
    output or system input to a component input or system output)
    with matching types, that no input is connected twice, that
    every system-level parameter applies to some element, and that
    component sources exist.  With `interfaces`, every connector and
    bound parameter is also checked against the component's FMU.

    Parameters
    ----------
    desc : SystemDescription
        The system to check.
    interfaces : Mapping of str to FmuInterface, optional
        Component name to the interface of its FMU.  A component
        listed here is checked against it instead of for the
        existence of its source file.

    Returns
    -------
    list of str
        One line per problem, naming file, element and reason.
    """
    interfaces = interfaces or {}
    problems: list[str] = []
    problems += _check_components(desc, interfaces)
    problems += _check_connections(desc, interfaces)
    problems += _check_parameters(desc)
    for component in desc.components:
        if component.name in interfaces:
            problems += _check_against_fmu(desc, component, interfaces[component.name])
    return problems


def _duplicate_connectors(desc: SystemDescription, owner: str, connectors) -> list[str]:
    problems = []
    first: dict[str, Connector] = {}
    for connector in connectors:
        if connector.name in first:
            problems.append(
                f"{_where(desc, connector.line)}: {owner}: duplicate connector "
                f"{connector.name!r} (first on line {first[connector.name].line})"
            )
        first.setdefault(connector.name, connector)
    return problems


def _check_components(
    desc: SystemDescription, interfaces: Mapping[str, FmuInterface]
) -> list[str]:
    problems = _duplicate_connectors(desc, "system", desc.connectors)
    first: dict[str, Component] = {}
    for component in desc.components:
        where = f"{_where(desc, component.line)}: component {component.name!r}"
        if component.name in first:
            problems.append(
                f"{where}: duplicate component name "
                f"(first on line {first[component.name].line})"
            )
        first.setdefault(component.name, component)
        problems += _duplicate_connectors(
            desc, f"component {component.name!r}", component.connectors
        )
        if component.type not in (None, _FMU_TYPE):
            problems.append(f"{where}: type {component.type!r} is not supported, only FMUs")
        if component.name in interfaces:
            continue
        try:
            path = desc.resolve(component.source)
        except SystemDescriptionError as e:
            problems.append(f"{where}: {e.reason}")
            continue
        if not path.is_file():
            problems.append(f"{where}: source {component.source!r} does not exist")
    return problems


def _check_connections(
    desc: SystemDescription, interfaces: Mapping[str, FmuInterface]
) -> list[str]:
    components: dict[str, Component] = {}
    for component in desc.components:
        components.setdefault(component.name, component)
    system = {c.name: c for c in reversed(desc.connectors)}  # first one wins
    problems = []
    ends: collections.Counter[tuple[str | None, str]] = collections.Counter()

    def endpoint(connection: Connection, side: str) -> tuple[str, str | None] | None:
        """Return (kind, type) of one end, or None after a problem."""
        element = getattr(connection, f"{side}_element")
        name = getattr(connection, f"{side}_connector")
        where = f"{_where(desc, connection.line)}: connection {connection}"
        if element is None:
            connector = system.get(name)
            owner = "the system"
        elif element not in components:
            problems.append(f"{where}: {side}Element {element!r} does not exist")
            return None
        else:
            connector = components[element].connector(name)
            owner = repr(element)
        if connector is None:
            problems.append(f"{where}: {side}Connector {name!r} of {owner} does not exist")
            return None
        type_ = connector.type
        if type_ is None and element in interfaces:  # type left to the FMU
            type_ = interfaces[element].variables.get(name, (None, None))[1]
        return connector.kind, type_

    for connection in desc.connections:
        where = f"{_where(desc, connection.line)}: connection {connection}"
        start = endpoint(connection, "start")
        end = endpoint(connection, "end")
        # data flows from a component output or a system input to a
        # component input or a system output
        for side, found, on_system, on_component in (
            ("start", start, "input", "output"),
            ("end", end, "output", "input"),
        ):
            element = getattr(connection, f"{side}_element")
            expected = on_system if element is None else on_component
            if found is not None and found[0] != expected:
                owner = "the system" if element is None else repr(element)
                name = getattr(connection, f"{side}_connector")
                problems.append(
                    f"{where}: {side} {name!r} of {owner} is {_article(found[0])}, "
                    f"expected {_article(expected)}"
                )
        if end is not None:
            key = (connection.end_element, connection.end_connector)
            ends[key] += 1
            if ends[key] == 2:  # report once, on the second connection
                problems.append(
                    f"{where}: {connection.end_connector!r} is connected more than once"
                )
        if start is not None and end is not None and None not in (start[1], end[1]):
            if start[1] != end[1]:
                problems.append(f"{where}: type mismatch, {start[1]} -> {end[1]}")
    return problems


def _article(word: str) -> str:
    return f"an {word}" if word[0] in "aeiou" else f"a {word}"


def _check_parameters(desc: SystemDescription) -> list[str]:
    """Report system-level parameters that apply to no element."""
    names = {c.name for c in desc.components}
    connectors = {c.name for c in desc.connectors}
    problems = []
    for binding in desc.parameter_bindings:
        for parameter in binding.parameter_set.parameters:
            name = binding.prefix + parameter.name
            if name in connectors or any(name.startswith(n + ".") for n in names):
                continue
            problems.append(
                f"{desc.file.name}: parameter set {binding.parameter_set.name!r}: "
                f"parameter {name!r} applies to no component or system connector"
            )
    return problems


def _check_against_fmu(
    desc: SystemDescription, component: Component, interface: FmuInterface
) -> list[str]:
    fmu = posixpath.basename(component.source) or interface.model_name
    problems = []
    for connector in component.connectors:
        where = f"{_where(desc, connector.line)}: component {component.name!r}"
        if connector.name not in interface.variables:
            problems.append(f"{where}: connector {connector.name!r} is not a variable of {fmu}")
            continue
        causality, type_ = interface.variables[connector.name]
        # inout has no FMI 2.0 causality to compare with
        if connector.kind != "inout" and connector.kind != causality:
            problems.append(
                f"{where}: connector {connector.name!r} is {_article(connector.kind)} "
                f"in the SSD but {_article(causality)} of {fmu}"
            )
        if connector.type is not None and connector.type != type_:
            problems.append(
                f"{where}: connector {connector.name!r} is {connector.type} "
                f"in the SSD but {type_} in {fmu}"
            )
    where = f"{_where(desc, component.line)}: component {component.name!r}"
    for name, parameter in desc.parameters_for(component.name).items():
        if name not in interface.variables:
            problems.append(f"{where}: parameter {name!r} is not a variable of {fmu}")
            continue
        causality, type_ = interface.variables[name]
        if causality not in ("parameter", "input"):
            problems.append(
                f"{where}: parameter {name!r} is {_article(causality)} of {fmu}, "
                "expected a parameter or input"
            )
        if parameter.type != type_:
            problems.append(
                f"{where}: parameter {name!r} is {parameter.type} in the SSD "
                f"but {type_} in {fmu}"
            )
    return problems
