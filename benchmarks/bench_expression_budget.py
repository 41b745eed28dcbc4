"""How fast hostile expressions are refused, and what legit ones cost.

Usage::

    python benchmarks/bench_expression_budget.py            # every case, then the legit set-ups
    python benchmarks/bench_expression_budget.py --quick    # smoke run: the refusals only
    python benchmarks/bench_expression_budget.py --isolated --timeout 60
    python benchmarks/bench_expression_budget.py --cases sin_product exp_tower

1. **Refusals**: the catalogue :data:`CASES`, expressions of about 2 KB of
   many shapes (wide ``min``/``max``, long products of ``sin``, nested
   powers, deep parentheses, ``exp`` towers, sums whose derivatives grow,
   ``speed_ref``, ``ref_x``, ``path_implicit``), each given to the law that
   reads it, built from its parameters as ``pathfollow run`` does in its
   preflight. Columns: the parameter, its length, the time to refuse it
   [s] (once: SymPy caches what it built, so a second refusal in the same
   process would be faster), the exception and its ``reason``
   (:class:`~controllers.errors.ExpressionError`), and the message. With
   ``--isolated`` each case runs in a process of its own, cut off after
   ``--timeout`` seconds (an expression that hangs shows as ``> 60``): that
   is how the "before" column of the issue was measured, on the sources
   before the budget.
2. **Legit set-ups** (not with ``--quick``): the controller of every
   scenario (``pathfollow.scenario_specs``), TrailerADTFL with its defaults
   and TrailerATFL on the Cassinian oval with the signed distance (the 5th
   derivatives of the oval), their set-up times and the work their path expressions' derivative
   budgets spent, against :data:`~controllers.expressions.MAX_DERIVATIVE_WORK`.

It is a script, not a test: nothing asserts a time
(``tests/unit/test_expression_budget.py`` checks the same catalogue by its
structured facts; ``tests/integration/test_benchmarks.py`` smoke-runs this).
"""
from __future__ import annotations

import argparse
import itertools
import json
import subprocess
import sys
import time
from dataclasses import dataclass
from typing import Any, Callable, Iterable

LIMIT = 1990  # characters of a catalogue expression: just under MAX_LENGTH (2000)


def _join(parts: Iterable[str], sep: str, head: str = "", tail: str = "",
          limit: int = LIMIT) -> str:
    """``head + sep.join(parts) + tail``, as many parts as fit in ``limit`` characters."""
    out: list[str] = []
    size = len(head) + len(tail)
    for part in parts:
        extra = len(part) + (len(sep) if out else 0)
        if size + extra > limit:
            break
        out.append(part)
        size += extra
    return head + sep.join(out) + tail


def _nest(wrap: Callable[[str, int], str], inner: str, depth: int) -> str:
    for i in range(depth):
        inner = wrap(inner, i)
    return inner


def _count(start: int = 1) -> Iterable[int]:
    return itertools.count(start)


@dataclass(frozen=True)
class Case:
    """One hostile expression: the parameter, the law that reads it, the text."""

    name: str
    parameter: str
    law: str  # a model name of pathfollow.fmus.registry
    text: str
    shape: str  # what makes it hostile, for the table

    def params(self) -> dict[str, Any]:
        """The law's parameters with the hostile one (the others at their defaults)."""
        extra: dict[str, Any] = {self.parameter: self.text}
        if self.parameter in ("path_x", "path_y"):
            extra["path_implicit"] = ""  # the curve alone: no form to contradict it
            extra["path_implicit_method"] = "distance"
        if self.parameter == "path_implicit":
            extra.update(path_x="l", path_y="l", path_l0=-5.0, path_l1=5.0,
                         path_closed=False)
        return extra


