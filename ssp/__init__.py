"""SSP 1.0 systems: parsing, validation, archives, and our fmpy-based master."""
from .archive import extracted, safe_extract
from .packing import pack
from .description import (Component, Connection, Connector, DefaultExperiment, Parameter,
                          ParameterBinding, ParameterSet, SystemDescription)
from .errors import ArchiveError, SimulationError, SystemDescriptionError
from .master import RunOptions, SimulationResult, simulate
from .reader import open_system, read_ssd
from .validation import FmuInterface, validate_system

__all__ = ["ArchiveError", "Component", "Connection", "Connector", "DefaultExperiment",
           "FmuInterface", "Parameter", "ParameterBinding", "ParameterSet", "RunOptions",
           "SimulationError", "SimulationResult", "SystemDescription",
           "SystemDescriptionError", "extracted", "open_system", "pack", "read_ssd",
           "safe_extract", "simulate", "validate_system"]
