"""The hand-written C of the native export, function by function, callable from Python.

The runtime (``fmus/native/runtime``) is a library of ``static`` functions
that a native FMU's one translation unit includes after its generated
tables. A *shim* here is such a translation unit: base.h, the tables the
export itself prints for a real path or plant
(a geometric law's path tables and jet,
:func:`~fmus.native.components.plant_model_source`,
:func:`~fmus.native.components.spline_tables`, a law's
:func:`~fmus.native.components.law_source`), the runtime files, and small
non-static ``twin_*`` wrappers, compiled into a shared library with the
export's own flags (``fmus.native.export._CFLAGS``, fmpy's FMI headers,
``-I runtime``) and loaded with :mod:`ctypes`. Warnings are errors: a
wrapper that does not match the runtime's signatures does not load.

Each ``*_source`` function returns a shim's C text; :func:`build` compiles
several shims at once (one compiler per shim, run side by side) and
returns the loaded :class:`Shim` objects, whose methods call the C
functions with Python floats.
"""
from __future__ import annotations

import ctypes
import math
import struct
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import native_fmus
from pathfollow.fmus.native.codegen import spline_table_name
from pathfollow.fmus.native.components import law_source, plant_model_source, spline_tables
from pathfollow.fmus.native.constants import runtime_defines
from pathfollow.fmus.native.export import _CFLAGS, HEADERS, RUNTIME_DIR
from pathfollow.fmus.native.laws.geometric import _path as geometric_path

__all__ = ["Shim", "build", "base_source", "path_source", "plant_source", "spline_source",
           "law_shim_source", "bits", "same_double", "MESSAGE_SIZE"]

MESSAGE_SIZE = 512
"""base.h's MESSAGE_SIZE: the error buffers the wrappers fill."""

_HEAD = """/* A test shim of the native runtime (tests/integration/native_twins.py). */
#define N_VARIABLES {n_variables}
#define PATHFOLLOW_NATIVE_LOGGER /* no FMU here: base.h's logger would be unused */
#include "base.h"
#define MODEL_NAME "twins"
#define TWIN /* the wrappers are what the shared library exports */

static MAYBE_UNUSED void twin_message(const Message *m, char *error)
{{
    memcpy(error, m->text, MESSAGE_SIZE);
    error[MESSAGE_SIZE - 1] = '\\0';
}}

/* base.h's helpers, in every shim */
TWIN double twin_py_hypot(double a, double b) {{ return py_hypot(a, b); }}
TWIN double twin_py_mod(double a, double b) {{ return py_mod(a, b); }}
TWIN int twin_bisect_right(const double *a, int n, double x) {{ return bisect_right(a, n, x); }}
TWIN int twin_all_finite(const double *values, int n) {{ return all_finite(values, n); }}
"""


def _head(n_variables: int = 1) -> str:
    """What every shim begins with, the runtime's constants as model.c defines them."""
    head = _HEAD.format(n_variables=max(1, n_variables))
    marker = '#define MODEL_NAME "twins"\n'
    return head.replace(marker, marker + runtime_defines())


# -- base.h and policy.c --------------------------------------------------------------------

