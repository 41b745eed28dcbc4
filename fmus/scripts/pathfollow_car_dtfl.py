"""Dynamic TFL of the car-like robot (thesis 3.2-3.5, Algorithm 1) as an FMI 2.0 co-simulation FMU.

pythonfmu loads this script by its module name, which is unique across
our FMUs (two FMUs whose scripts share a name cannot load in one process).
"""
from fmus.adapter import ControllerSlave
from controllers.dtfl import CarDTFL as _Law


class CarDTFL(ControllerSlave):
    law = _Law

    # pythonfmu 0.7 crashes the host at the second instantiation in a
    # process unless the slave class defines a method in this very script
    # (a base class from another module is not enough). Keep this.
    def do_step(self, current_time: float, step_size: float) -> bool:
        return super().do_step(current_time, step_size)
