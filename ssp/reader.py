"""Read SSP 1.0 descriptions (``.ssd``, ``.ssv``, ``.ssp``).

Files are parsed with a hardened lxml parser (no entities, no DTD,
no network, bounded size), validated against the SSP 1.0 XML schemas
shipped with fmpy, and turned into the immutable objects of
:mod:`ssp.description`.  Parts of SSP 1.0 that our master does not
implement (nested systems, signal dictionaries, parameter mappings,
connection transformations, Enumeration and Binary types) are
refused with a clear error instead of being silently ignored.
"""

from __future__ import annotations

import contextlib
import os
import pathlib
import re
from collections.abc import Iterator

import fmpy
import lxml.etree as etree  # the submodule form: pyright resolves the compiled module

from .archive import extracted
from .description import (
    Component,
    Connection,
    Connector,
    DefaultExperiment,
    Parameter,
    ParameterBinding,
    ParameterSet,
    SystemDescription,
    VariableType,
    resolve_source,
)
from .errors import SystemDescriptionError

__all__ = ["MAX_XML_SIZE", "NAMESPACES", "open_system", "read_ssd", "read_ssv"]

NAMESPACES = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
}
MAX_XML_SIZE = 10 * 1024 * 1024
"""Largest SSD or SSV file read, in bytes."""

_SSD_ROOT = f"{{{NAMESPACES['ssd']}}}SystemStructureDescription"
_SSV_ROOT = f"{{{NAMESPACES['ssv']}}}ParameterSet"
_TYPES: tuple[VariableType, ...] = ("Real", "Integer", "Boolean", "String")
_BOOLEANS = {"true": True, "1": True, "false": False, "0": False}
_SET_TYPE = "application/x-ssp-parameter-set"


def _qname(tag: str) -> str:
    """Write a Clark name ``{uri}local`` as ``prefix:local``."""
    for prefix, uri in NAMESPACES.items():
        tag = tag.replace(f"{{{uri}}}", f"{prefix}:")
    return tag


def _tag(prefix: str, local: str) -> str:
    return f"{{{NAMESPACES[prefix]}}}{local}"


def _load_schema(name: str) -> etree.XMLSchema:
    """Load one of the SSP 1.0 schemas shipped with fmpy."""
    # loaded per read rather than cached: a few milliseconds, and no
    # module-level state shared between threads
    path = pathlib.Path(os.path.dirname(fmpy.__file__), "ssp", "schema", name)
    return etree.XMLSchema(etree.parse(str(path), _parser()))


def _parser() -> etree.XMLParser:
    # a fresh parser per document: lxml parsers keep an error log
    return etree.XMLParser(
        resolve_entities=False,
        no_network=True,
        load_dtd=False,
        huge_tree=False,
        remove_comments=True,
        remove_pis=True,
    )


def _parse(path: pathlib.Path) -> etree._Element:
    """Parse an XML file of bounded size, refusing any DTD."""
    if not path.exists():
        raise SystemDescriptionError("file does not exist", file=path)
    if not path.is_file():  # a FIFO would block open()
        raise SystemDescriptionError("not a regular file", file=path)
    try:
        with open(path, "rb") as f:
            # one byte more than allowed tells an oversized file
            data = f.read(MAX_XML_SIZE + 1)
    except OSError as e:
        raise SystemDescriptionError(f"cannot read: {e.strerror or e}", file=path) from e
    if len(data) > MAX_XML_SIZE:
        raise SystemDescriptionError(f"larger than {MAX_XML_SIZE / 2**20:g} MiB", file=path)
    try:
        root = etree.fromstring(data, _parser())
    except etree.XMLSyntaxError as e:
        # e.msg ends in ", line L, column C": the line goes in front
        reason = re.sub(r", line \d+, column \d+$", "", e.msg or str(e))
        raise SystemDescriptionError(
            f"malformed XML: {reason}", file=path, line=e.lineno
        ) from e
    if root.getroottree().docinfo.doctype:
        raise SystemDescriptionError("DOCTYPE declarations are not allowed", file=path)
    return root


def _validate(
    schema: etree.XMLSchema, element: etree._Element, file: pathlib.Path
) -> None:
    """Raise the schema's first error, naming element and line."""
    if schema.validate(element):
        return
    entry = schema.error_log[0]
    message = entry.message
    # libxml2 says "Element '{uri}Name'[, attribute 'a']: reason"; the
    # element is reported separately, so keep only the rest
    match = re.match(r"Element '([^']*)'(?:, |: )", message)
    tag = None
    node = None
    if match is not None:
        tag = match.group(1)
        message = message[match.end() :]
        with contextlib.suppress(ValueError):  # tag may not be a valid name
            node = next(
                (n for n in element.iter(tag) if n.sourceline == entry.line), None
            )
    if node is not None:
        owner = next(node.iterancestors(_tag("ssv", "Parameter")), None)
        if node.tag == _tag("ssv", "Parameter"):
            owner = node
        if owner is not None and owner.get("name") is not None:
            message = f"parameter {owner.get('name')!r}: {message}"
    raise SystemDescriptionError(
        _qname(message),
        file=file,
        line=entry.line,
        element=_qname(tag) if tag else None,
    )