_BASE = """#include "policy.c"

TWIN double twin_steering_time(int has_step, double h) { return steering_time(has_step, h); }
TWIN double twin_saturate(double value, double limit) { return saturate(value, limit); }
TWIN double twin_clamp(double value, double low, double high) { return clamp(value, low, high); }

TWIN int twin_limit_steering(double phi, double *omega, double phi_max, double time)
{
    return limit_steering(phi, omega, phi_max, time);
}

/* out: u1, u2, margin */
TWIN void twin_damped_solve(const double *d, const double *w, double margin_warn, double *out)
{
    damped_solve(d, w, margin_warn, &out[0], &out[1], &out[2]);
}

TWIN int twin_chain_stable(const double *k, int r) { return chain_stable(k, r); }

TWIN int twin_chain_poles_within(const double *k, int r, double bound)
{
    return chain_poles_within(k, r, bound);
}

/* n updates of one Alarm: whether each logged, and `raised` after it. */
TWIN void twin_alarm_run(int n, const int *active, const int *cleared, int *logged, int *raised)
{
    Alarm a = {0};
    int k;
    for (k = 0; k < n; k++) {
        logged[k] = alarm_update(&a, active[k], cleared[k]);
        raised[k] = a.raised;
    }
}

/* n updates of one Episodes: whether each logged, and its counts after it. */
TWIN void twin_episodes_run(int n, const int *active, int *logged, long *count, long *steps)
{
    Episodes e = {0, 0, 0};
    int k;
    for (k = 0; k < n; k++) {
        logged[k] = episodes_update(&e, active[k]);
        count[k] = e.count;
        steps[k] = e.steps;
    }
}

TWIN int twin_limits_acts(const double *y, double omega_max, const double *rate_limits,
                          int n_rates, double phi_max, int steering, double omega,
                          const double *rates, double time)
{
    return limits_acts(y, omega_max, rate_limits, n_rates, phi_max, steering, omega, rates,
                       time);
}

/* n calls of one CommandLimits' apply, call k at y + k * n_y with omega[k] and
 * rates + k * n_rates (both limited in place); noted[k]: whether the call logged. */
TWIN void twin_limits_run(int n, const double *y, int n_y, double omega_max,
                          const double *rate_limits, int n_rates, double phi_max, int steering,
                          double *omega, double *rates, const double *time, int *noted)
{
    CommandLimits lim;
    int k;
    memset(&lim, 0, sizeof lim);
    for (k = 0; k < n; k++) {
        Notes notes;
        notes.text[0] = '\\0';
        limits_apply(&lim, y + (size_t)k * (size_t)n_y, omega_max, rate_limits, n_rates,
                     phi_max, steering, &omega[k], rates + (size_t)k * (size_t)n_rates, &notes,
                     time[k]);
        noted[k] = notes.text[0] != '\\0';
    }
}
"""


def base_source() -> str:
    """The shim of policy.c (and base.h's helpers, as every shim)."""
    return _head() + _BASE


# -- path.c and geometric.c ----------------------------------------------------------------

_PATH = """#include "policy.c"
#include "path.c"
#include "geometric.c"

static void twin_projection(const Projection *p, double *out)
{
    out[0] = p->l;
    out[1] = p->x;
    out[2] = p->y;
    out[3] = p->distance;
    out[4] = p->converged;
}

/* out: l, x, y, distance, converged */
TWIN int twin_path_project(double px, double py, int has_guess, double guess, double *out,
                           char *error)
{
    Projection p;
    Message m;
    if (path_project(px, py, has_guess, guess, &p, &m) != 0) {
        twin_message(&m, error);
        return -1;
    }
    twin_projection(&p, out);
    return 0;
}

TWIN int twin_path_global(double px, double py, int has_guess, double guess, double *out,
                          char *error)
{
    Projection p;
    Message m;
    if (path_global(px, py, has_guess, guess, &p, &m) != 0) {
        twin_message(&m, error);
        return -1;
    }
    twin_projection(&p, out);
    return 0;
}

TWIN int twin_path_arc_length(double l, double *value, char *error)
{
    Message m;
    if (path_arc_length(l, value, &m) != 0) {
        twin_message(&m, error);
        return -1;
    }
    return 0;
}

TWIN int twin_path_tube_margin(double l, double px, double py, double *value, char *error)
{
    Message m;
    if (path_tube_margin(l, px, py, value, &m) != 0) {
        twin_message(&m, error);
        return -1;
    }
    return 0;
}

TWIN double twin_path_wrap(double l) { return path_wrap(l); }

static void twin_put_frame(const PathFrame *f, double *out)
{
    out[0] = f->l;
    out[1] = f->eta1;
    out[2] = f->x;
    out[3] = f->y;
    out[4] = f->heading;
    out[5] = f->offset;
    out[6] = f->curvature;
    out[7] = f->tube;
}

static void twin_get_frame(const double *in, PathFrame *f)
{
    f->l = in[0];
    f->eta1 = in[1];
    f->x = in[2];
    f->y = in[3];
    f->heading = in[4];
    f->offset = in[5];
    f->curvature = in[6];
    f->tube = in[7];
}

/* warm: has_guess, guess (updated as the law's WarmStart); frame: PathFrame's 8 fields */
TWIN int twin_geo_frame(double *warm, double px, double py, int direction, double *frame,
                        char *error)
{
    WarmStart w;
    PathFrame f;
    Message m;
    int failed;
    w.has_guess = warm[0] != 0.0;
    w.guess = warm[1];
    failed = geo_frame(&w, px, py, direction, &f, &m);
    warm[0] = w.has_guess;
    warm[1] = w.guess;
    if (failed != 0) {
        twin_message(&m, error);
        return -1;
    }
    twin_put_frame(&f, frame);
    return 0;
}

TWIN int twin_geo_point_ahead(const double *frame, double distance, int direction, double *g,
                              char *error)
{
    PathFrame f;
    Message m;
    twin_get_frame(frame, &f);
    if (geo_point_ahead(&f, distance, direction, &g[0], &g[1], &m) != 0) {
        twin_message(&m, error);
        return -1;
    }
    return 0;
}


TWIN double twin_wrap_angle(double angle) { return wrap_angle(angle); }
"""


