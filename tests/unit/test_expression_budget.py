"""The expression budget: hostile expressions refused early and clearly.

The catalogue of hostile expressions is the benchmark's
(``benchmarks/bench_expression_budget.py``, which prints how fast each is
refused); here each is checked by structured facts, never by time: the
exception, the parameter it names, the limit that refused it, and that the
work the limit bounds was not done (SymPy never built a tree the parse tree
had already refused, differentiation never started on an expression refused
before it, and stopped within one node of its budget). Legit expressions (the
scenarios', chapter 5's) stay well inside the budget. Also the DTFL's and the
tracking law's references that are not real.
"""
from __future__ import annotations

import importlib.util
import math
import sys
from collections import Counter
from pathlib import Path

import pytest
import sympy

from pathfollow.controllers import expressions
from pathfollow.controllers.atfl import TrailerADTFL
from pathfollow.controllers.dtfl import CarDTFL, UnicycleDTFL
from pathfollow.controllers.errors import ExpressionError, ParameterError, PathError
from pathfollow.controllers.expressions import (MAX_ARGUMENTS, MAX_DERIVATIVE_SIZE,
                                                MAX_DERIVATIVE_WORK, MAX_OPERATIONS,
                                                DerivativeBudget, differentiate,
                                                parse_expression)
from pathfollow.controllers.tracking import UnicycleTracking
from pathfollow.fmus.registry import entry
from pathfollow.scenario_specs import SCENARIOS


