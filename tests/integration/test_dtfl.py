"""The dynamic TFL scenarios (UnicycleDTFL, CarDTFL) in closed loop under our master.

The five DTFL scenarios run at the default ``h = 0.01`` (Gauss-Seidel). The
measured values below are pinned by the tests (tail = last 20 % of a run;
"reaches 1e-3" = first time the distance to the path falls below 1e-3):

==========================  =====  ===========  =======  ===========  ==========  ======
scenario                    d(0)   reaches 1e-3 tail d   tail speed   min margin  min
                                                          error                    tube
==========================  =====  ===========  =======  ===========  ==========  ======
unicycle_dtfl_circle        0.131  2.89 s       1.8e-15  2.4e-3 (1)   0.194       1.000
car_dtfl_sine               0.700  5.13 s       5.3e-4   8.7e-3 (2)   0.722       0.300
car_dtfl_sine_decay         0.700  5.31 s       3.6e-5   1.1e-5       0.841       0.300
car_dtfl_sine_pathspeed     0.300  2.84 s (3)   1.25e-3  2.0e-3 (4)   0.729       0.994
car_dtfl_poly               3.6e-3 2.89 s       9.4e-8   7.3e-10      0.737       0.999
==========================  =====  ===========  =======  ===========  ==========  ======

(1) the step of the reference at t = 10 (-0.5 -> -1.5) decaying with the
    tangential pole k3 = -1: 1.0 * e^-(t - 10), 2.48e-3 at t = 16;
(2) the step -0.5 -> -1 decaying with the double pole -1:
    0.5 (1 + tau) e^-tau, 8.68e-3 at tau = 6;
(3) at 2 m/s the held commands leave an O(h) ripple around 1e-3: the
    distance stays below 1e-3 only from 18.4 s, the tail bound is 2e-3;
(4) O(h) as well (3.8e-3, 2.0e-3, 1.0e-3 at h = 0.02, 0.01, 0.005): the
    zero-order hold at 2 m/s, not the feedforward.

The co-simulation is checked against the continuous closed loop (plant
state + extension states integrated by ``solve_ivp``, :func:`dtfl_closed_loop`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
import sympy

from pathfollow.studies.closed_loop import continuous_loop
from pathfollow.controllers.dtfl import CarDTFL, UnicycleDTFL
from pathfollow.controllers.expressions import parse_expression
from pathfollow.plants import CAR, UNICYCLE
from pathfollow.plants.model import PlantModel
from pathfollow.results import path_distance
from support import CIRCLE_FOR_CAR, distances, run, scenario_setup, start

pytestmark = pytest.mark.integration

OMEGA_MAX = 10.0  # the laws' default limit, used by every scenario

def controller(**values) -> dict:
    return {("controller", name): value if isinstance(value, str) else repr(value)
            for name, value in values.items()}


@dataclass(frozen=True)
class Expect:
    """Pinned behaviour of one scenario at h = 0.01 (Gauss-Seidel)."""

    start_above: float       # distance at t = 0 exceeds this
    tail_below: float        # the bound on the tail distance
    reach: tuple[float, float]   # first time below 1e-3 lies in this interval [s]
    margin_above: float      # smallest decoupling margin over the run
    tube_above: float        # smallest tube margin over the run


EXPECT = {
    "unicycle_dtfl_circle": Expect(0.1, 1e-6, (2.8, 3.0), 0.15, 0.99),
    "car_dtfl_sine": Expect(0.6, 2e-3, (5.0, 5.3), 0.6, 0.29),
    "car_dtfl_sine_decay": Expect(0.6, 2e-3, (5.2, 5.45), 0.75, 0.29),
    "car_dtfl_sine_pathspeed": Expect(0.25, 2e-3, (2.5, 2.7), 0.6, 0.99),  # hold average: 2.58
    "car_dtfl_poly": Expect(3e-3, 1e-6, (2.8, 3.0), 0.6, 0.99),
}


@pytest.fixture(scope="module")
def default_run(fmu_dir):
    """Scenario name -> (result, path) of the default run, computed once."""
    cache: dict[str, tuple] = {}

    def get(name: str):
        if name not in cache:
            cache[name] = run(name, fmu_dir)
        return cache[name]
    return get


def tail(values: np.ndarray) -> np.ndarray:
    return values[int(0.8 * (len(values) - 1)):]


def speed_reference(text: str):
    """eta2_ref(t, eta1) compiled from the controller's speed_ref text."""
    t, eta1 = sympy.Symbol("t", real=True), sympy.Symbol("eta1", real=True)
    expr = parse_expression(text, ["t", "eta1"])
    fn = sympy.lambdify([t, eta1], expr, modules="numpy")
    return lambda tt, ee: np.broadcast_to(np.asarray(fn(tt, ee), dtype=float),
                                          np.shape(tt)).copy()


