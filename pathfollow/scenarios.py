"""Resolve what ``pathfollow`` runs: scenario names, ``.ssd`` and ``.ssp`` files.

A scenario is an ``.ssd`` file in this folder. Its components reference
``resources/<Model>.fmu``; when no such file sits next to the SSD, the FMU
of that model name is taken from the build folder and built on demand
(missing or stale). An ``.ssp`` archive carries its own FMUs.
"""
from __future__ import annotations

import contextlib
import zipfile
from dataclasses import dataclass
from pathlib import Path as FilePath
from typing import Any, Callable, Iterator, Mapping

import lxml.etree as etree  # pyright finds the compiled module in this form only
import numpy as np
import sympy
from fmpy import read_model_description

from . import ssp
from .controllers.expressions import parse_expression
from .controllers.errors import one_line
from .controllers.law import ControlLaw
from .controllers.path_setup import path_only
from .controllers.paths import Path
from .fmus import registry
from .fmus.build import ensure_built
from .ssp.description import SystemDescription
from .ssp.errors import SystemDescriptionError
from .ssp.reader import open_system
from .ssp.start_values import check_override_components, check_override_inputs, start_values
from .ssp.validation import read_interfaces, validate_system

__all__ = ["SCENARIO_DIR", "Target", "scenario_names", "scenario_summary", "open_target",
           "component_parameters", "controller_path", "controller_speed_ref", "speed_reference",
           "check_target", "preflight"]

SCENARIO_DIR = FilePath(ssp.__file__).resolve().parent
"""The folder of the scenario ``.ssd`` files."""


def scenario_names() -> list[str]:
    """Return the names of the shipped scenarios, sorted."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.ssd"))


def scenario_summary(name: str) -> str:
    """Return the one-line description of a scenario (its SSD ``description``)."""
    root = etree.parse(str(SCENARIO_DIR / f"{name}.ssd"),
                       etree.XMLParser(resolve_entities=False, no_network=True)).getroot()
    return one_line(root.get("description", ""))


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


MODEL_DESCRIPTION_MAX = 64 * 1024 * 1024
"""Largest ``modelDescription.xml`` read [bytes]: far above any real one, below a zip bomb."""


def _check_readable(path: FilePath, component: str, source: str,
                    system: SystemDescription) -> None:
    """Refuse an FMU whose model description cannot be read, in one line naming it.

    A text file renamed ``.fmu``, an empty file, a zip without
    ``modelDescription.xml`` or with malformed XML would otherwise surface
    as fmpy's traceback wherever the description is first read.
    """
    try:
        with zipfile.ZipFile(path) as archive:
            size = archive.getinfo("modelDescription.xml").file_size
        if size > MODEL_DESCRIPTION_MAX:
            raise ValueError(f"modelDescription.xml has {size} bytes")
        read_model_description(str(path), validate=False)
    except KeyError:
        reason = "it has no modelDescription.xml"
    except zipfile.BadZipFile:
        reason = "it is not a zip archive"
    except Exception as error:  # noqa: BLE001 - fmpy and lxml raise many kinds
        reason = one_line(str(error)) or type(error).__name__
    else:
        return
    raise SystemDescriptionError(f"component '{component}': FMU '{source}' cannot be read: "
                                 f"{reason}", file=system.file)


def _resolve_fmus(system: SystemDescription, build_dir: FilePath | str | None,
                  archive: bool) -> Target:
    fmus: dict[str, FilePath] = {}
    resources: dict[str, FilePath] = {}
    for component in system.components:
        source = component.source
        local = system.resolve(source)
        if local.is_file():
            path = local
            _check_readable(path, component.name, source, system)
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
def open_target(target: str, build_dir: FilePath | str | None = None) -> Iterator[Target]:
    """Open a scenario name, an ``.ssd`` file or an ``.ssp`` archive.

    Parameters
    ----------
    target : str
        Scenario name (stem of an ``.ssd`` in :data:`SCENARIO_DIR`) or file.
    build_dir : path, optional
        Where our FMUs are built on demand
        (:func:`pathfollow.fmus.build.build_dir` by default).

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
        yield _resolve_fmus(system, build_dir, path.suffix.lower() == ".ssp")


def component_parameters(target: Target, component: str,
                         overrides: Mapping[tuple[str, str], Any] | None = None,
                         parameter_set: str | None = None) -> dict[str, Any]:
    """Return a component's parameter values as the run will see them.

    Start values of the FMU, then the SSD's bindings, then overrides, by the
    master's own resolution (:func:`~pathfollow.ssp.start_values.start_values`),
    so an unknown name or a bad value is refused here as the run would.

    Parameters
    ----------
    target : Target
        The opened system.
    component : str
        Component name.
    overrides : mapping, optional
        ``(component, variable) -> value``, as ``--set`` gives them.
    parameter_set : str, optional
        The parameter set to apply; all bindings when None.

    Returns
    -------
    dict
        Variable name -> typed value.

    Raises
    ------
    SystemDescriptionError
        For an override of an unknown component or variable, or a bad value.
    """
    overrides = overrides or {}
    check_override_components(overrides, [c.name for c in target.system.components])
    check_override_inputs(overrides, target.system)
    md = read_model_description(str(target.fmus[component]), validate=False)
    variables = {v.name: v for v in md.modelVariables}
    return start_values(target.system, component, variables, parameter_set, overrides)


