"""Consistency checks of a system, optionally against FMUs.

Like ``fmpy.validation.validate_fmu``, the validators collect every
problem they find and return them as one-line messages. With the FMUs'
interfaces and ``for_master=True`` (what ``pathfollow validate`` and the
master itself check), an empty list means the system is usable by our
master: the master refuses a system with the first of these problems and
nothing else about the files, so the two cannot disagree.

Connections join connectors of the same type (Real, Integer, Boolean,
String, or Enumeration: FMI 2.0's types). SSP 1.0 defines no conversion
between types: a connector's type must be that of its FMU variable, and
its transformations (not supported here) map values within one type.
"""

from __future__ import annotations

import collections
import math
import os
import posixpath
import types
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import fmpy

from .description import Component, Connection, Connector, SystemDescription
from .errors import SystemDescriptionError
from .ordering import AlgebraicLoopError, dependency_order, has_feedthrough

__all__ = ["FmuInterface", "MAX_NAME_BYTES", "read_interfaces", "validate_system"]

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
    co_simulation : str or None
        The co-simulation ``modelIdentifier``; None for an FMU without a
        co-simulation interface.
    feedthrough : bool
        Whether an output depends directly on an input
        (:func:`~ssp.ordering.has_feedthrough`).
    binary : bool
        Whether the FMU holds the shared library fmpy loads on this
        platform (``binaries/<platform>/<modelIdentifier><extension>``).
    """

    model_name: str
    variables: Mapping[str, tuple[str, str]]
    co_simulation: str | None
    feedthrough: bool
    binary: bool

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
        if md.modelName is None:  # required by FMI; fmpy reads it without validation
            raise ValueError("fmiModelDescription has no modelName")
        variables = {v.name: (v.causality, v.type) for v in md.modelVariables}
        identifier = md.coSimulation.modelIdentifier if md.coSimulation is not None else None
        binary = identifier is not None and _has_binary(Path(path), identifier)
        return cls(model_name=md.modelName, variables=types.MappingProxyType(variables),
                   co_simulation=identifier, feedthrough=has_feedthrough(md), binary=binary)

MAX_NAME_BYTES = 251
"""Longest component name, in UTF-8 bytes: ``<name>.fmu`` must be a file name."""


def _binary_name(identifier: str) -> str:
    return f"binaries/{fmpy.platform}/{identifier}{fmpy.sharedLibraryExtension}"


def _has_binary(path: Path, identifier: str) -> bool:
    name = _binary_name(identifier)
    if path.is_dir():
        return (path / name).is_file()
    with zipfile.ZipFile(path) as archive:
        return name in archive.namelist()


def read_interfaces(desc: SystemDescription,
                    fmus: Mapping[str, str | os.PathLike[str]]) -> dict[str, FmuInterface]:
    """Read the interfaces of the system's components from their FMUs.

    Parameters
    ----------
    desc : SystemDescription
        The system; FMUs of names it has no component of are skipped.
    fmus : Mapping of str to path
        Component name to its ``.fmu`` file (or extracted folder).

    Returns
    -------
    dict of str to FmuInterface

    Raises
    ------
    SystemDescriptionError
        Naming the component and FMU whose model description cannot be read.
    """
    names = {c.name for c in desc.components}
    interfaces = {}
    for name, path in fmus.items():
        if name not in names:
            continue
        try:
            interfaces[name] = FmuInterface.from_fmu(path)
        except Exception as error:  # noqa: BLE001 - fmpy raises bare Exceptions
            reason = " ".join(str(error).split()) or type(error).__name__
            raise SystemDescriptionError(f"component '{name}': cannot read the model "
                                         f"description of {Path(path).name}: {reason}",
                                         file=desc.file) from None
    return interfaces


def _where(desc: SystemDescription, line: int | None) -> str:
    return desc.file.name if line is None else f"{desc.file.name}:{line}"


def validate_system(
    desc: SystemDescription,
    interfaces: Mapping[str, FmuInterface] | None = None,
    *,
    for_master: bool = False,
) -> list[str]:
    """Check a system description; return every problem found.

    Checks that names are unique, that every connection joins
    existing connectors in the right direction (from a component
    output or system input to a component input or system output)
    with matching types, that no input is connected twice, that
    every system-level parameter applies to some element, that
    component sources exist and that the default experiment's stop
    time (if any) follows its start time.  With `interfaces`, every
    connector and bound parameter is also checked against the
    component's FMU.  With `for_master`, also what our master needs
    beyond SSP 1.0: connections between components only (none to the
    system's own connectors), FMUs with a co-simulation interface and
    a binary for this platform, and no algebraic loop between
    components with direct feedthrough.

    Parameters
    ----------
    desc : SystemDescription
        The system to check.
    interfaces : Mapping of str to FmuInterface, optional
        Component name to the interface of its FMU.  A component
        listed here is checked against it instead of for the
        existence of its source file.
    for_master : bool
        Also report what our master cannot run (see above).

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
    problems += _check_experiment(desc)
    for component in desc.components:
        if component.name in interfaces:
            problems += _check_against_fmu(desc, component, interfaces[component.name])
    if for_master:
        problems += _check_for_master(desc, interfaces)
    return problems


def _check_experiment(desc: SystemDescription) -> list[str]:
    experiment = desc.default_experiment
    start, stop = experiment.start_time, experiment.stop_time
    where = f"{desc.file.name}: DefaultExperiment"
    if not math.isfinite(start):
        return [f"{where}: startTime {start} is not finite"]
    if stop is not None and not (math.isfinite(stop) and stop > start):
        return [f"{where}: stopTime {stop} is not after startTime {start}"]
    return []


def _check_for_master(
    desc: SystemDescription, interfaces: Mapping[str, FmuInterface]
) -> list[str]:
    """What our master needs beyond SSP 1.0 (the master refuses the rest)."""
    problems = []
    for connection in desc.connections:
        if connection.start_element is None or connection.end_element is None:
            problems.append(
                f"{_where(desc, connection.line)}: connection {connection}: connections to "
                "the system's own connectors are not supported"
            )
    for component in desc.components:
        interface = interfaces.get(component.name)
        if interface is None:
            continue
        fmu = posixpath.basename(component.source) or interface.model_name
        where = f"{_where(desc, component.line)}: component {component.name!r}"
        if interface.co_simulation is None:
            problems.append(f"{where}: {fmu} is not a co-simulation FMU")
        elif not interface.binary:
            problems.append(f"{where}: {fmu} has no binary for this platform "
                            f"({_binary_name(interface.co_simulation)})")
    names = [c.name for c in desc.components]
    if names and all(n in interfaces for n in names) and len(set(names)) == len(names):
        index = {n: i for i, n in enumerate(names)}
        links = [(index[c.start_element], index[c.end_element]) for c in desc.connections
                 if c.start_element in index and c.end_element in index]
        try:
            dependency_order(names, [interfaces[n].feedthrough for n in names], links,
                             desc.file)
        except AlgebraicLoopError as error:
            problems.append(str(error))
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
        size = len(component.name.encode("utf-8"))
        if size > MAX_NAME_BYTES:
            problems.append(
                f"{_where(desc, component.line)}: component name of {size} bytes is too long "
                f"(at most {MAX_NAME_BYTES}: an export stores its FMU as resources/<name>.fmu, "
                "and file systems hold names of at most 255 bytes)"
            )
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
        element: str | None = getattr(connection, f"{side}_element")
        name: str = getattr(connection, f"{side}_connector")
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
        if type_ is None and element is not None and element in interfaces:  # type left to the FMU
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
