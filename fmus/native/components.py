"""What each kind of FMU prints into its native ``model.c``.

A native FMU's ``model.c`` is the variable table (:mod:`fmus.native.export`)
plus what this module writes for its model: the symbolic pieces, printed
from the same SymPy expressions the Python FMU lambdifies, the tables its
run-time code reads, the constants that configure that code, and the list
of runtime files (``fmus/native/runtime``) it includes, in order.

* plants (:func:`plant_source`): the input vector fields and the output
  point with the lengths as arguments (tunable), DOP853's tableau;
* control laws (:func:`law_source`): each law family's module in
  :mod:`fmus.native.laws`; the path-following ones share
  :func:`path_law_source`: the transversal chain the Python law evaluates
  (it takes ``v_nominal`` and the controller's model lengths as arguments:
  tunable) and the form's jet, the path's tables, and for the hold the controller's
  model of the plant (:func:`plant_model_source` with the controller's
  lengths) and the scheme's tableau.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import sympy

from ...controllers.compiled import symbolic_source
from ...controllers.gains import MAX_POLE
from ...controllers.errors import ExpressionError, ParameterError, PathError
from ...controllers.paths import Path
from ...plants.model import PlantModel
from .codegen import ExportError, c_array, c_function, spline_table_name

__all__ = ["Source", "plant_source", "plant_model_source", "law_source", "path_law_source",
           "path_tables", "spline_tables", "build_law", "LAW_MODULES", "define", "int_array",
           "double_array"]


@dataclass
class Source:
    """The model-specific part of a native FMU's ``model.c``.

    Attributes
    ----------
    code : str
        C definitions (constants, tables, functions), before the runtime.
    runtime : list of str
        Runtime files to include after ``code``, in order (``slave.c`` last,
        added by the export).
    start_values : dict
        Parameter start values the export sets (designed gains).
    fixed_note : str
        What was fixed at export beyond the parameters (for the description).
    """

    code: str
    runtime: list[str]
    start_values: dict[str, Any] = field(default_factory=dict)


def define(name: str, value: Any) -> str:
    """``#define name value`` (a float written exactly, as a double: ``400.0``, not ``400``)."""
    if isinstance(value, bool):
        value = int(value)
    if isinstance(value, float):
        return f"#define {name} ({value!r})\n"
    return f"#define {name} {value}\n"


def int_array(name: str, values: list[int]) -> str:
    """``static const int name[] = {...};``."""
    body = ", ".join(str(int(v)) for v in values) if values else "0"
    return f"static const int {name}[] MAYBE_UNUSED = {{{body}}};\n"


def double_array(name: str, values) -> str:
    """``static const double name[] = {...};`` (17 significant digits), 8 values a line.

    Short lines: C99 compilers need take no longer logical line than 4095
    characters, and a waypoint path's tables hold hundreds of thousands.
    """
    values = list(values) or [0.0]
    if len(values) <= 8:
        return f"static const double {name}[] MAYBE_UNUSED = {c_array(values)};\n"
    lines = (c_array(values[k:k + 8])[1:-1] for k in range(0, len(values), 8))
    return (f"static const double {name}[] MAYBE_UNUSED = {{\n    "
            + ",\n    ".join(lines) + "\n};\n")


def _wrapper(name: str, raw: str, n_args: int, params: list[int], n_out: int,
             outputs: list[str]) -> str:
    """A C function ``name(const Values *v, const double *x, ...)`` over ``raw(in, out)``."""
    lines = [f"static void {name}(const Values *v, const double *x, {', '.join(f'double *{o}' for o in outputs)})",
             "{", f"    double in[{n_args + len(params) or 1}], out[{n_out}];", "    int k;",
             f"    for (k = 0; k < {n_args}; k++)", "        in[k] = x[k];"]
    for j, vr in enumerate(params):
        lines.append(f"    in[{n_args + j}] = v->r[{vr}];")
    if not params:
        lines.append("    (void)v;")
    lines.append(f"    {raw}(in, out);")
    width = n_out // len(outputs)
    for j, o in enumerate(outputs):
        lines.append(f"    for (k = 0; k < {width}; k++)")
        lines.append(f"        {o}[k] = out[{j * width} + k];")
    lines.append("}")
    return "\n".join(lines) + "\n"


