"""The start values a component runs with: FMU starts, SSD bindings, ``--set``.

One resolution serves the master (which sets the bound and overridden
values on the FMU) and every tool that needs the values a run will see
without starting an FMU (preflight checks, reference models, tables), so
the two cannot disagree on a name, a type or a refusal.

Precedence, lowest first: the FMU's own start values, the SSD's parameter
bindings of the chosen parameter set (:meth:`SystemDescription.parameters_for`),
then the overrides. Text values are converted by :func:`convert_value`.
"""
from __future__ import annotations

import math
import re
from typing import Any, Iterable, Mapping, Protocol

from .description import SystemDescription
from .errors import SystemDescriptionError

__all__ = ["ModelVariable", "convert_value", "bound_values", "start_values",
           "check_override_components", "check_override_inputs"]


class ModelVariable(Protocol):
    """What is read of an FMU variable (fmpy's ``ScalarVariable`` has it)."""

    # Properties: read only, so fmpy's narrower Literal types satisfy them.
    @property
    def name(self) -> str: ...
    @property
    def type(self) -> str: ...
    @property
    def causality(self) -> str: ...
    @property
    def variability(self) -> str: ...
    @property
    def start(self) -> Any: ...


_REAL = re.compile(r"[+-]?([0-9]+(\.[0-9]*)?|\.[0-9]+)([eE][+-]?[0-9]+)?", re.ASCII)
"""A Real as written in XML and on the command line: ASCII digits, no ``_``."""
_INTEGER = re.compile(r"[+-]?[0-9]+", re.ASCII)


def convert_value(text: str, type_name: str, what: str) -> Any:
    """Convert a textual value (``--set``) to an FMU variable's type.

    Parameters
    ----------
    text : str
        The value as given.
    type_name : {"Real", "Integer", "Enumeration", "Boolean", "String"}
        Variable type (an Enumeration's value is its Integer).
    what : str
        Name used in the error message.

    Returns
    -------
    float, int, bool or str

    Raises
    ------
    SystemDescriptionError
        ``"<what>: '<text>' is not a valid <type>"`` for text that is not a
        finite Real, an Integer, or one of true/false/1/0.
    """
    try:
        if type_name == "Real":
            # float() would also take "1_0" (10) and non-ASCII digits.
            if not _REAL.fullmatch(str(text).strip()):
                raise ValueError
            value = float(text)
            if not math.isfinite(value):
                raise ValueError
            return value
        if type_name in ("Integer", "Enumeration"):
            if not _INTEGER.fullmatch(str(text).strip()):
                raise ValueError
            return int(text)
        if type_name == "Boolean":
            lowered = str(text).strip().lower()
            if lowered in ("true", "1"):
                return True
            if lowered in ("false", "0"):
                return False
            raise ValueError
        return str(text)
    except ValueError:
        raise SystemDescriptionError(f"{what}: '{text}' is not a valid {type_name}") from None


def _variable(variables: Mapping[str, ModelVariable], component: str, name: str,
              where: str) -> ModelVariable:
    try:
        return variables[name]
    except KeyError:
        raise SystemDescriptionError(f"{where}: '{name}' is not a variable of component "
                                     f"'{component}'") from None


def bound_values(system: SystemDescription, component: str,
                 variables: Mapping[str, ModelVariable], parameter_set: str | None = None,
                 overrides: Mapping[tuple[str, str], Any] | None = None) -> dict[str, Any]:
    """Return the values the SSD and the overrides give one component.

    These are the values the master sets between instantiation and
    initialization; the FMU's own start values are not among them.

    Parameters
    ----------
    system : SystemDescription
        The parsed SSD.
    component : str
        Name of the component.
    variables : mapping
        The component's FMU variables by name.
    parameter_set : str, optional
        Bindings of this parameter set only; all bindings when None.
    overrides : mapping, optional
        ``(component, variable) -> value`` (text or typed), applied last;
        entries of other components are skipped.

    Returns
    -------
    dict
        Variable name -> value, bindings in file order, then overrides.

    Raises
    ------
    SystemDescriptionError
        For a binding or override of a name the FMU does not have, an
        override of a variable that is neither parameter nor input, or a
        value that does not convert to the variable's type.
    """
    where = f"{system.file.name}: component '{component}'"
    values: dict[str, Any] = {}
    for name, param in system.parameters_for(component, parameter_set).items():
        var = _variable(variables, component, name, f"{where}: parameter binding")
        # The reader types binding values already; only a String binding of
        # a non-String variable is text to convert.
        values[name] = convert_value(param.value, var.type, f"{component}.{name}") \
            if isinstance(param.value, str) and var.type != "String" else param.value
    for (target, name), value in (overrides or {}).items():
        if target != component:
            continue
        var = _variable(variables, component, name, "--set")
        if var.causality not in ("parameter", "input"):
            raise SystemDescriptionError(f"--set {target}.{name}: variable has "
                                         f"causality {var.causality}, not parameter")
        values[name] = convert_value(value, var.type, f"--set {target}.{name}") \
            if isinstance(value, str) else value
    return values


def start_values(system: SystemDescription, component: str,
                 variables: Mapping[str, ModelVariable], parameter_set: str | None = None,
                 overrides: Mapping[tuple[str, str], Any] | None = None) -> dict[str, Any]:
    """Return a component's parameter values as a run will see them.

    The FMU's start values of its parameters and constants (a native
    export's path strings are constants: the run sees them as fixed
    parameters), updated by :func:`bound_values` (which may also hold
    inputs given by ``--set``).

    Parameters
    ----------
    system, component, variables, parameter_set, overrides
        As for :func:`bound_values`.

    Returns
    -------
    dict
        Variable name -> typed value.

    Raises
    ------
    SystemDescriptionError
        As :func:`bound_values`, and for an FMU start value that does not
        convert to its type.
    """
    values: dict[str, Any] = {}
    for var in variables.values():
        if (var.causality == "parameter" or var.variability == "constant") \
                and var.start is not None:
            values[var.name] = convert_value(var.start, var.type, f"{component}.{var.name}")
    values.update(bound_values(system, component, variables, parameter_set, overrides))
    return values


def check_override_components(overrides: Mapping[tuple[str, str], Any],
                              components: Iterable[str]) -> None:
    """Refuse overrides of a component the system does not have.

    Parameters
    ----------
    overrides : mapping
        ``(component, variable) -> value``.
    components : iterable of str
        The system's component names, in order (listed in the message).

    Raises
    ------
    SystemDescriptionError
        ``--set: no component named '<name>' (components: ...)``, naming the
        first unknown one in sorted order.
    """
    names = list(components)
    unknown = {c for c, _ in overrides} - set(names)
    if unknown:
        raise SystemDescriptionError(f"--set: no component named '{sorted(unknown)[0]}' "
                                     f"(components: {', '.join(names)})")


def check_override_inputs(overrides: Mapping[tuple[str, str], Any],
                          system: SystemDescription) -> None:
    """Refuse overrides of a connected input: the connection would overwrite them.

    Raises
    ------
    SystemDescriptionError
        ``--set <c>.<v>: the input is connected (from <source>) ...``, for the
        first such override in sorted order.
    """
    driven = {(c.end_element, c.end_connector): c for c in system.connections}
    for component, variable in sorted(overrides):
        connection = driven.get((component, variable))
        if connection is not None:
            source = ".".join(p for p in (connection.start_element,
                                          connection.start_connector) if p)
            raise SystemDescriptionError(f"--set {component}.{variable}: the input is "
                                         f"connected (from {source}), so a value set on it "
                                         "would be overwritten at the first step")