# -- the continuous closed loop --------------------------------------------------

def dtfl_closed_loop(plant: PlantModel, law_class, plant_params: dict, law_params: dict,
                     times: np.ndarray, breaks: tuple[float, ...] = ()) -> np.ndarray:
    """Integrate plant and DTFL as one continuous system with ``solve_ivp``.

    :func:`pathfollow.studies.closed_loop.continuous_loop` (DOP853, rtol 1e-10):
    the state is the plant state and the extension states ``zeta``, the
    law applied continuously (``v = v_nominal + zeta1`` and ``omega`` drive
    the plant, ``u1 = hold[0]`` the last extension state); ``breaks`` are
    the times where the speed reference jumps.

    Returns
    -------
    ndarray, shape (len(times), n + r - 1)
        Plant state then extension states at ``times``.
    """
    physical = {p.name: plant_params[p.name] for p in plant.parameters}
    x0 = [float(plant_params[f"{s}0"]) for s in plant.states]
    return continuous_loop(plant, physical, x0, law_class(law_params), times, breaks=breaks,
                           rtol=1e-10)


def test_closed_loop_reference_applies_v_nominal_plus_zeta1(fmu_dir):
    """The reference's plant speed is the law's v output, v_nominal + zeta1."""
    _, law_params = scenario_setup("car_dtfl_sine", fmu_dir)
    law = CarDTFL(law_params)
    values = law.evaluate(0.0, [0.0, 0.3, math.pi, 0.0], [0.25, -0.1]).values
    assert values[0] == law_params["v_nominal"] + 0.25
    assert values[-2:] == (0.25, -0.1)


# -- 1. convergence ----------------------------------------------------------------

@pytest.mark.parametrize("name", sorted(EXPECT))
def test_scenario_converges_and_stays(default_run, name):
    """Starts off the path, meets the issue's tail bound (1e-6 circle and
    quartic, 2e-3 sinusoids), first reaches 1e-3 at the pinned time
    (module table), margins stay away from their singular values, and
    |omega| <= omega_max at every row."""
    result, path = default_run(name)
    expect = EXPECT[name]
    assert result.error is None
    assert np.all(np.isfinite(result.rows))
    d = distances(result, path)
    assert d[0] > expect.start_above, d[0]
    assert tail(d).max() < expect.tail_below, tail(d).max()
    t = result.column("time")
    reached = t[np.argmax(d < 1e-3)]
    assert expect.reach[0] <= reached <= expect.reach[1], reached
    assert result.column("controller.margin").min() > expect.margin_above
    assert result.column("controller.tube_margin").min() > expect.tube_above
    assert np.abs(result.column("controller.omega")).max() <= OMEGA_MAX
    warnings = [r.message for r in result.log if r.status != "ok"]
    # No singularity on the way; a command limit during the first
    # approach (omega_max) is logged, not hidden.
    limits = [w for w in warnings if "command limited" in w]
    assert warnings == limits, warnings
    assert all(float(w.split("t = ")[1].split(":")[0]) < 1.0 for w in limits), limits


# -- 2. speed tracking ---------------------------------------------------------------

STEPS = {  # scenario -> (time of the last reference step, tangential closed-loop envelope)
    "unicycle_dtfl_circle": (10.0, lambda tau: np.exp(-tau)),                 # pole k3 = -1
    "car_dtfl_sine": (10.0, lambda tau: (1.0 + tau) * np.exp(-tau)),          # double pole -1
}


