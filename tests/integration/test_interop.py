"""Our packed ``.ssp`` archives in other SSP engines: ecos, libcosim and fmpy.

Every scenario is packed with :func:`ssp.archive.pack`, then run by our
master in ``jacobi`` mode, by ecos (ecospy), by OSP libcosim (libcosimpy)
and by ``fmpy.ssp.simulation.simulate_ssp`` at ``h = 0.01`` up to the SSD's
stop time.

ecos
    Its fixed-step loop steps all components in parallel, reads their
    outputs, copies the connections, then sets the inputs and reads the
    outputs once more (a refresh, no step). For the plant this is exactly
    our Jacobi scheme: the plant outputs agree with ours at every row,
    t = 0 included. The controller has direct feedthrough, so the refresh
    re-evaluates it at the new plant state: ecos's controller column at
    row ``k`` is ``law(x_k)``, the command the plant will *receive* at the
    next transfer, while our row ``k + 1`` records the command actually
    held over ``[t_k+1, t_k+2)``, which is the same ``law(x_k)``. Hence
    ``ecos[k] == ours[k + 1]`` for every controller output.
    ecos applies only component-level bindings of the parameter set named
    in ``init`` (our scenarios use component-level sets named
    ``scenario``), ignores FMU failures, accumulates time (``t += h``) and
    leaves ``ecos_ssp_<uuid>`` behind in ``$TMPDIR`` (pointed at a pytest
    folder here).

OSP libcosim (libcosimpy)
    Its ``fixed_step_algorithm`` initializes (in initialization mode) by as
    many set-inputs/get-outputs passes with transfers as there are
    components, exits initialization and transfers once more; each step
    sets the inputs last transferred, calls ``doStep`` on all components in
    parallel, reads their outputs and transfers them (no refresh). That is
    our Jacobi scheme exactly: every column equals ours on the same row,
    row 0 included. Time is an integer number of nanoseconds (``k h``).
    It applies the *first* component-level parameter set of each
    component whatever its name (it cannot select one), with Real,
    Integer, Boolean and String values (``test_libcosim.py``), and it
    reports a failed ``doStep``.

fmpy ``simulate_ssp``
    Ignores SSD bindings unless given a parameter set, cannot set String
    parameters (raises), turns the Boolean literal ``"false"`` into True,
    starts every connector at 0.0 without an initial exchange, ignores the
    DefaultExperiment and has no t = 0 row: row ``k`` is labelled with the
    step start ``t_k`` but holds the values at ``t_k + h``. Its loop is
    otherwise Jacobi like ours. We hand it a parameter set converted from
    the SSD (String parameters dropped, Booleans converted), so its
    controller follows its FMU default path ``(cos l, sin l)``: the unit
    circle.
"""
from __future__ import annotations

import numpy as np
import pytest

from pathfollow.fmus.registry import laws
from pathfollow.studies.closed_loop import sampled_loop
from pathfollow.results import path_distance
from support import UNIT_CIRCLE, ecos_class, run_ecos
from interop import fmpy_parameter_set
from packed import H, PLANTS, PackedScenario, packed_scenarios

pytestmark = pytest.mark.integration

SCENARIOS = ("unicycle_tfl_circle", "unicycle_tfl_line", "unicycle_tfl_sine", "car_tfl_sine",
             "trailer_atfl_circle")
# The thesis's trailer start x01 is within 1e-4 of the path: no approach to see.
APPROACHING = SCENARIOS[:4]
# The foundation's bounds on the distance to the path at the end of a scenario
# (tests/integration/test_closed_loop.py, TAIL_LIMITS).
TAIL_LIMITS = {"unicycle_tfl_circle": 1e-6, "unicycle_tfl_line": 1e-6,
               "unicycle_tfl_sine": 2e-3, "car_tfl_sine": 2e-3}
LAWS = laws()
@pytest.fixture(scope="module")
def scenarios(fmu_dir, tmp_path_factory):
    """Scenario name -> :class:`packed.PackedScenario`, packed into a pytest folder once."""
    return packed_scenarios(fmu_dir, tmp_path_factory)


# -- ecos ------------------------------------------------------------------------

