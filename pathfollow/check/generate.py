"""Write the reference cases (``pathfollow check --regenerate``).

Plants: the states under the case's held inputs from the kinematic models
written out here once more (thesis 2.1, 3.1, 4.1), in closed form where the
case has one, else with scipy's ``solve_ivp`` (DOP853, rtol = atol = 1e-12)
from one communication point to the next, the input held as the FMU holds
it. Controllers: the scenario run in our master (Jacobi), the plant outputs
wired to the controller's inputs as the input table, the controller's
outputs as the reference. Every new case is checked on our built FMU
before it replaces the old one; a case that fails, or a singular case
whose policy never acted, is not written.
"""
from __future__ import annotations

import math
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np
from fmpy import read_model_description
from scipy.integrate import solve_ivp

from ..fmus.build import ensure_built
from ..ssp.archive import extracted
from ..ssp.master import RunOptions, simulate
from ..ssp.start_values import bound_values
from ..scenarios import open_target
from .cases import CASES, ControllerCase, PlantCase
from .layout import read_case, write_case
from .verify import Outcome, check_case, FMUS_CASES

__all__ = ["GenerationError", "Generated", "regenerate", "plant_reference", "time_grid"]

COMMAND = "pathfollow check --regenerate"


class GenerationError(RuntimeError):
    """A case that could not be made, or that our own FMU does not pass."""


@dataclass(frozen=True)
class Generated:
    """One case written: where, and how our FMU did on it."""

    folder: Path
    outcome: Outcome

    def line(self) -> str:
        return f"wrote {self.folder}: {self.outcome.line()}"


def time_grid(stop_time: float, step_size: float) -> np.ndarray:
    """The communication points ``0, h, ..., stop`` as the master and fmpy compute them."""
    steps = round(stop_time / step_size)
    return np.arange(steps + 1) * step_size


# -- plant references ---------------------------------------------------------

def _rates(model: str, p: Mapping[str, float]) -> Callable[[np.ndarray, float, float], list]:
    if model == "Unicycle":
        return lambda x, v, w: [v * math.cos(x[2]), v * math.sin(x[2]), w]
    if model == "Car":
        return lambda x, v, w: [v * math.cos(x[2]), v * math.sin(x[2]),
                                v * math.tan(x[3]) / p["wheelbase"], w]
    if model == "Trailer":
        return lambda x, v, w: [v * math.cos(x[2]), v * math.sin(x[2]),
                                v * math.tan(x[3]) / p["wheelbase"], w,
                                v * math.sin(x[2] - x[4]) / p["hitch_length"]]
    raise GenerationError(f"no reference model for plant '{model}'")


_STATES = {"Unicycle": ("x", "y", "theta"), "Car": ("x", "y", "theta", "phi"),
           "Trailer": ("x", "y", "theta", "phi", "theta_trailer")}


def _outputs(model: str, states: np.ndarray, p: Mapping[str, float]) -> dict[str, np.ndarray]:
    out = {name: states[:, k] for k, name in enumerate(_STATES[model])}
    if model == "Trailer":  # the trailer axle (4.2)
        d1 = p["hitch_length"]
        out["px"] = out["x"] - d1 * np.cos(out["theta_trailer"])
        out["py"] = out["y"] - d1 * np.sin(out["theta_trailer"])
    else:
        out["px"], out["py"] = out["x"], out["y"]
    return out


def _closed_form(case: PlantCase, t: np.ndarray, v: float, w: float) -> np.ndarray:
    p = case.start_values
    x0, y0, th0 = p["x0"], p["y0"], p["theta0"]
    if case.model == "Trailer":  # straight ahead, theta = phi = 0
        if not (w == 0 and th0 == 0 and p["phi0"] == 0):
            raise GenerationError(f"{case.model}/{case.name}: the closed form is for "
                                  "driving straight")
        x5 = 2 * np.arctan(math.tan(p["theta_trailer0"] / 2) * np.exp(-v * t / p["hitch_length"]))
        zero = np.zeros_like(t)
        return np.column_stack([x0 + v * t, y0 + zero, zero, zero, x5])
    turn = w if case.model == "Unicycle" else v * math.tan(p["phi0"]) / p["wheelbase"]
    if case.model == "Car" and w != 0:
        raise GenerationError(f"{case.model}/{case.name}: the closed form needs omega = 0")
    theta = th0 + turn * t
    radius = v / turn
    columns = [x0 + radius * (np.sin(theta) - math.sin(th0)),
               y0 - radius * (np.cos(theta) - math.cos(th0)), theta]
    if case.model == "Car":
        columns.append(np.full_like(t, p["phi0"]))
    return np.column_stack(columns)


def plant_reference(case: PlantCase) -> tuple[np.ndarray, dict[str, np.ndarray],
                                              dict[str, np.ndarray]]:
    """Return the time grid, the input samples and the reference outputs of a plant case."""
    t = time_grid(case.stop_time, case.step_size)
    inputs = {k: np.asarray(v, dtype=float) for k, v in case.inputs(t).items()}
    p = case.start_values
    if case.reference == "closed form":
        if np.ptp(inputs["v"]) or np.ptp(inputs["omega"]):
            raise GenerationError(f"{case.model}/{case.name}: the closed form needs "
                                  "constant inputs")
        states = _closed_form(case, t, float(inputs["v"][0]), float(inputs["omega"][0]))
    else:
        rates = _rates(case.model, p)
        names = ("x0", "y0", "theta0", "phi0", "theta_trailer0")[:len(_STATES[case.model])]
        x = np.array([p[n] for n in names], dtype=float)
        states = [x]
        for k in range(len(t) - 1):  # the k-th samples held over [t_k, t_k+1]
            v, w = inputs["v"][k], inputs["omega"][k]
            sol = solve_ivp(lambda _, s: rates(s, v, w), (t[k], t[k + 1]), x,
                            method="DOP853", rtol=1e-12, atol=1e-12)
            x = sol.y[:, -1]
            states.append(x)
        states = np.array(states)
    return t, inputs, _outputs(case.model, states, p)