def path_source(law: Any) -> str:
    """The shim of path.c and geometric.c on a geometric law's path.

    What the geometric laws' export prints for ``law``
    (:class:`~controllers.geometric.GeometricPathLaw`): the path's tables and
    ``geo_curve_jet``, ``Path.jet_function(2)`` printed as C.
    """
    return _head() + geometric_path(law) + _PATH


# -- integrate.c and unicycle_flow.c -------------------------------------------------------

_PLANT = """
/* x advanced in place over h with u held; lengths: the plant's, in order. */
TWIN int twin_plant_step_held(const double *lengths, double t, double *x, const double *u,
                              double h, char *error)
{
    Values v;
    Message m;
    int k;
    memset(&v, 0, sizeof v);
    for (k = 0; k < TWIN_LENGTHS; k++)
        v.r[k] = lengths[k];
    if (plant_step_held(&v, t, x, u, h, &m) != 0) {
        twin_message(&m, error);
        return -1;
    }
    return 0;
}
"""

_FLOW = """
TWIN void twin_plant_flow(double *x, const double *u, double h) { plant_flow(x, u, h); }
"""


def plant_source(plant: Any) -> str:
    """The shim of integrate.c (and the exact flow, if any) for ``plant``'s model.

    What :func:`~fmus.native.components.plant_model_source` prints, the
    lengths read from ``Values.r[0..]`` in the plant's order.
    """
    n = len(plant.parameters)
    code, runtime = plant_model_source(plant, list(range(n)))
    includes = "".join(f'#include "{name}"\n' for name in runtime)
    flow = _FLOW if "unicycle_flow.c" in runtime else ""
    return (_head(n) + f"#define TWIN_LENGTHS {n}\n" + code + includes + _PLANT + flow)


# -- spline.c ------------------------------------------------------------------------------

_SPLINE = """
TWIN double twin_spline_value(int axis, int order, double l)
{{
    return spline_value(&{name}, axis, order, l);
}}

TWIN double twin_spline_length(void) {{ return {name}.length; }}
"""


def spline_source(spline: Any) -> str:
    """The shim of spline.c over ``spline``'s tables (what ``spline_tables`` prints)."""
    return _head() + spline_tables(spline) + _SPLINE.format(name=spline_table_name(spline))


# -- path_law.c: the report and the hold ------------------------------------------------------

