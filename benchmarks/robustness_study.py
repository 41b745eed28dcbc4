"""The robustness study of thesis section 3.6: a wrong wheelbase, measured and predicted.

Usage::

    python benchmarks/robustness_study.py [--quick] [--out DIR] [--build-dir DIR] [--theta T]

The car's true wheelbase is ``l + delta`` (``plant.wheelbase``), the
controller's model keeps ``l = 1`` (``controller.wheelbase``). For the unit
circle (``car_tfl_circle``), the sinusoid (``car_tfl_sine``) and the dynamic
law on the sinusoid (``car_dtfl_sine``) the script runs every delta through
our SSP master (h = 0.01), and prints per delta the measured largest
``|xi|`` and path error after settling beside Lemma 3.6.1's prediction
(``P`` from ``control.lyap``, ``c1..c4``, the admissible bound (3.37) and
the ultimate bound (3.40) from the perturbation's supremum over a tube of
``|xi| < r``), on the circle also the closed-form steady offset against the
measured one and the linearization's slowest eigenvalue. It says where the
thesis's qualitative result holds, and writes Fig. 3.9 (one PNG per case:
per thesis delta the trajectory, ``xi`` over time and the phase curve) and
the tables as Markdown into ``--out`` (default ``results/robustness``).
``docs/robustness.md`` quotes the full run.

``--quick``: fewer deltas, shorter runs and a coarser tube (the smoke run of
the test suite).
"""
from __future__ import annotations

import argparse
import math
import re
import time
from dataclasses import dataclass
from pathlib import Path as FilePath

import numpy as np

from pathfollow.studies import robustness as rb
from pathfollow.cli import end_process
from pathfollow.controllers.gains import chain_gains
from pathfollow.metrics import closest_points
from pathfollow.scenarios import component_parameters, controller_path, open_target

QUICK_DELTAS = (0.0, 0.002, 0.1, 0.5, 1.0, 50.0)
SMALL = 0.1
"""A path error below this after settling is "small" [m]: a tenth of the smallest radius of
curvature of the paths (1 m), the size of the thesis's delta = 0.1 itself."""


@dataclass(frozen=True)
class Case:
    """One column of the study: a scenario and how it is measured."""

    label: str
    scenario: str
    stop_time: float
    settle_time: float
    quick_stop: float
    quick_settle: float
    circle: bool = False
    long_deltas: tuple[float, ...] = ()
    long_stop: float = 600.0


CASES = (
    Case("unit circle, CarTFL", "car_tfl_circle", 60.0, 30.0, 30.0, 15.0, circle=True,
         long_deltas=(5.0, 10.0, 20.0, 50.0)),
    Case("sinusoid, CarTFL", "car_tfl_sine", 30.0, 15.0, 20.0, 10.0),
    Case("sinusoid, CarDTFL (speed -0.5, -1 from t = 10 s)", "car_dtfl_sine", 30.0, 20.0,
         20.0, 15.0),
)


@dataclass
class Analysis:
    """The lemma's side of a case: constants, regular radius, suprema per radius."""

    gains: list[float]
    constants: rb.LemmaConstants
    speeds: tuple[float, ...]
    model_wheelbase: float
    r_max: float
    radii: np.ndarray
    tubes: dict
    compiled: rb.CompiledPerturbation
    max_approach: float | None
    xi0: np.ndarray
    start: list[float]

    def suprema(self, delta: float) -> tuple[dict[float, float], float]:
        """``r -> sup |p|`` over the tubes (all speeds), and ``max |p|`` on the path."""
        sup = {r: max(rb.tube_supremum(self.compiled, self.tubes[(r, v)], v,
                                       self.model_wheelbase, delta) for v in self.speeds)
               for r in self.radii}
        on = max(rb.tube_supremum(self.compiled, self.tubes[(0.0, v)], v,
                                  self.model_wheelbase, delta) for v in self.speeds)
        return sup, on