CASES: tuple[Case, ...] = (
    Case("wide_min", "path_x", "CarDTFL",
         _join((f"l**{k % 7 + 2}+{k}" for k in _count()), ", ", "min(", ")"),
         "min of ~200 polynomials (before the budget: > 400 s)"),
    Case("wide_max", "path_y", "CarDTFL",
         _join((f"sin({k}*l)" for k in _count()), ",", "max(", ")"),
         "max of ~180 sines"),
    Case("nested_min_max", "path_x", "UnicycleTFL",
         _join((f"min(l+{k}, 2*l-{k}, l**2)" for k in _count()), ", ", "max(", ")"),
         "max of mins: the arguments of nested calls add up"),
    Case("sin_product_100", "path_x", "CarDTFL",
         "*".join(f"sin(l+{k})" for k in range(1, 101)),
         "100-factor product of sines (before the budget: 87 s)"),
    Case("sin_product", "path_y", "TrailerADTFL",
         _join((f"sin(l+{k}.2345678901)" for k in _count()), "*"),
         "2 KB product of ~90 sines, under 300 operations"),
    Case("sin_product_operations", "path_y", "CarDTFL",
         _join((f"sin(0.{k:03d}*l+{k}.25)" for k in _count()), "*"),
         "2 KB product of ~75 sines of affine arguments"),
    Case("nested_powers", "path_x", "CarDTFL",
         _join((_nest(lambda s, i, k=k: f"({s} + {k}.234567890123456*l)**2", "l", 22)
                for k in _count()), " + "),
         "sums of squares nested 22 deep"),
    Case("deep_parentheses", "path_y", "CarDTFL",
         "(" * 990 + "l" + ")" * 990, "990 parentheses"),
    Case("function_nest", "path_x", "CarDTFL",
         _nest(lambda s, i: ("sin(%s)", "cos(%s)", "tanh(%s)")[i % 3] % s, "l", 48)
         + "".join(f" + {k}e-3*l" for k in range(1, 120)),
         "sin(cos(tanh(...))) 48 deep"),
    Case("simplification_doubles", "path_y", "CarDTFL",
         _nest(lambda s, i: ("sin(%s)", "atan(%s)")[i % 2] % s, "l", 30),
         "sin(atan(z)) = z/sqrt(z**2+1): SymPy doubles z at each level"),
    Case("exp_tower", "path_x", "CarDTFL",
         _nest(lambda s, i: f"exp({s}/2)", "l", 48), "exp(exp(...)/2) 48 deep"),
    Case("power_tower", "path_y", "CarDTFL", "**".join(["l"] * 49), "l**l**...**l"),
    Case("continued_fraction", "path_x", "CarDTFL",
         _nest(lambda s, i: f"1/(l+{i % 9 + 1}/(1+{s}))", "l", 24),
         "1/(l+1/(1+1/(l+...)))"),
    Case("long_sum", "path_x", "TrailerADTFL",
         _join((f"exp(sin({k}.234567*l)*cos(l/{k}.234567))/(1.2345+l**2)" for k in _count()),
               " + "), "a sum of terms whose derivatives grow"),
    Case("long_sum_operations", "path_y", "CarDTFL",
         _join((f"sin({k}*l)*cos(l**{k % 5 + 2})/(1+l**2)" for k in _count()), "+"),
         "2 KB sum of ~60 products"),
    Case("many_operations", "path_x", "CarDTFL", "+".join(["l"] * 995),
         "l+l+...+l: 994 operations"),
    Case("huge_constant", "path_x", "CarDTFL", "min(l, exp(exp(exp(100))))",
         "a constant beyond double precision (SymPy compares it in arbitrary precision)"),
    Case("too_long", "path_y", "CarDTFL", "+".join(["sin(l)"] * 400), "2.8 KB"),
    Case("speed_ref_product", "speed_ref", "CarDTFL",
         _join((f"cos(0.0{k:02d}3456789012*t+eta1/{k}.23456789012)" for k in _count()), "*"),
         "2 KB speed_ref product (before the budget: 45 s)"),
    Case("speed_ref_operations", "speed_ref", "CarDTFL",
         _join((f"cos(0.{k:02d}*t+eta1/{k}+{k})" for k in _count()), "*"),
         "2 KB speed_ref product, more than 300 operations"),
    Case("speed_ref_polynomial", "speed_ref", "TrailerADTFL",
         _join((f"(t-{k}.234567890123*eta1)" for k in _count()), "*"),
         "product of ~80 binomials"),
    Case("speed_ref_wide_max", "speed_ref", "UnicycleDTFL",
         _join((f"{k}*t-eta1" for k in _count()), ", ", "max(", ")"), "max of ~170 terms"),
    Case("ref_x_product", "ref_x", "UnicycleTracking",
         "*".join(f"sin(t+{k})" for k in range(1, 101)), "100-factor product of sines"),
    Case("ref_y_tower", "ref_y", "UnicycleTracking",
         _nest(lambda s, i: f"exp({s}/3)", "t", 48), "exp tower in t"),
    Case("implicit_product", "path_implicit", "CarDTFL",
         _join((f"(x-{k}.234567890123*y+{k}.2345678)" for k in _count()), "*"),
         "2 KB product of ~60 lines"),
    Case("implicit_nest", "path_implicit", "TrailerATFL",
         _nest(lambda s, i: f"sin(x*{s}+y)", "x-y", 45), "sin(x*sin(x*...)+y) 45 deep"),
)
"""The catalogue of hostile expressions, each refused with a message naming its parameter."""


def build_law(model: str, params: dict[str, Any]) -> Any:
    """The law ``model`` built from its defaults updated by ``params``."""
    from pathfollow.fmus.registry import entry
    law = entry(model).load()
    return law({**law.defaults(), **params})


def refuse(case: Case) -> dict[str, Any]:
    """Build the case's law once; its time, exception, reason and message."""
    start = time.perf_counter()
    try:
        build_law(case.law, case.params())
        kind, reason, message = "(accepted)", "", ""
    except Exception as error:  # noqa: BLE001 - the table reports whatever it is
        kind, reason = type(error).__name__, getattr(error, "reason", None) or ""
        message = " ".join(str(error).split())
    return {"seconds": time.perf_counter() - start, "exception": kind, "reason": reason,
            "message": message}