# -- controller references ----------------------------------------------------

def _overrides(case: ControllerCase) -> dict[tuple[str, str], str]:
    overrides = {}
    for name, value in case.overrides.items():
        component, variable = name.split(".", 1)  # "component.variable", as --set names it
        overrides[(component, variable)] = value
    return overrides


def controller_reference(case: ControllerCase, build_dir: Path | None = None
                         ) -> tuple[np.ndarray, dict, dict, dict]:
    """Return time, inputs, reference outputs and start values of a controller case."""
    overrides = _overrides(case)
    options = RunOptions(step_size=case.step_size, stop_time=case.stop_time, mode="jacobi",
                         overrides=overrides)
    with open_target(case.scenario, build_dir) as target:
        result = simulate(target.system, target.fmus, options)
        if result.error:
            raise GenerationError(f"{case.model}/{case.name}: the run of {case.scenario} "
                                  f"stopped: {result.error}")
        md = read_model_description(str(target.fmus["controller"]), validate=False)
        if md.modelName != case.model:
            raise GenerationError(f"{case.model}/{case.name}: {case.scenario}'s controller "
                                  f"is {md.modelName}")
        variables = {v.name: v for v in md.modelVariables}
        start = bound_values(target.system, "controller", variables, None, overrides)
        wiring = {c.end_connector: f"{c.start_element}.{c.start_connector}"
                  for c in target.system.connections
                  if c.end_element == "controller" and c.start_element}
    columns = {name: result.column(name) for name in result.columns}
    if case.pinned is not None and not case.pinned(columns):
        raise GenerationError(f"{case.model}/{case.name}: the run of {case.scenario} does "
                              f"not show what the case is for ({case.about})")
    inputs = {v.name: columns[wiring[v.name]] for v in md.modelVariables
              if v.causality == "input"}
    outputs = {v.name: columns[f"controller.{v.name}"] for v in md.modelVariables
               if v.causality == "output" and v.type == "Real"}
    return columns["time"], inputs, outputs, start


# -- writing --------------------------------------------------------------------

def _readme(case: PlantCase | ControllerCase) -> list[str]:
    lines = [f"{case.model}/{case.name}: {case.about}.", ""]
    if isinstance(case, PlantCase):
        how = ("in closed form" if case.reference == "closed form" else
               "with scipy solve_ivp (DOP853, rtol = atol = 1e-12) between communication points")
        lines.append(f"Reference: the kinematic model solved {how}, each input sample held "
                     "over its step.")
    else:
        sets = " ".join(f"--set {k}={v}" for k, v in case.overrides.items())
        lines.append(f"Recorded: pathfollow run {case.scenario} --master jacobi "
                     f"--step-size {case.step_size:g} --stop-time {case.stop_time:g}"
                     + (f" {sets}" if sets else "") + ": the plant outputs wired to the "
                     "controller are the inputs, the controller's outputs the reference.")
    lines += [f"Band: RelTol = {case.rel_tol:g} of each output's range either side, and at "
              f"least AbsTol = {case.abs_tol:g}.",
              f"Made by: {COMMAND} (pathfollow/check/cases.py).",
              "Check an FMU: pathfollow check MODEL.fmu [--cases DIR]."]
    return lines


def _make(case: PlantCase | ControllerCase, stage: Path, build_dir: Path | None) -> Path:
    if isinstance(case, PlantCase):
        t, inputs, outputs = plant_reference(case)
        start = dict(case.start_values)
    else:
        t, inputs, outputs, start = controller_reference(case, build_dir)
    return write_case(stage, case.model, case.name, start_values=start, time=t,
                      step_size=case.step_size, inputs=inputs, outputs=outputs,
                      rel_tol=case.rel_tol, abs_tol=case.abs_tol, readme=_readme(case))


def regenerate(root: Path = FMUS_CASES, models: Sequence[str] | None = None,
               build_dir: Path | None = None,
               progress: Callable[[Generated], None] | None = None) -> list[Generated]:
    """Write every case of the given models (all when None) under ``root``.

    Each model's folder is replaced whole once all its cases are made and
    our built FMU passes each of them.

    Raises
    ------
    GenerationError
        For a case that cannot be made or that our FMU fails; nothing of
        that model is replaced.
    """
    root = Path(root)
    wanted = list(dict.fromkeys(case.model for case in CASES))
    if models:
        unknown = sorted(set(models) - set(wanted))
        if unknown:
            raise GenerationError(f"no cases are defined for {', '.join(unknown)} "
                                  f"(models: {', '.join(wanted)})")
        wanted = [m for m in wanted if m in models]
    fmus = ensure_built(out_dir=build_dir)
    done: list[Generated] = []
    for model in wanted:
        with tempfile.TemporaryDirectory(prefix="cases-") as stage:
            md = read_model_description(str(fmus[model]), validate=False)
            made = []
            with extracted(fmus[model]) as folder:
                for case in (c for c in CASES if c.model == model):
                    written = _make(case, Path(stage), build_dir)
                    outcome = check_case(fmus[model], folder, md, read_case(written))
                    if outcome.status != "passed":
                        raise GenerationError(f"our {model}.fmu does not pass the new case: "
                                              f"{outcome.line()}")
                    made.append((case.name, outcome))
            target = root / model
            if target.exists():
                shutil.rmtree(target)
            shutil.copytree(Path(stage) / model, target)
        for name, outcome in made:
            done.append(Generated(target / name, outcome))
            if progress:
                progress(done[-1])
    return done