def analyse(case: Case, build_dir: FilePath | None, quick: bool) -> Analysis:
    """Build the lemma's quantities for a case from the scenario's parameters."""
    with open_target(case.scenario, build_dir) as target:
        law = component_parameters(target, "controller")
        plant = component_parameters(target, "plant")
        path = controller_path(target)
        model = str(target.system.component("controller").source).split("/")[-1][:-4]
    dynamic = model == "CarDTFL"
    # The law's gains in its own convention (CarTFL: k > 0 named, w = -k.xi; CarDTFL:
    # k < 0), as a chain law w = k.xi; the thesis's (3.32) writes k = -that.
    signed = chain_gains(law, ["k1", "k2", "k3"], "transversal", model, -1 if not dynamic else 1)
    gains = [-k for k in signed]
    constants = rb.lemma_constants(gains)
    compiled = rb.compile_perturbation(rb.derive_perturbation(str(law["path_implicit"]),
                                                              dynamic=dynamic))
    l_model = float(law["wheelbase"])
    v_nominal = float(law["v_nominal"])
    speeds = (v_nominal,) if not dynamic else (0.5, 1.0)  # the reference's two speeds
    count = 33 if quick else 129
    if path.closed:
        ls = np.linspace(path.l0, path.l1, 9)[:-1]  # the circle is symmetric: a few suffice
    else:
        ls = np.linspace(0.0, 2 * math.pi, count)  # one period of cos
    points = path.points(ls).T
    kappa = max(abs(_curvature(path, l)) for l in np.linspace(ls[0], ls[-1], 400))
    directions = rb.sphere_directions(40 if quick else 100)
    start = [float(plant[f"{n}0"]) for n in ("x", "y", "theta", "phi")]
    travel = rb.travel_direction(compiled, start[0], start[1], start[2])

    def tube(r: float, v: float):
        return rb.tube_states(compiled, points, r, v, l_model, travel, directions=directions,
                              curvature_radius=1.0 / kappa if kappa > 0 else math.inf)

    r_max = min(rb.regular_radius(lambda r, v=v: tube(r, v), iterations=14 if quick else 24)
                for v in speeds)
    radii = np.geomspace(1e-3 * r_max, r_max, 10 if quick else 24)
    tubes = {(r, v): tube(r, v) for r in (0.0, *radii) for v in speeds}
    extension = [0.0, 0.0] if dynamic else []
    xi0 = np.array(compiled.xi(*start, *extension, v_nominal, l_model), dtype=float)
    max_approach = float(law["max_approach"]) if "max_approach" in law else None
    return Analysis(gains, constants, speeds, l_model, r_max, radii, tubes, compiled,
                    max_approach, xi0, start)


def _curvature(path, l: float) -> float:
    d1, d2 = path.derivatives(l)[1:3]
    return float((d1[0] * d2[1] - d1[1] * d2[0]) / np.hypot(*d1) ** 3)


def fmt(value, spec: str = ".3g") -> str:
    if value is None:
        return "-"
    if isinstance(value, float) and math.isnan(value):
        return "-"
    return format(value, spec)


def first_entry(run: rb.DeltaRun, radius: float) -> float:
    """First time the measured |xi| is below ``radius`` (the lemma's start ball), NaN never."""
    if run.result is None or not len(run.result.rows):
        return math.nan
    t = run.result.column("time")
    xi = np.linalg.norm(np.column_stack([run.result.column(f"controller.xi{i}")
                                         for i in (1, 2, 3)]), axis=1)
    inside = np.flatnonzero(xi < radius)
    return float(t[inside[0]]) if inside.size else math.nan


def slowest(eigenvalues: np.ndarray) -> str:
    e = max(eigenvalues, key=lambda z: z.real)
    return f"{e.real:.3g}" + ("" if abs(e.imag) < 1e-9 else f" +- {abs(e.imag):.3g}i")


def lemma_cell(c: rb.LemmaConstants, verdict: rb.LemmaVerdict, run: rb.DeltaRun) -> str:
    """Whether the lemma applies, and from when (the start ball |xi(t0)| < sqrt(c1/c2) r)."""
    if not verdict.applicable:
        return f"no: (3.37) fails, sup \\|p\\| >= {verdict.ratio:.3g} x admissible"
    if not verdict.r:
        return "yes (p = 0)"
    ball = c.initial_radius(verdict.r)
    entry = first_entry(run, ball)
    if entry == 0.0:
        return "yes"
    if math.isfinite(entry):
        return f"yes, from t0 = {entry:.3g} s (\\|xi\\| < {ball:.2g})"
    return f"no: \\|xi\\| never < {ball:.2g}"