def plant_model_source(plant: PlantModel, length_vrs: list[int]) -> tuple[str, list[str]]:
    """What ``integrate.c`` reads to integrate ``plant`` with held inputs: ``(code, runtime)``.

    The input vector fields with the lengths read from ``length_vrs`` (the
    plant's own parameters, or a controller's model of them), the angle
    states, DOP853's tableau, and the exact flow where the model has one
    (``runtime``: ``unicycle_flow.c``, then ``integrate.c``).
    """
    from scipy.integrate._ivp import dop853_coefficients as dop853

    x = sympy.symbols(plant.states, real=True)
    lengths = {p.name: sympy.Symbol(p.name, real=True) for p in plant.parameters}
    g_v, g_omega = plant.columns(x, lengths, sympy)
    n = len(x)
    code = [
        define("N_STATES", n), define("N_ANGLES", len(plant.angle_states)),
        int_array("ANGLE_STATES", list(plant.angle_states)),
        c_function("plant_columns_raw", [*x, *lengths.values()], [*g_v, *g_omega],
                   f"{plant.name} vector fields"),
        _wrapper("plant_columns", "plant_columns_raw", n, length_vrs, 2 * n, ["g_v", "g_omega"]),
        "static const double DOP853_A[12][12] MAYBE_UNUSED = {"
        + ", ".join(c_array(row[:12]) for row in dop853.A[:12]) + "};\n",
        double_array("DOP853_B", dop853.B[:12]),
        double_array("DOP853_C", dop853.C[:12]),
    ]
    runtime = []
    if plant.flow is not None:
        if plant.name != "Unicycle":
            raise ExportError(f"{plant.name}: its exact flow has no C version")
        runtime.append("unicycle_flow.c")
    else:
        code.append(define("PLANT_FLOW", 0))
    runtime.append("integrate.c")
    return "".join(code), runtime


def plant_source(plant: PlantModel, vr: Mapping[str, int]) -> Source:
    """``model.c``'s part for a plant: vector fields, output point, integrator tables.

    Parameters
    ----------
    plant : PlantModel
        The plant.
    vr : mapping
        Value reference of every variable by name.
    """
    x = sympy.symbols(plant.states, real=True)
    lengths = {p.name: sympy.Symbol(p.name, real=True) for p in plant.parameters}
    point = plant.output(x, lengths, sympy)
    args = [*x, *lengths.values()]
    n = len(x)
    length_vrs = [vr[p.name] for p in plant.parameters]
    model, runtime = plant_model_source(plant, length_vrs)
    code = [
        define("N_INPUTS", len(plant.inputs)),
        define("N_LENGTHS", len(plant.parameters)),
        int_array("STATE_VRS", [vr[s] for s in plant.states]),
        int_array("START_VRS", [vr[f"{s}0"] for s in plant.states]),
        int_array("INPUT_VRS", [vr[u] for u in plant.inputs]),
        int_array("LENGTH_VRS", length_vrs),
        define("PX_VR", vr["px"]), define("PY_VR", vr["py"]),
        model,
        c_function("plant_point_raw", args, list(point), f"{plant.name} output point"),
        _wrapper("plant_point", "plant_point_raw", n, length_vrs, 2, ["p"]),
    ]
    return Source("".join(code), [*runtime, "plant.c"])


# -- control laws -----------------------------------------------------------------------

LAW_MODULES = {
    # the most specific first: a class name, else a base class name (its MRO decides)
    "TrailerATFL": "atfl",
    "TrailerADTFL": "adtfl",
    "TransverseFeedbackLaw": "tfl",
    "DynamicTransverseLaw": "dtfl",
    "UnicycleTracking": "tracking",
    "GeometricPathLaw": "geometric",
}
"""Law class (or base class) name -> module of :mod:`fmus.native.laws` that exports it.

Each module has ``source(law_class, params, vr) -> Source``; the path-following
families build on :func:`path_law_source`."""


