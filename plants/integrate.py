"""Integration of a plant over one communication step with held inputs.

Inside an FMU's ``do_step`` the inputs are constant. Where the model has a
closed-form solution under constant inputs (the unicycle's arcs) that is
used. Otherwise the state is advanced with the 8th-order Runge-Kutta method of Dormand and Prince (the main
formula of DOP853, coefficients from SciPy) on equal substeps. The substep
is bounded both in time and in the turn each angle makes during it, so the
local error stays near rounding for every step size a master may choose.
The split is chosen from the rates themselves (no error estimate or
rejected steps), which keeps the result a smooth function of the inputs,
as the master-to-reference comparisons rely on, and costs one Python call
per stage.

C twins
-------
The native FMUs run the same in C, compared function by function by
``tests/integration/test_native_twins.py``:

* ``step_held``: fmus/native/runtime/integrate.c ``plant_step_held``
"""
from __future__ import annotations

import math
from typing import Mapping, Sequence

import functools

from .model import PlantModel

__all__ = ["MAX_SUBSTEP", "MAX_TURN", "MAX_SUBSTEPS", "MAX_STEP", "step_held"]

MAX_SUBSTEP = 0.02
"""Longest substep [s]."""
MAX_TURN = 0.05
"""Largest change of any angle state over one substep [rad]."""
MAX_SUBSTEPS = 20000
"""Substeps one step may take before the model is declared singular."""
MAX_STEP = MAX_SUBSTEPS * MAX_SUBSTEP
"""Longest step [s] the integrator takes (a model with a closed-form flow takes any)."""

_STAGES = 12  # stages of DOP853's 8th-order formula


@functools.cache
def _tableau() -> tuple[list, list, list]:
    """Return DOP853's tableau as sparse rows, loaded on first use.

    Rows are (index, coefficient) pairs without the zeros: the state is
    tiny, so plain Python beats NumPy's per-call cost. Loading lazily keeps
    ``scipy.integrate`` out of the start-up of FMUs that never need it (the
    unicycle integrates in closed form). Constant data, so sharing it
    between instances is harmless.
    """
    from scipy.integrate._ivp import dop853_coefficients as dop853

    assert dop853.N_STAGES == _STAGES
    a = [[(j, float(c)) for j, c in enumerate(row[:i]) if c != 0.0]
         for i, row in enumerate(dop853.A[:_STAGES])]
    b = [(j, float(c)) for j, c in enumerate(dop853.B) if c != 0.0]
    return a, b, [float(c) for c in dop853.C[:_STAGES]]


def step_held(model: PlantModel, t: float, x: Sequence[float], u: Sequence[float],
              params: Mapping[str, float], h: float) -> list[float]:
    """Advance the state of a plant over ``[t, t + h]`` with inputs held.

    Parameters
    ----------
    model : PlantModel
        The plant (its ``rhs`` and ``angle_states``).
    t : float
        Start time of the step.
    x : sequence of float, shape (n,)
        State at ``t``.
    u : sequence of float, shape (m,)
        Inputs, constant over the step.
    params : mapping
        Plant parameters.
    h : float
        Step size, ``h >= 0``.

    Returns
    -------
    list of float, shape (n,)
        State at ``t + h``.

    Raises
    ------
    ArithmeticError
        If the step is longer than :data:`MAX_STEP`, or the rates grow
        without bound within it.
    """
    x = [float(xi) for xi in x]
    if h <= 0.0:
        return x
    if model.flow is not None:  # the exact solution, where there is one
        return model.flow(x, u, params, h)
    if h > MAX_STEP:
        raise ArithmeticError(f"{model.name}: a step of {h:g} s is too large for the plant's "
                              f"integrator (at most {MAX_STEP:g} s: {MAX_SUBSTEPS} substeps of "
                              f"at most {MAX_SUBSTEP:g} s)")
    rhs = model.rhs
    _A, _B, _C = _tableau()
    dim = range(len(x))
    done = 0.0
    k0 = rhs(t, x, u, params)
    for _ in range(MAX_SUBSTEPS):
        # Split what remains so every substep meets both bounds at the rate
        # seen now; the rate can grow within a step (the car's tan(phi)), so
        # the split is chosen again after each substep.
        remaining = h - done
        rate = max((abs(k0[i]) for i in model.angle_states), default=0.0)
        n = max(1, math.ceil(remaining / MAX_SUBSTEP), math.ceil(remaining * rate / MAX_TURN))
        dt = remaining / n
        tj = t + done
        k = [k0]
        for s in range(1, _STAGES):
            row = _A[s]
            xs = [x[i] + dt * sum(a * k[j][i] for j, a in row) for i in dim]
            k.append(rhs(tj + _C[s] * dt, xs, u, params))
        x = [x[i] + dt * sum(b * k[j][i] for j, b in _B) for i in dim]
        if n == 1:
            return x
        done += dt
        k0 = rhs(t + done, x, u, params)
    # The rates grew without bound (the car's steering angle reaching
    # +-pi/2): there is no solution to continue, only a reason to report.
    raise ArithmeticError(f"{model.name}: the state rates grow without bound in "
                          f"[{t:.6g}, {t + h:.6g}] with the inputs held over the step (a "
                          f"steering angle reaching +-pi/2): the step of {h:g} s is too long "
                          "for the loop, or the model is singular")
