"""Resolve what ``pathfollow`` runs: scenario names, ``.ssd`` and ``.ssp`` files.

A scenario is an ``.ssd`` file in this folder. Its components reference
``resources/<Model>.fmu``; when no such file sits next to the SSD, the FMU
of that model name is taken from the build folder and built on demand
(missing or stale). An ``.ssp`` archive carries its own FMUs.
"""
from __future__ import annotations

import contextlib
from dataclasses import dataclass
from pathlib import Path as FilePath
from typing import Any, Iterator, Mapping

from fmpy import read_model_description
from lxml import etree

import sympy

from . import ssp
from .controllers.law import ControlLaw
from .controllers.expressions import parse_expression
from .controllers.paths import Path, PathSpec
from .fmus import registry
from .fmus.build import DEFAULT_BUILD_DIR, ensure_built

from .ssp.description import SystemDescription
from .ssp.errors import SystemDescriptionError
from .ssp.master import convert_value
from .ssp.reader import open_system

__all__ = ["SCENARIO_DIR", "Target", "scenario_names", "scenario_summary", "open_target",
           "component_parameters", "controller_path", "controller_speed_ref", "preflight"]

SCENARIO_DIR = FilePath(ssp.__file__).resolve().parent
"""The folder of the scenario ``.ssd`` files."""


def scenario_names() -> list[str]:
    """Return the names of the shipped scenarios, sorted."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.ssd"))


def scenario_summary(name: str) -> str:
    """Return the one-line description of a scenario (its SSD ``description``)."""
    root = etree.parse(str(SCENARIO_DIR / f"{name}.ssd"),
                       etree.XMLParser(resolve_entities=False, no_network=True)).getroot()
    return " ".join(root.get("description", "").split())


@dataclass(frozen=True)
class Target:
    """A system ready to run or pack.

    Attributes
    ----------
    system : SystemDescription
        The parsed description.
    fmus : dict
        Component name -> FMU file.
    resources : dict
        Archive name (``Unicycle.fmu``) -> FMU file, for packing.
    """

    system: SystemDescription
    fmus: dict[str, FilePath]
    resources: dict[str, FilePath]


def _resolve_fmus(system: SystemDescription, build_dir: FilePath, archive: bool) -> Target:
    fmus: dict[str, FilePath] = {}
    resources: dict[str, FilePath] = {}
    for component in system.components:
        source = component.source
        local = system.resolve(source)
        if local.is_file():
            path = local
        elif archive:  # an .ssp is self-contained: never substitute our own build
            raise SystemDescriptionError(f"component '{component.name}': the archive has no "
                                         f"'{source}'", file=system.file)
        else:
            model = FilePath(source).stem
            if not source.startswith("resources/") or model not in registry.model_names():
                raise SystemDescriptionError(f"component '{component.name}': FMU '{source}' "
                                             "not found", file=system.file)
            path = ensure_built([model], build_dir)[model]
        fmus[component.name] = path
        resources[FilePath(source).name] = path
    return Target(system, fmus, resources)


@contextlib.contextmanager
def open_target(target: str, build_dir: FilePath | str = DEFAULT_BUILD_DIR) -> Iterator[Target]:
    """Open a scenario name, an ``.ssd`` file or an ``.ssp`` archive.

    Parameters
    ----------
    target : str
        Scenario name (stem of an ``.ssd`` in :data:`SCENARIO_DIR`) or file.
    build_dir : path
        Where our FMUs are built on demand.

    Yields
    ------
    Target
    """
    path = FilePath(target)
    if path.suffix.lower() not in (".ssd", ".ssp"):
        if target not in scenario_names():
            raise SystemDescriptionError(f"'{target}' is neither a scenario "
                                         f"({', '.join(scenario_names())}) nor an .ssd/.ssp file")
        path = SCENARIO_DIR / f"{target}.ssd"
    elif not path.is_file():
        raise SystemDescriptionError("file not found", file=path)
    with open_system(path) as system:
        yield _resolve_fmus(system, FilePath(build_dir), path.suffix.lower() == ".ssp")


def component_parameters(target: Target, component: str,
                         overrides: Mapping[tuple[str, str], Any] | None = None,
                         parameter_set: str | None = None) -> dict[str, Any]:
    """Return a component's parameter values as the run will see them.

    Start values of the FMU, then the SSD's bindings, then overrides.
    """
    md = read_model_description(str(target.fmus[component]), validate=False)
    types = {v.name: v.type for v in md.modelVariables}
    values: dict[str, Any] = {}
    for v in md.modelVariables:
        if v.causality == "parameter" and v.start is not None:
            values[v.name] = convert_value(v.start, v.type, f"{component}.{v.name}")
    for name, param in target.system.parameters_for(component, parameter_set).items():
        values[name] = param.value
    for (comp, name), value in (overrides or {}).items():
        if comp == component and name in types:
            values[name] = convert_value(value, types[name], f"--set {comp}.{name}") \
                if isinstance(value, str) else value
    return values


def controller_path(target: Target, overrides: Mapping[tuple[str, str], Any] | None = None,
                    parameter_set: str | None = None) -> Path | None:
    """Return the path the ``controller`` component follows, if it has one."""
    if "controller" not in target.fmus:
        return None
    p = component_parameters(target, "controller", overrides, parameter_set)
    if "path_x" not in p:
        return None
    return Path(PathSpec(x=p["path_x"], y=p["path_y"], implicit=p.get("path_implicit", ""),
                         l0=float(p["path_l0"]), l1=float(p["path_l1"]),
                         closed=bool(p["path_closed"])))


def controller_speed_ref(target: Target, overrides: Mapping[tuple[str, str], Any] | None = None,
                         parameter_set: str | None = None):
    """Return ``speed_ref(t, eta1)`` of the ``controller``, vectorized, or None."""
    if "controller" not in target.fmus:
        return None
    p = component_parameters(target, "controller", overrides, parameter_set)
    if "speed_ref" not in p:
        return None
    t, eta1 = sympy.Symbol("t", real=True), sympy.Symbol("eta1", real=True)
    expr = parse_expression(str(p["speed_ref"]), ["t", "eta1"], what="speed_ref")
    return sympy.lambdify([t, eta1], expr, modules="numpy")


def preflight(target: Target, overrides: Mapping[tuple[str, str], Any] | None = None,
              parameter_set: str | None = None) -> dict[str, ControlLaw]:
    """Check the parameters of our FMUs in-process, before any FMU starts.

    A bad value (an expression that does not parse, gains that do not
    stabilize, a negative wheelbase) is bad input, reported in one line;
    inside the FMU it would only surface as a failed first step.

    Returns
    -------
    dict
        Component name -> the law built from its parameters, for the
        components that run one of our control laws.
    """
    laws: dict[str, ControlLaw] = {}
    for name, fmu in target.fmus.items():
        model = read_model_description(str(fmu), validate=False).modelName
        if model not in registry.model_names():
            continue  # not ours: the FMU checks its own parameters
        params = component_parameters(target, name, overrides, parameter_set)
        ours = registry.entry(model)
        if ours.kind == "plant":
            ours.load().check_params(params)
        else:
            laws[name] = ours.load()(params)
    return laws