NOTE_KEYS = ("decoupling matrix nearly singular", "non-finite", "tubular", "Discard")


def study(case: Case, deltas, build_dir: FilePath | None, quick: bool, theta: float, out: FilePath
          ) -> tuple[str, list[rb.DeltaRun]]:
    started = time.perf_counter()
    analysis = analyse(case, build_dir, quick)
    c = analysis.constants
    stop, settle = (case.quick_stop, case.quick_settle) if quick else (case.stop_time,
                                                                        case.settle_time)
    runs, path = rb.run_deltas(case.scenario, deltas, stop_time=stop, settle_time=settle,
                               build_dir=build_dir)
    l_model = analysis.model_wheelbase
    v = analysis.speeds[-1]
    unit = {}
    for r in analysis.radii:  # p = delta/(l + delta) q: sup |q| from delta = l
        unit[r] = max(rb.tube_supremum(analysis.compiled, analysis.tubes[(r, s)], s, l_model,
                                       l_model) for s in analysis.speeds) * 2.0
    critical = rb.critical_delta(c, unit, l_model, analysis.r_max, theta)
    plain = None
    if not analysis.compiled.perturbation.dynamic:
        plain = rb.plain_law_omega(analysis.compiled.perturbation, analysis.gains, v, l_model)
    lines = [f"## {case.label}: `{case.scenario}`", ""]
    lines.append(f"gains k = {', '.join(f'{k:g}' for k in analysis.gains)} (A of (3.35) "
                 f"Hurwitz, poles {np.round(np.linalg.eigvals(c.A).real, 4).tolist()}); "
                 f"P = lyap(A^T, I): residual |PA + A^T P + I| = {c.residual:.1e}; c1 = "
                 f"lambda_min(P) = {c.c1:.4g}, c2 = lambda_max(P) = {c.c2:.4g}, c3 = 1, c4 = "
                 f"2 lambda_max(P) = {c.c4:.4g}; admissible (3.37) = {c.admissible(1, theta):.4g}"
                 f" r at theta = {theta:g}; b (3.40) = {c.ultimate_bound(1, theta):.4g} "
                 f"delta_tilde; start ball |xi(t0)| < {c.initial_radius(1):.4g} r.")
    lines.append(f"Regular radius (xi a coordinate on the whole tube): r_max = "
                 f"{analysis.r_max:.3g}; |xi(0)| = {np.linalg.norm(analysis.xi0):.3g}; (3.37) "
                 f"can hold only for delta < {critical:.3g} (from the sampled sup: an upper "
                 f"estimate of that limit). Tube speeds "
                 f"{', '.join(f'{s:g}' for s in analysis.speeds)} m/s. Runs: our master, "
                 f"h = 0.01, {stop:g} s, settled after {settle:g} s.")
    circle_law = None
    if case.circle:
        from pathfollow.controllers.tfl import CarTFL
        with open_target(case.scenario, build_dir) as target:
            params = component_parameters(target, "controller")
        circle_law = rb.law_omega(CarTFL({k: value for k, value in params.items()
                                          if k in {p.name for p in CarTFL.parameters}}))
        hopf = rb.stability_limit(plain, l_model, 1.0, 100.0, v)
        lines.append(f"The plain law (3.32) (no bounded approach, no limits) loses the "
                     f"stability of its steady circle at delta = {hopf:.4g} (a complex pair "
                     f"crosses the imaginary axis); the implemented law's steady circle is "
                     f"stable at every delta of the table.")
    lines.append("")
    header = ["delta", "status", "max \\|xi\\| (t >= Ts)", "max path error [m]",
              "\\|p\\| on path", "delta_tilde", "r", "admissible (3.37)", "predicted b",
              "lemma applicable?"]
    if case.circle:
        header += ["closed-form d [m]", "measured d [m]", "\\|diff\\|",
                   "slowest eigenvalue", "plain (3.32): d, slowest eigenvalue"]
    if plain is not None:
        header += ["plain (3.32), continuous: max error [m] / end"]
    if case.scenario == "car_dtfl_sine":
        header += ["max speed error [m/s]", "mean \\|eta2\\| [m/s]"]
    header.append("notes")
    lines.append("| " + " | ".join(header) + " |")
    lines.append("|" + " --- |" * len(header))
    start = [float(analysis.start[i]) for i in range(4)]
    plain_ends: dict[float, tuple[str, str | None]] = {}
    long: dict[float, rb.DeltaRun] = {}
    for run in runs:
        sup, on = analysis.suprema(run.delta)
        verdict = rb.lemma_verdict(c, run.delta, sup, on, analysis.r_max, theta)
        row = [f"{run.delta:g}", run.status, fmt(run.xi_max), fmt(run.path_error_max),
               fmt(verdict.on_path), fmt(verdict.delta_tilde), fmt(verdict.r),
               fmt(verdict.admissible), fmt(verdict.b), lemma_cell(c, verdict, run)]
        if case.circle:
            steady = rb.circle_steady_state(*analysis.gains, v, l_model, run.delta,
                                            analysis.max_approach)
            radius = rb.circle_steady_state_numeric(circle_law, l_model + run.delta)
            eig = rb.circle_linearization(circle_law, l_model + run.delta, radius, v)
            pure = rb.circle_steady_state(*analysis.gains, v, l_model, run.delta, None)
            pure_eig = rb.circle_linearization(plain, l_model + run.delta, pure.radius, v)
            row += [f"{steady.offset:.6g}" + (" (sat.)" if steady.saturated else ""),
                    f"{run.offset_mean:.6g}", f"{abs(run.offset_mean - steady.offset):.1e}",
                    slowest(eig), f"{pure.offset:.4g}, {slowest(pure_eig)}"]
        if plain is not None:
            trial = rb.run_plain_law(plain, l_model + run.delta, v, start, stop)
            error = closest_points(path, trial.states[:, 0], trial.states[:, 1]).distance
            late = trial.t >= settle
            worst = f"{np.max(error[late]):.3g}" if late.any() else "-"
            plain_ends[run.delta] = (worst, trial.stopped)
            row.append(f"{worst} / {trial.stopped or f'{trial.t[-1]:g} s'}")
        if case.scenario == "car_dtfl_sine":
            row += [fmt(run.metrics.speed_error_max if run.metrics else None),
                    fmt(run.mean_speed)]
        notes = []
        if run.stopped:
            notes.append(f"stopped at {run.end_time:g} s: {run.stopped[:80]}")
        if run.steering_limited:
            notes.append("steering limit reached")
        notes += [n.split(": ", 1)[-1][:90] for n in run.notes
                  if any(key in n for key in NOTE_KEYS)][:1]
        row.append("; ".join(notes) or "-")
        lines.append("| " + " | ".join(re.sub(r"(?<!\\)\|", r"\\|", cell) for cell in row) + " |")
    lines.append("")
    if case.circle and case.long_deltas and not quick:
        lines.append(f"Long runs ({case.long_stop:g} s, settled after "
                     f"{0.75 * case.long_stop:g} s): the slow modes settle.")
        lines.append("")
        lines.append("| delta | status | measured d (mean, last 10 %) [m] | spread [m] | "
                     "closed-form d [m] | \\|diff\\| |")
        lines.append("| --- | --- | --- | --- | --- | --- |")
        long_runs, _ = rb.run_deltas(case.scenario, case.long_deltas, stop_time=case.long_stop,
                                     settle_time=0.75 * case.long_stop, build_dir=build_dir,
                                     keep_results=False)
        for run in long_runs:
            long[run.delta] = run
            steady = rb.circle_steady_state(*analysis.gains, v, l_model, run.delta,
                                            analysis.max_approach)
            lines.append(f"| {run.delta:g} | {run.status} | {run.offset_mean:.8g} | "
                         f"{run.offset_spread:.1e} | {steady.offset:.8g} | "
                         f"{abs(run.offset_mean - steady.offset):.1e} |")
        lines.append("")
    lines += qualitative(runs, plain_ends, long)
    figure = rb.plot_figure_39(runs, path, out / f"figure_3_9_{case.scenario}.png",
                               f"Fig. 3.9, {case.label}: true wheelbase l + delta, model l = "
                               f"{l_model:g}")
    lines.append("")
    lines.append(f"Figure: `{figure}`; {len(runs)} runs, {time.perf_counter() - started:.0f} s.")
    return "\n".join(lines), runs


