"""Native export of the geometric comparison laws (controllers/geometric.py and its kin).

UnicycleSlidingMode (runtime/law_sliding_mode.c), CarPurePursuit and
CarStanley (runtime/law_steering.c), on the path frame of runtime/geometric.c
and the path of runtime/path.c. Each law's command is printed from the
expressions the Python law lambdifies (controllers.sliding_mode
sliding_mode_command; controllers.pursuit speed_loop, pure_pursuit_command,
stanley_command), its arguments read where the runtime keeps them. Fixed at
export: the curve (its tables and printed derivatives), ``switching`` (only
its switching function is printed), ``speed_ref`` (printed from the
expression the Python law lambdifies). Every number stays a parameter.

The symbolic pieces are printed from the compiled form the Python functions
evaluate (controllers.compiled.shared_form), and the runtime computes
``math.hypot`` as CPython does (``py_hypot``, base.h): the native and Python
runs of a scenario agree bit for bit.
"""
from __future__ import annotations

from typing import Any, Mapping

from ....controllers.compiled import symbolic_source
from ....controllers.pursuit import pure_pursuit_command, speed_loop, stanley_command
from ....controllers.sliding_mode import sliding_mode_command
from ..codegen import ExportError, c_function
from ..components import Source, path_tables, build_law, define
from .tracking import interface, law_function

__all__ = ["source"]

_STEERING = {"CarPurePursuit": ("STEERING_PURE_PURSUIT", pure_pursuit_command),
             "CarStanley": ("STEERING_STANLEY", stanley_command)}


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
        # The path frame's fields are arguments: PathFrame is declared after model.c.
        command = law_function(
            "static void smc_command(const Values *v, const double *y, double heading, "
            "double offset, double curvature, double tube, double *out)", law,
            sliding_mode_command(law.switching),
            {"psi": "heading", "offset": "offset", "curvature": "curvature", "tube": "tube"},
            ["out[1]", "out[2]", "out[3]", "out[4]"],
            f"the sliding-mode law of {law.model_name} (switching = {law.switching})")
        code = [interface(law, vr), _path(law), command]
        runtime.append("law_sliding_mode.c")
    elif name in _STEERING:
        args, exprs = symbolic_source(law.reference)
        kind, steering = _STEERING[name]
        loop = law_function(
            "static void steering_speed_loop(const Values *v, const double *y, const double *z, "
            "double ref, double heading, double tube, int direction, double *speed, "
            "double *eta2, double *rate)", law, speed_loop(),
            {"eta2_ref": "ref", "zeta": "z[0]", "psi": "heading", "tube": "tube",
             "direction": "direction"}, ["*speed", "*eta2", "*rate"],
            f"the speed loop of {law.model_name}")
        command = law_function(
            "static void steering_command(const Values *v, const double *y, double heading, "
            "double offset, const double *extras, double speed, double *phi_ref, "
            "double *omega)", law, steering(),
            {"goal_x": "extras[0]", "goal_y": "extras[1]", "psi": "heading",
             "offset": "offset", "speed": "speed"}, ["*phi_ref", "*omega"],
            f"the steering angle of {law.model_name}")
        code = [interface(law, vr, n_z=len(law.state_names)), define("STEERING_LAW", kind),
                define("PLANT_STEERING", law.plant.steering), _path(law),
                c_function("speed_reference", args, exprs, "speed_ref", cse=False), loop,
                command]
        runtime.append("law_steering.c")
    else:
        raise ExportError(f"{law_class.model_name}: no native version of this law yet")
    return Source("".join(code), [*runtime, "controller.c"])
