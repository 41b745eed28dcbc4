"""The ``pathfollow`` command line (``pathfollow --help`` lists every subcommand).

Exit status: 0 success; 1 a run or a check failed; 2 bad usage or bad
input, with one line naming the file, element and reason, never a
traceback.
"""
from __future__ import annotations

import argparse
import contextlib
import math
import os
import sys
from pathlib import Path
from typing import NoReturn, Sequence

from . import interrupts

__all__ = ["main", "console", "end_process"]

DEMO_SCENARIO = "car_dtfl_sine"
"""The headline scenario ``pathfollow demo`` runs."""


class UsageError(Exception):
    """Bad usage or bad input: exit status 2."""


class _OneLineParser(argparse.ArgumentParser):
    """argparse, but a usage error is one line and exit status 2 (bad input)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: {message} (see {self.prog} --help)\n")


def _parse_set(items: Sequence[str]) -> dict[tuple[str, str], str]:
    overrides = {}
    for item in items:
        name, sep, value = item.partition("=")
        component, dot, variable = name.strip().partition(".")
        if not sep or not dot or not component or not variable:
            raise UsageError(f"--set {item!r}: expected COMPONENT.VARIABLE=VALUE")
        overrides[(component, variable)] = value
    return overrides


def _overrides(args: argparse.Namespace, targets: Sequence[str]) -> dict[tuple[str, str], str]:
    """``--set``'s start values, after ``--path``'s (which need the targets' components)."""
    overrides = _parse_set(args.set or [])
    if getattr(args, "path", None) is None:
        if getattr(args, "path_closed", False):
            raise UsageError("--path-closed: only with --path FILE")
        return overrides
    from .path_files import merged, path_overrides, read_path_file
    from .scenarios import open_target
    points = read_path_file(args.path)
    with contextlib.ExitStack() as stack:
        opened = [stack.enter_context(open_target(name, args.build_dir)) for name in targets]
        found = path_overrides(opened, points, args.path_closed)
    if not found:
        raise UsageError(f"--path {args.path}: no component of {', '.join(targets)} follows a "
                         "path (none has a path_points parameter)")
    return merged(found, overrides)


def _echo(record) -> None:
    if record.status != "ok":
        print(f"[{record.status}] {record.message}", file=sys.stderr)


def _cmd_build(args: argparse.Namespace) -> int:
    from .fmus.build import build_all
    for path in build_all(args.build_dir):
        print(path)
    return 0


def _cmd_list(args: argparse.Namespace) -> int:
    from .scenarios import scenario_names, scenario_summary
    names = scenario_names()
    width = max(map(len, names), default=0)
    for name in names:
        print(f"{name:<{width}}  {scenario_summary(name)}")
    return 0


def _run(target_name: str, args: argparse.Namespace, csv_path: Path | None,
         png_path: Path | None) -> int:
    from .ssp.master import RunOptions, simulate
    from .plots import plot_result
    from .results import write_csv
    from .scenarios import controller_speed_ref, open_target, preflight

    overrides = _overrides(args, [target_name])
    options = RunOptions(step_size=args.step_size, stop_time=args.stop_time,
                         mode=args.master, overrides=overrides,
                         stop_requested=interrupts.stop_reason)
    with open_target(target_name, args.build_dir) as target:
        # Bad parameters are bad input (exit 2), not a failed run.
        laws = preflight(target, overrides)
        path = getattr(laws.get("controller"), "path", None)
        speed_ref = controller_speed_ref(target, overrides, laws=laws)
        # The CSV is written with the signals still deferred: one arriving
        # during the write waits for its end, so every row computed is kept
        # (raised mid-write, it would remove the unfinished file).
        with interrupts.deferred():
            result = simulate(target.system, target.fmus, options, echo=_echo)
            if csv_path is not None:
                write_csv(result, csv_path)
        if csv_path is not None:
            # With --output - the CSV is standard output: the note goes to stderr.
            print(f"wrote {csv_path} ({len(result.rows)} rows)",
                  file=sys.stderr if str(csv_path) == "-" else sys.stdout)
        if png_path is not None and len(result.rows) > 1:
            plot_result(result, path, png_path, title=Path(target_name).stem,
                        speed_ref=speed_ref)
            print(f"wrote {png_path}")
    signum = interrupts.pending()
    if signum is not None:  # the rows so far are written; end as the signal asks
        print(f"pathfollow: {result.error or interrupts.describe(signum)} "
              f"({len(result.rows)} rows kept)", file=sys.stderr)
        return 128 + signum
    if result.error:
        print(f"pathfollow: run stopped early: {result.error}", file=sys.stderr)
        return 1
    if result.termination is not None:  # an FMU may end the run: a success
        print(f"pathfollow: component '{result.termination.component}' ended the simulation "
              f"at t = {result.termination.time:.6g}", file=sys.stderr)
    return 0


def check_output(path: Path) -> None:
    """:func:`pathfollow.ssp.output_files.check_output`, imported when used."""
    from .ssp.output_files import check_output as check
    check(path)


def _check_plot(path: Path | None) -> None:
    """Refuse a --plot name matplotlib cannot write, before any run."""
    if path is None:
        return
    from matplotlib.backend_bases import FigureCanvasBase
    formats = FigureCanvasBase.get_supported_filetypes()
    suffix = path.suffix.lower().lstrip(".")
    if path.is_dir() or suffix not in formats:
        raise UsageError(f"--plot {str(path)!r}: needs a file name ending in an image "
                         f"format ({', '.join('.' + f for f in ('png', 'pdf', 'svg'))}, ...; "
                         f"matplotlib writes {', '.join(sorted(formats))})")


def _cmd_run(args: argparse.Namespace) -> int:
    csv_path = args.output
    if csv_path is None and args.plot is None:
        csv_path = Path("results") / f"{Path(args.target).stem}.csv"
    _check_plot(args.plot)
    if csv_path is not None and str(csv_path) != "-":
        check_output(csv_path)  # before the run: a bad destination loses no result
    if args.plot is not None:
        check_output(args.plot)
    return _run(args.target, args, csv_path, args.plot)


def _cmd_demo(args: argparse.Namespace) -> int:
    out = Path(args.out)
    csv_path, png_path = out / f"{DEMO_SCENARIO}.csv", out / f"{DEMO_SCENARIO}.png"
    for output in (csv_path, png_path):
        check_output(output)  # before the run, as for run --output
    return _run(DEMO_SCENARIO, args, csv_path, png_path)


def _cmd_compare(args: argparse.Namespace) -> int:
    from .compare import ComparisonError, CompareSettings, run_comparison

    def echo(label: str, record) -> None:
        if record.status != "ok":
            print(f"[{record.status}] {label}: {record.message}", file=sys.stderr)

    settings = CompareSettings(step_size=args.step_size, stop_time=args.stop_time,
                               mode=args.master, overrides=_overrides(args, args.targets),
                               settle_time=args.settle_time, build_dir=args.build_dir)
    try:
        comparison = run_comparison(args.targets, settings, args.output_dir, echo=echo)
    except ComparisonError as error:
        raise UsageError(str(error)) from None
    print(comparison.markdown, end="")
    for path in comparison.files:
        print(f"wrote {path}")
    for run in comparison.failed:
        print(f"pathfollow: target '{run.label}': run stopped early: {run.result.error}",
              file=sys.stderr)
    signum = interrupts.pending()
    if signum is not None:
        return 128 + signum
    return 1 if comparison.failed else 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from .sweep import SpecError, SweepSettings, parse_vary, require_packages, run_sweep

    try:
        require_packages(args.scheduler)  # before --path reads a file or FMUs are built
        settings = SweepSettings(
            parse_vary(args.vary or []), samples=args.samples, sampling=args.sampling,
            seed=args.seed, overrides=_overrides(args, [args.target]), stop_time=args.stop_time,
            step_size=args.step_size, mode=args.master, settle_time=args.settle_time,
            keep_series=args.keep_series, timeout=args.timeout, metric=args.metric,
            build_dir=args.build_dir, native=args.native)
        report = run_sweep(args.target, settings, args.output, workers=args.workers,
                           scheduler=args.scheduler, progress=not args.no_progress,
                           on_start=lambda todo, done: print(
                               f"sweep: {todo + done} runs, {done} finished before, {todo} "
                               "to run", file=sys.stderr))
    except SpecError as error:
        raise UsageError(str(error)) from None
    counts = ", ".join(f"{n} {status}" for status, n in sorted(report.counts().items()))
    ran = report.outcome
    rate = f"; {ran.finished} in {ran.elapsed:.1f} s on {report.workers} workers " \
           f"({ran.finished / ran.elapsed:.2f} runs/s)" if ran and ran.elapsed > 0 else ""
    print(f"{len(report.rows)} of {len(report.plan)} runs finished ({counts or 'none'}){rate}")
    for path in report.files:
        print(f"wrote {path}")
    if report.signum is not None:
        print(f"pathfollow: {interrupts.describe(report.signum)}: {len(report.rows)} of "
              f"{len(report.plan)} runs kept; the same command resumes", file=sys.stderr)
        return 128 + report.signum
    if report.lost is not None:
        print(f"pathfollow: {report.missing} of {len(report.plan)} runs missing: {report.lost}; "
              "the same command runs them", file=sys.stderr)
        return 1
    return 0


def _cmd_pack(args: argparse.Namespace) -> int:
    from .ssp.packing import pack
    if str(args.output) == "-":
        raise UsageError("pack --output -: an archive is not written to standard output; "
                         "give a file name")
    from .scenarios import check_target, open_target
    check_output(args.output)
    with open_target(args.target, args.build_dir) as target:
        check_target(target, for_master=False)  # packing needs SSP, not a runnable system
        path = pack(target.system.file, target.resources, args.output)
    print(f"wrote {path}")
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from .export import ExportError, export_system
    output = args.output
    if str(output) == "-":
        raise UsageError("export --output -: an archive is not written to standard output; "
                         "give a file name")
    # Refused before any FMU is built: the wrong kind of file under the asked-for name.
    suffix = output.suffix.lower()
    if args.container and suffix == ".ssp":
        raise UsageError(f"export --container --output {str(output)!r}: the container is one "
                         "FMU, not an SSP archive; name it .fmu (or drop --container)")
    if not args.container and suffix == ".fmu":
        raise UsageError(f"export --output {str(output)!r}: without --container the export is "
                         "an SSP archive, not an FMU; name it .ssp (or add --container)")
    if args.step_size is not None and not args.container:
        raise UsageError("export --step-size: only the container (--container) offers a default "
                         "step; an .ssp is stepped by whatever runs it")
    if args.master is not None and not args.container:
        raise UsageError("export --master: only the container (--container) runs a master's "
                         "loop; an .ssp is stepped by whatever runs it")
    overrides = _overrides(args, [args.target])
    try:
        if not args.container:
            check_output(output)
            report = export_system(args.target, output, overrides, args.build_dir)
        else:
            from .container import export_container
            step = 0.01 if args.step_size is None else args.step_size
            report = export_container(args.target, output, mode=args.master or "gauss-seidel",
                                      step_size=step, overrides=overrides,
                                      build_dir=args.build_dir, what="--step-size")
    except ExportError as error:
        raise UsageError(str(error)) from None
    for component, seconds in report.seconds.items():
        fixed = ", ".join(report.fixed[component]) or "none"
        print(f"{component}: native FMU {report.resources[component]} in {seconds:.2f} s "
              f"(fixed at export: {fixed})")
    print(f"wrote {report.output}")
    return 0


def _cmd_validate(args: argparse.Namespace) -> int:
    from .validate import validate_paths
    notes: list[str] = []
    problems = validate_paths(args.paths, args.build_dir, notes)
    for line in problems + notes:
        print(line)
    if not problems:
        print("no problems found")
    return 1 if problems else 0


def _cmd_check(args: argparse.Namespace) -> int:
    from .check import (CASES, FMUS_CASES, CaseFileError, CheckInputError,
                             GenerationError, check_fmu, regenerate)
    cases = args.cases or FMUS_CASES
    try:
        if args.regenerate:
            if args.fmus:
                raise UsageError("--regenerate writes the cases from our own FMUs: give no "
                                 "FMU files (--model NAME to choose)")
            defined = list(dict.fromkeys(case.model for case in CASES))
            unknown = sorted(set(args.model or ()) - set(defined))
            if unknown:
                raise UsageError(f"--model {unknown[0]}: no cases are defined for it "
                                 f"(models: {', '.join(defined)})")
            for generated in regenerate(cases, args.model or None, args.build_dir,
                                        progress=lambda g: print(g.line(), flush=True)):
                pass
            return 0
        if args.model:
            raise UsageError("--model goes with --regenerate")
        if not args.fmus:
            raise UsageError("give the FMU files to check (or --regenerate)")
        if not cases.is_dir():
            raise UsageError(f"--cases {str(cases)!r}: not a folder")
        counts = {"passed": 0, "failed": 0, "skipped": 0}
        for fmu in args.fmus:
            for outcome in check_fmu(fmu, cases):
                print(outcome.line(), flush=True)
                counts[outcome.status] += 1
    except (CheckInputError, CaseFileError) as error:
        print(f"pathfollow: {error}", file=sys.stderr)
        return 2
    except GenerationError as error:
        print(f"pathfollow: {error}", file=sys.stderr)
        return 1
    print(", ".join(f"{n} {status}" for status, n in counts.items()))
    return 1 if counts["failed"] else 0


IMPLICITIZE_METHODS = ("bernstein", "bernstein-lsq", "chebyshev")
"""``controllers.approximation.METHODS``, spelt out for the help text (a test keeps them equal)."""

IMPLICIT_MAX_DEGREE = 12
"""Highest piece degree ``implicitize --implicit`` prints the resultant of (its text
has ~degree^2/2 terms, and is expanded symbolically)."""


def _number(text: str, what: str) -> float:
    """A number or constant expression such as ``4*pi`` (parsed, never eval'd)."""
    from .controllers.errors import ParameterError
    from .controllers.expressions import parse_expression
    value = complex(parse_expression(text, [], what=what).evalf())
    if value.imag != 0 or not math.isfinite(value.real):
        raise ParameterError(f"{what}: {text!r} is not a finite real number")
    return value.real


def _cmd_implicitize(args: argparse.Namespace) -> int:
    import json

    from .controllers.approximation import approximate
    from .plots import plot_approximation
    l0 = _number(args.interval[0], "interval L0")
    l1 = _number(args.interval[1], "interval L1")
    approx = approximate(args.x, args.y, l0, l1, pieces=args.pieces, tol=args.tol,
                         method=args.method, max_degree=args.max_degree,
                         samples=args.samples)
    implicit: list[str] = []
    if args.implicit:
        from .controllers.implicitization import implicit_polynomial
        for i, piece in enumerate(approx.pieces, 1):
            if piece.degree > IMPLICIT_MAX_DEGREE:
                raise UsageError(
                    f"--implicit: piece {i} [{piece.l0:.6g}, {piece.l1:.6g}] has degree "
                    f"{piece.degree}; the resultant is printed up to degree "
                    f"{IMPLICIT_MAX_DEGREE} (try --method chebyshev or more --pieces)")
            implicit.append(implicit_polynomial(piece).text())
    if args.plot is not None:  # before any output: a failure leaves none behind
        plot_approximation(approx, (args.x, args.y), args.plot)
    if args.json:
        document = approx.to_json()
        for entry, text in zip(document["pieces"], implicit):
            entry["implicit"] = text
        print(json.dumps(document))
    else:
        rows = [(str(i), f"[{p.l0:.6g}, {p.l1:.6g}]", str(p.degree), f"{p.error:.6g}",
                 p.method, f"{approx.tol:g}") for i, p in enumerate(approx.pieces, 1)]
        header = ("piece", "interval", "degree", "error", "method", "tol")
        widths = [max(len(r[k]) for r in [header, *rows]) for k in range(len(header))]
        for row in [header, *rows]:
            print("  ".join(cell.ljust(width) for cell, width in zip(row, widths)).rstrip())
        print(f"max error {approx.max_error:.6g} over {len(approx.pieces)} pieces")
        for i, text in enumerate(implicit, 1):
            print(f"piece {i}: {text}")
    if args.plot is not None:
        # stdout stays exactly the JSON document with --json
        print(f"wrote {args.plot}", file=sys.stderr if args.json else sys.stdout)
    return 0


def _parser() -> argparse.ArgumentParser:
    def build_dir_option(p: argparse.ArgumentParser, *aliases: str) -> None:
        p.add_argument("--build-dir", *aliases, type=Path, default=None, metavar="DIR",
                       help="where the FMUs are built and looked for (default: under "
                            "$PATHFOLLOW_CACHE if set, else fmus/build/ in a source "
                            "checkout, else the user's cache folder)")

    parser = _OneLineParser(
        prog="pathfollow",
        description="Path-following controllers for planar mobile robots as FMI 2.0 FMUs, "
                    "wired and run with SSP 1.0.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                parser_class=_OneLineParser)

    build = sub.add_parser("build", help="build every FMU")
    build_dir_option(build, "--out")
    build.set_defaults(func=_cmd_build)

    sub.add_parser("list", help="list the scenarios").set_defaults(func=_cmd_list)

    def path_options(p: argparse.ArgumentParser) -> None:
        p.add_argument("--path", type=Path, default=None, metavar="FILE",
                       help="follow these waypoints (CSV: x,y per line) instead of the "
                            "system's path expressions")
        p.add_argument("--path-closed", action="store_true",
                       help="with --path: the points are a closed loop")

    def run_options(p: argparse.ArgumentParser) -> None:
        p.add_argument("--stop-time", type=float, default=None,
                       help="stop time (default: the SSD's DefaultExperiment)")
        p.add_argument("--step-size", type=float, default=0.01,
                       help="communication step (default 0.01)")
        p.add_argument("--set", action="append", metavar="NAME=VALUE",
                       help="override a start value, e.g. controller.v_nominal=0.8")
        p.add_argument("--master", choices=("gauss-seidel", "jacobi"),
                       default="gauss-seidel", help="stepping order (default gauss-seidel)")
        path_options(p)
        build_dir_option(p)

    run = sub.add_parser("run", help="run a scenario, .ssd or .ssp")
    run.add_argument("target", help="scenario name, .ssd file or .ssp archive")
    run_options(run)
    run.add_argument("--output", type=Path, default=None, help="result CSV")
    run.add_argument("--plot", type=Path, default=None, help="plot PNG")
    run.set_defaults(func=_cmd_run)

    compare = sub.add_parser(
        "compare", help="run scenarios on one robot and path: one figure, one table",
        description="Run every TARGET (same robot, same path) with the same step, stop time "
                    "and --set values (each applied to the targets that have it), and write "
                    "comparison.png, comparison.md and comparison.csv (and runs/<name>.csv) "
                    "with the same metrics for every controller, computed from plant.px, "
                    "plant.py, controller.v and controller.omega only. A target without a "
                    "path (a trajectory tracker) is measured against the others' path. "
                    "--stop-time defaults to the longest DefaultExperiment of the targets.")
    compare.add_argument("targets", nargs="+", metavar="TARGET",
                         help="scenario name, .ssd file or .ssp archive")
    run_options(compare)
    compare.add_argument("--settle-time", type=float, default=None, metavar="T",
                         help="start of the window of the RMS, max and variation figures "
                              "[s] (default: the middle of the run)")
    compare.add_argument("--output-dir", type=Path, default=Path("results") / "compare",
                         metavar="DIR", help="folder for the figure and tables "
                                             "(default results/compare/)")
    compare.set_defaults(func=_cmd_compare)

    sweep = sub.add_parser(
        "sweep", help="run a system over a grid or sample of parameter values: one table",
        description="Run TARGET once per combination of the --vary values (or per sampled "
                    "point with --samples), each a full co-simulation through the FMUs, in "
                    "parallel; write one row per run (status and metrics) to DIR as it "
                    "finishes, then DIR/sweep.parquet, DIR/sweep.csv and DIR/plots/. The same "
                    "command again resumes: finished runs are kept. SPEC: a,b,c | "
                    "lin:START:STOP:NUM | log:START:STOP:NUM | uniform:LOW:HIGH | "
                    "loguniform:LOW:HIGH (the last two with --samples).")
    sweep.add_argument("target", help="scenario name, .ssd file or .ssp archive")
    sweep.add_argument("--vary", action="append", metavar="NAME=SPEC",
                       help="a varied start value (COMPONENT.VARIABLE, or master.step_size) "
                            "and its values (repeatable)")
    sweep.add_argument("--samples", type=int, default=None, metavar="N",
                       help="draw N points instead of the full grid")
    sweep.add_argument("--sampling", choices=("lhs", "random"), default="lhs",
                       help="how --samples draws: Latin hypercube (default) or random")
    sweep.add_argument("--seed", type=int, default=0, metavar="S",
                       help="seed of the draw (default 0)")
    run_options(sweep)
    sweep.add_argument("--settle-time", type=float, default=None, metavar="T",
                       help="start of the metrics' settled window [s] (default: the middle "
                            "of the run)")
    sweep.add_argument("--keep-series", action="store_true",
                       help="also keep each run's result CSV in DIR/runs/")
    sweep.add_argument("--workers", type=int, default=None, metavar="N",
                       help="local worker processes (default: one per core)")
    sweep.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="run on this dask.distributed scheduler instead "
                            "(e.g. tcp://scheduler:8786)")
    sweep.add_argument("--timeout", type=float, default=None, metavar="SECONDS",
                       help="longest one run may take (wall time); it is recorded as timeout")
    sweep.add_argument("--metric", default="settling_time",
                       help="the metric the map over two parameters shows "
                            "(default settling_time)")
    sweep.add_argument("--native", action="store_true",
                       help="export the target's native (C) FMUs once, into DIR/native.ssp, "
                            "and sweep them (with the --set values; a parameter fixed at "
                            "export, such as a path expression, cannot be varied)")
    sweep.add_argument("--no-progress", action="store_true", help="no progress bar")
    sweep.add_argument("--output", type=Path, required=True, metavar="DIR",
                       help="the sweep's folder (new, empty, or this sweep's to resume)")
    sweep.set_defaults(func=_cmd_sweep)

    pack = sub.add_parser("pack", help="write an SSP 1.0 archive")
    pack.add_argument("target", help="scenario name or .ssd file")
    pack.add_argument("--output", type=Path, required=True, help="the .ssp to write")
    build_dir_option(pack)
    pack.set_defaults(func=_cmd_pack)

    export = sub.add_parser(
        "export", help="native (C) FMUs of a system, packed as an SSP",
        description="Export every component as a native FMI 2.0 co-simulation FMU (C "
                    "generated from the symbolic law, built with the system compiler; no "
                    "Python needed to run it) and pack the system with them.")
    export.add_argument("target", help="scenario name, .ssd or .ssp file")
    export.add_argument("--set", action="append", metavar="COMPONENT.VARIABLE=VALUE",
                        help="parameter value to export with (repeatable)")
    path_options(export)
    export.add_argument("--container", action="store_true",
                        help="write the closed loop as one container FMU (.fmu) instead of "
                             "an .ssp, for tools that cannot read SSP")
    export.add_argument("--master", choices=("gauss-seidel", "jacobi"), default=None,
                        help="with --container: the stepping order it runs, as pathfollow run "
                             "--master (default gauss-seidel)")
    export.add_argument("--step-size", type=float, default=None, metavar="H",
                        help="with --container: the DefaultExperiment step it offers importers "
                             "(default 0.01 s); it steps by whatever step its importer takes")
    export.add_argument("--output", type=Path, required=True,
                        help="the .ssp (or, with --container, the .fmu) to write")
    build_dir_option(export)
    export.set_defaults(func=_cmd_export)

    validate = sub.add_parser("validate", help="check FMUs and SSD/SSP files")
    validate.add_argument("paths", nargs="*", type=Path,
                          help="files to check (default: every scenario and built FMU)")
    build_dir_option(validate)
    validate.set_defaults(func=_cmd_validate)

    check = sub.add_parser(
        "check", help="run FMUs open-loop on their reference cases (FMI Cross-Check layout)",
        description="Run each FMU through fmpy on the cases of its model (CASES/<Model>/<case>/: "
                    "<Model>_in.csv, _ref.csv, _ref.opt, _start.json) and compare every "
                    "reference output with fmpy's band of RelTol times the output's range. "
                    "One line per case; exit 1 if any fails.")
    check.add_argument("fmus", nargs="*", type=Path, metavar="FMU",
                       help="FMU files (ours, rebuilt, or exported natively)")
    check.add_argument("--cases", type=Path, default=None, metavar="DIR",
                       help="the cases folder (default: the project's fmus/cases)")
    check.add_argument("--regenerate", action="store_true",
                       help="write the cases anew from the references and our built FMUs")
    check.add_argument("--model", action="append", metavar="NAME",
                       help="with --regenerate: only this model's cases (repeatable)")
    build_dir_option(check)
    check.set_defaults(func=_cmd_check)

    demo = sub.add_parser("demo", help=f"run the headline scenario ({DEMO_SCENARIO})")
    run_options(demo)
    demo.add_argument("--out", type=Path, default=Path("results"),
                      help="folder for the CSV and PNG (default results/)")
    demo.set_defaults(func=_cmd_demo)

    implicitize = sub.add_parser(
        "implicitize", help="approximate a curve piecewise by polynomials (chapter 5)",
        description="Approximate sigma(l) = (X, Y) on [L0, L1] by one polynomial per equal "
                    "piece, its degree raised from 1 until the largest distance "
                    "|sigma(l) - p(l)| on the piece is below EPS. Expressions starting with "
                    "'-' need the --x=EXPR form, a negative bound parentheses: (-pi).")
    implicitize.add_argument("--x", required=True, metavar="EXPR", help="sigma1(l)")
    implicitize.add_argument("--y", required=True, metavar="EXPR", help="sigma2(l)")
    implicitize.add_argument("--interval", required=True, nargs=2, metavar=("L0", "L1"),
                             help="parameter interval: numbers or expressions like 4*pi")
    implicitize.add_argument("--pieces", type=int, default=1,
                             help="number of equal pieces (default 1)")
    implicitize.add_argument("--tol", type=float, default=0.05, metavar="EPS",
                             help="tolerance on the Euclidean error (default 0.05)")
    # Checked by approximate() (exit 2 naming the methods): importing
    # controllers here would slow every subcommand's start by ~0.5 s.
    implicitize.add_argument("--method", default="bernstein",
                             metavar="{" + ",".join(IMPLICITIZE_METHODS) + "}",
                             help="approximant (default bernstein: the thesis's Algorithm 2)")
    implicitize.add_argument("--samples", type=int, default=2001,
                             help="grid points per piece for the error (default 2001)")
    implicitize.add_argument("--max-degree", type=int, default=200,
                             help="highest degree tried per piece (default 200)")
    implicitize.add_argument("--json", action="store_true",
                             help='print {"pieces": [{"l0", "l1", "degree", "error"}, ...]}')
    implicitize.add_argument("--plot", type=Path, default=None, metavar="PNG",
                             help="draw curve, approximation and partition points")
    implicitize.add_argument("--implicit", action="store_true",
                             help="also print each piece's resultant s(x, y) = 0 (5.18)")
    implicitize.set_defaults(func=_cmd_implicitize)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit status."""
    from .controllers.errors import ExpressionError, ParameterError, PathError
    from .fmus.build import BuildDirError, BuildError
    from .plants import PlantParameterError
    from .ssp.errors import ArchiveError, SimulationError, SystemDescriptionError

    parser = _parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (UsageError, SystemDescriptionError, ArchiveError, ExpressionError, PathError,
            ParameterError, PlantParameterError, BuildDirError) as error:
        print(f"pathfollow: {error}", file=sys.stderr)
        return 2
    except (SimulationError, BuildError) as error:
        print(f"pathfollow: {error}", file=sys.stderr)
        return 1
    except BrokenPipeError:  # e.g. `pathfollow list | head`: the reader left
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as error:
        print(f"pathfollow: {error.filename or ''}: {error.strerror or error}", file=sys.stderr)
        return 2
    except interrupts.Interrupted as interrupt:
        print(f"pathfollow: {interrupts.describe(interrupt.signum)}", file=sys.stderr)
        return interrupt.status
    except KeyboardInterrupt:  # a SIGINT before the handlers were installed
        print("pathfollow: interrupted (SIGINT)", file=sys.stderr)
        return 130


def end_process(status: int) -> None:
    """Flush the standard streams and end the process at once with ``status``.

    Skips the exit handlers, because pythonfmu 0.7 corrupts the heap in
    them in every process that ran a Python FMU: its library releases its
    ``std::shared_ptr<PyState>`` in the C++ static destructor and again in
    its destructor function ``finalizePythonInterpreter``, which decrements
    a count inside the freed block. glibc then aborts ("corrupted
    double-linked list") when it happens to check that chunk, rarely,
    turning a clean exit status into SIGABRT after the results were
    written. ``tests/integration/test_pythonfmu_teardown.py`` shows it.
    Everything must be written before this is called.

    multiprocessing's exit function, one of the exit handlers skipped, is
    run first: its finalizers remove its temporary folder (``pymp-*``, the
    fork server's socket) and the folder of the local sweeps' files
    (:mod:`pathfollow.sweep.lifetime`); it runs Python code only, none of
    the library's teardown.
    """
    util = sys.modules.get("multiprocessing.util")
    if util is not None:
        util._exit_function()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe: nothing more to say
            pass
    os._exit(status)


def console() -> None:
    """The ``pathfollow`` command: :func:`main`, then :func:`end_process`."""
    interrupts.install()
    try:
        status = main()
    except (interrupts.Interrupted, KeyboardInterrupt) as interrupt:  # during start-up
        status = getattr(interrupt, "status", 130)
        print("pathfollow: interrupted", file=sys.stderr)
    end_process(status)


if __name__ == "__main__":
    console()
