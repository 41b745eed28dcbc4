"""Every law parameter is checked at build.

A value outside a parameter's domain, or one whose derived quantities (the
gains a pole placement or an LQR design gives) cannot be used, is refused
with a one-line :class:`ParameterError` naming the parameter when the law is
built: in-process that is the command line's preflight (exit 2), inside an
FMU the first step's fmi2Discard. Only the named parameter is asserted, never
the wording.
"""
from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from pathfollow.controllers.errors import ParameterError
from pathfollow.controllers.gains import MAX_POLE, chain_gains, chain_poles
from pathfollow.controllers.law import POSITIVE
from pathfollow.fmus.registry import laws

LAWS = laws()


def chain_orders(law) -> dict[str, int]:
    """``<kind>_poles`` / ``<kind>_lqr`` parameter -> the chain's order, for ``law``."""
    orders = {}
    for p in law.parameters:
        for suffix in ("_poles", "_lqr"):
            if p.name.endswith(suffix) and p.type == "String":
                kind = p.name[:-len(suffix)]
                orders[p.name] = _order(law, kind)
    return orders


def _order(law, kind: str) -> int:
    """The number of poles of chain ``kind``, from the law's declaration."""
    if kind == "exact":  # TrailerATFL's exact law of relative degree 3
        return 3
    gains = getattr(law, f"{kind}_gains", None)  # the dynamic laws name them
    return len(gains) if gains is not None else law.relative_degree


DESIGNED = [(name, parameter, order) for name, law in LAWS.items()
            for parameter, order in chain_orders(law).items()]


def refused(law, values: dict, name: str) -> ParameterError:
    """Build ``law`` with ``values``; return the ParameterError, which must name ``name``."""
    with pytest.raises(ParameterError) as info:
        law(values)
    message = str(info.value)
    assert "\n" not in message
    assert name in message, message
    return info.value


def test_every_chain_law_offers_a_design():
    assert {name for name, _, _ in DESIGNED} >= {"UnicycleTFL", "CarTFL", "UnicycleDTFL",
                                                  "CarDTFL", "TrailerATFL", "TrailerADTFL"}


@pytest.mark.parametrize("name, parameter, order",
                         [c for c in DESIGNED if c[1].endswith("_poles")],
                         ids=lambda c: str(c))
@pytest.mark.parametrize("fastest", [-1e200, -1e300, -2 * MAX_POLE])
def test_poles_beyond_the_fastest_are_refused(name, parameter, order, fastest):
    """-1e200 used to give gains like -1e200 (or -inf) and a run with u1 = -inf."""
    poles = ", ".join([repr(fastest)] + ["-1"] * (order - 1))
    refused(LAWS[name], {parameter: poles}, parameter)


@pytest.mark.parametrize("name, parameter, order",
                         [c for c in DESIGNED if c[1].endswith("_lqr")], ids=lambda c: str(c))
@pytest.mark.parametrize("weights", ["huge_state", "tiny_state", "tiny_input"])
def test_lqr_weights_the_design_cannot_use_are_refused(name, parameter, order, weights):
    """control.lqr fails for some (LinAlgError) and returns gains that do not
    stabilize the chain for others (1e300, 1, 1: poles +-0.71)."""
    values = {"huge_state": ["1e300"] + ["1"] * order,
              "tiny_state": ["1e-300"] + ["1"] * order,
              "tiny_input": ["1"] * order + ["1e-300"]}[weights]
    refused(LAWS[name], {parameter: ", ".join(values)}, parameter)


@pytest.mark.parametrize("name, parameter, order",
                         [c for c in DESIGNED if c[1].endswith("_lqr")], ids=lambda c: str(c))
def test_lqr_without_python_control_is_a_parameter_error(monkeypatch, name, parameter, order):
    """A host without python-control: the ImportError names the option that needs it."""
    monkeypatch.setitem(sys.modules, "control", None)  # import control -> ImportError
    refused(LAWS[name], {parameter: ", ".join(["1"] * (order + 1))}, parameter)


def test_designs_within_the_bound_are_kept():
    gains = chain_gains({"transversal_poles": f"{-0.5 * MAX_POLE!r}, -1"}, ["k1", "k2"],
                        "transversal", "M")
    assert all(math.isfinite(k) for k in gains)
    np.testing.assert_allclose(np.sort(chain_poles(gains).real), [-0.5 * MAX_POLE, -1.0],
                               rtol=1e-9)
    slow = chain_gains({"transversal_poles": "-1e-300, -1"}, ["k1", "k2"], "transversal", "M")
    assert slow[0] < 0.0  # a very slow pole is stable, and kept
    lqr = chain_gains({"transversal_lqr": "4, 1, 0.5"}, ["k1", "k2"], "transversal", "M")
    assert np.all(chain_poles(lqr).real < 0.0)


@pytest.mark.parametrize("k1", [-1e200, -4 * MAX_POLE ** 2])
def test_named_gains_beyond_the_fastest_pole_are_refused(k1):
    """k1 = -1e200 with k2 = -3: poles +-1e100 i, as meaningless as the poles -1e200."""
    with pytest.raises(ParameterError) as info:
        chain_gains({"k1": k1, "k2": -3.0}, ["k1", "k2"], "transversal", "M")
    assert "k1" in str(info.value)


@pytest.mark.parametrize("name", sorted(LAWS))
def test_lengths_of_the_model_must_be_positive(name):
    law = LAWS[name]
    lengths = [p.name for p in law.parameters if p.name in ("wheelbase", "hitch_length")]
    for parameter in lengths:
        for bad in (0.0, -1.0, math.nan, math.inf):
            refused(law, {parameter: bad}, parameter)


@pytest.mark.parametrize("name", sorted(LAWS))
def test_limits_must_be_positive(name):
    law = LAWS[name]
    limits = [p.name for p in law.parameters
              if p.name.endswith("_max") or p.name in ("omega_max", "u1_max", "speed_max")]
    assert limits, name  # every law bounds its command
    for parameter in limits:
        for bad in (0.0, -1.0):
            refused(law, {parameter: bad}, parameter)


@pytest.mark.parametrize("name", sorted(LAWS))
def test_every_real_parameter_must_be_finite(name):
    law = LAWS[name]
    for p in law.parameters:
        if p.type == "Real":
            refused(law, {p.name: math.nan}, p.name)
            refused(law, {p.name: -math.inf}, p.name)


@pytest.mark.parametrize("name", sorted(n for n, law in LAWS.items()
                                        if any(p.name == "margin_warn" for p in law.parameters)))
def test_margin_warn_lies_in_the_margin_range(name):
    """The margin lies in [0, 1]; 0 or below would switch the damping off
    (a division by det D = 0 at the singularity), 1 or above guard everywhere."""
    for bad in (0.0, -0.1, 1.0, 5.0):
        refused(LAWS[name], {"margin_warn": bad}, "margin_warn")


def test_positive_bounds_are_declared_on_limits():
    # the declarations the checks above rely on
    for name, law in LAWS.items():
        for p in law.parameters:
            if p.name in ("omega_max", "u1_max", "speed_max", "wheelbase", "hitch_length"):
                assert p.bounds == POSITIVE, (name, p.name)


def test_trailer_speed_that_overflows_the_switching_scale_is_refused():
    """v_nominal = 1e200: v^2 / (l d1) overflowed with a traceback out of preflight."""
    refused(LAWS["TrailerATFL"], {"v_nominal": 1e200}, "v_nominal")
