"""Car pulling one trailer, the standard 1-trailer (thesis eqs. 4.1, 4.2).

==============  ================================================  ======
state           meaning                                           unit
==============  ================================================  ======
x, y            position of the car's rear axle centre            m
theta           car heading                                       rad
phi             steering angle                                    rad
theta_trailer   trailer heading (x5 in the thesis)                rad
==============  ================================================  ======

Inputs as for the car. Output: the trailer axle,
``(x - d1 cos x5, y - d1 sin x5)`` (eq. 4.2). Parameters: ``wheelbase``
l and ``hitch_length`` d1 (m). The car part reuses :mod:`plants.car`.
"""
from __future__ import annotations

import math
from types import ModuleType
from typing import Mapping, Sequence

from . import car
from .model import Parameter, PlantModel

__all__ = ["TRAILER", "HITCH_LENGTH", "columns", "output"]

HITCH_LENGTH = Parameter("hitch_length", 1.0,
                         "Hitch length d1: car rear axle to trailer axle [m]")


def columns(x: Sequence, params: Mapping[str, float],
            lib: ModuleType = math) -> tuple[list, list]:
    """Return the input vector fields ``(g_v, g_omega)`` of eq. (4.1).

    Parameters
    ----------
    x : sequence, shape (5,)
        State ``(x, y, theta, phi, theta_trailer)``.
    params : mapping
        ``wheelbase`` l, ``hitch_length`` d1.
    lib : module
        ``math`` or ``sympy``.

    Returns
    -------
    g_v, g_omega : list, shape (5,)
    """
    g_v, g_omega = car.columns(x, params, lib)
    g_v.append(lib.sin(x[2] - x[4]) / params["hitch_length"])
    g_omega.append(0)
    return g_v, g_omega


def output(x: Sequence, params: Mapping[str, float], lib: ModuleType = math) -> tuple:
    """Return the trailer axle position (eq. 4.2)."""
    d1 = params["hitch_length"]
    return x[0] - d1 * lib.cos(x[4]), x[1] - d1 * lib.sin(x[4])


TRAILER = PlantModel(
    name="Trailer",
    states=("x", "y", "theta", "phi", "theta_trailer"),
    state_descriptions=car.CAR.state_descriptions + ("Trailer heading x5 [rad]",),
    inputs=car.CAR.inputs,
    input_descriptions=car.CAR.input_descriptions,
    parameters=(car.WHEELBASE, HITCH_LENGTH),
    columns=columns,
    output=output,
    heading=2,
    steering=3,
    output_heading=4,
    angle_states=(2, 3, 4),
)