def test_ecospy_is_installed():
    """ecospy must be importable: a missing engine fails, it does not skip."""
    assert ecos_class().__name__ == "EcosSimulation"


@pytest.mark.parametrize("name", SCENARIOS)
def test_ecos_plant_outputs_equal_our_jacobi_run(scenarios, name):
    """ecos's plant outputs equal our jacobi master's to 1e-9 at every row.

    Same grid (n + 1 rows from t = 0, ecos's accumulated time within 1e-9 of
    ours); measured differences are below 2e-13 for all four scenarios.
    """
    s = scenarios(name)
    ours, ecos = s.ours, s.ecos
    assert ecos.rows.shape == (s.steps + 1, len(ours.columns))
    assert np.all(np.isfinite(ecos.rows))  # ecos would not report an FMU failure
    np.testing.assert_allclose(ecos.column("time"), ours.column("time"), rtol=0, atol=1e-9)
    assert ecos.column("time")[-1] == pytest.approx(s.stop_time, abs=1e-9)
    for column in s.plant_columns:
        gap = np.abs(ecos.column(column) - ours.column(column))
        assert gap[0] == 0.0, column  # both start from the bound x0, y0, ...
        assert gap.max() < 1e-9, (column, gap.max(), int(gap.argmax()))


@pytest.mark.parametrize("name", APPROACHING)
def test_ecos_controller_outputs_run_one_row_ahead_of_ours(scenarios, name):
    """ecos's controller column at row k equals ours at row k + 1 (to 1e-9).

    ecos refreshes the controller's outputs from the new plant state after
    each step (feedthrough), so its row k shows law(x_k); our row k + 1
    records law(x_k) as the command held over the following step. Row 0 is
    law(x_0) in both (ours holds it twice, rows 0 and 1). Row by row the
    two differ (omega by more than 1e-3), so the shift is real, and ecos's
    row k is the law evaluated in-process at ecos's plant state of row k,
    given the step from row 1 on. With the sinusoids' average hold the rows
    from 1 on shift so; row 0, the law at initialization (no step known), is
    the law at x_0 in both, which our row 1, an average, is not.
    """
    s = scenarios(name)
    ours, ecos = s.ours, s.ecos
    law = LAWS[s.law_model](s.law_params)
    states = np.column_stack([ecos.column(f"plant.{v}") for v in s.plant_states])
    first = 0 if s.law_params.get("hold", "zoh") == "zoh" else 1
    for column in s.controller_columns:
        e, o = ecos.column(column), ours.column(column)
        assert abs(e[0] - o[0]) < 1e-9, column
        gap = np.abs(e[first:-1] - o[first + 1:]).max()
        assert gap < 1e-9, (column, gap)
        if first == 0:
            assert o[0] == o[1], column  # our first command is held over two steps
        if column == "controller.omega":
            assert np.abs(e - o).max() > 1e-3  # same-row comparison does not hold
    for k in (0, 1, s.steps // 2, s.steps):  # the refresh: ecos row k = law(x_k)
        expected = law.evaluate(ecos.column("time")[k], list(states[k]),
                                step=H if k else None).values
        got = [ecos.column(f"controller.{out.name}")[k] for out in law.outputs]
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)


@pytest.mark.parametrize("name", APPROACHING)
def test_ecos_run_converges_onto_the_path(scenarios, name):
    """At the SSD stop time ecos's robot is on the path: the foundation's bounds.

    Max distance to the scenario's path over the last 20 % of the run below
    1e-6 (circle, line) or 2e-3 (sine paths: the zero-order hold and the
    Jacobi loop's extra step of delay leave an O(h) error), the bounds the
    foundation sets for our Gauss-Seidel default.
    """
    s = scenarios(name)
    ecos = s.ecos
    assert ecos.column("time")[-1] == pytest.approx(s.stop_time, abs=1e-9)
    d = path_distance(s.path, ecos.column("plant.px"), ecos.column("plant.py"))
    assert d[0] > 0.3  # the scenarios start off the path
    assert d[-1] < TAIL_LIMITS[name], d[-1]
    tail = d[int(0.8 * (len(d) - 1)):]
    assert tail.max() < TAIL_LIMITS[name], tail.max()