def _controller_params(target: Target, overrides, parameter_set) -> tuple[str, dict] | None:
    """The model name and parameters of our ``controller`` component, if any."""
    if "controller" not in target.fmus:
        return None
    model = read_model_description(str(target.fmus["controller"]), validate=False).modelName
    if model not in registry.model_names():
        return None
    return model, component_parameters(target, "controller", overrides, parameter_set)


def controller_path(target: Target, overrides: Mapping[tuple[str, str], Any] | None = None,
                    parameter_set: str | None = None,
                    laws: Mapping[str, ControlLaw] | None = None) -> Path | None:
    """Return the path the ``controller`` component follows, if it has one.

    Parameters
    ----------
    target : Target
        The opened system.
    overrides, parameter_set
        As for :func:`component_parameters`.
    laws : mapping, optional
        The laws :func:`preflight` built; their path is returned as is.

    Returns
    -------
    controllers.paths.Path or None
        None when the system has no path-following controller of ours.
    """
    if laws is not None and "controller" in laws:
        return getattr(laws["controller"], "path", None)
    found = _controller_params(target, overrides, parameter_set)
    if found is None or "path_x" not in found[1]:
        return None
    # The law's own construction of the curve; its implicit form is not needed here.
    return path_only(found[1], found[0])


def speed_reference(text: str) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """Compile a ``speed_ref`` expression for arrays: ``f(t, eta1)``.

    The law compiles the same text, parsed by the same
    :func:`~pathfollow.controllers.expressions.parse_expression`, for
    scalars; this one serves plots and tables of whole runs.

    Parameters
    ----------
    text : str
        The expression in ``t`` and ``eta1``.

    Returns
    -------
    callable
        ``f(t, eta1) -> ndarray`` of the broadcast shape of its arguments
        (also for a constant reference).

    Raises
    ------
    ExpressionError
        If the text is not an accepted expression.
    """
    expr = parse_expression(str(text), ["t", "eta1"], what="speed_ref")
    # The symbols parse_expression builds: same names, same assumptions.
    symbols = sympy.symbols("t eta1", real=True)
    compiled = sympy.lambdify(symbols, expr, modules="numpy")

    def reference(t: np.ndarray, eta1: np.ndarray) -> np.ndarray:
        shape = np.broadcast(t, eta1).shape
        return np.broadcast_to(np.asarray(compiled(t, eta1), dtype=float), shape)

    return reference


def controller_speed_ref(target: Target, overrides: Mapping[tuple[str, str], Any] | None = None,
                         parameter_set: str | None = None,
                         laws: Mapping[str, ControlLaw] | None = None):
    """Return ``speed_ref(t, eta1)`` of the ``controller``, vectorized, or None.

    Parameters
    ----------
    target : Target
        The opened system.
    overrides, parameter_set
        As for :func:`component_parameters`.
    laws : mapping, optional
        The laws :func:`preflight` built; the reference is then the text the
        law was built with.

    Returns
    -------
    callable or None
        :func:`speed_reference` of the controller's ``speed_ref``; None when
        it has none.
    """
    if laws is not None and "controller" in laws:
        params = laws["controller"].params
    else:
        found = _controller_params(target, overrides, parameter_set)
        if found is None:
            return None
        params = found[1]
    if "speed_ref" not in params:
        return None
    return speed_reference(params["speed_ref"])


def check_target(target: Target, for_master: bool = True) -> None:
    """Refuse a system that does not validate, with its first problem.

    Run before anything reads parameters: a duplicate component name, say,
    would otherwise be reported as whatever it breaks first.

    Parameters
    ----------
    target : Target
        The opened system.
    for_master : bool
        Also what our master needs to run it (True: ``run``, as ``validate``
        checks); False: SSP 1.0 alone (``pack``).

    Raises
    ------
    SystemDescriptionError
        The first problem of :func:`~pathfollow.ssp.validation.validate_system`
        and how many more there are.
    """
    interfaces = read_interfaces(target.system, target.fmus)
    problems = validate_system(target.system, interfaces, for_master=for_master)
    if problems:
        more = f" (and {len(problems) - 1} more problems)" if len(problems) > 1 else ""
        raise SystemDescriptionError(problems[0] + more)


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
    check_target(target)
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
