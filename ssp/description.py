"""Typed, immutable objects describing an SSP 1.0 system.

The objects are built by :func:`ssp.reader.read_ssd` and hold only
what our co-simulation master needs: one flat system of FMU
components, their connectors, the connections between them,
parameter bindings and the default experiment.  Everything is a
frozen dataclass holding tuples, so a description can be shared
freely between the master, the validators and the tests.
"""

from __future__ import annotations

import dataclasses
import pathlib
import posixpath
import urllib.parse
from dataclasses import dataclass, field
from typing import Literal, get_args

from .errors import SystemDescriptionError

__all__ = [
    "Component",
    "Connection",
    "Connector",
    "ConnectorKind",
    "DefaultExperiment",
    "Parameter",
    "ParameterBinding",
    "ParameterSet",
    "SystemDescription",
    "VariableType",
    "resolve_source",
]

ConnectorKind = Literal["input", "output", "parameter", "calculatedParameter", "inout"]
VariableType = Literal["Real", "Integer", "Boolean", "String"]

# Python type a Parameter value must have, per SSV type; bool is
# excluded from Integer and Real explicitly because it subclasses int
_VALUE_TYPES: dict[str, type] = {"Real": float, "Integer": int, "Boolean": bool, "String": str}


def _check_choice(value: object, choices: object, what: str) -> None:
    """Raise ValueError unless `value` is one of a Literal's values."""
    allowed = get_args(choices)
    if value not in allowed:
        raise ValueError(f"{what} must be one of {allowed}, not {value!r}")


@dataclass(frozen=True)
class Connector:
    """A connector of a component or of the system.

    Attributes
    ----------
    name : str
    kind : {"input", "output", "parameter", "calculatedParameter", "inout"}
    type : {"Real", "Integer", "Boolean", "String"} or None
        None when the SSD leaves the type to the component.
    line : int or None
        Line of the ``ssd:Connector`` element (not compared).
    """

    name: str
    kind: ConnectorKind
    type: VariableType | None
    line: int | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        _check_choice(self.kind, ConnectorKind, "Connector.kind")
        if self.type is not None:
            _check_choice(self.type, VariableType, "Connector.type")


@dataclass(frozen=True)
class Parameter:
    """A parameter value of a parameter set.

    Attributes
    ----------
    name : str
    type : {"Real", "Integer", "Boolean", "String"}
    value : float, int, bool or str
        Already converted to the Python type matching `type`.
    """

    name: str
    type: VariableType
    value: float | int | bool | str

    def __post_init__(self) -> None:
        _check_choice(self.type, VariableType, "Parameter.type")
        expected = _VALUE_TYPES[self.type]
        if not isinstance(self.value, expected) or (
            isinstance(self.value, bool) and expected is not bool
        ):
            raise ValueError(
                f"Parameter {self.name!r} of type {self.type} needs a "
                f"{expected.__name__} value, not {self.value!r}"
            )


@dataclass(frozen=True)
class ParameterSet:
    """A named set of parameter values (an ``ssv:ParameterSet``).

    Attributes
    ----------
    name : str or None
        None for a binding that carries no parameter values.
    parameters : tuple of Parameter
    """

    name: str | None
    parameters: tuple[Parameter, ...]


@dataclass(frozen=True)
class ParameterBinding:
    """A parameter binding of a component or of the system.

    Attributes
    ----------
    prefix : str
        Prepended to every parameter name of the set ("" for none).
    source : str or None
        The external ``.ssv`` file as written in the SSD, or None for
        an inline ``ssv:ParameterSet``.
    parameter_set : ParameterSet
        The values, read at parse time in both cases.
    """

    prefix: str
    source: str | None
    parameter_set: ParameterSet


@dataclass(frozen=True)
class Component:
    """A component (an FMU) of the system.

    Attributes
    ----------
    name : str
    source : str
        URI of the FMU relative to the SSD, e.g. ``resources/X.fmu``.
    type : str or None
        MIME type as written in the SSD; None means the default,
        ``application/x-fmu-sharedlibrary``.
    connectors : tuple of Connector
    parameter_bindings : tuple of ParameterBinding
    line : int or None
        Line of the ``ssd:Component`` element (not compared).
    """

    name: str
    source: str
    type: str | None
    connectors: tuple[Connector, ...]
    parameter_bindings: tuple[ParameterBinding, ...]
    line: int | None = field(default=None, compare=False, repr=False)

    def connector(self, name: str) -> Connector | None:
        """Return the first connector called `name`, or None."""
        return next((c for c in self.connectors if c.name == name), None)


@dataclass(frozen=True)
class Connection:
    """A connection between two connectors.

    Attributes
    ----------
    start_element : str or None
        Component name; None for a connector of the system itself.
    start_connector : str
    end_element : str or None
        Component name; None for a connector of the system itself.
    end_connector : str
    line : int or None
        Line of the ``ssd:Connection`` element (not compared).
    """

    start_element: str | None
    start_connector: str
    end_element: str | None
    end_connector: str
    line: int | None = field(default=None, compare=False, repr=False)

    def __str__(self) -> str:
        def end(element: str | None, connector: str) -> str:
            return connector if element is None else f"{element}.{connector}"

        start = end(self.start_element, self.start_connector)
        return f"{start} -> {end(self.end_element, self.end_connector)}"


@dataclass(frozen=True)
class DefaultExperiment:
    """Default start and stop time of the system.

    Attributes
    ----------
    start_time : float
        0.0 when the SSD gives none.
    stop_time : float or None
    """

    start_time: float
    stop_time: float | None