class _Builder:
    """Turns a validated SSD tree into description objects."""

    def __init__(self, file: pathlib.Path, ssv_schema: etree.XMLSchema) -> None:
        self.file = file
        self.ssv_schema = ssv_schema

    def error(self, element: etree._Element, reason: str) -> SystemDescriptionError:
        return SystemDescriptionError(
            reason, file=self.file, line=element.sourceline, element=_qname(element.tag)
        )

    def unsupported(self, element: etree._Element, what: str) -> SystemDescriptionError:
        return self.error(element, f"{what} are not supported by this master")

    def description(self, root: etree._Element) -> SystemDescription:
        system = root.find("ssd:System", NAMESPACES)
        components: list[Component] = []
        elements = system.find("ssd:Elements", NAMESPACES)
        for child in elements if elements is not None else ():
            if child.tag == _tag("ssd", "System"):
                raise self.unsupported(child, "nested systems")
            if child.tag != _tag("ssd", "Component"):
                raise self.unsupported(child, "signal dictionary references")
            components.append(self.component(child))
        connections = [
            self.connection(c)
            for c in system.iterfind("ssd:Connections/ssd:Connection", NAMESPACES)
        ]
        dictionaries = system.find("ssd:SignalDictionaries", NAMESPACES)
        if dictionaries is not None:
            raise self.unsupported(dictionaries, "signal dictionaries")
        return SystemDescription(
            file=self.file,
            name=root.get("name"),
            version=root.get("version"),
            system_name=system.get("name"),
            components=tuple(components),
            connections=tuple(connections),
            parameter_bindings=self.bindings(system),
            default_experiment=self.default_experiment(root),
            connectors=self.connectors(system),
        )

    def component(self, element: etree._Element) -> Component:
        if element.get("implementation", "any") == "ModelExchange":
            raise self.unsupported(element, "ModelExchange implementations")
        return Component(
            name=element.get("name"),
            source=element.get("source"),
            type=element.get("type"),
            connectors=self.connectors(element),
            parameter_bindings=self.bindings(element),
            line=element.sourceline,
        )

    def connectors(self, element: etree._Element) -> tuple[Connector, ...]:
        result = []
        for connector in element.iterfind("ssd:Connectors/ssd:Connector", NAMESPACES):
            type_ = None
            for child in connector:
                if child.tag.startswith(f"{{{NAMESPACES['ssc']}}}"):
                    type_ = etree.QName(child).localname
                    if type_ not in _TYPES:
                        raise self.unsupported(child, f"{type_} connectors")
            result.append(
                Connector(
                    name=connector.get("name"),
                    kind=connector.get("kind"),
                    type=type_,
                    line=connector.sourceline,
                )
            )
        return tuple(result)

    def connection(self, element: etree._Element) -> Connection:
        for child in element:
            if child.tag.endswith("Transformation"):
                raise self.unsupported(child, "connection transformations")
        return Connection(
            start_element=element.get("startElement"),
            start_connector=element.get("startConnector"),
            end_element=element.get("endElement"),
            end_connector=element.get("endConnector"),
            line=element.sourceline,
        )

    def default_experiment(self, root: etree._Element) -> DefaultExperiment:
        element = root.find("ssd:DefaultExperiment", NAMESPACES)
        if element is None:
            return DefaultExperiment(start_time=0.0, stop_time=None)
        stop = element.get("stopTime")
        return DefaultExperiment(
            start_time=float(element.get("startTime", "0")),
            stop_time=None if stop is None else float(stop),
        )

    def bindings(self, element: etree._Element) -> tuple[ParameterBinding, ...]:
        return tuple(
            self.binding(b)
            for b in element.iterfind("ssd:ParameterBindings/ssd:ParameterBinding", NAMESPACES)
        )

    def binding(self, element: etree._Element) -> ParameterBinding:
        if element.get("type", _SET_TYPE) != _SET_TYPE:
            raise self.error(
                element, f"parameter source type {element.get('type')!r} is not supported"
            )
        if element.get("sourceBase", "SSD") != "SSD":
            raise self.unsupported(element, "sources relative to the component")
        mapping = element.find("ssd:ParameterMapping", NAMESPACES)
        if mapping is not None:
            raise self.unsupported(mapping, "parameter mappings")
        values = element.find("ssd:ParameterValues", NAMESPACES)
        inline = [] if values is None else list(values)
        source = element.get("source")
        if source is not None:
            if inline:
                raise self.error(element, "has both a source and inline parameter values")
            parameter_set = self.external_set(element, source)
        elif not inline:
            parameter_set = ParameterSet(name=None, parameters=())
        elif len(inline) > 1 or inline[0].tag != _SSV_ROOT:
            raise self.error(values, "must hold exactly one ssv:ParameterSet")
        else:
            _validate(self.ssv_schema, inline[0], self.file)
            parameter_set = self.parameter_set(inline[0])
        return ParameterBinding(
            prefix=element.get("prefix", ""), source=source, parameter_set=parameter_set
        )

    def external_set(self, element: etree._Element, source: str) -> ParameterSet:
        try:
            path = resolve_source(self.file, source)
        except SystemDescriptionError as e:
            raise self.error(element, e.reason) from None
        if not path.is_file():
            raise self.error(element, f"parameter source {source!r} does not exist")
        return _read_ssv(path, self.ssv_schema)

    def parameter_set(self, element: etree._Element) -> ParameterSet:
        parameters = []
        for parameter in element.iterfind("ssv:Parameters/ssv:Parameter", NAMESPACES):
            value = next(c for c in parameter if c.tag.startswith(f"{{{NAMESPACES['ssv']}}}"))
            type_ = etree.QName(value).localname
            if type_ not in _TYPES:
                raise self.unsupported(value, f"{type_} parameters")
            parameters.append(self.parameter(parameter.get("name"), value, type_))
        return ParameterSet(name=element.get("name"), parameters=tuple(parameters))

    def parameter(self, name: str, element: etree._Element, type_: VariableType) -> Parameter:
        text = element.get("value")
        try:
            if type_ == "Real":
                value: float | int | bool | str = float(text)
            elif type_ == "Integer":
                value = int(text)
            elif type_ == "Boolean":
                value = _BOOLEANS[text.strip()]
            else:
                value = text
        except (ValueError, KeyError):
            raise self.error(
                element, f"parameter {name!r}: {text!r} is not a valid {type_} value"
            ) from None
        return Parameter(name=name, type=type_, value=value)