@pytest.mark.parametrize("name", sorted(STEPS))
def test_eta2_error_after_a_reference_step_follows_the_tangential_poles(default_run, fmu_dir,
                                                                       name):
    """eta2 - eta2_ref(t, eta1) (reference recomputed from speed_ref) decays as
    the tangential poles predict from the step size Delta of the reference:
    unicycle Delta e^-tau (Delta = -1, error 2.41e-3 at tau = 6 against the
    predicted 2.48e-3: the sampled pole is 1 - h); car Delta (1 + tau) e^-tau
    (Delta = -0.5, measured 8.68e-3 against 8.68e-3). Over the tail the error
    stays within 6 % + 3e-5 of the prediction (the sampled pole 1 - h lags
    e^-h by 3 % after 6 s; the car's O(h) transversal ripple on y = cos x
    adds ~2e-5 in eta2); before the step the error is already below 1e-3."""
    result, _ = default_run(name)
    _, law_params = scenario_setup(name, fmu_dir)
    ref = speed_reference(law_params["speed_ref"])
    t = result.column("time")
    eta1, eta2 = result.column("controller.eta1"), result.column("controller.eta2")
    error = eta2 - ref(t, eta1)
    t_step, envelope = STEPS[name]
    k = int(np.argmax(t >= t_step))
    delta = ref(t_step, eta1[k]) - ref(t_step - 1e-9, eta1[k])
    assert abs(delta) > 0.4, delta
    assert abs(error[k - 1]) < 1e-3  # converged before the step
    assert error[k] == pytest.approx(-delta, abs=1e-3)  # the step itself
    tau = tail(t) - t_step
    predicted = -delta * envelope(tau)
    gap = np.abs(tail(error) - predicted)
    assert np.all(gap <= 0.06 * np.abs(predicted) + 3e-5), (gap / np.abs(predicted)).max()
    assert np.abs(tail(error)).max() == pytest.approx(np.abs(predicted).max(), rel=0.04)


@pytest.mark.parametrize("name, bound", [
    # the scenarios hold the average; zoh's figures in parentheses
    ("car_dtfl_sine_decay", 1e-4),      # (3.27), time varying: measured 1.8e-7 (1.13e-5)
    ("car_dtfl_sine_pathspeed", 2.5e-3),  # (3.28), of eta1: 1.7e-4, O(h^2) (2.0e-3, O(h))
    ("car_dtfl_poly", 1e-6),            # constant 0.5 from t = 0: 4.2e-10 (7.3e-10)
])
def test_eta2_tracks_a_varying_reference_with_feedforward(default_run, fmu_dir, name, bound):
    """With the reference's derivatives fed forward the tail speed error is small."""
    result, _ = default_run(name)
    _, law_params = scenario_setup(name, fmu_dir)
    ref = speed_reference(law_params["speed_ref"])
    t = result.column("time")
    error = result.column("controller.eta2") - ref(t, result.column("controller.eta1"))
    assert np.abs(tail(error)).max() < bound, np.abs(tail(error)).max()


def test_pathspeed_tracking_error_is_the_zero_order_hold(fmu_dir):
    """car_dtfl_sine_pathspeed with hold = zoh: the tail speed error halves with
    h (2.0e-3 at h = 0.01, 1.03e-3 at 0.005): a sampling effect at 2 m/s, the
    feedforward of d eta2_ref / d eta1 is exact (the scenario's average hold:
    test_hold_fmus.py)."""
    name = "car_dtfl_sine_pathspeed"
    _, law_params = scenario_setup(name, fmu_dir)
    ref = speed_reference(law_params["speed_ref"])
    errors = []
    zoh = {("controller", "hold"): "zoh"}
    for result in (run(name, fmu_dir, overrides=zoh)[0],
                   run(name, fmu_dir, step_size=0.005, overrides=zoh)[0]):
        t = result.column("time")
        error = result.column("controller.eta2") - ref(t, result.column("controller.eta1"))
        errors.append(np.abs(tail(error)).max())
    assert 0.4 < errors[1] / errors[0] < 0.6, errors


# -- 3. eta1 is the arc length --------------------------------------------------------

def chord_length(px: np.ndarray, py: np.ndarray) -> float:
    """Length of the sampled trajectory: the segment sum at h and at 2h,
    Richardson-extrapolated (the chord error is O(h^2))."""
    fine = np.hypot(np.diff(px), np.diff(py)).sum()
    coarse = np.hypot(np.diff(px[::2]), np.diff(py[::2])).sum()
    return (4.0 * fine - coarse) / 3.0


def max_curvature(path, px: np.ndarray, py: np.ndarray) -> float:
    kappas = []
    for point in zip(px[::20], py[::20]):
        l = path.project(np.asarray(point)).l
        _, d1, d2, _ = path.derivatives(l)
        kappas.append(abs(d1[0] * d2[1] - d1[1] * d2[0]) / math.hypot(*d1) ** 3)
    return max(kappas)


