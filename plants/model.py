"""Description of a kinematic plant: states, inputs, parameters, dynamics.

A plant is a set of pure functions in the convention of python-control's
``nlsys`` (``updfcn(t, x, u, params)``), so that the same right-hand side
serves :func:`scipy.integrate.solve_ivp`, :class:`control.NonlinearIOSystem`
and the FMU adapter in :mod:`fmus`.

C twins
-------
The native FMUs run the same in C, compared function by function by
``tests/integration/test_native_twins.py`` (the vector fields printed from the
same SymPy expressions):

* ``PlantModel.rhs``: fmus/native/runtime/integrate.c ``plant_rhs``
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Mapping, Optional, Sequence

import numpy as np

__all__ = ["Parameter", "PlantModel", "PlantParameterError"]


class PlantParameterError(ValueError):
    """A plant parameter (initial state or length) cannot be used."""

# Both take a ``lib`` argument, ``math`` for numbers or ``sympy`` for symbols,
# so one definition of the kinematics serves the plant and the controllers.
Columns = Callable[..., tuple]
OutputMap = Callable[..., tuple]
Flow = Callable[[Sequence[float], Sequence[float], Mapping[str, float], float], list]


@dataclass(frozen=True)
class Parameter:
    """A physical parameter of a plant, with its default and unit."""

    name: str
    default: float
    description: str


@dataclass(frozen=True)
class PlantModel:
    """Kinematic model ``x' = f(t, x, u, p)``, ``(px, py) = h(x, p)``.

    Attributes
    ----------
    name : str
        Model name, also the FMU's model name (``Unicycle``, ``Car``, ...).
    states : tuple of str
        State names in order; the FMU outputs them under these names and
        takes their initial values from parameters named ``<state>0``.
    state_descriptions : tuple of str
        One description (with unit) per state.
    inputs : tuple of str
        Input names in order, ``("v", "omega")`` for every plant here.
    input_descriptions : tuple of str
        One description (with unit) per input.
    parameters : tuple of Parameter
        Physical parameters (``wheelbase``, ``hitch_length``).
    columns : callable
        ``columns(x, params, lib=math) -> (g_v, g_omega)``: the input vector
        fields of the drift-free model ``x' = g_v(x) v + g_omega(x) omega``.
    output : callable
        ``output(x, params, lib=math) -> (px, py)``, the point that follows
        the path.
    heading : int
        Index of the heading angle among the states (the laws measure their
        singularity margin against it).
    output_heading : int or None
        Index of the angle along which the output point moves (the
        trailer's heading for the trailer); None: the heading.
    steering : int or None
        Index of the steering angle, for plants steered through a steering
        rate (car, trailer); None where ``omega`` turns the heading directly.
        The laws keep it below ``phi_max``, where the models are singular,
        and straighten it when they cannot steer.
    angle_states : tuple of int
        Indices of states that are angles; their rates bound the substep of
        the integrator (positions depend on them through sin and cos).
    flow : callable or None
        ``flow(x, u, params, h) -> list``: the exact solution after ``h``
        under constant inputs, where the model has one in closed form; the
        integrator then uses it instead of Runge-Kutta.
    """

    name: str
    states: tuple[str, ...]
    state_descriptions: tuple[str, ...]
    inputs: tuple[str, ...]
    input_descriptions: tuple[str, ...]
    parameters: tuple[Parameter, ...]
    columns: Columns
    output: OutputMap
    heading: int = 2
    steering: Optional[int] = None
    output_heading: Optional[int] = None
    angle_states: tuple[int, ...] = field(default=())
    flow: Optional[Flow] = None

    def check_params(self, values: Mapping[str, float]) -> None:
        """Raise PlantParameterError unless initial states are finite and lengths positive.

        Parameters
        ----------
        values : mapping
            Parameter values by name (``x0``, ..., ``wheelbase``, ...); missing
            ones are not checked.
        """
        for state in self.states:
            value = values.get(f"{state}0", 0.0)
            if not math.isfinite(value):
                raise PlantParameterError(f"{self.name}: parameter {state}0 = {value} is not "
                                          "finite")
        for p in self.parameters:
            value = values.get(p.name, p.default)
            if not (math.isfinite(value) and value > 0.0):
                raise PlantParameterError(f"{self.name}: parameter {p.name} = {value} must be "
                                          "a positive length")

    def default_params(self) -> dict[str, float]:
        """Return the parameter defaults as a dict."""
        return {p.name: p.default for p in self.parameters}

    def rhs(self, t: float, x: Sequence[float] | np.ndarray, u: Sequence[float],
            params: Mapping[str, float]) -> list[float]:
        """Return ``f(t, x, u, p) = g_v(x) v + g_omega(x) omega``.

        Parameters
        ----------
        t : float
            Time (the models are time invariant).
        x : sequence of float or ndarray, shape (n,)
            State.
        u : sequence of float, shape (2,)
            Input ``(v, omega)``.
        params : mapping
            Physical parameters.

        Returns
        -------
        list of float, shape (n,)
        """
        g_v, g_omega = self.columns(x, params)
        v, omega = u
        return [v * a + omega * b for a, b in zip(g_v, g_omega)]

    def rhs_array(self, t: float, x: np.ndarray, u: Sequence[float],
                  params: Mapping[str, float]) -> np.ndarray:
        """Return ``f(t, x, u, p)`` as an array (for ``solve_ivp``)."""
        return np.asarray(self.rhs(t, x, u, params), dtype=float)