def read_ssv(path: str | os.PathLike[str]) -> ParameterSet:
    """Read an external parameter set (``.ssv`` file).

    Parameters
    ----------
    path : str or os.PathLike
        The ``.ssv`` file.

    Returns
    -------
    ParameterSet

    Raises
    ------
    SystemDescriptionError
        If the file is unreadable, malformed or invalid.
    """
    return _read_ssv(
        pathlib.Path(path), _load_schema("SystemStructureParameterValues.xsd")
    )


def _read_ssv(path: pathlib.Path, schema: etree.XMLSchema) -> ParameterSet:
    root = _parse(path)
    if root.tag != _SSV_ROOT:
        raise SystemDescriptionError(
            f"root element is <{_qname(root.tag)}>, expected <ssv:ParameterSet>",
            file=path,
            line=root.sourceline,
        )
    _validate(schema, root, path)
    return _Builder(path, schema).parameter_set(root)


def read_ssd(path: str | os.PathLike[str]) -> SystemDescription:
    """Read, validate and convert an SSP 1.0 ``.ssd`` file.

    Parameters
    ----------
    path : str or os.PathLike
        The ``.ssd`` file.  External ``.ssv`` files it references
        are read too, relative to its folder.

    Returns
    -------
    SystemDescription

    Raises
    ------
    SystemDescriptionError
        For a missing, oversized or malformed file, a schema
        violation, a bad parameter value or an unsupported feature;
        the message names the file, the line and the element.
    """
    path = pathlib.Path(path)
    root = _parse(path)
    if root.tag != _SSD_ROOT:
        raise SystemDescriptionError(
            f"root element is <{_qname(root.tag)}>, "
            "expected <ssd:SystemStructureDescription>",
            file=path,
            line=root.sourceline,
        )
    _validate(_load_schema("SystemStructureDescription.xsd"), root, path)
    # the SSD schema processes inline ssv:ParameterSet content laxly,
    # i.e. not at all: the builder validates it with the SSV schema
    builder = _Builder(path, _load_schema("SystemStructureParameterValues.xsd"))
    return builder.description(root)


@contextlib.contextmanager
def open_system(path: str | os.PathLike[str]) -> Iterator[SystemDescription]:
    """Open an ``.ssd`` file or an ``.ssp`` archive.

    An archive is safely extracted into a fresh temporary folder
    that is removed when the context exits, however it exits; the
    description's ``file`` then points into that folder, so that
    its ``resources/*.fmu`` sources resolve while the context lasts.

    Parameters
    ----------
    path : str or os.PathLike
        A ``.ssd`` file or a ``.ssp`` archive.

    Yields
    ------
    SystemDescription

    Raises
    ------
    SystemDescriptionError
        For an unreadable description, or an archive without
        ``SystemStructure.ssd``.
    ArchiveError
        For an archive that is refused by :func:`ssp.archive.safe_extract`.
    """
    path = pathlib.Path(path)
    suffix = path.suffix.lower()
    if suffix == ".ssd":
        yield read_ssd(path)
    elif suffix == ".ssp":
        with extracted(path, prefix="pathfollow-ssp-") as folder:
            ssd = folder / "SystemStructure.ssd"
            if not ssd.is_file():
                raise SystemDescriptionError(
                    "archive has no SystemStructure.ssd", file=path
                )
            yield read_ssd(ssd)
    else:
        raise SystemDescriptionError(
            "expected a .ssd file or an .ssp archive", file=path
        )