@pytest.mark.parametrize("name, window, on_path", [
    ("unicycle_dtfl_circle", (6.0, 20.0), 1e-6),   # closed: eta1 unwrapped, ~2.5 laps
    ("car_dtfl_sine_decay", (7.0, 40.0), 1e-4),    # y = cos x
    ("car_dtfl_poly", (4.0, 30.0), 1e-4),          # the quartic, not unit speed
])
def test_eta1_increase_is_the_travelled_arc_length(default_run, name, window, on_path):
    """Once on the path, |eta1(b) - eta1(a)| equals the length of the plant's
    (px, py) trajectory between a and b, by quadrature of the samples and
    independent of the controller's formula (3.20).

    Off the path by d the closest point moves at v cos(psi) / (1 - kappa d),
    so the two differ by at most about kappa_max d_max L. Measured
    differences: circle 4.7e-8 (L = 16.0 m), y = cos x 4.6e-5 (13.3 m),
    quartic 1.8e-5 (13.0 m); eta1 has the sign of eta2 and no jump (the
    closed circle's eta1 is unwrapped).
    """
    result, path = default_run(name)
    t = result.column("time")
    i, j = (int(np.argmax(t >= w - 1e-9)) for w in window)
    j -= (j - i) % 2
    px, py = result.column("plant.px")[i:j + 1], result.column("plant.py")[i:j + 1]
    d = path_distance(path, px, py)
    assert d.max() < on_path, d.max()
    eta1, eta2 = result.column("controller.eta1"), result.column("controller.eta2")
    h = t[1] - t[0]
    assert np.abs(np.diff(eta1[i:j + 1])).max() < 2.0 * np.abs(eta2[i:j + 1]).max() * h
    signs = np.sign(eta2[i:j + 1])
    assert np.all(signs == signs[0])
    length = chord_length(px, py)
    travelled = signs[0] * (eta1[j] - eta1[i])
    tolerance = max_curvature(path, px, py) * d.max() * length + 1e-7 * length
    assert abs(travelled - length) < tolerance, (travelled, length, tolerance)


# -- 4. on-path invariance -------------------------------------------------------------

X_ON_COS = 0.3
_SLOPE = -math.sin(X_ON_COS)                                    # y = cos x
_KAPPA_BACKWARDS = math.cos(X_ON_COS) / (1.0 + _SLOPE ** 2) ** 1.5  # travelled towards -x
ON_COS = {**start(x0=X_ON_COS, y0=math.cos(X_ON_COS), theta0=math.atan2(-_SLOPE, -1.0),
                  phi0=math.atan(_KAPPA_BACKWARDS)),
          **controller(speed_ref="-0.8", zeta1_0=0.3, zeta2_0=0.0)}


@pytest.mark.parametrize("name, overrides", [
    # clockwise on the unit circle at |ref| = 0.5 = v_nominal (1) + zeta1_0 (-0.5)
    ("unicycle_dtfl_circle", {**start(x0=1.0, y0=0.0, theta0=-math.pi / 2),
                              **controller(speed_ref="-0.5", zeta1_0=-0.5)}),
    # car clockwise on the unit circle, phi = -atan(l kappa), |ref| = 0.8 = 0.5 + 0.3
    ("car_dtfl_sine", {**CIRCLE_FOR_CAR,
                       **start(x0=0.0, y0=1.0, theta0=0.0, phi0=-math.atan(1.0)),
                       **controller(speed_ref="-0.8", zeta1_0=0.3, zeta2_0=0.0)}),
])
def test_path_invariance_on_a_circle(fmu_dir, name, overrides):
    """On the circle, tangent, steady steering, speed = |reference|: the held
    commands draw the exact circle, the robot stays on it for 20 s
    (measured 1.5e-15 unicycle, 1.9e-14 car), the speed stays put."""
    result, path = run(name, fmu_dir, stop_time=20.0, overrides=overrides)
    assert result.error is None
    assert distances(result, path).max() < 1e-6
    zeta1 = result.column("controller.zeta1")
    assert np.abs(zeta1 - zeta1[0]).max() < 1e-9
    assert np.abs(np.abs(result.column("controller.eta2")) -
                  abs(float(overrides[("controller", "speed_ref")]))).max() < 1e-9


def test_path_invariance_on_cos_under_sampling(fmu_dir):
    """Car on y = cos x at x = 0.3 heading -x, phi = atan(l kappa), v = 0.8 =
    |ref|: the held commands on a varying curvature leave the sampling
    error only, below the bound 2e-3 for 20 s (measured 2.9e-4)."""
    result, path = run("car_dtfl_sine", fmu_dir, stop_time=20.0, overrides=ON_COS)
    assert result.error is None
    d = distances(result, path)
    assert d[0] < 1e-12
    assert d.max() < 2e-3, d.max()


