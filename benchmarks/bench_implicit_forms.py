"""The implicit forms side by side on the thesis's curves (chapter 5).

Usage::

    python benchmarks/bench_implicit_forms.py [--law car|unicycle] [--tol 1e-3]
                                              [--pieces 16 32] [--stop-time 25]
                                              [--tail 10] [--offset 0.25]
                                              [--curves sine 5.22 cassini] [--jet-calls 400]
                                              [--methods distance chebyshev ...] [--quick]

Curves, given by their parametric form only (``path_implicit`` empty):

* ``sine``: (5.8), sigma = (sin l, l), l in [0, 4 pi], open;
* ``5.22``: sigma = (2 cos l + cos 8l, 2 sin l + sin 8l), l in [0, 2 pi], closed;
* ``cassini``: the Cassinian oval (5.23) with a = 1, b = 1.25,
  r = sqrt(a^2 cos 2l + sqrt(b^4 - a^4 + a^4 cos^2 2l)), sigma = (r cos l,
  r sin l), l in [0, 2 pi], closed.

Forms (``path_implicit_method``): ``distance`` (the signed distance through
the closest point) and the resultant forms ``chebyshev``, ``bernstein-lsq``,
``bernstein`` with ``path_implicit_pieces = 0`` (the automatic choice of
:func:`controllers.implicitization.piecewise_implicit`) at
``path_implicit_tol = --tol``; ``chebyshev`` and ``bernstein-lsq`` also at the
explicit piece counts ``--pieces``.

For each curve and form the law (``CarDTFL`` by default, ``speed_ref`` 0.5,
``v_nominal`` 0.5) is built from its parameters, so the form is what the
law derives; a form that cannot be built is a row with its one-line reason.
Columns:

* pieces; deg p: degree of the approximation per piece (range); deg s:
  degree of the resultant per piece (range); approx err: the largest
  ``sup |sigma - p|`` of the pieces;
* max abs s: ``max |s(sigma(l), l)|`` on 4000 points of the curve;
  min grad: the smallest ``|grad s|`` there; s/grad: ``max |s| / |grad s|``,
  the first-order distance from the path to the zero set of s [m];
  blend gap: ``max |s_i - s_j|`` of the two pieces of a blending zone, on
  the curve (what the weights' l-derivatives, scaled by ``(2 delta)^-k``,
  turn into the jet's l-derivatives); s_lll/v^3: the largest
  ``|d^3 s / dl^3| / |sigma'(l)|^3`` on the curve, the third derivative of
  s in the closest point's arc length (resultant forms: s depends on l
  only through the weights, so this is the blending alone, about
  ``gap x 52.5 / (2 delta |sigma'|)^3``; the car's law uses it, times the
  cube of the speed along the path);
* form s / law s: the time to build the form (``implicit_form``, timed
  inside the law's construction) and to construct the whole law (parse,
  form, symbolic derivation, lambdify; SymPy's cache makes later
  constructions of the same law cheaper, so the law column depends on the
  order); jet us: one call of the form's ``jet_function`` of the partials
  the law needs (recorded from the law's own request) / of the full jet of
  order <= 3 (all ``(i, j, k)`` with ``i + j + k <= 3``) at points near the
  path;
* the closed loop: the law and the plant
  (:func:`pathfollow.studies.closed_loop.sampled_loop`, Gauss-Seidel), h = 0.01,
  from ``--offset`` m to the right of sigma(l_start) (0.3 on the sine, 0
  on the closed curves: their outermost point) heading along the path, at
  rest (zeta = 0, phi = 0), for ``--stop-time`` s; t(d<1e-2): from when on
  the distance to the true path (``Path.project_global`` of the parametric
  path: the distance to the path as a set) stays below 1e-2 m;
  tail max d: its largest value over the last ``--tail`` s; warnings: the
  law's warnings by kind (steer: steering-rate limit, D: damped decoupling
  matrix, tube: left the tube, eval: law not evaluable; each counted once
  per episode, as the law logs them) and omega_max: the number of steps at
  which the command omega was clipped to +-omega_max (not logged by the law).

Timings are wall clock on a shared VM (10-30 % noise); everything printed is
measured in this run. This is a script, not a test. ``--quick`` is a smoke
run: the sine, two forms, 2 s of closed loop, few jet calls.
"""
from __future__ import annotations

import argparse
import math
import statistics
import sys
import time

import numpy as np


