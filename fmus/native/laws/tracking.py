"""Native export of Kanayama's tracking law (controllers/tracking.py, runtime/law_tracking.c).

``ref_x`` and ``ref_y`` are fixed at export: the reference and its first two
derivatives are printed from the expressions the Python law lambdifies, with
its common subexpressions (``cse=True``): the same operations in the same
order. The gains and ``omega_max`` stay parameters (read at each evaluation).
"""
from __future__ import annotations

from typing import Any, Mapping

from ....controllers.compiled import symbolic_source
from ..codegen import c_function
from ..components import Source, build_law, define, int_array

__all__ = ["source", "interface"]


def interface(law: Any, vr: Mapping[str, int], n_z: int = 0) -> str:
    """What controller.c reads of any law: sizes, value references of its variables."""
    return "".join([
        define("N_Y", len(law.inputs)), define("N_Z", n_z),
        int_array("INPUT_VRS", [vr[name] for name in law.inputs]),
        define("N_OUTPUTS", len(law.outputs)),
        int_array("OUTPUT_VRS", [vr[o.name] for o in law.outputs]),
        *(define(f"VR_{p.name}", vr[p.name]) for p in law.parameters),
    ])


def source(law_class: type, params: Mapping[str, Any], vr: Mapping[str, int]) -> Source:
    """``model.c``'s part for UnicycleTracking."""
    law = build_law(law_class, params)
    args, exprs = symbolic_source(law.reference)
    code = [interface(law, vr),
            c_function("tracking_reference", args, exprs,
                       "ref_x, ref_y and their first two derivatives", cse=True)]
    return Source("".join(code), ["policy.c", "law_tracking.c", "controller.c"])