def test_path_invariance_on_cos_of_the_continuous_loop(fmu_dir):
    """The same start in the continuous closed loop: distance < 1e-6 for 20 s
    (measured 1.2e-12; zeta1 stays at 0.3 to 1.3e-12)."""
    plant_params, law_params = scenario_setup("car_dtfl_sine", fmu_dir, ON_COS)
    times = np.linspace(0.0, 20.0, 401)
    states = dtfl_closed_loop(CAR, CarDTFL, plant_params, law_params, times)
    path = CarDTFL(law_params).path
    d = path_distance(path, states[:, 0], states[:, 1])
    assert d.max() < 1e-6, d.max()
    assert np.abs(states[:, 4] - 0.3).max() < 1e-6  # zeta1: the speed stays 0.8


# -- 5. co-simulation -> continuous closed loop ------------------------------------------

@pytest.mark.parametrize("plant, law, name, speed_ref", [
    (UNICYCLE, UnicycleDTFL, "unicycle_dtfl_circle", "-0.5 - step(t - 5)"),
    (CAR, CarDTFL, "car_dtfl_sine", "-0.5 - 0.5*step(t - 5)"),
])
def test_master_converges_to_the_continuous_closed_loop(fmu_dir, plant, law, name, speed_ref):
    """Over the first 10 s, with the reference stepping at t = 5, the max gap
    in (x, y) between our Gauss-Seidel run with hold = zoh and the continuous
    loop halves with h: measured unicycle 0.144, 0.075, 0.039 and car 0.70,
    0.425, 0.219 at h = 0.04, 0.02, 0.01 (ratios 0.52, 0.52 and 0.61, 0.51);
    the average hold's: test_hold_fmus.py. The
    gaps are along the path (at h = 0.01 the eta1 offset is 0.039 / 0.219,
    the distances to the path differ by at most 4.0e-3 / 4.4e-3): the loop
    stabilizes the speed, not the position along the path, so the
    transient's O(h) speed error stays. (Jacobi is not monotone here and at
    h = 0.04 the car's Jacobi loop diverges: v reaches 47 m/s and the plant
    fails at t = 8.16 with phi at -pi/2.)"""
    overrides = controller(speed_ref=speed_ref, hold="zoh")
    plant_params, law_params = scenario_setup(name, fmu_dir, overrides)
    fine = 0.01
    times = np.arange(0, round(10.0 / fine) + 1) * fine
    reference = dtfl_closed_loop(plant, law, plant_params, law_params, times, breaks=(5.0,))
    gaps = []
    for h in (0.04, 0.02, 0.01):
        result, _ = run(name, fmu_dir, step_size=h, stop_time=10.0, overrides=overrides)
        assert result.error is None
        got = np.column_stack([result.column("plant.x"), result.column("plant.y")])
        gaps.append(np.abs(got - reference[::round(h / fine), :2]).max())
    ratios = [gaps[1] / gaps[0], gaps[2] / gaps[1]]
    assert all(0.4 < r < 0.65 for r in ratios), (gaps, ratios)


# -- 6. singular start --------------------------------------------------------------------

def test_singular_start_at_the_centre_with_zero_speed(fmu_dir):
    """unicycle_dtfl_circle from the centre (every point of the circle is
    closest: tube margin 0) at v = v_nominal + zeta1 = 0 (D singular): the
    run completes with finite rows, |omega| <= omega_max (measured 1.93),
    the log names the tubular neighbourhood, the law drives straight on
    while the speed returns to v_nominal, and the robot ends on the circle
    (measured 1.4e-15)."""
    overrides = {**start(x0=0.0, y0=0.0), **controller(zeta1_0=-1.0)}
    result, path = run("unicycle_dtfl_circle", fmu_dir, overrides=overrides)
    assert result.error is None
    assert np.all(np.isfinite(result.rows))
    assert result.column("controller.v")[0] == 0.0
    assert abs(result.column("controller.tube_margin")[0]) < 1e-12
    assert np.abs(result.column("controller.omega")).max() <= OMEGA_MAX
    warnings = [r.message for r in result.log if r.status == "warning"]
    assert any("tubular neighbourhood" in m or "decoupling matrix" in m for m in warnings), \
        warnings
    d = distances(result, path)
    assert d[-1] < 1e-6 and tail(d).max() < 1e-6, (d[-1], tail(d).max())