import pathfollow.controllers.path_setup as path_setup  # noqa: E402
from pathfollow.controllers.dtfl import CarDTFL, UnicycleDTFL  # noqa: E402
from pathfollow.controllers.errors import ParameterError, PathError  # noqa: E402
from pathfollow.controllers.implicitization import PiecewiseImplicit  # noqa: E402
from pathfollow.controllers.paths import Path, PathSpec  # noqa: E402
from pathfollow.studies.closed_loop import sampled_loop  # noqa: E402
from pathfollow.controllers.errors import one_line  # noqa: E402

CASSINI_A, CASSINI_B = 1.0, 1.25
_R = (f"sqrt({CASSINI_A}**2*cos(2*l) + sqrt({CASSINI_B}**4 - {CASSINI_A}**4 "
      f"+ {CASSINI_A}**4*cos(2*l)**2))")
CURVES = {
    "sine": ("(5.8) (sin l, l), [0, 4pi] open", "sin(l)", "l", 0.0, 4 * math.pi, False),
    "5.22": ("(5.22) (2cos l + cos 8l, 2sin l + sin 8l), closed", "2*cos(l) + cos(8*l)",
             "2*sin(l) + sin(8*l)", 0.0, 2 * math.pi, True),
    "cassini": (f"(5.23) Cassini a = {CASSINI_A:g}, b = {CASSINI_B:g}, closed", f"{_R}*cos(l)",
                f"{_R}*sin(l)", 0.0, 2 * math.pi, True),
}
METHODS = ("distance", "chebyshev", "bernstein-lsq", "bernstein")
JET3 = [(i, j, k) for i in range(4) for j in range(4) for k in range(4) if i + j + k <= 3]
H = 0.01
# The closed loop starts --offset m to the right of sigma(START[curve]): a
# point whose closest point on the whole path is that one ((5.22) crosses
# itself: 0.25 m right of sigma(0.3) is 0.04 m from sigma(1.50)).
START = {"sine": 0.3, "5.22": 0.0, "cassini": 0.0}
WARNING_KINDS = (("steering rate limited", "steer"), ("decoupling matrix", "D"),
                 ("tubular neighbourhood", "tube"), ("cannot be evaluated", "eval"),
                 ("non-finite", "eval"))


def curve_params(name: str) -> dict:
    _, x, y, l0, l1, closed = CURVES[name]
    return {"path_x": x, "path_y": y, "path_l0": l0, "path_l1": l1, "path_closed": closed,
            "path_implicit": ""}


def build_law(cls, name: str, method: str, pieces: int, tol: float):
    """Construct the law; return (law or None, reason, form seconds, law seconds)."""
    params = dict(curve_params(name), path_implicit_method=method,
                  path_implicit_pieces=pieces, path_implicit_tol=tol,
                  v_nominal=0.5, speed_ref="0.5")
    spent = []
    original = path_setup.implicit_form

    def timed(*args, **kwargs):
        start = time.perf_counter()
        try:
            return original(*args, **kwargs)
        finally:
            spent.append(time.perf_counter() - start)

    path_setup.implicit_form = timed  # path_from_params calls it by this name
    start = time.perf_counter()
    try:
        law = cls(params)
        reason = ""
    except (PathError, ParameterError) as error:
        # one line, and a markdown table cell: "|grad s|" would split it
        law, reason = None, one_line(str(error)).replace("|", "\\|")
    finally:
        path_setup.implicit_form = original
    return law, reason, sum(spent), time.perf_counter() - start


def law_jet_indices(cls) -> tuple:
    """The partials of s the law asks its form for (recorded once, on a circle)."""
    asked = []
    original = PiecewiseImplicit.jet_function

    def recording(self, indices):
        asked.append(tuple(indices))
        return original(self, indices)

    PiecewiseImplicit.jet_function = recording
    try:
        cls({"path_implicit": "", "path_implicit_method": "chebyshev"})
    finally:
        PiecewiseImplicit.jet_function = original
    return asked[0]


def span(values) -> str:
    lo, hi = min(values), max(values)
    return f"{lo}" if lo == hi else f"{lo}-{hi}"


