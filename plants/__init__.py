"""Kinematic plant models: pure dynamics and output maps (thesis 2.1, 3.1, 4.1)."""
from .car import CAR
from .integrate import step_held
from .model import Parameter, PlantModel, PlantParameterError
from .trailer import TRAILER
from .unicycle import UNICYCLE

__all__ = ["CAR", "Parameter", "PlantModel", "PlantParameterError", "TRAILER",
           "UNICYCLE", "step_held"]
