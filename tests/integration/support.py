"""Helpers for the integration tests: run scenarios, closed-loop references."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from controllers.law import ControlLaw
from plants.model import PlantModel
from ssp.master import RunOptions, SimulationResult, simulate
from ssp.results import path_distance
from ssp.scenarios import component_parameters, controller_path, open_target


def run(name: str, fmu_dir: Path, **options: Any) -> tuple[SimulationResult, Any]:
    """Run a scenario with our master; return the result and its path."""
    overrides = options.pop("overrides", {})
    with open_target(name, fmu_dir) as target:
        result = simulate(target.system, target.fmus, RunOptions(overrides=overrides, **options))
        path = controller_path(target, overrides)
    return result, path


def distances(result: SimulationResult, path) -> np.ndarray:
    """Distance of the output point to the path at every row."""
    return path_distance(path, result.column("plant.px"), result.column("plant.py"))


def scenario_setup(name: str, fmu_dir: Path, overrides=None) -> tuple[dict, dict]:
    """Return the plant and controller parameters a scenario runs with."""
    with open_target(name, fmu_dir) as target:
        return (component_parameters(target, "plant", overrides),
                component_parameters(target, "controller", overrides))


def closed_loop_reference(plant: PlantModel, law_class: type[ControlLaw], plant_params: dict,
                          law_params: dict, times: np.ndarray) -> np.ndarray:
    """Integrate plant and law as one continuous system with ``solve_ivp``.

    The law is applied continuously (no sampling), so this is the limit the
    co-simulation must approach as the communication step shrinks.

    Returns
    -------
    ndarray, shape (len(times), n)
        Plant state at ``times``.
    """
    law = law_class(law_params)
    physical = {p.name: plant_params[p.name] for p in plant.parameters}
    x0 = [plant_params[f"{s}0"] for s in plant.states]

    def rhs(t, x):
        values = law.evaluate(t, x).values
        return plant.rhs(t, x, values[:2], physical)

    sol = solve_ivp(rhs, (times[0], times[-1]), x0, t_eval=times, method="DOP853",
                    rtol=1e-11, atol=1e-12)
    assert sol.success, sol.message
    return sol.y.T
