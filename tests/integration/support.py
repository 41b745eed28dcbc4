"""Helpers for the integration tests: run scenarios, closed-loop references."""
from __future__ import annotations

import math
import os
import re
import subprocess
from dataclasses import dataclass
from pathlib import Path as FilePath
from typing import Any

import numpy as np
import pytest

from pathfollow.studies.closed_loop import continuous_loop
from pathfollow.controllers.law import ControlLaw
from pathfollow.controllers.paths import Path, PathSpec
import interop
from pathfollow.plants.model import PlantModel
from pathfollow.ssp.master import RunOptions, SimulationResult, simulate
from pathfollow.results import path_distance
from pathfollow.scenarios import component_parameters, controller_path, open_target


# The unit circle as the controller's path, for the car scenarios' --set.
CIRCLE_FOR_CAR = {("controller", "path_x"): "cos(l)", ("controller", "path_y"): "sin(l)",
                  ("controller", "path_implicit"): "x**2 + y**2 - 1",
                  ("controller", "path_l0"): "0", ("controller", "path_l1"): repr(2 * math.pi),
                  ("controller", "path_closed"): "true"}


def start(**values: float) -> dict:
    """Overrides of the plant's initial states, ``start(x0=1.0, ...)``."""
    return {("plant", name): repr(value) for name, value in values.items()}


def run(name: str, fmu_dir: FilePath, **options: Any) -> tuple[SimulationResult, Any]:
    """Run a scenario with our master; return the result and its path."""
    overrides = options.pop("overrides", {})
    with open_target(name, fmu_dir) as target:
        result = simulate(target.system, target.fmus, RunOptions(overrides=overrides, **options))
        path = controller_path(target, overrides)
    return result, path


def distances(result: SimulationResult, path) -> np.ndarray:
    """Distance of the output point to the path at every row."""
    return path_distance(path, result.column("plant.px"), result.column("plant.py"))


def scenario_setup(name: str, fmu_dir: FilePath, overrides=None) -> tuple[dict, dict]:
    """Return the plant and controller parameters a scenario runs with."""
    with open_target(name, fmu_dir) as target:
        return (component_parameters(target, "plant", overrides),
                component_parameters(target, "controller", overrides))


def closed_loop_reference(plant: PlantModel, law_class: type[ControlLaw], plant_params: dict,
                          law_params: dict, times: np.ndarray) -> np.ndarray:
    """Integrate plant and law as one continuous system with ``solve_ivp``.

    The law is applied continuously (no sampling), so this is the limit the
    co-simulation must approach as the communication step shrinks
    (:func:`pathfollow.studies.closed_loop.continuous_loop`, DOP853 at rtol 1e-11).

    Returns
    -------
    ndarray, shape (len(times), n)
        Plant state at ``times``.
    """
    x0 = [plant_params[f"{s}0"] for s in plant.states]
    physical = {p.name: plant_params[p.name] for p in plant.parameters}
    states = continuous_loop(plant, physical, x0, law_class(law_params), times, rtol=1e-11)
    return states[:, :len(plant.states)]


# -- other SSP engines (ecos, fmpy's simulate_ssp) ----------------------------


ECOSPY_MISSING = ("ecospy is not importable ({error}); it needs Debian's libtbb12 "
                  "(apt-get install libtbb12) and the test extra (pip install -e '.[test]')")

# The controller FMUs' default path, which simulate_ssp cannot change (it
# cannot set String parameters).
UNIT_CIRCLE = Path(PathSpec(x="cos(l)", y="sin(l)", implicit="x**2 + y**2 - 1",
                            l0=0.0, l1=2 * math.pi, closed=True))


@dataclass
class Table:
    """Recorded rows of one engine, columns named ``component.variable``."""

    columns: list[str]
    rows: np.ndarray

    def column(self, name: str) -> np.ndarray:
        return self.rows[:, self.columns.index(name)]


def ecos_class():
    """Return ``ecospy.EcosSimulation``; without it, skip with the reason, or fail under CI.

    A newcomer's ``pytest`` on a machine without Debian's libtbb12 skips the
    ecos tests and says which package is missing; CI (``CI=true``), whose
    ``.ci/run`` installs it, fails instead, so the interoperability tests
    never go silently missing there.
    """
    try:
        from ecospy import EcosSimulation
    except Exception as error:  # noqa: BLE001 - ImportError or a broken native library
        reason = ECOSPY_MISSING.format(error=f"{type(error).__name__}: {error}")
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(reason, pytrace=False)
        pytest.skip(reason)
    return EcosSimulation


def run_ecos(ssp, columns, steps: int, h: float, tmp, parameter_set: str | None = "scenario"
             ) -> Table:
    """Run an .ssp in ecos (row 0 after init); fail, never skip, without ecospy."""
    ecos_class()
    names, rows = interop.run_ecos(ssp, columns, steps, h, tmp, parameter_set)
    return Table(names, rows)


class LogStatuses:
    """A :mod:`pathfollow.ssp.fmi_logger` sink that keeps each message's status."""

    def __init__(self) -> None:
        self.statuses: list[int] = []

    def record(self, status: int, category: bytes | None, message: bytes | None) -> None:
        self.statuses.append(status)


@pytest.fixture
def place(tmp_path):
    """``(work folder, scratch TMPDIR)``; the scratch must be empty at the end."""
    work, scratch = tmp_path / "work", tmp_path / "tmp"
    work.mkdir()
    scratch.mkdir()
    yield work, scratch
    assert list(scratch.iterdir()) == []


def one_line(done: subprocess.CompletedProcess, status: int, names: str) -> str:
    """The stderr of a refused command: one line, naming ``names`` (a regex)."""
    assert done.returncode == status, (done.returncode, done.stdout, done.stderr)
    lines = [l for l in done.stderr.splitlines() if not l.startswith("[warning]")]
    assert len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    assert re.search(names, lines[0]), lines[0]
    return lines[0]


# -- 1. outputs onto devices, FIFOs and links -----------------------------------------
