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
from ....controllers.dtfl import decoupled_targets, escape_rate, extension_flow
from ..codegen import bound_function, c_function
from ..components import Source, define, int_array, path_law_source
from . import tfl

__all__ = ["source", "constants", "designed_gains", "dynamics"]


def dynamics(law: Any, vr: Mapping[str, int]) -> str:
    """The extension's flow and escape rate and the decoupled targets ``w``, printed as C.

    controllers/dtfl.py's extension_flow, escape_rate and decoupled_targets
    with their arguments read where law_dtfl.c keeps them: the states in
    ``z``, the chain's values in ``values``, the gains and the feedforward
    switch in the parameters.
    """
    r, k, n = law.relative_degree, law.order, law.diagnostic_count
    flow, escape, targets = extension_flow(k), escape_rate(k), decoupled_targets(r, k)
    inputs = [*(f"ref[{i}]" for i in range(k + 1)), *(f"values[{r + i}]" for i in range(k)),
              *(f"v->r[{vr[name]}]" for name in law.tangential_gains),
              *(f"values[{i}]" for i in range(r)),
              *(f"v->r[{vr[name]}]" for name in law.transversal_gains),
              f"values[{n}]", f"values[{n + 1}]", f"(v->i[{vr['feedforward']}] ? 1.0 : 0.0)"]
    return "".join([
        bound_function("static void family_advance(const Values *v, double *z, "
                       "const double *hold, double h)", symbolic_source(flow)[0],
                       [*(f"z[{i}]" for i in range(k)), "hold[0]", "h"],
                       symbolic_source(flow)[1], [f"z[{i}]" for i in range(k)],
                       "the extension's flow"),
        bound_function("static void escape_rate(const double *z, double *out)",
                       symbolic_source(escape)[0], [f"z[{i}]" for i in range(k)],
                       symbolic_source(escape)[1], ["out[0]"], "the escape rate"),
        bound_function("static void decoupled_targets(const Values *v, const double *values, "
                       "const double *ref, double *w)", symbolic_source(targets)[0], inputs,
                       symbolic_source(targets)[1], ["w[0]", "w[1]"], "the decoupled targets"),
    ])


def constants(law: Any, vr: Mapping[str, int]) -> str:
    """What law_dtfl.c reads: chain lengths, gains, starts, speed_ref, the printed dynamics."""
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
        dynamics(law, vr),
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
