"""Kinematic unicycle plant (thesis eq. 2.1) as an FMI 2.0 co-simulation FMU.

pythonfmu loads this script by its module name, which is unique across
our FMUs (two FMUs whose scripts share a name cannot load in one process).
"""
from fmus.adapter import PlantSlave
from plants import UNICYCLE


class Unicycle(PlantSlave):
    model = UNICYCLE
