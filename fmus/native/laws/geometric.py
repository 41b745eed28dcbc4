"""Native export of the geometric comparison laws (controllers/geometric.py and its kin).

UnicycleSlidingMode (runtime/law_sliding_mode.c), CarPurePursuit and
CarStanley (runtime/law_steering.c), on the path frame of runtime/geometric.c
and the path of runtime/path.c. Fixed at export: the curve (its tables and
printed derivatives), ``switching``, ``speed_ref`` (printed from the
expression the Python law lambdifies). Every number stays a parameter.

The symbolic pieces are printed with the common subexpressions the Python
functions were compiled with (the path's jet: ``cse=True``; ``speed_ref``:
none), and the runtime computes ``math.hypot`` as CPython does (``py_hypot``, base.h): the
native and Python runs of a scenario agree bit for bit.
"""
from __future__ import annotations

from typing import Any, Mapping

from ....controllers.compiled import symbolic_source
from ..codegen import ExportError, c_function
from ..components import Source, path_tables, build_law, define
from .tracking import interface

__all__ = ["source"]

_SWITCHING = {"sign": 0, "sat": 1, "tanh": 2}
_STEERING = {"CarPurePursuit": "STEERING_PURE_PURSUIT", "CarStanley": "STEERING_STANLEY"}


def _path(law: Any) -> str:
    """The path's run-time tables and Path.curve_jet(l, 2), as GeometricPathLaw.frame reads it."""
    args, exprs = symbolic_source(law.path.jet_function(2))
    return path_tables(law.path) + c_function("geo_curve_jet", args, exprs,
                                               "the path's derivatives up to order 2", cse=True)


def source(law_class: type, params: Mapping[str, Any], vr: Mapping[str, int]) -> Source:
    """``model.c``'s part for a GeometricPathLaw."""
    law = build_law(law_class, params)
    name = law_class.__name__
    runtime = ["policy.c", "path.c", "geometric.c"]
    if name == "UnicycleSlidingMode":
        code = [interface(law, vr), define("SWITCHING", _SWITCHING[law.switching]), _path(law)]
        runtime.append("law_sliding_mode.c")
    elif name in _STEERING:
        args, exprs = symbolic_source(law.reference)
        code = [interface(law, vr, n_z=len(law.state_names)),
                define("STEERING_LAW", _STEERING[name]),
                define("PLANT_STEERING", law.plant.steering), _path(law),
                c_function("speed_reference", args, exprs, "speed_ref", cse=False)]
        runtime.append("law_steering.c")
    else:
        raise ExportError(f"{law_class.model_name}: no native version of this law yet")
    return Source("".join(code), [*runtime, "controller.c"])