_LAW = """
TWIN int twin_n_outputs(void) { return N_OUTPUTS; }

/* law_report on a fresh LawState's alarms carried through n points: trouble[k] (0 none,
 * 1 state, 2 tube, 3 chain) and tube[k]; noted[k] whether point k logged, and after it the
 * alarms' raised flags (state, tube) in raised[2k], raised[2k + 1]. */
TWIN void twin_law_report_run(const double *r, int n, const int *trouble, const double *tube,
                              int *noted, int *raised)
{
    static LawState s;
    Values v;
    int k;
    memset(&v, 0, sizeof v);
    memcpy(v.r, r, sizeof v.r);
    law_reset(&s);
    for (k = 0; k < n; k++) {
        Point pt;
        Notes notes;
        notes.text[0] = '\\0';
        pt.trouble = trouble[k];
        pt.has_lam = 1;
        pt.lam = 0.0;
        pt.tube = tube[k];
        law_report(&s, &v, &pt, &notes);
        noted[k] = notes.text[0] != '\\0';
        raised[2 * k] = s.state_alarm.raised;
        raised[2 * k + 1] = s.tube_alarm.raised;
    }
}

/* The hold's command at (y, z = none) from the warm start guess, for a step h:
 * law_measure_at and family_control at the sample, then law_look_ahead.
 * Returns -1 (the law fails at the sample), 0 (the sample is not trusted, or the hold falls
 * back to it) or 1 with held: whether it averaged the speed, the speed, omega, and at: the
 * state the policy limits it at. */
TWIN int twin_law_look_ahead(const double *r, const double *y, int has_guess, double guess,
                             double h, int has_previous, const double *previous, double *held,
                             double *at, char *error)
{
    static LawState s;
    Values v;
    double values[N_VALUES > 0 ? N_VALUES : 1], z[N_Z > 0 ? N_Z : 1];
    Point pt;
    Command cmd, out;
    Sampling sampling;
    Message m;
    int found;
    memset(&v, 0, sizeof v);
    memset(&out, 0, sizeof out);
    memcpy(v.r, r, sizeof v.r);
    law_reset(&s);
    family_initial_state(&v, z);
    memset(&cmd, 0, sizeof cmd);
    if (law_measure_at(&v, y, z, has_guess, guess, values, &pt, &m) != 0) {
        twin_message(&m, error);
        return -1;
    }
    if (pt.trouble != TROUBLE_NONE)
        return 0;
    if (pt.has_lam && path_arc_length(pt.lam, &s.eta1, &m) != 0) {
        twin_message(&m, error);
        return -1;
    }
    if (family_control(&s, &v, 0.0, y, z, values, s.eta1, &cmd, &m) != 0) {
        twin_message(&m, error);
        return -1;
    }
    sampling.has_step = 1;
    sampling.step = h;
    sampling.has_previous = has_previous;
    sampling.previous = previous;
    found = law_look_ahead(&s, &v, 0.0, y, z, &cmd, pt.has_lam, pt.lam, &sampling, &out, at);
    if (found) {
        held[0] = out.has_speed;
        held[1] = out.speed;
        held[2] = out.omega;
    }
    return found;
}
"""


def law_shim_source(law_class: type, params: Mapping[str, Any]) -> tuple[str, dict[str, int]]:
    """The shim of path_law.c for a path-following law, and the value references it reads.

    The law's ``model.c`` part as the export prints it
    (:func:`~fmus.native.components.law_source`) and its runtime up to the
    law module, without ``controller.c`` and ``slave.c`` (no FMU: the
    wrappers pass the parameter values in ``r``, indexed by the returned
    value references: the law's inputs, outputs and parameters, in order).
    """
    law = law_class(dict(params))
    names = [*law.inputs, *(o.name for o in law.outputs), *(p.name for p in law.parameters)]
    vr = {name: k for k, name in enumerate(names)}
    source = law_source(law_class, params, vr)
    runtime = [name for name in source.runtime if name != "controller.c"]
    includes = "".join(f'#include "{name}"\n' for name in runtime)
    # law_evaluate (the controller's entry) and family_* hooks that controller.c would call
    tail = ("static void twin_unused(void) { (void)family_check; (void)law_evaluate; "
            "(void)family_remember; (void)family_outputs; (void)family_advance; "
            "(void)family_escape_rates; (void)law_straighten; }\n"
            "TWIN void twin_touch(void) { (void)twin_unused; }\n")
    return _head(len(names)) + source.code + includes + tail + _LAW, vr


# -- building and calling ------------------------------------------------------------------

_D = ctypes.c_double
_I = ctypes.c_int
_PD = ctypes.POINTER(ctypes.c_double)
_PI = ctypes.POINTER(ctypes.c_int)
_PL = ctypes.POINTER(ctypes.c_long)
_PC = ctypes.c_char_p

