"""Native export of the fixed-speed TFL laws (controllers/tfl.py; runtime/law_tfl.c)."""
from __future__ import annotations

from typing import Any, Mapping, Sequence

from ....controllers.compiled import symbolic_source
from ....controllers.tfl import transversal_command
from ..codegen import bound_function
from ..components import Source, define, int_array, path_law_source

__all__ = ["source", "constants", "designed_gains", "command"]


def command(name: str, law: Any, vr: Mapping[str, int], exact: bool = False) -> str:
    """``name(v, y, values, out)``: the law's transversal command as C, ``out = (omega, margin)``.

    controllers.tfl.transversal_command printed with each argument read
    where the runtime keeps it: ``xi``, the Lie derivatives and ``grad s``
    in the chain's values, the heading in the state, the gains and limits
    in the parameters. ``exact``: TrailerATFL's exact law (relative degree
    3, its designed gains fixed at export).
    """
    r = len(law.k_exact) if exact else law.relative_degree
    n = law.diagnostic_count
    plant = law.plant
    heading = plant.heading if plant.output_heading is None else plant.output_heading
    lie = [f"values[{r}]", f"values[{r + 1}]"] if exact else [f"values[{n}]",
                                                              f"values[{n + 1}]"]
    gains = ([f"{k:.17g}" for k in law.k_exact] if exact else
             [f"({law.gain_sign}) * v->r[{vr[f'k{i + 1}']}]" for i in range(r)])
    inputs = [*(f"values[{i}]" for i in range(r)), *lie, f"values[{n + 2}]",
              f"values[{n + 3}]", f"y[{heading}]", *gains,
              *(f"v->r[{vr[name]}]" for name in ("v_nominal", "max_approach", "omega_max"))]
    args, exprs = symbolic_source(transversal_command(r))
    return bound_function(f"static void {name}(const Values *v, const double *y, "
                          "const double *values, double *out)", args, inputs, exprs,
                          ["out[0]", "out[1]"], f"the transversal command of {law.model_name}")


def constants(law: Any, vr: Mapping[str, int]) -> str:
    """What runtime/transversal.c reads: relative degree, gain convention and gains."""
    r = law.relative_degree
    return "".join([define("RELATIVE_DEGREE", r), define("GAIN_SIGN", f"({law.gain_sign})"),
                    int_array("GAIN_VRS", [vr[f"k{i + 1}"] for i in range(r)])])


def tfl_constants(law: Any, vr: Mapping[str, int]) -> str:
    """law_tfl.c's constants and its transversal command."""
    return constants(law, vr) + command("tfl_command", law, vr)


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