def _warm_up() -> None:
    """Import SymPy, the laws and the lambdify printers before anything is timed."""
    build_law("UnicycleTracking", {})
    build_law("CarDTFL", {})


def _isolated(case: Case, timeout: float) -> dict[str, Any]:
    command = [sys.executable, __file__, "--one", case.name]
    try:
        done = subprocess.run(command, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"seconds": None, "exception": f"(still running after {timeout:g} s)",
                "reason": "", "message": ""}
    if done.returncode != 0:
        return {"seconds": None, "exception": f"(exit {done.returncode})", "reason": "",
                "message": " ".join(done.stderr.split())[-200:]}
    return json.loads(done.stdout.splitlines()[-1])


_OVAL = "sqrt(cos(2*l) + sqrt(1.25**4 - 1 + cos(2*l)**2))"
EXTRA_LEGIT = (
    ("TrailerADTFL, defaults", "TrailerADTFL", {}),
    ("TrailerATFL, Cassinian oval, signed distance", "TrailerATFL",
     {"path_x": f"{_OVAL}*cos(l)", "path_y": f"{_OVAL}*sin(l)", "path_implicit": "",
      "path_implicit_method": "distance", "path_l0": 0.0, "path_l1": 6.283185307179586,
      "path_closed": True}),
)
"""Set-ups beyond the scenarios': TrailerADTFL with its defaults, and the 5th derivatives
of the oval (the highest order any law takes, of the largest legit curve)."""


def _legit_rows() -> list[str]:
    from pathfollow.scenario_specs import SCENARIOS
    setups = [*EXTRA_LEGIT, *((f"`{spec.name}`", spec.controller,
                               dict(spec.controller_parameters)) for spec in SCENARIOS)]
    rows = []
    for label, model, params in setups:
        start = time.perf_counter()
        law = build_law(model, params)
        seconds = time.perf_counter() - start
        path = getattr(law, "path", None)
        budgets = getattr(path, "_budgets", {})
        spent = ", ".join(f"{name} {b.used}" for name, b in budgets.items() if b.used)
        rows.append(f"| {label} | {model} | {seconds:.2f} | {spent or '-'} |")
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true",
                        help="smoke run: the refusals only, no legit set-ups")
    parser.add_argument("--cases", nargs="+", metavar="NAME", help="only these cases")
    parser.add_argument("--isolated", action="store_true",
                        help="each case in a process of its own (with --timeout)")
    parser.add_argument("--timeout", type=float, default=60.0,
                        help="seconds an isolated case may run (default 60)")
    parser.add_argument("--one", metavar="NAME", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    by_name = {case.name: case for case in CASES}
    if args.one:  # a child of --isolated: one case, one JSON line
        _warm_up()
        print(json.dumps(refuse(by_name[args.one])))
        return 0
    unknown = set(args.cases or ()) - set(by_name)
    if unknown:
        parser.error(f"unknown case(s): {', '.join(sorted(unknown))}")
    cases = [by_name[n] for n in args.cases] if args.cases else list(CASES)
    if not args.isolated:
        _warm_up()
    from pathfollow.controllers import expressions
    budget = [f"{name} = {getattr(expressions, name)}" for name in (
        "MAX_LENGTH", "MAX_DEPTH", "MAX_OPERATIONS", "MAX_ARGUMENTS", "MAX_SIZE",
        "MAX_DERIVATIVE_WORK", "MAX_DERIVATIVE_SIZE") if hasattr(expressions, name)]
    print("== 1. Refusals of hostile expressions ==")
    print("budget: " + ", ".join(budget))
    print("| case | parameter | law | chars | refused in [s] | exception | reason | message |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    slowest = 0.0
    for case in cases:
        # Once: SymPy caches what it built, a second refusal would be faster.
        result = _isolated(case, args.timeout) if args.isolated else refuse(case)
        seconds = result["seconds"]
        shown = f"{seconds:.3f}" if seconds is not None else f"> {args.timeout:g}"
        slowest = max(slowest, seconds if seconds is not None else float("inf"))
        print(f"| {case.name} | {case.parameter} | {case.law} | {len(case.text)} | {shown} | "
              f"{result['exception']} | {result['reason']} | {result['message'][:110]} |")
    print(f"slowest refusal: {slowest:.3f} s")
    if not args.quick:
        print()
        print("== 2. Legit set-ups: every scenario's controller, and more ==")
        print("| set-up | law | seconds | derivative work spent (of MAX_DERIVATIVE_WORK) |")
        print("| --- | --- | --- | --- |")
        for row in _legit_rows():
            print(row)
    return 0


if __name__ == "__main__":
    sys.exit(main())