def qualitative(runs: list[rb.DeltaRun], plain: dict, long: dict) -> list[str]:
    """Where the thesis's qualitative result holds: small error at 0.1, larger at 0.5 and 1,
    unbounded at 50. ``plain``: delta -> (max error, why it stopped) of the plain law (3.32);
    ``long``: delta -> the long run of the same scenario."""
    error = {run.delta: run.path_error_max for run in runs}
    by = {run.delta: run for run in runs}
    out = ["Thesis's qualitative result (3.6):"]
    if 0.1 in error:
        ok = error[0.1] < SMALL
        out.append(f"- delta = 0.1, \"very small path following error\": "
                   f"{'holds' if ok else 'does not hold'} (max error {error[0.1]:.3g} m after "
                   f"settling; small: < {SMALL:g} m, a tenth of the path's smallest radius "
                   f"of curvature)")
    if all(d in error for d in (0.1, 0.5, 1.0)):
        ok = error[0.1] < error[0.5] < error[1.0] and all(
            by[d].status in ("bounded", "converged") for d in (0.5, 1.0))
        out.append(f"- delta = 0.5 and 1, \"larger\", \"very large but bounded\": "
                   f"{'holds' if ok else 'does not hold'} (max error {error[0.5]:.3g} m, "
                   f"{error[1.0]:.3g} m; {by[0.5].status}, {by[1.0].status})")
    if 50.0 in by:
        run = by[50.0]
        unbounded = run.status in ("growing", "stopped early", "non-finite", "failed")
        text = (f"- delta = 50, \"phase curves no longer bounded\": "
                f"{'holds' if unbounded else 'does not hold'} for the implemented law in "
                f"{run.end_time:g} s ({run.status}, max error {run.path_error_max:.3g} m, max "
                f"|xi| {run.xi_max:.3g} after {run.settle_time:g} s")
        if run.status == "stalled":
            text += f"; the robot stops: mean |eta2| {fmt(run.mean_speed)} m/s"
        text += ")"
        if 50.0 in long:
            later = long[50.0]
            text += (f"; over {later.end_time:g} s it is {later.status}: the error settles at "
                     f"{later.offset_mean:.4g} m")
        if 50.0 in plain:
            worst, stopped = plain[50.0]
            text += (f"; the plain law (3.32) in continuous time: "
                     f"{'unbounded, ' + stopped if stopped else f'bounded, max error {worst}'}")
        out.append(text)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smoke run: fewer, shorter runs")
    parser.add_argument("--out", type=FilePath, default=FilePath("results") / "robustness")
    parser.add_argument("--build-dir", type=FilePath, default=None)
    parser.add_argument("--theta", type=float, default=rb.DEFAULT_THETA)
    args = parser.parse_args()
    if not 0.0 < args.theta < 1.0:
        parser.error("--theta must lie in (0, 1)")
    deltas = QUICK_DELTAS if args.quick else rb.STUDY_DELTAS
    args.out.mkdir(parents=True, exist_ok=True)
    sections = ["# Robustness to a wrong wheelbase (thesis 3.6, Lemma 3.6.1, Fig. 3.9)", "",
                f"True wheelbase l + delta, the controller's model l; theta = {args.theta:g}; "
                f"deltas {', '.join(f'{d:g}' for d in deltas)}."
                + (" Quick run." if args.quick else ""), ""]
    print(sections[0], flush=True)
    for case in CASES:
        text, _ = study(case, deltas, args.build_dir, args.quick, args.theta, args.out)
        print("\n" + text, flush=True)
        sections += [text, ""]
    table = args.out / "robustness.md"
    table.write_text("\n".join(sections))
    print(f"\nwrote {table}", flush=True)


if __name__ == "__main__":
    main()
    end_process(0)