def form_quality(form, path: Path) -> dict:
    """Residual, gradient and blend gap of a form on 4000 points of the curve."""
    ls = np.linspace(path.l0, path.l1, 4000, endpoint=not path.closed)
    points = path.points(ls)
    jet = form.jet_function([(0, 0, 0), (1, 0, 0), (0, 1, 0)])
    values = np.array([jet(x, y, l) for (x, y), l in zip(points.T, ls)])
    grad = np.hypot(values[:, 1], values[:, 2])
    out = {"s": float(np.max(np.abs(values[:, 0]))), "grad": float(np.min(grad)),
           "dist": float(np.max(np.abs(values[:, 0]) / grad)), "gap": None, "slll": None}
    if isinstance(form, PiecewiseImplicit):
        third = form.jet_function([(0, 0, 3)])
        speed = [path.arc_speed(l) for l in ls]
        out["slll"] = max(abs(third(x, y, l)[0]) / v ** 3
                          for (x, y), l, v in zip(points.T, ls, speed))
        gap = 0.0
        for (x, y), l in zip(points.T, ls):
            active = form.weights(l)
            if len(active) == 2:
                a, b = (float(form.polynomials[p](x, y)) for p, _ in active)
                gap = max(gap, abs(a - b))
        out["gap"] = gap
    return out


def sample_points(law, path: Path, n: int) -> list[tuple[float, float, float]]:
    """n points within 0.1 of the path, with their closest-point parameters."""
    rng = np.random.default_rng(0)
    ls = np.linspace(path.l0, path.l1, n, endpoint=not path.closed)
    out = []
    for l in ls:
        sigma, d1, _, _ = path.derivatives(l)
        normal = np.array([-d1[1], d1[0]]) / math.hypot(*d1)
        p = sigma + rng.uniform(-0.1, 0.1) * normal
        out.append((float(p[0]), float(p[1]), float(path.project(p, l).l)))
    return out