@pytest.mark.parametrize("name", SCENARIOS)
def test_ecos_applies_the_ssd_bindings(scenarios, name):
    """ecos starts the plant at the scenario's x0, y0, theta0 (phi0), not at
    the FMU defaults (all 0.0; only the car scenario's start equals them),
    and sets the controller's bound path interval (read back after init)."""
    s = scenarios(name)
    start = [s.ecos.column(f"plant.{v}")[0] for v in s.plant_states]
    assert start == [float(s.plant_params[f"{v}0"]) for v in s.plant_states]
    if name.startswith("unicycle"):
        assert start != [0.0] * len(s.plant_states)
    bound = run_ecos(s.ssp, ["time", "controller.path_l0", "controller.path_l1"], 0, H,
                     s.folder)
    assert list(bound.rows[0, 1:]) == [s.law_params["path_l0"], s.law_params["path_l1"]]


def test_ecos_applies_only_the_named_parameter_set(scenarios):
    """Without a set name (or with another name) ecos applies no binding at
    all: the plant starts at the FMU defaults (0, 0, 0), not at (0, -2, 0)."""
    s = scenarios("unicycle_tfl_line")
    columns = ["time", *s.plant_columns]
    for parameter_set in (None, "no such set"):
        ecos = run_ecos(s.ssp, columns, 1, H, s.folder, parameter_set=parameter_set)
        assert list(ecos.rows[0, 1:4]) == [0.0, 0.0, 0.0], parameter_set
    bound = run_ecos(s.ssp, columns, 1, H, s.folder, parameter_set="scenario")
    assert list(bound.rows[0, 1:4]) == [0.0, -2.0, 0.0]


# -- OSP libcosim ------------------------------------------------------------------

@pytest.mark.parametrize("name", SCENARIOS)
def test_libcosim_equals_our_jacobi_run_row_by_row(scenarios, name):
    """libcosim's whole table equals our jacobi master's, row for row, to
    1e-9: every plant and controller column, no shift (measured largest
    difference 2.3e-14 circle, 3.0e-14 line, 2.7e-14 sine, 4.8e-14 car;
    time within 1e-14, libcosim's integer nanoseconds against our k h);
    row 0 is bit-identical."""
    s = scenarios(name)
    ours, lc = s.ours, s.libcosim
    assert lc.columns == ours.columns
    assert lc.rows.shape == ours.rows.shape == (s.steps + 1, len(ours.columns))
    np.testing.assert_allclose(lc.column("time"), ours.column("time"), rtol=0, atol=1e-12)
    assert lc.column("time")[-1] == pytest.approx(s.stop_time, abs=1e-12)
    assert np.array_equal(lc.rows[0], ours.rows[0])  # both start from x0 and law(x0)
    gap = np.abs(lc.rows - ours.rows).max(axis=0)
    worst = int(gap.argmax())
    assert gap.max() < 1e-9, (ours.columns[worst], gap.max(),
                              int(np.abs(lc.rows - ours.rows)[:, worst].argmax()))


@pytest.mark.parametrize("name", APPROACHING)
def test_libcosim_controller_rows_are_the_commands_held(scenarios, name):
    """libcosim reads outputs right after ``doStep`` and sets the transferred
    inputs only at the next step, without a refresh: its controller row
    k >= 1 is law(x_k-1), the command held over [t_k, t_k+1] (to 1e-9; given
    the step, the sinusoids' average hold needs it), and row 0 law(x_0), held
    over the first two steps as in ours where the hold is zoh (row 1 is the
    average's). ecos's one-row shift does not apply (shifted, omega differs
    by > 1e-3)."""
    s = scenarios(name)
    lc = s.libcosim
    law = LAWS[s.law_model](s.law_params)
    states = np.column_stack([lc.column(f"plant.{v}") for v in s.plant_states])
    t = lc.column("time")
    for k in (0, 1, 2, s.steps // 2, s.steps):
        expected = law.evaluate(t[k], list(states[max(k - 1, 0)]),
                                step=H if k else None).values
        got = [lc.column(f"controller.{out.name}")[k] for out in law.outputs]
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9, err_msg=f"row {k}")
    for column in s.controller_columns:
        if s.law_params.get("hold", "zoh") == "zoh":
            assert lc.column(column)[0] == lc.column(column)[1], column
    omega, ours = lc.column("controller.omega"), s.ours.column("controller.omega")
    assert np.abs(omega[:-1] - ours[1:]).max() > 1e-3


