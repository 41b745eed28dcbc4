"""Kinematic unicycle (thesis eq. 2.1, output 2.2).

=========  =====================================================  ======
state      meaning                                                unit
=========  =====================================================  ======
x, y       position of the wheel axle centre                      m
theta      heading, measured from the x axis                      rad
=========  =====================================================  ======

Inputs: ``v`` translational speed (m/s), ``omega`` turn rate (rad/s).
Output: ``(px, py) = (x, y)``. No physical parameters.
"""
from __future__ import annotations

import math
from types import ModuleType
from typing import Mapping, Sequence

from .model import PlantModel

__all__ = ["UNICYCLE", "columns", "output"]


def columns(x: Sequence, params: Mapping[str, float],
            lib: ModuleType = math) -> tuple[list, list]:
    """Return the input vector fields ``(g_v, g_omega)`` of eq. (2.1).

    Parameters
    ----------
    x : sequence, shape (3,)
        State ``(x, y, theta)``, numbers or SymPy symbols.
    params : mapping
        Unused.
    lib : module
        ``math`` or ``sympy``.

    Returns
    -------
    g_v, g_omega : list, shape (3,)
    """
    return [lib.cos(x[2]), lib.sin(x[2]), 0], [0, 0, 1]


def output(x: Sequence, params: Mapping[str, float], lib: ModuleType = math) -> tuple:
    """Return the output point ``(x, y)`` (eq. 2.2)."""
    return x[0], x[1]


UNICYCLE = PlantModel(
    name="Unicycle",
    states=("x", "y", "theta"),
    state_descriptions=("Position x [m]", "Position y [m]", "Heading theta [rad]"),
    inputs=("v", "omega"),
    input_descriptions=("Translational speed v [m/s]", "Turn rate omega [rad/s]"),
    parameters=(),
    columns=columns,
    output=output,
    angle_states=(2,),
)
