"""``pathfollow export``: a system with native FMUs, packed as an SSP.

For every component of a scenario, ``.ssd`` or ``.ssp`` (each must be one of
our FMUs), the native FMU is exported with the component's parameter values
(:func:`~pathfollow.fmus.native.export.export_fmu`) and packed as
``resources/<component>.fmu``: one FMU per component, since two components
of one model (a controller and an observer) have different values fixed in
them. The system keeps its wiring and its parameter sets, less the
parameters fixed at export (they are constants of the native FMUs, so a
master must not set them), with the native FMUs' start values (the ``--set``
values, gains designed at export) written in, at component and at system
level.

An ``.ssp`` that is itself an export exports again as it is: the values a
native FMU holds as constants (the path, the hold, the design strings)
are the component's values, as its parameters' start values are, so a
re-export writes the same FMUs, and runs exactly as the first export.
``--set`` may change a constant there too: the law is derived anew.

The archive is byte-reproducible: the same target and values, the same
compiler and Python FMUs, give the same bytes in any folder at any time.
"""
from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import lxml.etree as etree  # pyright finds the compiled module in this form only
from fmpy import read_model_description

from .fmus import registry
from .fmus.native.export import ExportError, export_fmu, fixed_at_export, parameter_types
from .scenarios import check_target, component_parameters, open_target
from .ssp.archive import plain_names
from .ssp.packing import pack
from .ssp.start_values import convert_value

__all__ = ["ExportError", "ExportReport", "export_system"]

_NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
       "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
_INLINE = "ssd:ParameterValues/ssv:ParameterSet/ssv:Parameters/ssv:Parameter"


@dataclass
class ExportReport:
    """What :func:`export_system` wrote.

    Attributes
    ----------
    output : Path
        The ``.ssp``.
    seconds : dict
        Component name -> seconds its native FMU took to export.
    fixed : dict
        Component name -> the parameters the system sets (in its parameter
        sets, by ``--set``, or as constants of a native FMU it had) that
        are fixed at export.
    resources : dict
        Component name -> its FMU's entry in the archive
        (``resources/<component>.fmu``).
    """

    output: Path
    seconds: dict[str, float] = field(default_factory=dict)
    fixed: dict[str, list[str]] = field(default_factory=dict)
    resources: dict[str, str] = field(default_factory=dict)


def _refuse_external(ssd: etree._ElementTree) -> None:
    """External ``.ssv`` files would be packed unchanged: refuse them."""
    for binding in ssd.xpath("//ssd:ParameterBinding[@source]", namespaces=_NS):
        raise ExportError(f"parameter binding source '{binding.get('source')}': parameter "
                          "values in an external .ssv file cannot be rewritten for the native "
                          "FMUs; inline them")


def _bound(ssd: etree._ElementTree, component: str) -> list[tuple[etree._Element, str]]:
    """The inline ``ssv:Parameter`` elements that bind variables of ``component``.

    With the variable's name: the binding's prefix and the parameter's name,
    at system level qualified by the component's name, as a master reads
    them.
    """
    found = []
    level = "/ssd:SystemStructureDescription/ssd:System"
    for binding in ssd.xpath(f"{level}/ssd:Elements/ssd:Component[@name=$name]/"
                             "ssd:ParameterBindings/ssd:ParameterBinding", name=component,
                             namespaces=_NS):
        prefix = binding.get("prefix", "")
        found += [(p, prefix + p.get("name")) for p in binding.xpath(_INLINE, namespaces=_NS)]
    qualifier = component + "."
    for binding in ssd.xpath(f"{level}/ssd:ParameterBindings/ssd:ParameterBinding",
                             namespaces=_NS):
        prefix = binding.get("prefix", "")
        for p in binding.xpath(_INLINE, namespaces=_NS):
            name = prefix + p.get("name")
            if name.startswith(qualifier):
                found.append((p, name[len(qualifier):]))
    return found


def _rewrite(ssd: etree._ElementTree, component: str, source: str, types: Mapping[str, str],
             starts: Mapping[str, str | None]) -> list[str]:
    """Drop the fixed parameters of ``component`` from the SSD; the others get the
    native FMU's start values (the ``--set`` values, and gains designed at export).
    Return the names dropped."""
    fixed = []
    for parameter, name in _bound(ssd, component):
        start = starts.get(name)
        if name in types and fixed_at_export(name, types[name]):
            parameter.getparent().remove(parameter)
            fixed.append(name)
        elif start is not None:
            parameter[0].set("value", start)
    node = ssd.xpath("/ssd:SystemStructureDescription/ssd:System/ssd:Elements/"
                     "ssd:Component[@name=$name]", name=component, namespaces=_NS)[0]
    node.set("source", source)
    return fixed


