"""Kinematic unicycle (thesis eq. 2.1, output 2.2).

=========  =====================================================  ======
state      meaning                                                unit
=========  =====================================================  ======
x, y       position of the wheel axle centre                      m
theta      heading, measured from the x axis                      rad
=========  =====================================================  ======

Inputs: ``v`` translational speed (m/s), ``omega`` turn rate (rad/s).
Output: ``(px, py) = (x, y)``. No physical parameters.

C twins
-------
The native FMUs run the same in C, compared function by function by
``tests/integration/test_native_twins.py``:

* ``flow``: fmus/native/runtime/unicycle_flow.c ``plant_flow``
"""
from __future__ import annotations

import math
from types import ModuleType
from typing import Mapping, Sequence

from .model import PlantModel

__all__ = ["UNICYCLE", "columns", "output", "flow"]

_SERIES_TURN = 1e-4
"""Turn ``|omega h|`` [rad] below which the flow uses its series (the first term left out,
``turn**5 / 720``, is far below rounding there)."""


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


def flow(x: Sequence[float], u: Sequence[float], params: Mapping[str, float],
         h: float) -> list[float]:
    """Return the exact state after ``h`` with ``(v, omega)`` held.

    The unicycle then drives an arc of radius ``v / omega`` (a segment if
    ``omega = 0``):

        dx = v h (cos(theta) S - sin(theta) C),  dy = v h (sin(theta) S + cos(theta) C)

    with ``a = omega h``, ``S = sin(a)/a`` and ``C = (1 - cos a)/a``, written
    so that they stay accurate as ``a -> 0``.

    Parameters
    ----------
    x : sequence of float, shape (3,)
        State ``(x, y, theta)`` at the start.
    u : sequence of float, shape (2,)
        Held input ``(v, omega)``.
    params : mapping
        Unused.
    h : float
        Duration.

    Returns
    -------
    list of float, shape (3,)
    """
    v, omega = u
    theta = x[2]
    a = omega * h
    if abs(a) < _SERIES_TURN:  # series: the closed forms cancel badly here
        a2 = a * a
        s, c = 1.0 - a2 / 6.0 + a2 * a2 / 120.0, a / 2.0 - a * a2 / 24.0
    else:
        s, c = math.sin(a) / a, 2.0 * math.sin(0.5 * a) ** 2 / a
    cos_t, sin_t = math.cos(theta), math.sin(theta)
    return [x[0] + v * h * (cos_t * s - sin_t * c), x[1] + v * h * (sin_t * s + cos_t * c),
            theta + a]


UNICYCLE = PlantModel(
    name="Unicycle",
    states=("x", "y", "theta"),
    state_descriptions=("Position x [m]", "Position y [m]", "Heading theta [rad]"),
    inputs=("v", "omega"),
    input_descriptions=("Translational speed v [m/s]", "Turn rate omega [rad/s]"),
    parameters=(),
    columns=columns,
    output=output,
    heading=2,
    angle_states=(2,),
    flow=flow,
)
