"""Native export of the fixed-speed TFL laws (controllers/tfl.py; runtime/law_tfl.c)."""
from __future__ import annotations

from typing import Any, Mapping, Sequence

from ....controllers.compiled import symbolic_source
from ....controllers.tfl import transversal_command
from ..codegen import c_function
from ..components import Source, define, int_array, path_law_source

__all__ = ["source", "constants", "designed_gains", "transversal_commands"]


def transversal_commands(lengths: Sequence[int]) -> str:
    """``transversal_command_of(r, in, out)``: controllers.tfl.transversal_command(r) as C.

    One printed function per chain length the law uses, and the dispatch
    runtime/transversal.c calls.
    """
    code, cases = [], []
    for r in sorted(set(lengths)):
        args, exprs = symbolic_source(transversal_command(r))
        code.append(c_function(f"transversal_command_{r}", args, exprs,
                               f"the transversal command of a chain of {r}"))
        cases.append(f"    case {r}:\n        transversal_command_{r}(in, out);\n        return;")
    return "".join(code) + "".join([
        "static void transversal_command_of(int r, const double *in, double *out)\n{\n",
        "    switch (r) {\n", "\n".join(cases), "\n    default:\n        out[0] = out[1] = NAN;\n",
        "    }\n}\n"])


def constants(law: Any, vr: Mapping[str, int]) -> str:
    """What runtime/transversal.c reads: relative degree, gain convention and gains, output heading."""
    r = law.relative_degree
    plant = law.plant
    heading = plant.heading if plant.output_heading is None else plant.output_heading
    return "".join([define("RELATIVE_DEGREE", r), define("GAIN_SIGN", f"({law.gain_sign})"),
                    define("OUTPUT_HEADING", heading),
                    int_array("GAIN_VRS", [vr[f"k{i + 1}"] for i in range(r)])])


def tfl_constants(law: Any, vr: Mapping[str, int]) -> str:
    """law_tfl.c's constants and its one transversal command."""
    return constants(law, vr) + transversal_commands([law.relative_degree])


def designed_gains(law: Any, kind: str = "transversal",
                   names: Sequence[str] | None = None) -> dict[str, float]:
    """Start values of the named gains when ``<kind>_poles`` or ``<kind>_lqr`` designed them.

    The design strings are fixed at export; the native law reads its gains
    from the (tunable) named parameters, so the designed gains become their
    start values, in the thesis's sign convention of the named gains.
    """
    p = law.params
    if not (str(p.get(f"{kind}_poles", "")).strip() or str(p.get(f"{kind}_lqr", "")).strip()):
        return {}
    gains = law.k_transversal if kind == "transversal" else law.k_tangential
    names = names or [f"k{i + 1}" for i in range(len(gains))]
    sign = getattr(law, "gain_sign", 1)
    return {name: float(k) / sign for name, k in zip(names, gains)}


def source(law_class: type, params: Mapping[str, Any], vr: Mapping[str, int]) -> Source:
    """``model.c``'s part for a TransverseFeedbackLaw."""
    gains: dict[str, float] = {}

    def constants_and_gains(law: Any, vr: Mapping[str, int]) -> str:
        gains.update(designed_gains(law))
        return tfl_constants(law, vr)

    found = path_law_source(law_class, params, vr, "law_tfl.c", constants_and_gains)
    found.start_values.update(gains)
    return found