_SIGNATURES: dict[str, tuple[Any, tuple[Any, ...]]] = {
    "twin_py_hypot": (_D, (_D, _D)),
    "twin_py_mod": (_D, (_D, _D)),
    "twin_bisect_right": (_I, (_PD, _I, _D)),
    "twin_all_finite": (_I, (_PD, _I)),
    "twin_steering_time": (_D, (_I, _D)),
    "twin_saturate": (_D, (_D, _D)),
    "twin_clamp": (_D, (_D, _D, _D)),
    "twin_limit_steering": (_I, (_D, _PD, _D, _D)),
    "twin_damped_solve": (None, (_PD, _PD, _D, _PD)),
    "twin_chain_stable": (_I, (_PD, _I)),
    "twin_chain_poles_within": (_I, (_PD, _I, _D)),
    "twin_alarm_run": (None, (_I, _PI, _PI, _PI, _PI)),
    "twin_episodes_run": (None, (_I, _PI, _PI, _PL, _PL)),
    "twin_limits_acts": (_I, (_PD, _D, _PD, _I, _D, _I, _D, _PD, _D)),
    "twin_limits_run": (None, (_I, _PD, _I, _D, _PD, _I, _D, _I, _PD, _PD, _PD, _PI)),
    "twin_path_project": (_I, (_D, _D, _I, _D, _PD, _PC)),
    "twin_path_global": (_I, (_D, _D, _I, _D, _PD, _PC)),
    "twin_path_arc_length": (_I, (_D, _PD, _PC)),
    "twin_path_tube_margin": (_I, (_D, _D, _D, _PD, _PC)),
    "twin_path_wrap": (_D, (_D,)),
    "twin_geo_frame": (_I, (_PD, _D, _D, _I, _PD, _PC)),
    "twin_geo_point_ahead": (_I, (_PD, _D, _I, _PD, _PC)),
    "twin_wrap_angle": (_D, (_D,)),
    "twin_plant_step_held": (_I, (_PD, _D, _PD, _PD, _D, _PC)),
    "twin_plant_flow": (None, (_PD, _PD, _D)),
    "twin_spline_value": (_D, (_I, _I, _D)),
    "twin_spline_length": (_D, ()),
    "twin_n_outputs": (_I, ()),
    "twin_law_report_run": (None, (_PD, _I, _PI, _PD, _PI, _PI)),
    "twin_law_look_ahead": (_I, (_PD, _PD, _I, _D, _D, _I, _PD, _PD, _PD, _PC)),
}


class TwinError(RuntimeError):
    """A C function of the runtime failed: its message."""


def _doubles(values: Sequence[float]) -> ctypes.Array:
    return (ctypes.c_double * max(1, len(values)))(*map(float, values))


def _ints(values: Sequence[int]) -> ctypes.Array:
    return (ctypes.c_int * max(1, len(values)))(*map(int, values))


