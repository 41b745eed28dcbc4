"""Native export of Kanayama's tracking law (controllers/tracking.py, runtime/law_tracking.c).

``ref_x`` and ``ref_y`` are fixed at export: the reference and its first two
derivatives are printed from the expressions the Python law lambdifies, with
its common subexpressions (``cse=True``): the same operations in the same
order. The law itself is controllers.tracking.kanayama_command printed
likewise. The gains and ``omega_max`` stay parameters (read at each
evaluation).
"""
from __future__ import annotations

from typing import Any, Callable, Mapping, Sequence

from ....controllers.compiled import symbolic_source
from ....controllers.tracking import kanayama_command
from ..codegen import ExportError, bound_function, c_function
from ..components import Source, build_law, define, int_array

__all__ = ["source", "interface", "law_function"]


def interface(law: Any, vr: Mapping[str, int], n_z: int = 0) -> str:
    """What controller.c reads of any law: sizes, value references of its variables."""
    return "".join([
        define("N_Y", len(law.inputs)), define("N_Z", n_z),
        int_array("INPUT_VRS", [vr[name] for name in law.inputs]),
        define("N_OUTPUTS", len(law.outputs)),
        int_array("OUTPUT_VRS", [vr[o.name] for o in law.outputs]),
        *(define(f"VR_{p.name}", vr[p.name]) for p in law.parameters),
    ])


def law_function(signature: str, law: Any, function: Callable[..., Any],
                 bindings: Mapping[str, str], outputs: Sequence[str], what: str) -> str:
    """A law's compiled command as C, each argument read where the runtime keeps it.

    The expressions of ``function`` (a :func:`~controllers.compiled.lambdify_math`
    function) printed by :func:`~fmus.native.codegen.bound_function`; an
    argument is bound by its name: to ``bindings[name]``, else to the plant
    state of that name (``y[k]``), else to the law's parameter of that name
    (``v->r[VR_name]``, ``v->i[...]`` for an Integer).

    Raises
    ------
    ExportError
        For an argument that is none of these.
    """
    args, exprs = symbolic_source(function)
    types = {p.name: p.type for p in law.parameters}
    inputs = []
    for arg in args:
        name = str(arg)
        if name in bindings:
            inputs.append(bindings[name])
        elif name in law.inputs:
            inputs.append(f"y[{list(law.inputs).index(name)}]")
        elif types.get(name) in ("Real", "Integer"):
            inputs.append(f"v->{'r' if types[name] == 'Real' else 'i'}[VR_{name}]")
        else:
            raise ExportError(f"{what}: the argument {name} is no state or parameter of "
                              f"{law.model_name}")
    return bound_function(signature, args, inputs, exprs, outputs, what)


def source(law_class: type, params: Mapping[str, Any], vr: Mapping[str, int]) -> Source:
    """``model.c``'s part for UnicycleTracking."""
    law = build_law(law_class, params)
    args, exprs = symbolic_source(law.reference)
    names = ("x_r", "dx_r", "ddx_r", "y_r", "dy_r", "ddy_r")
    command = law_function(
        "static void tracking_command(const Values *v, const double *y, const double *r, "
        "double *out, double *v_r)", law, kanayama_command(),
        {name: f"r[{k}]" for k, name in enumerate(names)},
        [*(f"out[{k}]" for k in range(len(law.outputs))), "*v_r"],
        f"Kanayama's law of {law.model_name}")
    code = [interface(law, vr),
            c_function("tracking_reference", args, exprs,
                       "ref_x, ref_y and their first two derivatives", cse=True),
            command]
    return Source("".join(code), ["policy.c", "law_tracking.c", "controller.c"])
