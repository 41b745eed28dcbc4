"""Kinematic car-like robot (thesis eq. 3.1, output 3.2).

=========  =====================================================  ======
state      meaning                                                unit
=========  =====================================================  ======
x, y       position of the rear axle centre                       m
theta      heading, measured from the x axis                      rad
phi        steering angle of the front wheels                     rad
=========  =====================================================  ======

Inputs: ``v`` translational speed (m/s), ``omega`` steering-angle rate
(rad/s). Output: ``(px, py) = (x, y)``. Parameter: ``wheelbase`` l (m).
"""
from __future__ import annotations

import math
from types import ModuleType
from typing import Mapping, Sequence

from .model import Parameter, PlantModel

__all__ = ["CAR", "WHEELBASE", "columns", "output"]

WHEELBASE = Parameter("wheelbase", 1.0, "Wheelbase l: rear to front axle [m]")


def columns(x: Sequence, params: Mapping[str, float],
            lib: ModuleType = math) -> tuple[list, list]:
    """Return the input vector fields ``(g_v, g_omega)`` of eq. (3.1).

    Parameters
    ----------
    x : sequence, shape (4,)
        State ``(x, y, theta, phi)``, numbers or SymPy symbols.
    params : mapping
        ``wheelbase``: l.
    lib : module
        ``math`` or ``sympy``.

    Returns
    -------
    g_v, g_omega : list, shape (4,)
    """
    return ([lib.cos(x[2]), lib.sin(x[2]), lib.tan(x[3]) / params["wheelbase"], 0],
            [0, 0, 0, 1])


def output(x: Sequence, params: Mapping[str, float], lib: ModuleType = math) -> tuple:
    """Return the output point ``(x, y)`` (eq. 3.2)."""
    return x[0], x[1]


CAR = PlantModel(
    name="Car",
    states=("x", "y", "theta", "phi"),
    state_descriptions=("Position x of the rear axle [m]", "Position y of the rear axle [m]",
                        "Heading theta [rad]", "Steering angle phi [rad]"),
    inputs=("v", "omega"),
    input_descriptions=("Translational speed v [m/s]", "Steering-angle rate omega [rad/s]"),
    parameters=(WHEELBASE,),
    columns=columns,
    output=output,
    heading=2,
    steering=3,
    angle_states=(2, 3),
)