@dataclass
class Shim:
    """One compiled shim: its ``twin_*`` functions with their C signatures, and helpers
    that call them with Python numbers (lists in, lists out; a failure raises
    :class:`TwinError` with the C message)."""

    name: str
    library: ctypes.CDLL

    def __post_init__(self) -> None:
        for symbol, (restype, argtypes) in _SIGNATURES.items():
            function = getattr(self.library, symbol, None)
            if function is not None:
                function.restype = restype
                function.argtypes = argtypes

    def __getattr__(self, symbol: str) -> Any:
        # only reached for what the dataclass does not hold: the C functions
        if not symbol.startswith("twin_"):
            raise AttributeError(symbol)
        return getattr(self.library, symbol)

    @staticmethod
    def _checked(status: int, error: ctypes.Array) -> None:
        if status != 0:
            raise TwinError(error.value.decode("utf-8", "replace"))

    # base.h, policy.c
    def bisect_right(self, a: Sequence[float], x: float) -> int:
        return self.library.twin_bisect_right(_doubles(a), len(a), x)

    def limit_steering(self, phi: float, omega: float, phi_max: float,
                       time: float) -> tuple[float, bool]:
        rate = ctypes.c_double(omega)
        active = self.library.twin_limit_steering(phi, ctypes.byref(rate), phi_max, time)
        return rate.value, bool(active)

    def damped_solve(self, d: Sequence[Sequence[float]], w: Sequence[float],
                     margin_warn: float) -> tuple[float, float, float]:
        out = _doubles([0.0] * 3)
        self.library.twin_damped_solve(_doubles([*d[0], *d[1]]), _doubles(w), margin_warn, out)
        return out[0], out[1], out[2]

    def chain_stable(self, k: Sequence[float]) -> bool:
        return bool(self.library.twin_chain_stable(_doubles(k), len(k)))

    def chain_poles_within(self, k: Sequence[float], bound: float) -> bool:
        return bool(self.library.twin_chain_poles_within(_doubles(k), len(k), bound))

    def alarm_run(self, active: Sequence[bool],
                  cleared: Sequence[bool]) -> tuple[list[bool], list[bool]]:
        n = len(active)
        logged, raised = _ints([0] * n), _ints([0] * n)
        self.library.twin_alarm_run(n, _ints(active), _ints(cleared), logged, raised)
        return [bool(v) for v in logged[:n]], [bool(v) for v in raised[:n]]

    def episodes_run(self, active: Sequence[bool]) -> tuple[list[bool], list[int], list[int]]:
        n = len(active)
        logged = _ints([0] * n)
        count, steps = (ctypes.c_long * max(1, n))(), (ctypes.c_long * max(1, n))()
        self.library.twin_episodes_run(n, _ints(active), logged, count, steps)
        return [bool(v) for v in logged[:n]], list(count[:n]), list(steps[:n])

    def limits_acts(self, y: Sequence[float], omega_max: float, rate_limits: Sequence[float],
                    phi_max: float, steering: int, omega: float, rates: Sequence[float],
                    time: float) -> bool:
        return bool(self.library.twin_limits_acts(
            _doubles(y), omega_max, _doubles(rate_limits), len(rate_limits), phi_max, steering,
            omega, _doubles(rates), time))

    def limits_run(self, ys: Sequence[Sequence[float]], omega_max: float,
                   rate_limits: Sequence[float], phi_max: float, steering: int,
                   omegas: Sequence[float], rates: Sequence[Sequence[float]],
                   times: Sequence[float]) -> tuple[list[float], list[list[float]], list[bool]]:
        n, n_y, n_rates = len(ys), len(ys[0]), len(rate_limits)
        omega = _doubles(omegas)
        flat = _doubles([r for row in rates for r in row])
        noted = _ints([0] * n)
        self.library.twin_limits_run(n, _doubles([v for row in ys for v in row]), n_y,
                                     omega_max, _doubles(rate_limits), n_rates, phi_max,
                                     steering, omega, flat, _doubles(times), noted)
        return (list(omega[:n]), [list(flat[k * n_rates:(k + 1) * n_rates]) for k in range(n)],
                [bool(v) for v in noted[:n]])

    # path.c, geometric.c
    def project(self, px: float, py: float, guess: float | None = None,
                global_only: bool = False) -> tuple[float, float, float, float, bool]:
        """``(l, x, y, distance, converged)`` of path_project (global_only: path_global)."""
        out, error = _doubles([0.0] * 5), ctypes.create_string_buffer(MESSAGE_SIZE)
        call = self.library.twin_path_global if global_only else self.library.twin_path_project
        self._checked(call(px, py, int(guess is not None),
                           0.0 if guess is None else guess, out, error), error)
        return out[0], out[1], out[2], out[3], bool(out[4])

    def arc_length(self, l: float) -> float:
        value, error = ctypes.c_double(), ctypes.create_string_buffer(MESSAGE_SIZE)
        self._checked(self.library.twin_path_arc_length(l, ctypes.byref(value), error), error)
        return value.value

    def tube_margin(self, l: float, px: float, py: float) -> float:
        value, error = ctypes.c_double(), ctypes.create_string_buffer(MESSAGE_SIZE)
        self._checked(self.library.twin_path_tube_margin(l, px, py, ctypes.byref(value), error),
                      error)
        return value.value

    def frame(self, px: float, py: float, direction: int,
              guess: float | None) -> tuple[tuple[float, ...], float]:
        """geo_frame's 8 numbers (PathFrame's fields) and the warm start after it."""
        warm = _doubles([float(guess is not None), 0.0 if guess is None else guess])
        out, error = _doubles([0.0] * 8), ctypes.create_string_buffer(MESSAGE_SIZE)
        self._checked(self.library.twin_geo_frame(warm, px, py, direction, out, error), error)
        return tuple(out[:8]), warm[1]

    def point_ahead(self, frame: Sequence[float], distance: float,
                    direction: int) -> tuple[float, float]:
        out, error = _doubles([0.0] * 2), ctypes.create_string_buffer(MESSAGE_SIZE)
        self._checked(self.library.twin_geo_point_ahead(_doubles(frame), distance, direction,
                                                        out, error), error)
        return out[0], out[1]

    # integrate.c, unicycle_flow.c
    def step_held(self, lengths: Sequence[float], t: float, x: Sequence[float],
                  u: Sequence[float], h: float) -> list[float]:
        state, error = _doubles(x), ctypes.create_string_buffer(MESSAGE_SIZE)
        self._checked(self.library.twin_plant_step_held(_doubles(lengths), t, state,
                                                        _doubles(u), h, error), error)
        return list(state[:len(x)])

    def flow(self, x: Sequence[float], u: Sequence[float], h: float) -> list[float]:
        state = _doubles(x)
        self.library.twin_plant_flow(state, _doubles(u), h)
        return list(state[:len(x)])

    # path_law.c
    def law_report_run(self, r: Sequence[float], trouble: Sequence[int],
                       tube: Sequence[float]) -> tuple[list[bool], list[tuple[bool, bool]]]:
        n = len(trouble)
        noted, raised = _ints([0] * n), _ints([0] * (2 * n))
        self.library.twin_law_report_run(_doubles(r), n, _ints(trouble), _doubles(tube), noted,
                                         raised)
        return ([bool(v) for v in noted[:n]],
                [(bool(raised[2 * k]), bool(raised[2 * k + 1])) for k in range(n)])

    def law_look_ahead(self, r: Sequence[float], y: Sequence[float], guess: float | None,
                       h: float, previous: Sequence[float] = ()
                       ) -> tuple[bool, tuple[float | None, float], list[float]]:
        """``(found, (speed or None, omega), at)`` of the hold at the sample ``y``.

        found False: the sample is not trusted or the hold falls back to the law there.
        """
        held, at = _doubles([0.0] * 3), _doubles([0.0] * len(y))
        error = ctypes.create_string_buffer(MESSAGE_SIZE)
        n_out = self.library.twin_n_outputs()
        found = self.library.twin_law_look_ahead(
            _doubles(r), _doubles(y), int(guess is not None), 0.0 if guess is None else guess,
            h, int(len(previous) > 0), _doubles(list(previous) or [0.0] * n_out), held, at,
            error)
        if found < 0:
            raise TwinError(error.value.decode("utf-8", "replace"))
        return bool(found), (held[1] if held[0] else None, held[2]), list(at[:len(y)])