def law_source(law_class: type, params: Mapping[str, Any], vr: Mapping[str, int]) -> Source:
    """``model.c``'s part for a control law, from its module in :data:`LAW_MODULES`.

    Raises
    ------
    ExportError
        If the law has no native version.
    """
    import importlib

    for klass in law_class.__mro__:
        module = LAW_MODULES.get(klass.__name__)
        if module is None:
            continue
        try:
            found = importlib.import_module(f"{__package__}.laws.{module}")
        except ModuleNotFoundError:
            break
        return found.source(law_class, params, vr)
    raise ExportError(f"{law_class.model_name}: no native version of this law yet")


def build_law(law_class: type, params: Mapping[str, Any]) -> Any:
    """The law built from ``params`` as the Python FMU builds it; ExportError if refused."""
    try:
        return law_class(params)
    except (ParameterError, ExpressionError, PathError) as error:
        raise ExportError(str(error)) from None


def spline_tables(spline: Any) -> str:
    """A waypoint path's spline as runtime/spline.c evaluates it: its tables and SplineTable.

    The breaks and the Taylor coefficients of both coordinates (piece by
    piece, ascending powers) and the derivative factors, every double
    exactly, so that ``spline_value`` computes what ``Spline.value`` does.
    """
    name = spline_table_name(spline)
    flat = [[c for piece in spline.coefficients[axis] for c in piece] for axis in range(2)]
    return "".join([
        '#include "spline.c"\n',
        double_array(f"{name}_BREAKS", spline.breaks),
        double_array(f"{name}_X", flat[0]), double_array(f"{name}_Y", flat[1]),
        double_array(f"{name}_FACTORS", [f for row in spline.factors for f in row]),
        f"static const SplineTable {name} MAYBE_UNUSED = {{{spline.pieces}, {spline.degree}, "
        f"{int(spline.closed)}, {spline.length:.17g}, {name}_BREAKS, {{{name}_X, {name}_Y}}, "
        f"{name}_FACTORS}};\n",
    ])


def path_tables(path: Path) -> str:
    """A path's :attr:`~controllers.paths.Path.tables` as runtime/path.c reads them.

    A path from waypoints adds its spline's (:func:`spline_tables`): the
    printed curve calls ``spline_value`` over them.
    """
    tables = path.tables
    code = [spline_tables(path.spline)] if path.spline is not None else []
    code += [
        define("PATH_L0", float(path.l0)), define("PATH_L1", float(path.l1)),
        define("PATH_CLOSED", int(path.closed)), define("PATH_CELLS", tables.cells),
        define("PATH_H", float(tables.cell)), define("PATH_LENGTH", float(tables.length)),
        double_array("PATH_NODES", tables.nodes), double_array("PATH_GRID_X", tables.grid[:, 0]),
        double_array("PATH_GRID_Y", tables.grid[:, 1]),
        define("PATH_TAB_N", len(tables.arc_l)), double_array("PATH_TAB_L", tables.arc_l),
        double_array("PATH_TAB_S", tables.arc_s), double_array("GL8_T", tables.quadrature[0]),
        double_array("GL8_W", tables.quadrature[1]),
    ]
    args, exprs = symbolic_source(tables.curve)
    code.append(c_function("path_curve", args, exprs, "path_x, path_y"))
    args, exprs = symbolic_source(tables.speed)
    # without cse, as Path compiles it: the same operations as the Python arc length
    code.append(c_function("path_speed", args, exprs, "|sigma'|", cse=False))
    return "".join(code)


def _curve_jet(name: str, path: Any, order: int) -> str:
    args, exprs = symbolic_source(path.jet_function(order))
    return c_function(name, args, exprs, f"the path's derivatives up to order {order}")