def _benchmark():
    path = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_expression_budget.py"
    spec = importlib.util.spec_from_file_location("bench_expression_budget", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault(spec.name, module)  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


BENCH = _benchmark()
CASES = {case.name: case for case in BENCH.CASES}

# Which limit refuses each case of the catalogue.
REASONS = {
    "wide_min": "arguments", "wide_max": "arguments", "nested_min_max": "arguments",
    "sin_product_100": "derivatives", "sin_product": "derivatives",
    "sin_product_operations": "operations", "nested_powers": "derivatives",
    "deep_parentheses": "depth", "function_nest": "derivatives",
    "simplification_doubles": "size", "exp_tower": "derivatives",
    "power_tower": "derivatives", "continued_fraction": "derivatives",
    "long_sum": "operations", "long_sum_operations": "operations",
    "many_operations": "operations", "huge_constant": "number", "too_long": "length",
    "speed_ref_product": "derivatives", "speed_ref_operations": "operations",
    "speed_ref_polynomial": "derivatives", "speed_ref_wide_max": "arguments",
    "ref_x_product": "derivatives", "ref_y_tower": "derivatives",
    "implicit_product": "derivatives", "implicit_nest": "derivatives",
}
# Refused by the text or its parse tree: SymPy builds nothing.
BEFORE_SYMPY = {"length", "depth", "operations", "arguments", "number"}


def test_the_catalogue_is_covered():
    assert set(REASONS) == set(CASES)
    parameters = {case.parameter for case in CASES.values()}
    assert parameters == {"path_x", "path_y", "path_implicit", "speed_ref", "ref_x", "ref_y"}
    # about 2 KB each, apart from the deep nests (MAX_DEPTH bounds their length)
    assert sum(len(c.text) > 1400 for c in CASES.values()) >= 16


@pytest.fixture
def spy(monkeypatch):
    """The work done per parameter: SymPy nodes built from its parse tree, nodes differentiated."""
    counts = {"built": Counter(), "differentiated": Counter()}
    construct = expressions._Builder.construct
    rule = expressions._Differentiator.rule

    def counted_construct(self, node):
        counts["built"][self.what] += 1
        return construct(self, node)

    def counted_rule(self, e):
        counts["differentiated"][self.budget.what] += 1
        return rule(self, e)

    monkeypatch.setattr(expressions._Builder, "construct", counted_construct)
    monkeypatch.setattr(expressions._Differentiator, "rule", counted_rule)
    return counts


@pytest.mark.parametrize("name", sorted(CASES))
def test_hostile_expression_is_refused_naming_its_parameter(name, spy):
    case = CASES[name]
    law = entry(case.law).load()
    with pytest.raises(ExpressionError) as info:
        law({**law.defaults(), **case.params()})
    error = info.value
    message = str(error)
    assert error.what == case.parameter and message.startswith(f"{case.parameter}: ")
    assert "\n" not in message and len(message) < 200
    assert error.reason == REASONS[name], message
    if error.reason in BEFORE_SYMPY:
        assert spy["built"][case.parameter] == 0  # refused on the parse tree
    if error.reason != "derivatives":
        assert spy["differentiated"][case.parameter] == 0  # differentiation not attempted
    else:
        assert error.value > error.limit
        if error.limit == MAX_DERIVATIVE_WORK:  # stopped within one node of the budget
            assert error.value < 2 * MAX_DERIVATIVE_WORK
        else:
            assert error.limit == MAX_DERIVATIVE_SIZE


@pytest.mark.parametrize("name", ["sin_product_100", "exp_tower", "speed_ref_product"])
def test_differentiation_stops_as_soon_as_the_budget_is_spent(name):
    """The same expression and a smaller budget: refused after less work."""
    case = CASES[name]
    variable = "l" if case.parameter.startswith("path") else "t"
    names = ["t", "eta1"] if case.parameter == "speed_ref" else [variable]
    expr = parse_expression(case.text, names, what=case.parameter)
    symbol = sympy.Symbol(variable, real=True)
    for work in (1_000, 10_000, MAX_DERIVATIVE_WORK):
        budget = DerivativeBudget(case.parameter, work)
        with pytest.raises(ExpressionError) as info:
            differentiate(expr, symbol, 5, budget=budget)
        assert info.value.reason == "derivatives" and info.value.value == budget.used
        assert work < budget.used < work + 5_000


def test_operations_and_arguments_at_their_limits():
    ops = "+".join(["l"] * (MAX_OPERATIONS + 1))  # exactly MAX_OPERATIONS operators
    assert parse_expression(ops, ["l"]) == (MAX_OPERATIONS + 1) * sympy.Symbol("l", real=True)
    with pytest.raises(ExpressionError) as info:
        parse_expression(ops + "+l", ["l"], what="path_x")
    assert (info.value.reason, info.value.limit, info.value.value) == (
        "operations", MAX_OPERATIONS, MAX_OPERATIONS + 1)
    args = ", ".join(f"l**2 + {k}" for k in range(MAX_ARGUMENTS - 3))
    parse_expression(f"min({args}, max(l, 2*l))", ["l"])  # 14 + 2 arguments
    with pytest.raises(ExpressionError) as info:  # nested calls add up
        parse_expression(f"min({args}, max(l, 2*l, 3*l))", ["l"], what="path_y")
    assert (info.value.reason, info.value.what) == ("arguments", "path_y")


def test_constants_beyond_double_precision():
    for text in ("exp(exp(exp(100)))", "step(exp(710) - 1)", "(exp(700))**64", "10**299*10**10"):
        with pytest.raises(ExpressionError) as info:
            parse_expression(text, ["l"], what="path_x")
        assert info.value.reason == "number", text
    # undefined in the reals is not this check's business: sqrt(-1) is I
    assert parse_expression("sqrt(-1)*l", ["l"]) == sympy.I * sympy.Symbol("l", real=True)


# -- legit expressions stay inside the budget ----------------------------------

CASSINI = "sqrt(cos(2*l) + sqrt(1.25**4 - 1 + cos(2*l)**2))"
CURVES = {
    "cassini (5.23)": (f"{CASSINI}*cos(l)", f"{CASSINI}*sin(l)"),
    "(5.8)": ("sin(l)", "l"),
    "(5.9)": ("abs(l)", "l"),
    "(5.22)": ("2*cos(l) + cos(8*l)", "2*sin(l) + sin(8*l)"),
    "Example 3.4.1": ("l**4 - l + 1", "l**3 + l + 1"),
    **{spec.name: (spec.controller_parameters["path_x"], spec.controller_parameters["path_y"])
       for spec in SCENARIOS if spec.controller_parameters.get("path_x")},  # not waypoints
}


@pytest.mark.parametrize("name", sorted(CURVES))
def test_legit_curves_have_five_derivatives_well_inside_the_budget(name):
    """The 5th derivative is the highest a law takes (the trailer's, signed distance)."""
    l = sympy.Symbol("l", real=True)
    for what, text in zip(("path_x", "path_y"), CURVES[name]):
        expr = parse_expression(text, ["l"], what=what)
        budget = DerivativeBudget(what)
        exact = expr
        for order in range(1, 6):
            expr = differentiate(expr, l, budget=budget)
            exact = differentiate(exact, l, budget=None)  # SymPy's own diff
            assert not expr.has(sympy.DiracDelta)
            for at in (0.3, 1.1):
                got, want = (complex(sympy.lambdify(l, e, modules="math")(at))
                             for e in (expr, exact))
                assert got == pytest.approx(want, rel=1e-10, abs=1e-10), (what, order)
        assert budget.used <= MAX_DERIVATIVE_WORK / 2, (what, budget.used)


def test_legit_implicit_forms_and_speed_references_inside_the_budget():
    specs = [spec.controller_parameters for spec in SCENARIOS]
    x, y = sympy.symbols("x y", real=True)
    for text in {p["path_implicit"] for p in specs if p.get("path_implicit")}:
        s = parse_expression(text, ["x", "y"], what="path_implicit")
        budget = DerivativeBudget("path_implicit")
        for i in range(5):  # every partial up to order 4
            for j in range(5 - i):
                term = s
                if i:
                    term = differentiate(term, x, i, budget=budget)
                if j:
                    differentiate(term, y, j, budget=budget)
        assert budget.used <= MAX_DERIVATIVE_WORK / 4, text
    refs = {p["speed_ref"] for p in specs if "speed_ref" in p}
    assert len(refs) >= 5
    for text in refs:
        CarDTFL({**CarDTFL.defaults(), "speed_ref": text})  # its whole chain


def test_a_budget_is_shared_and_remembers():
    l = sympy.Symbol("l", real=True)
    expr = parse_expression(f"{CASSINI}*cos(l)", ["l"])
    budget = DerivativeBudget("path_x")
    d2 = differentiate(expr, l, 2, budget=budget)
    spent = budget.used
    assert differentiate(expr, l, 2, budget=budget) == d2 and budget.used == spent
    differentiate(d2, l, budget=budget)  # the third costs only what is new
    assert spent < budget.used < 4 * spent


# -- a speed_ref that is not real ------------------------------

@pytest.mark.parametrize("law", [UnicycleDTFL, CarDTFL, TrailerADTFL])
@pytest.mark.parametrize("text", ["sqrt(-1)", "2 + sqrt(-1)*0.1", "sqrt(eta1 - 1)",
                                  "(t - 1)**(1/3)"])
def test_dtfl_refuses_a_speed_ref_not_real_at_set_up(law, text):
    with pytest.raises(ParameterError) as info:
        law({**law.defaults(), "speed_ref": text})
    message = str(info.value)
    assert "speed_ref" in message and "\n" not in message


def _evaluate(law, t):
    y = [1.0, 0.1, 0.0, 0.0][:len(law.inputs)]
    return law.evaluate(t, y, law.initial_state())


@pytest.mark.parametrize("text", ["(1 - t)**(1/3)", "sqrt(1 - t)", "1/(t - 2)", "exp(1000*t)"])
def test_dtfl_speed_ref_that_fails_later_is_a_parameter_error(text):
    """Real where the run starts; not real (or not finite) at t = 2: one line, no TypeError."""
    law = CarDTFL({**CarDTFL.defaults(), "speed_ref": text})
    if text != "exp(1000*t)":
        assert all(map(math.isfinite, _evaluate(law, 0.5).values))
    with pytest.raises(ParameterError) as info:
        _evaluate(law, 2.0)
    message = str(info.value)
    assert message.startswith("speed_ref") and "\n" not in message


def test_tracking_reference_not_real():
    with pytest.raises(PathError, match="ref_x"):
        UnicycleTracking({**UnicycleTracking.defaults(), "ref_x": "sqrt(-1)"})
    law = UnicycleTracking({**UnicycleTracking.defaults(), "ref_x": "(1 - t)**(1/3)"})
    law.evaluate(0.5, [1.0, 0.0, 0.0])
    with pytest.raises(PathError, match="ref_x"):
        law.evaluate(2.0, [1.0, 0.0, 0.0])