def build(sources: Mapping[str, str], folder: Path) -> dict[str, Shim]:
    """Compile the shims ``name -> C text`` in ``folder`` side by side; load them.

    Compiled as the export compiles a native FMU (``_CFLAGS``, fmpy's FMI
    headers, the runtime folder on the include path), warnings as errors.

    Raises
    ------
    RuntimeError
        A shim that does not compile: its compiler's output.
    """
    cc = native_fmus.require_compiler()
    folder.mkdir(parents=True, exist_ok=True)
    running = {}
    for name, text in sources.items():
        # a prefix: a shim named after a runtime file would include itself ("spline.c")
        source, library = folder / f"twin-{name}.c", folder / f"twin-{name}.so"
        source.write_text(text)
        command = [cc, *_CFLAGS, "-Werror", "-I", str(HEADERS), "-I", str(RUNTIME_DIR),
                   str(source), "-o", str(library), "-lm"]
        running[name] = (subprocess.Popen(command, stdout=subprocess.PIPE,
                                          stderr=subprocess.STDOUT, text=True), library)
    shims = {}
    failures = []
    for name, (process, library) in running.items():
        said, _ = process.communicate()
        if process.returncode != 0:
            failures.append(f"{name}: {said[-3000:]}")
        else:
            shims[name] = Shim(name, ctypes.CDLL(str(library)))
    if failures:
        raise RuntimeError("a test shim of the native runtime does not compile:\n"
                           + "\n".join(failures))
    return shims


# -- comparing doubles -----------------------------------------------------------------------

def bits(value: float) -> int:
    """The IEEE 754 bit pattern of a double."""
    return struct.unpack("<Q", struct.pack("<d", value))[0]


def same_double(a: float, b: float) -> bool:
    """Bit for bit equal (signed zeros told apart), or both NaN (of any payload)."""
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return bits(a) == bits(b)
