"""Fixed-speed TFL of the car-like robot (thesis 3.6) as an FMI 2.0 co-simulation FMU.

pythonfmu loads this script by its module name, which is unique across
our FMUs (two FMUs whose scripts share a name cannot load in one process).
"""
from fmus.adapter import ControllerSlave
from controllers.tfl import CarTFL as _Law


class CarTFL(ControllerSlave):
    law = _Law