def path_law_source(law_class: type, params: Mapping[str, Any], vr: Mapping[str, int],
                    runtime: str, constants: Callable[[Any, Mapping[str, int]], str]) -> Source:
    """``model.c``'s part for a path-following law (TFL, DTFL and their kin).

    The law is built from ``params`` (checked as the Python FMU checks them);
    its chain, which takes the numbers that stay parameters as arguments
    (:attr:`~controllers.path_law.PathFollowingLaw.chain_parameters`, the
    model's lengths), is printed as C.

    Parameters
    ----------
    law_class : type
        A :class:`~controllers.path_law.PathFollowingLaw`.
    params, vr
        Parameter values; value references by name.
    runtime : str
        The family's runtime file (``law_tfl.c``: it includes ``path_law.c``).
    constants : callable
        ``constants(law, vr) -> str``: the family's own C definitions.

    Raises
    ------
    ExportError
        If the parameters are refused, or the form has no native version
        (the piecewise resultant forms of chapter 5).
    """
    from ...controllers.implicitization import PiecewiseImplicit
    from ...controllers.path_law import HOLD_TABLEAUS

    law = build_law(law_class, params)
    if isinstance(law.form, PiecewiseImplicit):
        raise ExportError(f"{law.model_name}: the {law.form.name} has no native version; give "
                          "path_implicit, or path_implicit_method = distance")
    plant = law.plant
    chain = law.symbolic_chain()
    exprs = chain.exprs
    indices = chain.jet
    lengths = {q.name: chain.parameters[q.name] for q in plant.parameters}
    jet = law.form.jet_function(indices)
    jet_args, jet_exprs = symbolic_source(jet.compiled)
    form_order = jet.curve_order
    path = law.path
    hold_at_ends = (not path.closed) and any(k for _, _, k in indices)
    x = sympy.symbols(plant.states, real=True)
    point = plant.output(x, lengths, sympy)
    length_vrs = [vr[q.name] for q in plant.parameters]
    code = [
        define("N_Y", len(law.inputs)), define("N_Z", len(law.state_names)),
        define("N_VALUES", len(exprs)), define("DIAGNOSTIC_COUNT", law.diagnostic_count),
        define("PROJECTS", int(law.projects)), define("N_JET", len(indices)),
        define("LAW_CURVE_ORDER", chain.curve_order), define("FORM_CURVE_ORDER", form_order),
        define("N_CHAIN_PARAMS", len(chain.parameters)), define("MAX_POLE", f"{MAX_POLE!r}"),
        int_array("CHAIN_PARAM_VRS", [vr[name] for name in chain.parameters]),
        define("HOLD_JET_AT_ENDS", int(hold_at_ends)),
        int_array("JET_KEEP", [int(k == 0) for _, _, k in indices]),
        define("PLANT_HEADING", plant.heading),
        define("PLANT_STEERING", -1 if plant.steering is None else plant.steering),
        define("PHI_MAX(v)", f"((v)->r[{vr['phi_max']}])" if plant.steering is not None
                else "(0.0)"),
        int_array("INPUT_VRS", [vr[name] for name in law.inputs]),
        define("N_OUTPUTS", len(law.outputs)),
        int_array("OUTPUT_VRS", [vr[o.name] for o in law.outputs]),
        *(define(f"VR_{p.name}", vr[p.name]) for p in law.parameters),
        constants(law, vr),
        path_tables(path),
        c_function("law_chain", chain.args, exprs, f"{law.model_name} transversal chain"),
        c_function("form_jet", jet_args, jet_exprs, law.form.name),
        c_function("law_point_raw", [*x, *lengths.values()], list(point), "the output point"),
        _wrapper("law_point", "law_point_raw", len(x), length_vrs, 2, ["p"]),
    ]
    if chain.curve_order >= 0:
        code.append(_curve_jet("law_curve_jet", path, chain.curve_order))
    if form_order >= 0:
        code.append(_curve_jet("form_curve_jet", path, form_order))
    # The hold (a String: fixed at export) and the controller's model of the plant it
    # predicts with: the vector fields with the controller's lengths (integrate.c).
    nodes, weights = HOLD_TABLEAUS[law.hold_scheme]
    names = [o.name for o in law.outputs]
    model, model_runtime = plant_model_source(plant, length_vrs)
    code += [
        define("HOLD_ACTIVE", int(law.hold != "zoh")),
        define("HOLD_DELAYED", int(law.hold_delayed)),
        define("HOLD_STAGES", len(nodes)), double_array("HOLD_NODES", nodes),
        double_array("HOLD_WEIGHTS", weights),
        define("V_OUTPUT", names.index("v")), define("OMEGA_OUTPUT", names.index("omega")),
        model,
    ]
    return Source("".join(code), ["policy.c", "path.c", *model_runtime, runtime, "controller.c"])
