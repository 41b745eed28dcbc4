"""The numbers the hand-written runtime shares with the Python it mirrors.

The runtime (``fmus/native/runtime``) repeats algorithms of the Python FMUs
operation for operation: the integrator's substep bounds, the path's Newton
and quadrature tolerances, the policy's steering time constant and damping,
the adapter's time tolerance... Each of those numbers is defined once, in
the Python module that owns it. :data:`RUNTIME_CONSTANTS` says which Python
value each C name is, and :func:`runtime_defines` prints them as
``#define`` lines at the head of every native ``model.c``, before the
runtime is included; the runtime itself defines only what C alone needs
(buffer sizes, flags, binary64's properties, DOP853's stage count).
"""
from __future__ import annotations

from types import MappingProxyType
from typing import Mapping

from ...controllers import atfl, geometric, paths, policy, sliding_mode, tracking
from ...plants import integrate, unicycle
from .. import adapter
from .components import define

__all__ = ["RUNTIME_CONSTANTS", "runtime_defines"]

RUNTIME_CONSTANTS: Mapping[str, int | float] = MappingProxyType({
    # integrate.c: plants/integrate.py's step_held
    "MAX_SUBSTEP": integrate.MAX_SUBSTEP,
    "MAX_TURN": integrate.MAX_TURN,
    "MAX_SUBSTEPS": integrate.MAX_SUBSTEPS,
    # unicycle_flow.c: plants/unicycle.py's flow
    "SERIES_TURN": unicycle._SERIES_TURN,
    # policy.c: controllers/policy.py
    "STEERING_TIME": policy.STEERING_TIME,
    "STEERING_STEPS": policy.STEERING_STEPS,
    "DAMPING": policy._DAMPING,
    "DAMPING_FLOOR": policy._DAMPING_FLOOR,
    # path.c: controllers/paths.py's Path
    "NEWTON_ITERS": paths._NEWTON_ITERS,
    "NEWTON_STEP_TOL": paths._NEWTON_STEP_TOL,
    "L_ROUNDING": paths._L_ROUNDING,
    "BRACKET_ITERS": paths._BRACKET_ITERS,
    "REFINE_TOL": paths._REFINE_TOL,
    "POLISH_SLACK": paths._POLISH_SLACK,
    "GLOBAL_CANDIDATES": paths._GLOBAL_CANDIDATES,
    "QUAD_ORDER": paths._QUAD_ORDER,
    "QUAD_EPSABS": paths._QUAD_EPSABS,
    "QUAD_EPSREL": paths._QUAD_EPSREL,
    # geometric.c: controllers/geometric.py's point_ahead
    "ARC_NEWTON_ITERS": geometric._ARC_NEWTON_ITERS,
    "ARC_TOL": geometric._ARC_TOL,
    # law_atfl.c: controllers/atfl.py's switch
    "GRADIENT_FLOOR": atfl._GRADIENT_FLOOR,
    # law_sliding_mode.c: controllers/sliding_mode.py's reaching alarm
    "REACHING_CLEARS": sliding_mode._REACHING_CLEARS,
    # law_tracking.c: controllers/tracking.py
    "MIN_SPEED": tracking._MIN_SPEED,
    # slave.c: fmus/adapter.py's step check
    "TIME_TOLERANCE": adapter.TIME_TOLERANCE,
})
"""C name -> the Python value the runtime uses under that name (an int or a float)."""


def runtime_defines() -> str:
    """The ``#define`` lines of :data:`RUNTIME_CONSTANTS`, floats written exactly.

    Returns
    -------
    str
        One ``#define NAME value`` line per constant, in the table's order.

    Raises
    ------
    TypeError
        If a value is neither an int nor a float that C reads as a double.
    """
    lines = []
    for name, value in RUNTIME_CONSTANTS.items():
        line = define(name, value)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise TypeError(f"runtime constant {name} = {value!r}: not an int or a float "
                            "that C reads as a double")
        lines.append(line)
    return "".join(lines)
