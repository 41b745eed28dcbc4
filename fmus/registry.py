"""The one list of FMUs this project builds: every plant and every control law.

Adding an FMU is one line here (plus the model or law it names). The FMU
scripts, the build list, the scenario resolution, the preflight checks and
the tests' parametrizations all come from :data:`FMUS`.

Module paths are relative to the package root, so the same registry serves
the installed ``pathfollow`` package and the versioned copy embedded in each
FMU (``pathfollow_rt_<id>``). Importing this module loads no model.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

if TYPE_CHECKING:  # pragma: no cover
    from ..controllers.law import ControlLaw
    from ..plants.model import PlantModel

__all__ = ["FmuEntry", "FMUS", "entry", "plants", "laws", "model_names"]

_ROOT = __name__.rsplit(".", 2)[0]  # "pathfollow", or the FMU's embedded copy


@dataclass(frozen=True)
class FmuEntry:
    """One FMU: its model name and where its plant model or control law lives.

    Attributes
    ----------
    model : str
        FMU model name (``Unicycle``, ``CarDTFL``, ...: the public names).
    kind : {"plant", "controller"}
        A :class:`~pathfollow.plants.model.PlantModel` or a
        :class:`~pathfollow.controllers.law.ControlLaw` subclass.
    module : str
        Module relative to the package root (``"controllers.dtfl"``).
    attribute : str
        Name of the model or law in that module.
    """

    model: str
    kind: Literal["plant", "controller"]
    module: str
    attribute: str

    def load(self) -> Any:
        """Import and return the plant model or law class."""
        return getattr(importlib.import_module(f"{_ROOT}.{self.module}"), self.attribute)


def _plant(model: str, module: str, attribute: str) -> FmuEntry:
    return FmuEntry(model, "plant", module, attribute)


def _law(model: str, module: str) -> FmuEntry:
    return FmuEntry(model, "controller", module, model)


FMUS: tuple[FmuEntry, ...] = (
    _plant("Unicycle", "plants.unicycle", "UNICYCLE"),
    _plant("Car", "plants.car", "CAR"),
    _plant("Trailer", "plants.trailer", "TRAILER"),
    _law("UnicycleTFL", "controllers.tfl"),
    _law("CarTFL", "controllers.tfl"),
    _law("UnicycleDTFL", "controllers.dtfl"),
    _law("CarDTFL", "controllers.dtfl"),
    _law("TrailerATFL", "controllers.atfl"),
    _law("TrailerADTFL", "controllers.atfl"),
    _law("UnicycleTracking", "controllers.tracking"),
    _law("UnicycleSlidingMode", "controllers.sliding_mode"),
    _law("CarPurePursuit", "controllers.pursuit"),
    _law("CarStanley", "controllers.pursuit"),
)
"""Every FMU of the project, plants first."""


def entry(model: str) -> FmuEntry:
    """Return the registry entry of a model name (KeyError naming the known ones)."""
    for e in FMUS:
        if e.model == model:
            return e
    raise KeyError(f"unknown FMU model '{model}' (known: {', '.join(model_names())})")


def model_names() -> list[str]:
    """Return every FMU model name, in registry order."""
    return [e.model for e in FMUS]


def plants() -> dict[str, "PlantModel"]:
    """Return the plant models by model name."""
    return {e.model: e.load() for e in FMUS if e.kind == "plant"}


def laws() -> dict[str, "type[ControlLaw]"]:
    """Return the control-law classes by model name."""
    return {e.model: e.load() for e in FMUS if e.kind == "controller"}
