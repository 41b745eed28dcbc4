"""``pathfollow export``: a system with native FMUs, packed as an SSP.

For every component of a scenario, ``.ssd`` or ``.ssp`` (each must be one of
our FMUs), the native FMU is exported with the component's parameter values
(:func:`~pathfollow.fmus.native.export.export_fmu`), and the system is packed
with those FMUs: the same wiring, the same parameter set, less the
parameters fixed at export (they are constants of the native FMUs, so a
master must not set them) and with the ``--set`` values written in.
"""
from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from lxml import etree

from .fmus import registry
from .fmus.native.export import ExportError, export_fmu, fixed_at_export
from .scenarios import check_target, component_parameters, open_target
from .ssp.packing import pack

__all__ = ["ExportError", "ExportReport", "export_system"]

_SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
_SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"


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
        Component name -> the parameters fixed at export.
    """

    output: Path
    seconds: dict[str, float] = field(default_factory=dict)
    fixed: dict[str, list[str]] = field(default_factory=dict)


def _parameter_values(ssd: etree._Element, component: str) -> list[etree._Element]:
    """The inline ``ssv:Parameter`` elements of a component."""
    found = ssd.xpath(f"//ssd:Component[@name=$name]//ssv:Parameter",
                      name=component, namespaces={"ssd": _SSD, "ssv": _SSV})
    external = ssd.xpath("//ssd:Component[@name=$name]/ssd:ParameterBindings/"
                         "ssd:ParameterBinding[@source]", name=component,
                         namespaces={"ssd": _SSD})
    if external:
        raise ExportError(f"component '{component}': parameter values in an external .ssv "
                          "file cannot be rewritten for the native FMUs; inline them")
    return found


def _rewrite(ssd: etree._Element, component: str, model: str, types: Mapping[str, str],
             starts: Mapping[str, str]) -> list[str]:
    """Drop the fixed parameters of ``component`` from the SSD; the others get the
    native FMU's start values (the ``--set`` values, and gains designed at export)."""
    fixed = []
    for parameter in _parameter_values(ssd, component):
        name = parameter.get("name")
        if name in types and fixed_at_export(name, types[name]):
            parameter.getparent().remove(parameter)
            fixed.append(name)
        elif starts.get(name) is not None:
            parameter[0].set("value", starts[name])
    component_node = ssd.xpath("//ssd:Component[@name=$name]", name=component,
                               namespaces={"ssd": _SSD})[0]
    component_node.set("source", f"resources/{model}.fmu")
    return fixed


def export_system(target: str, output: Path | str,
                  overrides: Mapping[tuple[str, str], Any] | None = None,
                  build_dir: Path | str | None = None) -> ExportReport:
    """Export every component of ``target`` natively and pack the system as an SSP.

    Parameters
    ----------
    target : str
        A scenario name, an ``.ssd`` or an ``.ssp``.
    output : path
        The ``.ssp`` to write.
    overrides : mapping, optional
        ``(component, variable) -> value``, as ``--set`` gives them.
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
        law refuses, a form that cannot be exported, a failed C build.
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
        fmus: dict[str, Path] = {}
        from fmpy import read_model_description

        for component in opened.system.components:
            md = read_model_description(str(opened.fmus[component.name]), validate=False)
            if md.modelName not in registry.model_names():
                raise ExportError(f"component '{component.name}': {md.modelName} is not one "
                                  "of pathfollow's FMUs; only ours export natively")
            types = {v.name: v.type for v in md.modelVariables if v.causality == "parameter"}
            values = component_parameters(opened, component.name, overrides)
            values = {name: value for name, value in values.items() if name in types}
            started = time.perf_counter()
            path = export_fmu(md.modelName, values, stage / f"{md.modelName}.fmu")
            report.seconds[component.name] = time.perf_counter() - started
            native = read_model_description(str(path), validate=False)
            starts = {v.name: v.start for v in native.modelVariables
                      if v.causality == "parameter"}
            fixed = _rewrite(ssd, component.name, md.modelName, types, starts)
            fixed += [v for (c, v), _ in overrides.items() if c == component.name
                      and v in types and fixed_at_export(v, types[v]) and v not in fixed]
            report.fixed[component.name] = fixed
            fmus[f"{md.modelName}.fmu"] = path
        ssd_path = stage / "SystemStructure.ssd"
        ssd.write(str(ssd_path), xml_declaration=True, encoding="UTF-8")
        pack(ssd_path, fmus, output)
    return report