# -- fmpy simulate_ssp -------------------------------------------------------------

def fmpy_scheme_in_process(s: PackedScenario) -> np.ndarray:
    """Reproduce ``simulate_ssp``'s loop in-process, without FMUs.

    :func:`pathfollow.studies.closed_loop.sampled_loop` in ``jacobi`` order without
    the initial exchange: connectors start at 0.0, so the plant's first step
    holds v = omega = 0 and the controller's first evaluation sees the plant
    state (0, 0, 0, ...); afterwards every step copies the outputs of the
    previous one. Time accumulates (t += h). String parameters keep the
    controller's defaults (its path is the unit circle), the others are the
    scenario's. Returns the plant states at t_1 .. t_n, like the rows of
    ``simulate_ssp``.
    """
    plant = PLANTS[s.plant_model]
    law_class = LAWS[s.law_model]
    defaults = law_class.defaults()
    law_params = {name: (defaults[name] if isinstance(defaults[name], str) else value)
                  for name, value in s.law_params.items()}
    physical = {p.name: s.plant_params[p.name] for p in plant.parameters}
    x0 = [float(s.plant_params[f"{v}0"]) for v in plant.states]
    loop = sampled_loop(plant, physical, x0, law_class(law_params), H, s.stop_time,
                        order="jacobi", accumulate=True,
                        initial_exchange=False)
    assert loop.failure is None, loop.failure
    return loop.states[1:]


@pytest.mark.parametrize("name", SCENARIOS)
def test_fmpy_runs_to_the_end_with_step_start_times(scenarios, name):
    """simulate_ssp runs the packed .ssp to the end with the converted set.

    n rows, no t = 0 row; the time column is the step start (0, h, ...,
    T - h, accumulated, within 1e-9 of k h) while the values are those at
    t + h: row 0 holds the plant at its bound start (the first step held
    the zero initial inputs) and the plant's inputs already carry the
    controller's first output (v = v_nominal).
    """
    s = scenarios(name)
    r = s.fmpy
    assert len(r) == s.steps
    k = np.arange(s.steps)
    assert r["time"][0] == 0.0
    np.testing.assert_allclose(r["time"], k * H, rtol=0, atol=1e-9)
    assert r["time"][-1] == pytest.approx(s.stop_time - H, abs=1e-9)
    for v in s.plant_states:  # x(h) = x0: the plant held v = omega = 0 over [0, h]
        assert r[f"plant.{v}"][0] == s.plant_params[f"{v}0"]
    assert r["plant.v"][0] == s.law_params["v_nominal"]
    assert r["plant.x"][1] != r["plant.x"][0]  # row 1 = t_2: the plant moved
    for column in s.plant_columns:
        assert np.all(np.isfinite(r[column]))


@pytest.mark.parametrize("name", SCENARIOS)
def test_fmpy_equals_its_scheme_reproduced_in_process(scenarios, name):
    """Why simulate_ssp differs from us: its plant states equal, to 1e-9, the
    in-process loop with zero initial connectors, one step of delay per
    connection and the controller's default (unit circle) path (measured:
    bit-identical, both accumulate t += h)."""
    s = scenarios(name)
    r = s.fmpy
    expected = fmpy_scheme_in_process(s)
    for i, v in enumerate(s.plant_states):
        gap = np.abs(r[f"plant.{v}"] - expected[:, i])
        assert gap.max() < 1e-9, (v, gap.max(), int(gap.argmax()))