def time_calls(function, points, repeats: int = 5) -> float:
    """Median over ``repeats`` of the mean time of one call [us]."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        for x, y, l in points:
            function(x, y, l)
        times.append((time.perf_counter() - start) / len(points))
    return 1e6 * statistics.median(times)


def closed_loop(law, path: Path, l_start: float, stop_time: float, tail: float,
                offset: float) -> dict:
    """Run law + plant from ``offset`` m right of sigma(l_start); distance to the true path."""
    sigma, d1, _, _ = path.derivatives(l_start)
    normal = np.array([-d1[1], d1[0]]) / math.hypot(*d1)
    p = sigma - offset * normal
    plant = law.plant
    y = [float(p[0]), float(p[1]), math.atan2(d1[1], d1[0])]
    y += [0.0] * (len(plant.states) - 3)
    params = {q.name: float(law.params[q.name]) for q in plant.parameters}
    steps = int(round(stop_time / H))
    loop = sampled_loop(plant, params, y, law, H, steps * H)
    warnings: dict[str, int] = {}
    for row, text in loop.warnings:
        if row < steps:  # the evaluations whose commands were applied
            kind = next((short for key, short in WARNING_KINDS if key in text), "other")
            warnings[kind] = warnings.get(kind, 0) + 1
    clipped = int(np.count_nonzero(np.abs(loop.column("controller.omega")[:steps])
                                   >= law.omega_max))
    if clipped:
        warnings["omega_max"] = clipped
    distance = np.full(steps, math.inf)
    # the distance to the path as a set: global, not warm-started
    for k, point in enumerate(loop.points[1:]):
        distance[k] = path.project_global(point).distance
    if loop.failure:
        warnings["plant" if loop.failure.startswith("plant") else "eval"] = 1
    t = H * (1 + np.arange(steps))
    above = np.nonzero(~(distance < 1e-2))[0]
    if not above.size:
        settle = 0.0
    elif above[-1] == steps - 1:
        settle = math.nan
    else:
        settle = float(t[above[-1] + 1])
    return {"settle": settle, "tail": float(np.max(distance[t > stop_time - tail])),
            "warnings": warnings}


def fmt(value, spec: str = ".2g") -> str:
    if value is None:
        return "-"
    if isinstance(value, float) and math.isnan(value):
        return "never"
    return format(value, spec)


def row(cls, name: str, method: str, pieces: int, args) -> str:
    law, reason, form_s, law_s = build_law(cls, name, method, pieces, args.tol)
    label = method if not pieces else f"{method}, pieces={pieces}"
    if law is None:
        return (f"| {name} | {label} | failed after {form_s:.2f} s: {reason} |"
                + " |" * 13)
    path = Path(PathSpec(*CURVES[name][1:3], "", *CURVES[name][3:]))  # the true path
    form = law.form
    if isinstance(form, PiecewiseImplicit):
        reports = form.reports
        count = str(len(form.polynomials))
        deg_p = span([r.degree for r in reports])
        deg_s = span([r.implicit_degree for r in reports])
        error = fmt(max(r.error for r in reports), ".2e")
    else:
        count, deg_p, deg_s, error = "-", "-", "-", "exact"
    quality = form_quality(form, path)
    points = sample_points(law, path, args.jet_calls)
    jet_law = time_calls(form.jet_function(args.jet_indices), points)
    jet_full = time_calls(form.jet_function(JET3), points)
    loop = closed_loop(law, path, START[name], args.stop_time, args.tail, args.offset)
    warnings = ", ".join(f"{k} {v}" for k, v in sorted(loop["warnings"].items())) or "-"
    return (f"| {name} | {label} | {count} | {deg_p} | {deg_s} | {error} | "
            f"{fmt(quality['s'], '.1e')} | {fmt(quality['grad'], '.2f')} | "
            f"{fmt(quality['dist'], '.1e')} | {fmt(quality['gap'], '.1e')} | "
            f"{fmt(quality['slll'], '.1e')} | "
            f"{form_s:.2f} / {law_s:.2f} | {jet_law:.0f} / {jet_full:.0f} | "
            f"{fmt(loop['settle'], '.2f')} | {fmt(loop['tail'], '.1e')} | {warnings} |")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--law", choices=("car", "unicycle"), default="car",
                        help="CarDTFL (jet of order 3, default) or UnicycleDTFL (order 2)")
    parser.add_argument("--tol", type=float, default=1e-3, help="path_implicit_tol [m]")
    parser.add_argument("--pieces", type=int, nargs="*", default=[16, 32],
                        help="explicit piece counts for chebyshev and bernstein-lsq")
    parser.add_argument("--stop-time", type=float, default=25.0)
    parser.add_argument("--tail", type=float, default=10.0,
                        help="the tail [s] over which the largest distance is taken")
    parser.add_argument("--offset", type=float, default=0.25,
                        help="start this far [m] to the right of the path")
    parser.add_argument("--curves", nargs="+", choices=tuple(CURVES), default=list(CURVES))
    parser.add_argument("--jet-calls", type=int, default=400,
                        help="points near the path at which the jet is timed")
    parser.add_argument("--methods", nargs="+", choices=METHODS, default=list(METHODS))
    parser.add_argument("--quick", action="store_true",
                        help="smoke run: sine, distance and chebyshev, no explicit counts, "
                             "2 s, 20 jet calls")
    args = parser.parse_args(argv)
    if args.quick:
        args.curves, args.methods, args.pieces = ["sine"], ["distance", "chebyshev"], []
        args.stop_time, args.tail, args.jet_calls = 2.0, 1.0, 20
    cls = CarDTFL if args.law == "car" else UnicycleDTFL
    started = time.perf_counter()
    indices = law_jet_indices(cls)
    args.jet_indices = indices  # what every row's law asks its form for
    print(f"{cls.__name__}, speed_ref 0.5, v_nominal 0.5, path_implicit_tol {args.tol:g}, "
          f"h = {H}, {args.stop_time:g} s from {args.offset:g} m right of sigma(l_start) "
          f"heading along the path, tail = last {args.tail:g} s\n")
    for name in args.curves:
        print(f"- {name}: {CURVES[name][0]}, l_start = {START[name]:g}")
    print(f"\nThe law's jet: {len(indices)} partials d^(i+j+k)s/dx^i dy^j dl^k, "
          f"i + j + k <= {max(sum(i) for i in indices)} "
          f"(all of order <= 3: {len(JET3)}).\n")
    print("| curve | form | pieces | deg p | deg s | approx err | max abs s | min grad "
          "| s/grad | blend gap | s_lll/v^3 | form s / law s | jet us (law / all <=3) "
          "| t(d<1e-2) s | tail max d | warnings |")
    print("|" + " --- |" * 16)
    for name in args.curves:
        for method in args.methods:
            print(row(cls, name, method, 0, args), flush=True)
        for pieces in args.pieces:
            for method in ("chebyshev", "bernstein-lsq"):
                print(row(cls, name, method, pieces, args), flush=True)
    print(f"\ntotal {time.perf_counter() - started:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
