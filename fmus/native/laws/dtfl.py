"""Native export of the dynamic TFL laws (controllers/dtfl.py; runtime/law_dtfl.c).

UnicycleDTFL, CarDTFL and every other DynamicTransverseLaw: the chain of
:func:`~fmus.native.components.path_law_source` (``xi``, ``eta2 ..
eta_{k+1}``, the law's diagnostics, ``L_f^r pi``, ``L_f^r alpha`` and the
decoupling matrix), the speed reference and its derivatives along the
tangential chain (printed from the expressions the Python law lambdifies),
and the gains. A gain design string (``*_poles``, ``*_lqr``) is fixed at
export: its gains are designed here, in Python, and become the start values
of the named gains, which the C law reads (tunable) and checks.
"""
from __future__ import annotations

from typing import Any, Mapping

from ....controllers.compiled import symbolic_source
from ..codegen import c_function
from ..components import Source, define, int_array, path_law_source
from . import tfl

__all__ = ["source", "constants", "designed_gains"]


def constants(law: Any, vr: Mapping[str, int]) -> str:
    """What law_dtfl.c reads: chain lengths, gain and start value references, speed_ref."""
    r, k = law.relative_degree, law.order
    args, exprs = symbolic_source(law.reference)
    return "".join([
        define("RELATIVE_DEGREE", r), define("EXTENSION_ORDER", k),
        define("N_TRANSVERSAL_GAINS", len(law.transversal_gains)),
        define("N_TANGENTIAL_GAINS", len(law.tangential_gains)),
        int_array("TRANSVERSAL_GAIN_VRS", [vr[name] for name in law.transversal_gains]),
        int_array("TANGENTIAL_GAIN_VRS", [vr[name] for name in law.tangential_gains]),
        int_array("ZETA_START_VRS", [vr[f"zeta{i + 1}_0"] for i in range(k)]),
        define("N_REFERENCE", len(exprs)),
        c_function("speed_reference", args, exprs, "speed_ref"),
    ])


def designed_gains(law: Any) -> dict[str, float]:
    """The named gains of every chain whose gains a design string sets (poles or LQR).

    DynamicTransverseLaw has no sign convention: the named gains are the law's gains.
    """
    out: dict[str, float] = {}
    for kind, names in (("transversal", law.transversal_gains),
                        ("tangential", law.tangential_gains)):
        out.update(tfl.designed_gains(law, kind, names))
    return out


def source(law_class: type, params: Mapping[str, Any], vr: Mapping[str, int]) -> Source:
    """``model.c``'s part for a DynamicTransverseLaw."""
    designed: dict[str, float] = {}

    def family(law: Any, vr: Mapping[str, int]) -> str:
        designed.update(designed_gains(law))
        return constants(law, vr)

    found = path_law_source(law_class, params, vr, "law_dtfl.c", family)
    found.start_values.update(designed)
    return found