def test_fmpy_on_the_circle_differs_from_jacobi_only_by_its_start(scenarios):
    """unicycle_tfl_circle: the path is the controller's default, so only the
    start differs from our jacobi run: zero inputs over [0, h], then the
    command for the state (0, 0, 0) -- the circle's centre, where the law
    saturates at omega = -omega_max -- over [h, 2h]; our run holds
    law(x0) (omega = 5.8867 with the default gains k1 = -9, k2 = -6) over
    both steps. The loops are the same after.

    max |x_fmpy(t) - x_ours(t)| over the run (fmpy row k against our row
    k + 1, both at t_k+1) measured 0.025407 (y: 0.027524); pinned to
    [0.0250, 0.0258] ([0.0271, 0.0280] for y).
    Both end on the circle (distance < 1e-6).
    """
    s = scenarios("unicycle_tfl_circle")
    r, ours = s.fmpy, s.ours
    assert r["controller.omega"][0] == pytest.approx(-s.law_params["omega_max"])
    assert ours.column("controller.omega")[0] == pytest.approx(5.886666667, abs=1e-8)
    gap_x = np.abs(r["plant.x"] - ours.column("plant.x")[1:]).max()
    assert 0.0250 <= gap_x <= 0.0258, gap_x
    gap_y = np.abs(r["plant.y"] - ours.column("plant.y")[1:]).max()
    assert 0.0271 <= gap_y <= 0.0280, gap_y
    assert path_distance(UNIT_CIRCLE, r["plant.px"][-1:], r["plant.py"][-1:])[0] < 1e-6
    assert path_distance(s.path, ours.column("plant.px")[-1:],
                         ours.column("plant.py")[-1:])[0] < 1e-6


@pytest.mark.parametrize("name", ["unicycle_tfl_line", "unicycle_tfl_sine", "car_tfl_sine"])
def test_fmpy_follows_the_default_unit_circle_not_the_scenario_path(scenarios, name):
    """line, sine and car: simulate_ssp cannot set the String parameters
    path_x, path_y, path_implicit, so the controller keeps its defaults
    (cos l, sin l; x**2 + y**2 - 1) over the scenario's [path_l0, path_l1].

    Over the last 20 % of the run the robot stays on the unit circle
    (distance measured <= 8.6e-12; bound 1e-9) and circles far from the
    scenario's path (largest distance of every 25th row, each by a global
    projection, measured 0.99, 0.999, 1.79; bound > 0.5: the circle crosses
    y = cos x, so single points can be close), while our run ends on it;
    max |x - x_ours| over the run measured 12.8, 15.9, 24.1 (bound > 5).
    """
    s = scenarios(name)
    r, ours = s.fmpy, s.ours
    tail = slice(int(0.8 * len(r)), None)
    px, py = r["plant.px"], r["plant.py"]
    assert path_distance(UNIT_CIRCLE, px[tail], py[tail]).max() < 1e-9
    far = max(path_distance(s.path, px[i:i + 1], py[i:i + 1])[0]  # global search each
              for i in range(int(0.8 * len(r)), len(r), 25))
    assert far > 0.5, far
    assert path_distance(s.path, ours.column("plant.px")[-1:],
                         ours.column("plant.py")[-1:])[0] < TAIL_LIMITS[name]
    assert np.abs(r["plant.x"] - ours.column("plant.x")[1:]).max() > 5.0


def test_fmpy_parameter_set_drops_strings_and_converts_booleans(scenarios):
    """Our workaround for simulate_ssp, which cannot set String parameters
    and reads the Boolean literal "false" as True: the set we hand it
    (``interop.fmpy_parameter_set``) holds no String, and every other
    binding of the scenario under its qualified name with the value our
    master applies (path_closed False, not True); the run with it keeps the
    FMU's default path (the tests above)."""
    s = scenarios("unicycle_tfl_line")
    given = {p.name: p.value for p in fmpy_parameter_set(s.ssp).parameters}
    assert {"controller.path_x", "controller.path_y", "controller.path_implicit"}.isdisjoint(
        given)
    assert {"plant.x0", "plant.y0", "plant.theta0", "controller.path_l0",
            "controller.path_l1", "controller.path_closed"} <= set(given)
    assert given["controller.path_closed"] is False
    ours = {**{f"plant.{k}": v for k, v in s.plant_params.items()},
            **{f"controller.{k}": v for k, v in s.law_params.items()}}
    for name, value in given.items():
        assert float(value) == float(ours[name]), name
