"""The shared law base: parameter declarations and the singularity policy."""
from __future__ import annotations

import math

import numpy as np
import pytest

from pathfollow.controllers.errors import ParameterError
from pathfollow.fmus import registry
from pathfollow.controllers.law import POSITIVE, ControlLaw, Interval, LawParameter
from pathfollow.controllers.policy import (STEERING_TIME, Alarm, Episodes, damped_solve,
                                           limit_steering, saturate)


def test_episodes_log_first_then_powers_of_ten():
    episodes = Episodes()
    logged = []
    for k in range(1, 1001):  # 1000 episodes of two limited evaluations each
        logged.append(episodes.update(True))
        assert not episodes.update(True)  # the same episode goes on
        assert not episodes.update(False)
    assert [k + 1 for k, hit in enumerate(logged) if hit] == [1, 10, 100, 1000]
    assert episodes.totals() == "episode 1000, 2000 evaluations so far"


def test_alarm_fires_once_and_rearms_only_when_cleared():
    alarm = Alarm()
    margin_warn = 0.05

    def update(margin):
        return alarm.update(margin < margin_warn, margin > 2 * margin_warn)

    assert update(0.01)                     # enters: logged
    assert not update(0.0)                  # still in it
    assert not update(0.07)                 # between warn and 2 warn: not cleared
    assert not update(0.01)                 # so no new episode
    assert not update(0.5)                  # cleared
    assert update(0.02)                     # a new episode is logged


def test_saturate():
    assert saturate(3.0, 2.0) == 2.0 and saturate(-3.0, 2.0) == -2.0
    assert saturate(1.5, 2.0) == 1.5
    assert saturate(math.inf, 2.0) == 2.0 and saturate(-math.inf, 2.0) == -2.0
    assert saturate(math.nan, 2.0) == 0.0


@pytest.mark.parametrize("phi, omega", [(1.19, 5.0), (-1.19, -5.0), (0.0, 50.0), (1.0, 30.0)])
def test_steering_never_crosses_phi_max(phi, omega):
    """Integrating the limited rate exactly over any step never crosses phi_max."""
    phi_max = 1.2
    limited, active = limit_steering(phi, omega, phi_max)
    assert abs(phi + STEERING_TIME * limited) <= phi_max + 1e-15
    assert active == (limited != omega)
    assert limit_steering(0.0, 1.0, phi_max) == (1.0, False)  # far from the limit: untouched


def test_damped_solve_is_exact_when_regular_and_bounded_when_singular():
    rng = np.random.default_rng(1)
    for _ in range(20):
        d = rng.normal(size=(2, 2)) + 2 * np.eye(2)
        w = rng.normal(size=2)
        u1, u2, margin = damped_solve(d.tolist(), w.tolist(), 0.05)
        if margin >= 0.05:
            np.testing.assert_allclose(d @ [u1, u2], w, rtol=1e-12, atol=1e-12)
    singular = [[1.0, 2.0], [2.0, 4.0]]
    u1, u2, margin = damped_solve(singular, [1.0, -1.0], 0.05)
    assert margin == 0.0 and math.isfinite(u1) and math.isfinite(u2)
    # Damped least squares is the regularized solution: D^T (D D^T + mu^2 I)^-1 w
    d, w = np.array(singular), np.array([1.0, -1.0])
    mu2 = 1e-2 * math.hypot(1, 2) * math.hypot(2, 4)
    expected = d.T @ np.linalg.solve(d @ d.T + mu2 * np.eye(2), w)
    np.testing.assert_allclose([u1, u2], expected, rtol=1e-12)
    assert damped_solve([[0.0, 0.0], [0.0, 0.0]], [1.0, 1.0], 0.05)[2] == 0.0


class _Law(ControlLaw):
    model_name = "Probe"
    description = "a law with one of each declaration"
    inputs = ("x",)
    input_descriptions = ("x [m]",)
    outputs = ()
    parameters = (
        LawParameter("gain", "Real", 1.0, "free"),
        LawParameter("limit", "Real", 1.0, "positive", bounds=POSITIVE),
        LawParameter("ratio", "Real", 0.5, "open interval", bounds=Interval(0.0, 1.0)),
        LawParameter("angle", "Real", 1.0, "named interval",
                     bounds=Interval(0.0, math.pi / 2, "(0, pi/2)")),
        LawParameter("speed", "Real", 1.0, "nonzero", nonzero="why not"),
        LawParameter("label", "String", "", "not checked"),
    )


@pytest.mark.parametrize("name, value, match", [
    ("gain", math.nan, r"^Probe: parameter gain = nan is not finite$"),
    ("limit", 0.0, r"^Probe: limit must be positive, got 0$"),
    ("limit", -math.inf, r"^Probe: parameter limit = -inf is not finite$"),
    ("ratio", 1.0, r"^Probe: ratio must lie in \(0, 1\), got 1$"),
    ("angle", 2.0, r"^Probe: angle must lie in \(0, pi/2\), got 2$"),
    ("speed", 0.0, r"^Probe: speed must be nonzero \(why not\)$"),
    ("unknown", 1.0, r"^Probe: unknown parameter 'unknown'$"),
])
def test_declared_checks(name, value, match):
    with pytest.raises(ParameterError, match=match):
        _Law({name: value})


def test_declarations_accept_good_values():
    law = _Law({"gain": -3.0, "limit": 1e-9, "ratio": 0.999, "angle": 1.5, "speed": -1.0,
                "label": "anything"})
    assert law.params["gain"] == -3.0 and law.params["label"] == "anything"


@pytest.mark.parametrize("model", sorted(registry.laws()))
def test_every_law_names_each_variable_once(model):
    """Inputs, outputs and parameters share one FMU namespace."""
    law = registry.laws()[model]
    names = [*law.inputs, *(o.name for o in law.outputs), *(p.name for p in law.parameters)]
    assert len(names) == len(set(names)), sorted(n for n in names if names.count(n) > 1)
    assert len(law.input_descriptions) == len(law.inputs)