def export_system(target: str, output: Path | str,
                  overrides: Mapping[tuple[str, str], Any] | None = None,
                  build_dir: Path | str | None = None) -> ExportReport:
    """Export every component of ``target`` natively and pack the system as an SSP.

    Parameters
    ----------
    target : str
        A scenario name, an ``.ssd`` or an ``.ssp`` (also one written by
        this function: it exports again to the same FMUs).
    output : path
        The ``.ssp`` to write.
    overrides : mapping, optional
        ``(component, variable) -> value``, as ``--set`` gives them; for a
        native component also a value it holds as a constant.
    build_dir : path, optional
        Where our Python FMUs are built on demand (their model descriptions
        are the native ones' templates).

    Returns
    -------
    ExportReport

    Raises
    ------
    ExportError
        One line: a component that is not one of our FMUs, a parameter the
        law refuses, a form that cannot be exported, a failed C build, an
        external ``.ssv`` file.
    """
    overrides = dict(overrides or {})
    output = Path(output)
    report = ExportReport(output)
    kwargs = {} if build_dir is None else {"build_dir": build_dir}
    with open_target(target, **kwargs) as opened, \
            tempfile.TemporaryDirectory(prefix="pathfollow-export-") as tmp:
        check_target(opened, for_master=False)
        stage = Path(tmp)
        ssd = etree.parse(str(opened.system.file))
        _refuse_external(ssd)
        components = opened.system.components
        plans = []
        for component in components:
            md = read_model_description(str(opened.fmus[component.name]), validate=False)
            if md.modelName not in registry.model_names():
                raise ExportError(f"component '{component.name}': {md.modelName} is not one "
                                  "of pathfollow's FMUs; only ours export natively")
            types = parameter_types(md.modelName, build_dir)
            # A native FMU's fixed parameters: constants of the same names.
            constants = {v.name: v.type for v in md.modelVariables
                         if v.variability == "constant" and v.name in types}
            plans.append((component.name, md.modelName, types, constants))
        # --set of such a constant is a value to derive the law for, not a start value.
        rederive = {key: value for key, value in overrides.items()
                    if any(key[0] == name and key[1] in constants
                           for name, _, _, constants in plans)}
        rest = {key: value for key, value in overrides.items() if key not in rederive}
        fmus: dict[str, Path] = {}
        for (name, model, types, constants), stem in zip(
                plans, plain_names([c.name for c in components])):
            values = component_parameters(opened, name, rest)
            for c, variable in rest:
                if c == name and variable not in types:  # an input: it would be lost
                    raise ExportError(f"--set {c}.{variable}: not a parameter of {model}; an "
                                      "export writes parameter values only")
            values.update({variable: convert_value(value, constants[variable],
                                                   f"--set {name}.{variable}")
                           for (c, variable), value in rederive.items() if c == name})
            values = {key: value for key, value in values.items() if key in types}
            started = time.perf_counter()
            try:
                path = export_fmu(model, values, stage / "resources" / f"{stem}.fmu",
                                  build_dir=build_dir)
            except ExportError as error:  # which component it is, for a system of several
                raise ExportError(f"component '{name}': {error}") from None
            report.seconds[name] = time.perf_counter() - started
            native = read_model_description(str(path), validate=False)
            starts = {v.name: v.start for v in native.modelVariables
                      if v.causality == "parameter"}
            source = f"resources/{stem}.fmu"
            dropped = _rewrite(ssd, name, source, types, starts)
            given = set(dropped) | set(constants) | {v for c, v in overrides if c == name}
            report.fixed[name] = [v for v in types if v in given
                                  and fixed_at_export(v, types[v])]
            report.resources[name] = source
            fmus[f"{stem}.fmu"] = path
        ssd_path = stage / "SystemStructure.ssd"
        ssd.write(str(ssd_path), xml_declaration=True, encoding="UTF-8")
        pack(ssd_path, fmus, output)
    return report