@dataclass(frozen=True)
class SystemDescription:
    """An SSP 1.0 system: components, connections and parameters.

    Attributes
    ----------
    file : pathlib.Path
        The ``.ssd`` file; relative sources resolve against its folder.
    name : str
        ``name`` of ``ssd:SystemStructureDescription``.
    version : str
        SSD format version, e.g. ``"1.0"``.
    system_name : str
        ``name`` of the top-level ``ssd:System``.
    components : tuple of Component
    connections : tuple of Connection
    parameter_bindings : tuple of ParameterBinding
        Bindings of the system itself.
    default_experiment : DefaultExperiment
        ``DefaultExperiment(0.0, None)`` when the SSD has none.
    connectors : tuple of Connector
        Connectors of the system itself.
    """

    file: pathlib.Path
    name: str
    version: str
    system_name: str
    components: tuple[Component, ...]
    connections: tuple[Connection, ...]
    parameter_bindings: tuple[ParameterBinding, ...]
    default_experiment: DefaultExperiment
    connectors: tuple[Connector, ...]

    def component(self, name: str) -> Component:
        """Return the component called `name`.

        Raises
        ------
        SystemDescriptionError
            If there is no such component.
        """
        for component in self.components:
            if component.name == name:
                return component
        known = ", ".join(repr(c.name) for c in self.components) or "none"
        raise SystemDescriptionError(
            f"no component named {name!r} (components: {known})",
            file=self.file,
            element="ssd:Component",
        )

    def parameter_sets(self) -> tuple[str, ...]:
        """Return the names of all parameter sets, in file order."""
        bindings = list(self.parameter_bindings)
        for component in self.components:
            bindings.extend(component.parameter_bindings)
        names = (b.parameter_set.name for b in bindings)
        return tuple(dict.fromkeys(n for n in names if n is not None))

    def parameters_for(
        self, component_name: str, parameter_set: str | None = None
    ) -> dict[str, Parameter]:
        """Return the parameters that apply to one component.

        Follows SSP 1.0 (``ssd:ParameterBinding``): the binding's
        ``prefix`` is prepended to every name of its set; names of a
        system-level binding are then qualified by the element name
        (``plant.x0`` is ``x0`` of component ``plant``) and those of
        a component-level binding are relative to the component.
        Later bindings override earlier ones on the same level, and
        system-level bindings override component-level ones.

        Parameters
        ----------
        component_name : str
            Name of the component.
        parameter_set : str, optional
            Use only the bindings whose set has this name; all
            bindings when None.

        Returns
        -------
        dict of str to Parameter
            Keyed by the component-relative name, which is also the
            ``name`` of each returned Parameter.

        Raises
        ------
        SystemDescriptionError
            For an unknown component or parameter set name.
        """
        component = self.component(component_name)
        if parameter_set is not None and parameter_set not in self.parameter_sets():
            known = ", ".join(repr(n) for n in self.parameter_sets()) or "none"
            raise SystemDescriptionError(
                f"no parameter set named {parameter_set!r} (parameter sets: {known})",
                file=self.file,
                element="ssv:ParameterSet",
            )

        def selected(bindings: tuple[ParameterBinding, ...]):
            for binding in bindings:
                if parameter_set is None or binding.parameter_set.name == parameter_set:
                    for parameter in binding.parameter_set.parameters:
                        yield binding.prefix + parameter.name, parameter

        result: dict[str, Parameter] = {}
        # component level first so that the system level, a higher
        # hierarchy level, takes precedence as SSP 1.0 prescribes
        for name, parameter in selected(component.parameter_bindings):
            result[name] = dataclasses.replace(parameter, name=name)
        qualifier = component.name + "."
        for name, parameter in selected(self.parameter_bindings):
            if name.startswith(qualifier):
                relative = name[len(qualifier) :]
                result[relative] = dataclasses.replace(parameter, name=relative)
        return result

    def resolve(self, source: str) -> pathlib.Path:
        """Resolve a relative source URI against the SSD's folder.

        See :func:`resolve_source`.
        """
        return resolve_source(self.file, source)


def resolve_source(ssd_file: pathlib.Path, source: str) -> pathlib.Path:
    """Resolve a relative source URI against an SSD's folder.

    Only plain relative references that stay inside the folder of
    the SSD are accepted: no scheme (``file:``, ``http:``, ``C:``),
    no absolute path, no ``..``, no backslash, no fragment.  The file
    itself need not exist.

    Parameters
    ----------
    ssd_file : pathlib.Path
        The SSD whose folder is the base.
    source : str
        A ``source`` attribute, e.g. ``resources/Unicycle.fmu``.

    Returns
    -------
    pathlib.Path
        Absolute path inside ``ssd_file.parent``.

    Raises
    ------
    SystemDescriptionError
        If `source` is not such a reference or escapes the folder.
    """

    def refuse(reason: str) -> SystemDescriptionError:
        return SystemDescriptionError(f"source {source!r}: {reason}", file=ssd_file)

    if "\\" in source:
        raise refuse("backslashes are not allowed, use '/'")
    parts = urllib.parse.urlsplit(source)
    if parts.scheme or parts.netloc or parts.query or parts.fragment:
        raise refuse("only relative file references are supported")
    path = urllib.parse.unquote(parts.path)
    if not path or path.startswith("/") or "\0" in path:
        raise refuse("must be a relative path")
    if ".." in path.split("/"):
        raise refuse("'..' is not allowed")
    base = pathlib.Path(ssd_file).parent.resolve()
    resolved = (base / posixpath.normpath(path)).resolve()
    # resolve() follows symlinks: a link pointing outside is refused
    if not resolved.is_relative_to(base):
        raise refuse("resolves outside of the SSD's folder")
    return resolved
