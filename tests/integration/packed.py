"""One packed scenario and its runs in every engine, shared by the interop tests.

``test_interop.py`` (fixed-speed laws) and ``test_dtfl_interop.py`` (dynamic
laws) compare the same four engines on packed scenarios: our master in
``jacobi`` mode, ecos, libcosim and fmpy's ``simulate_ssp``. Each run is
computed once, on demand, at the step :data:`H`.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path as FilePath
from typing import Any, Callable

import numpy as np

from pathfollow.controllers.paths import Path
from pathfollow.fmus.registry import plants
from pathfollow.scenarios import component_parameters, controller_path, open_target
from pathfollow.ssp.master import RunOptions, SimulationResult, simulate
from pathfollow.ssp.packing import pack
from support import Table, run_ecos
from interop import run_libcosim, run_simulate_ssp

H = 0.01
"""The communication step of every engine's run."""

PLANTS = plants()


@dataclass
class PackedScenario:
    """One packed scenario and its runs (each computed once, on demand)."""

    name: str
    ssp: FilePath
    folder: FilePath
    fmu_dir: FilePath
    stop_time: float
    plant_params: dict[str, Any]
    law_params: dict[str, Any]
    plant_model: str
    law_model: str
    path: Path
    _ours: SimulationResult | None = None
    _ecos: Table | None = None
    _fmpy: np.ndarray | None = None
    _libcosim: Table | None = None

    @property
    def steps(self) -> int:
        return round(self.stop_time / H)

    @property
    def ours(self) -> SimulationResult:
        if self._ours is None:
            with open_target(str(self.ssp), self.fmu_dir) as target:
                self._ours = simulate(target.system, target.fmus,
                                      RunOptions(step_size=H, mode="jacobi"))
            assert self._ours.error is None, self._ours.error
            assert len(self._ours.rows) == self.steps + 1
        return self._ours

    @property
    def ecos(self) -> Table:
        if self._ecos is None:
            self._ecos = run_ecos(self.ssp, self.ours.columns, self.steps, H, self.folder)
        return self._ecos

    @property
    def fmpy(self) -> np.ndarray:
        if self._fmpy is None:
            self._fmpy = run_simulate_ssp(self.ssp, self.steps, H)
        return self._fmpy

    @property
    def libcosim(self) -> Table:
        if self._libcosim is None:
            self._libcosim = Table(*run_libcosim(self.ssp, self.ours.columns, self.steps, H,
                                                 self.folder))
        return self._libcosim

    @property
    def plant_states(self) -> tuple[str, ...]:
        return PLANTS[self.plant_model].states

    @property
    def plant_columns(self) -> list[str]:
        return [f"plant.{s}" for s in (*self.plant_states, "px", "py")]

    @property
    def controller_columns(self) -> list[str]:
        return [c for c in self.ours.columns if c.startswith("controller.")]


def packed_scenarios(fmu_dir: FilePath, tmp_path_factory,
                     kind: type[PackedScenario] = PackedScenario
                     ) -> Callable[[str], PackedScenario]:
    """Scenario name -> ``kind``, packed into a pytest folder once (a fixture's body)."""
    cache: dict[str, PackedScenario] = {}

    def get(name: str) -> PackedScenario:
        if name not in cache:
            folder = tmp_path_factory.mktemp(name)
            with open_target(name, fmu_dir) as target:
                ssp = pack(target.system.file, target.resources, folder / f"{name}.ssp")
                models = {c.name: FilePath(c.source).stem for c in target.system.components}
                cache[name] = kind(
                    name=name, ssp=ssp, folder=folder, fmu_dir=fmu_dir,
                    stop_time=target.system.default_experiment.stop_time,
                    plant_params=component_parameters(target, "plant"),
                    law_params=component_parameters(target, "controller"),
                    plant_model=models["plant"], law_model=models["controller"],
                    path=controller_path(target))
        return cache[name]

    return get
