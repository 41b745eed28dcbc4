"""The DTFL scenarios as packed ``.ssp`` archives in ecos, libcosim and fmpy.

Every DTFL scenario is packed with :func:`ssp.archive.pack` and run by our
master in ``jacobi`` mode, by ecos (ecospy), by OSP libcosim (libcosimpy)
and by ``fmpy.ssp.simulation.simulate_ssp``
at ``h = 0.01`` up to the SSD's stop time (the helpers are copies of those
in ``test_interop.py``, whose notes on the engines apply here too).

The controllers are dynamic: each ``doStep`` advances the extension states
``zeta`` with the rate ``u1`` (``Evaluation.hold``) of the controller's
evaluation at the previous communication point (the end of the previous
``doStep`` or of initialization), made with the inputs set for that step.
An output read after the master sets new inputs refreshes the outputs
(feedthrough) but not that rate (``fmus/adapter.py``, ``at_step``), so
``doStep`` never depends on whether outputs were read:

our jacobi master
    sets the inputs ``x_k`` and steps: ``zeta`` advances over ``[t_k, t_k+1]``
    with ``u1 = law(t_k, x_k-1, zeta_k)``, from the same evaluation as the
    ``v`` and ``omega`` the plant holds;
ecos
    the same loop, plus a refresh (its controller rows show
    ``law(t_k, x_k, zeta_k)``); it accumulates time (``t += h``:
    9.99999999999983 at row 1000), so a reference ``step(t - 10)`` switches
    one row later than on our grid ``k h``: the two are compared up to that
    row;
OSP libcosim
    our jacobi loop exactly, without a refresh, on the integer-nanosecond
    grid ``k h``: equal to ours on every row, the reference step included;
fmpy ``simulate_ssp``
    the same loop from zero connectors (the controller first evaluates at
    the origin, the centre of its default unit circle: tube margin 0) and
    without String parameters (``speed_ref`` "1", the path ``(cos l, sin l)``
    over the scenario's ``[path_l0, path_l1]``, default gains).

Before commit fdb32ba a read after ``fmi2SetReal`` replaced the held rate:
ecos's plant outputs then departed from ours from row 3 on (largest gap in
(px, py) 0.022 circle, 0.45 sine, 0.24 decay, 0.065 pathspeed, 0.0074
poly); ``test_controller_fmu_state_does_not_depend_on_output_reads`` and
``test_ecos_plant_outputs_equal_our_jacobi_run`` guard against that. The
other tests pin each engine's loop exactly by reproducing it in-process.
"""
from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path as FilePath

import numpy as np
import pytest

from pathfollow.controllers.dtfl import CarDTFL, UnicycleDTFL
from pathfollow.fmus.registry import laws
from pathfollow.studies.closed_loop import sampled_loop
from pathfollow.results import path_distance
from support import UNIT_CIRCLE, ecos_class
from interop import fmpy_parameter_set
from packed import H, PLANTS, PackedScenario, packed_scenarios

pytestmark = pytest.mark.integration

SCENARIOS = ("unicycle_dtfl_circle", "car_dtfl_sine", "car_dtfl_sine_decay",
             "car_dtfl_sine_pathspeed", "car_dtfl_poly", "car_dtfl_cassini",
             "trailer_adtfl_circle", "trailer_adtfl_sine")
# References with a step at t = 10, which ecos's accumulated time sees one
# row late: the engines are compared up to that row.
STEP_AT = {"unicycle_dtfl_circle": 10.0, "car_dtfl_sine": 10.0}
# (trailer_adtfl_circle's step at t = 20 is not one of them: 2000 additions of
# 0.01 overshoot 20, so ecos sees it on its row.)
# The bounds on the tail distance (test_dtfl.py); ecos and our jacobi
# loops carry one more step of delay than the Gauss-Seidel default.
TAIL_LIMITS = {"unicycle_dtfl_circle": 1e-6, "car_dtfl_sine": 2e-3,
               "car_dtfl_sine_decay": 2e-3, "car_dtfl_sine_pathspeed": 5e-3,
               "car_dtfl_poly": 1e-6, "car_dtfl_cassini": 1e-3,
               "trailer_adtfl_circle": 1e-6, "trailer_adtfl_sine": 1e-3}
LAWS = laws()
class Scenario(PackedScenario):
    """A packed dynamic-law scenario: the rows before a reference step, the extension."""

    @property
    def looks_ahead(self) -> bool:
        """Whether the controller's hold predicts over the next step (not zoh):
        its command at t_k sees the reference at t_k + h, one row earlier."""
        return self.law_params.get("hold", "zoh") != "zoh"

    @property
    def compared_rows(self) -> slice:
        """Rows the engines share: up to the reference step, if any."""
        if self.name in STEP_AT:
            return slice(0, round(STEP_AT[self.name] / H) + 1 - self.looks_ahead)
        return slice(0, self.steps + 1)

    @property
    def zeta_columns(self) -> list[str]:
        return [c for c in self.controller_columns if c.startswith("controller.zeta")]


@pytest.fixture(scope="module")
def scenarios(fmu_dir, tmp_path_factory):
    """Scenario name -> :class:`Scenario`, packed into a pytest folder once."""
    return packed_scenarios(fmu_dir, tmp_path_factory, Scenario)


# -- the engines' loops, in-process ---------------------------------------------------

@dataclass
class Loop:
    """Plant states, extension states and controller outputs of a loop."""

    states: np.ndarray    # (rows, n)
    zeta: np.ndarray      # (rows, r - 1)
    outputs: np.ndarray   # (rows, number of law outputs)
    failure: str | None = None


def engine_loop(s: Scenario, *, refresh: bool, accumulate: bool, zero_start: bool = False,
                string_defaults: bool = False) -> Loop:
    """Reproduce an engine's Jacobi loop in-process, without FMUs.

    :func:`pathfollow.studies.closed_loop.sampled_loop` in ``jacobi`` order: the
    plant holds over ``[t_k, t_k+1]`` the controller outputs of the end of
    the previous step; the controller's ``doStep`` advances ``zeta`` with
    the rate of that same evaluation, then evaluates at the new time with
    the inputs of the step (``x_k``): the outputs and the rate for the next
    step. ``refresh``: the engine records the controller read again with the
    inputs ``x_k+1`` (ecos), which changes neither: the law at its own row
    ``(t_k, x_k, zeta_k)``, given the step and the outputs of the communication
    point before, as ControllerSlave gives an output read (the scenarios'
    average hold depends on both). ``accumulate``: time is ``t += h`` (ecos, fmpy).
    ``zero_start``: every connector starts at 0.0 and the first row is the
    state after the first step (fmpy). ``string_defaults``: String
    parameters keep the FMU defaults (fmpy). Rows: the states at every
    communication point and the controller outputs the engine records there.
    """
    plant = PLANTS[s.plant_model]
    law_class = LAWS[s.law_model]
    law_params = dict(s.law_params)
    if string_defaults:
        defaults = law_class.defaults()
        law_params = {name: (defaults[name] if isinstance(defaults[name], str) else value)
                      for name, value in law_params.items()}
    physical = {p.name: s.plant_params[p.name] for p in plant.parameters}
    x0 = [float(s.plant_params[f"{v}0"]) for v in plant.states]
    loop = sampled_loop(plant, physical, x0, law_class(law_params), H, s.stop_time,
                        order="jacobi", accumulate=accumulate, initial_exchange=not zero_start)
    outputs = loop.outputs
    if refresh:  # one law, row after row: its warm starts follow the run
        law = law_class(law_params)
        outputs = np.array([
            law.evaluate(t, list(x), list(z), step=H if k else None,
                         previous=loop.outputs[k - 1] if k else ()).values
            for k, (t, x, z) in enumerate(zip(loop.time, loop.states, loop.law_states))])
    rows = slice(1, None) if zero_start else slice(None)
    return Loop(loop.states[rows], loop.law_states[rows], outputs[rows], loop.failure)


def ecos_loop(s: Scenario, accumulate: bool = True) -> Loop:
    return engine_loop(s, refresh=True, accumulate=accumulate)


def fmpy_loop(s: Scenario) -> Loop:
    return engine_loop(s, refresh=False, accumulate=True, zero_start=True,
                       string_defaults=True)


def zeta_after_steps(fmu: FilePath, folder: FilePath, read: bool) -> list[float]:
    """zeta1 of UnicycleDTFL after three fmi2DoStep calls with changing inputs,
    with or without an fmi2GetReal(omega) after each fmi2SetReal."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    inputs = [vr["x"], vr["y"], vr["theta"]]
    unzipped = extract(str(fmu), unzipdir=str(folder / f"read-{read}"))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="c")
    slave.instantiate()
    try:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.setReal(inputs, [1.2, 0.3, 1.9])
        slave.exitInitializationMode()
        zeta = []
        for k, y in enumerate([(1.21, 0.31, 1.95), (1.22, 0.33, 2.0), (1.23, 0.36, 2.05)]):
            slave.setReal(inputs, list(y))
            if read:
                slave.getReal([vr["omega"]])
            slave.doStep(currentCommunicationPoint=k * 0.1, communicationStepSize=0.1)
            zeta.append(slave.getReal([vr["zeta1"]])[0])
        slave.terminate()
    finally:
        slave.freeInstance()
        shutil.rmtree(unzipped, ignore_errors=True)
    return zeta


def table_states(table, s: Scenario) -> np.ndarray:
    return np.column_stack([table.column(f"plant.{v}") for v in s.plant_states])


# -- ecos ------------------------------------------------------------------------

def test_ecospy_is_installed():
    """ecospy must be importable: a missing engine fails, it does not skip."""
    assert ecos_class().__name__ == "EcosSimulation"


@pytest.mark.parametrize("name", SCENARIOS)
def test_ecos_plant_outputs_equal_our_jacobi_run(scenarios, name):
    """ecos's plant outputs, extension states and speed v equal our jacobi
    master's to 1e-9 at every row (up to the reference step for the two
    step references, see STEP_AT; measured below 5e-13), t = 0 included.
    The speed v only where the hold is zoh (v = v_nominal + zeta1): the
    average hold's v is the mean along the prediction from the inputs, and
    ecos records the outputs read again after the new inputs (its refresh).

    Before the adapter held only the rate of its communication-point
    evaluations (fdb32ba), ecos's refresh replaced it and the runs parted
    from row 3 on (plant gaps 0.059 circle, 0.45 sine, 0.24 decay, 0.067
    pathspeed, 0.013 poly).
    """
    s = scenarios(name)
    ours, ecos = s.ours, s.ecos
    assert ecos.rows.shape == (s.steps + 1, len(ours.columns))
    assert np.all(np.isfinite(ecos.rows))  # ecos would not report an FMU failure
    np.testing.assert_allclose(ecos.column("time"), ours.column("time"), rtol=0, atol=1e-9)
    rows = s.compared_rows
    speed = ("controller.v",) if s.law_params.get("hold", "zoh") == "zoh" else ()
    for column in (*s.plant_columns, *s.zeta_columns, *speed):
        gap = np.abs(ecos.column(column)[rows] - ours.column(column)[rows])
        assert gap[0] == 0.0, column  # both start from the bound x0, y0, ... and zeta_0
        assert gap.max() < 1e-9, (f"{name}: {column} differs by {gap.max():.3g} (first at "
                                  f"row {int(np.argmax(gap >= 1e-9))}): does a read after "
                                  "fmi2SetReal change the rate the controller holds?")


@pytest.mark.parametrize("name", SCENARIOS)
def test_ecos_equals_its_loop_reproduced_in_process(scenarios, name):
    """ecos's plant states, extension states and every controller output
    equal, to 1e-9 on every row, the in-process loop with ecos's refresh
    (its controller row k is the law at its own row k: t_k, x_k, zeta_k)
    and time accumulated as t += h (measured: bit-identical). The
    ``ecos[k] == ours[k + 1]`` shift of the static laws does not carry over
    (zeta and t advance in between): measured > 1e-3 in omega."""
    s = scenarios(name)
    ecos = s.ecos
    loop = ecos_loop(s)
    assert loop.failure is None
    assert np.abs(table_states(ecos, s) - loop.states).max() < 1e-9
    zeta = np.column_stack([ecos.column(c) for c in s.zeta_columns])
    assert np.abs(zeta - loop.zeta).max() < 1e-9
    law = LAWS[s.law_model]
    for i, out in enumerate(law.outputs):
        gap = np.abs(ecos.column(f"controller.{out.name}") - loop.outputs[:, i])
        assert gap.max() < 1e-9, (out.name, gap.max(), int(gap.argmax()))
    if s.name == "car_dtfl_sine":  # no row shift between the two engines either
        shifted = np.abs(ecos.column("controller.omega")[:-1] -
                         s.ours.column("controller.omega")[1:])
        assert shifted.max() > 1e-3


@pytest.mark.parametrize("name", sorted(STEP_AT))
def test_ecos_sees_a_reference_step_one_row_late(scenarios, name):
    """ecos accumulates time: 9.99999999999983 at row 1000, so step(t - 10)
    switches one row after our grid's t = 10. The in-process ecos loop on
    the grid k h equals ecos to 1e-9 up to row 1000 and departs right after
    (measured 1.0e-2 circle, 5.0e-3 sine, by the end); one row earlier for
    car_dtfl_sine's average hold, whose last stage looks at t_k + h."""
    s = scenarios(name)
    ecos = s.ecos
    k = round(STEP_AT[name] / H)
    assert ecos.column("time")[k] < STEP_AT[name] <= s.ours.column("time")[k]
    on_grid = ecos_loop(s, accumulate=False)
    gap = np.abs(table_states(ecos, s) - on_grid.states).max(axis=1)
    last = k - s.looks_ahead  # the last row the two share
    assert gap[:last + 1].max() < 1e-9
    assert gap[last + 1] > 0.0 and gap.max() > 1e-3, gap.max()


@pytest.mark.parametrize("name", SCENARIOS)
def test_our_jacobi_controller_rows_are_the_law_at_the_inputs_of_the_step(scenarios, name):
    """Our row k + 1 of the controller is the law at t_k+1 with the plant
    state of row k (the inputs of the step), zeta of row k + 1, the step and
    the outputs of row k, to 1e-9: the command the plant holds over
    [t_k+1, t_k+2] (row 0 = law(x_0), no step)."""
    s = scenarios(name)
    ours = s.ours
    law = LAWS[s.law_model](s.law_params)
    states = table_states(ours, s)
    zeta = np.column_stack([ours.column(c) for c in s.zeta_columns])
    t = ours.column("time")
    got = np.column_stack([ours.column(f"controller.{o.name}") for o in law.outputs])
    expected = [law.evaluate(0.0, list(states[0]), list(zeta[0])).values]
    for k in range(s.steps):
        expected.append(law.evaluate(t[k + 1], list(states[k]), list(zeta[k + 1]), step=H,
                                     previous=got[k]).values)
    assert np.abs(got - np.array(expected)).max() < 1e-9


@pytest.mark.parametrize("name", SCENARIOS)
def test_ecos_run_converges_onto_the_path(scenarios, name):
    """At the SSD stop time ecos's robot is on the scenario's path: the tail
    distance meets the bounds (1e-6 circle and quartic; 2e-3 sinusoids,
    5e-3 for the 2 m/s pathspeed run, whose Jacobi delay doubles the
    Gauss-Seidel ripple of 1.25e-3)."""
    s = scenarios(name)
    ecos = s.ecos
    assert ecos.column("time")[-1] == pytest.approx(s.stop_time, abs=1e-9)
    d = path_distance(s.path, ecos.column("plant.px"), ecos.column("plant.py"))
    tail = d[int(0.8 * (len(d) - 1)):]
    assert tail.max() < TAIL_LIMITS[name], tail.max()


def test_controller_fmu_state_does_not_depend_on_output_reads(fmu_dir, tmp_path):
    """FMI: the result of fmi2DoStep must not depend on whether the master
    read an output after fmi2SetReal. Same UnicycleDTFL calls twice, the
    second time with one fmi2GetReal(omega) after each fmi2SetReal.

    Before fdb32ba zeta1 after the first step was 0.029232 without the read
    and 0.031609 with it.
    """
    fmu = fmu_dir / "UnicycleDTFL.fmu"
    without, with_read = (zeta_after_steps(fmu, tmp_path, read) for read in (False, True))
    assert without == pytest.approx(with_read, abs=1e-12), (without, with_read)


# -- OSP libcosim ------------------------------------------------------------------

@pytest.mark.parametrize("name", SCENARIOS)
def test_libcosim_equals_our_jacobi_run_row_by_row(scenarios, name):
    """libcosim's whole table (plant, extension states, every controller
    output) equals our jacobi master's on the same row to 1e-9 over the
    whole run, across the reference steps at t = 10 too: libcosim's time is
    an integer number of nanoseconds, exactly 10.0 at row 1000 as on our
    grid. Measured largest difference: 4.2e-14 circle, 4.7e-14 sine,
    1.8e-13 decay, 2.0e-12 pathspeed (eta3), 1.8e-12 poly (xi1), 1.1e-13
    cassini; row 0 bit-identical."""
    s = scenarios(name)
    ours, lc = s.ours, s.libcosim
    assert lc.columns == ours.columns
    assert lc.rows.shape == ours.rows.shape == (s.steps + 1, len(ours.columns))
    np.testing.assert_allclose(lc.column("time"), ours.column("time"), rtol=0, atol=1e-12)
    if name in STEP_AT:
        k = round(STEP_AT[name] / H)
        assert lc.column("time")[k] == STEP_AT[name] == ours.column("time")[k]
    assert np.array_equal(lc.rows[0], ours.rows[0])  # x0, zeta_0 and law(0, x0, zeta_0)
    diff = np.abs(lc.rows - ours.rows)
    gap = diff.max(axis=0)
    worst = int(gap.argmax())
    assert gap.max() < 1e-9, (f"{name}: {ours.columns[worst]} differs by {gap.max():.3g} "
                              f"(first at row {int(np.argmax(diff[:, worst] >= 1e-9))})")


# -- fmpy simulate_ssp -------------------------------------------------------------

RUNS_TO_THE_END = ("unicycle_dtfl_circle", "car_dtfl_sine_decay", "car_dtfl_sine_pathspeed",
                   "car_dtfl_poly")


@pytest.mark.parametrize("name", RUNS_TO_THE_END)
def test_fmpy_runs_to_the_end_from_zero_connectors(scenarios, name):
    """simulate_ssp runs the packed .ssp to the end with the converted set:
    n rows labelled with the step start (accumulated, within 1e-9 of k h)
    holding the values at t + h; row 0 holds the plant at its bound start
    (the first step held v = omega = 0) and the controller's first step
    still saw the zero connectors: the origin, the centre of its default
    unit circle, so tube margin 0 and the escape (v = v_nominal, omega = 0)."""
    s = scenarios(name)
    r = s.fmpy
    assert len(r) == s.steps
    np.testing.assert_allclose(r["time"], np.arange(s.steps) * H, rtol=0, atol=1e-9)
    for v in s.plant_states:
        assert r[f"plant.{v}"][0] == s.plant_params[f"{v}0"]
    assert abs(r["controller.tube_margin"][0]) < 1e-12  # the centre: 1 - kappa d = 0
    assert r["controller.v"][0] == s.law_params["v_nominal"]
    assert r["controller.omega"][0] == 0.0
    assert r["controller.tube_margin"][1] > 0.05  # row 1 sees the bound start
    for column in r.dtype.names:
        assert np.all(np.isfinite(r[column])), column


@pytest.mark.parametrize("name", RUNS_TO_THE_END)
def test_fmpy_equals_its_loop_reproduced_in_process(scenarios, name):
    """Why simulate_ssp differs from us: its plant states, extension states
    and controller outputs equal, to 1e-9, the in-process loop with zero
    initial connectors, no refresh, accumulated time and the String
    parameters at the FMU defaults (measured: bit-identical)."""
    s = scenarios(name)
    r = s.fmpy
    loop = fmpy_loop(s)
    assert loop.failure is None
    for i, v in enumerate(s.plant_states):
        gap = np.abs(r[f"plant.{v}"] - loop.states[:, i])
        assert gap.max() < 1e-9, (v, gap.max(), int(gap.argmax()))
    law = LAWS[s.law_model]
    for i, out in enumerate(law.outputs):
        gap = np.abs(r[f"controller.{out.name}"] - loop.outputs[:, i])
        assert gap.max() < 1e-9, (out.name, gap.max(), int(gap.argmax()))


def test_fmpy_on_the_circle_tracks_the_default_speed_reference(scenarios):
    """unicycle_dtfl_circle: the path is the controller's default, but
    speed_ref is dropped, so the robot runs counter-clockwise at the default
    eta2_ref = 1 instead of clockwise at -0.5 then -1.5: over the tail
    |eta2 - 1| < 1e-6 (measured 1.2e-7; ours: |eta2 + 1.5| < 3e-3, the pole
    e^-(t - 10)),
    both on the circle (distance < 1e-9; measured 2e-15)."""
    s = scenarios("unicycle_dtfl_circle")
    r, ours = s.fmpy, s.ours
    tail = slice(int(0.8 * len(r)), None)
    assert np.abs(r["controller.eta2"][tail] - 1.0).max() < 1e-6
    assert np.all(np.diff(r["controller.eta1"][tail]) > 0)
    assert np.abs(ours.column("controller.eta2")[-len(r) // 5:] + 1.5).max() < 3e-3
    assert path_distance(UNIT_CIRCLE, r["plant.px"][tail], r["plant.py"][tail]).max() < 1e-9
    d = path_distance(s.path, ours.column("plant.px"), ours.column("plant.py"))
    assert d[-len(r) // 5:].max() < 1e-9


@pytest.mark.parametrize("name, tail_bound, arc", [
    # car_dtfl_sine_pathspeed left out: at v_nominal = 2 from the zero start
    # on the default arc the steering limit phi_max binds and the robot ends
    # nearly at rest, 0.011 from the circle; the phi_max test covers it.
    ("car_dtfl_sine_decay", 1e-2, 50.0),      # measured 5.4e-3; one jump, at 35.07 s
    ("car_dtfl_poly", 1e-2, 5.0),             # measured 5.4e-3; jumps every 6.3 s
])
def test_fmpy_follows_an_arc_of_the_default_unit_circle(scenarios, name, tail_bound, arc):
    """The car scenarios under simulate_ssp: path_x, path_y, path_implicit
    and speed_ref are Strings, so the controller follows (cos l, sin l) at
    eta2_ref = 1 over the scenario's open [path_l0, path_l1]: an arc of
    length 70 (pathspeed), 50 (decay: 8 laps on top of each other) or 5
    (poly). pathspeed never reaches its end: over the tail it runs on the
    circle at eta2 = 1 (to 1e-5, measured 1.6e-6, still decaying). decay
    and poly do: eta1 stops at the arc's length, then the closest point
    jumps back (by 11.0 m; by 4.71 m, about
    3/4 of a lap, four times), the chains restart and the robot settles
    again; over the tail the distance to the circle stays below 1e-2 and
    |eta2 - 1| has a median below 1e-2 (measured 2.2e-3, 3.6e-3). In every
    case the robot ends far from the scenario's path (largest distance of
    every 25th tail row, each by a global projection, > 0.5: the circle
    crosses y = cos x), while our run ends on it."""
    s = scenarios(name)
    r, ours = s.fmpy, s.ours
    tail = slice(int(0.8 * len(r)), None)
    px, py = r["plant.px"], r["plant.py"]
    eta1, eta2 = r["controller.eta1"], r["controller.eta2"]
    assert path_distance(UNIT_CIRCLE, px[tail], py[tail]).max() < tail_bound
    if arc is None:
        assert np.abs(eta2[tail] - 1.0).max() < 1e-5
        assert np.diff(eta1[tail]).min() > 0.0 and eta1.max() < 70.0
    else:
        assert eta1.max() == pytest.approx(arc, abs=1e-9)
        assert np.diff(eta1).min() < -4.0
        assert np.median(np.abs(eta2[tail] - 1.0)) < 1e-2
    far = max(path_distance(s.path, px[i:i + 1], py[i:i + 1])[0]
              for i in range(int(0.8 * len(r)), len(r), 25))
    assert far > 0.5, far
    d = path_distance(s.path, ours.column("plant.px")[-1:], ours.column("plant.py")[-1:])
    assert d[0] < TAIL_LIMITS[name]


@pytest.mark.parametrize("name", ["car_dtfl_sine", "car_dtfl_sine_pathspeed"])
def test_fmpy_keeps_the_steering_below_phi_max(scenarios, name):
    """Under simulate_ssp the car scenarios run on the default path (an open
    arc of the unit circle over the scenario's interval, laps on top of each
    other) from zero inputs: the closest point jumps between laps and the
    law demands ever sharper steering. Before the steering limit the run of
    car_dtfl_sine died at t = 3.38 with phi at -pi/2, where the car model is
    singular; now the law keeps |phi| near phi_max (1.2; simulate_ssp's
    extra step of delay lets it overshoot a little, measured 1.25) and the
    run, and its in-process reproduction, reach the end with every value
    finite."""
    s = scenarios(name)
    loop = fmpy_loop(s)
    assert loop.failure is None
    assert np.all(np.isfinite(loop.states)) and np.all(np.isfinite(loop.outputs))
    assert np.abs(loop.states[:, 3]).max() < 1.3
    r = s.fmpy
    assert len(r) == s.steps
    assert np.abs(r["plant.phi"]).max() < 1.3


def test_fmpy_parameter_set_drops_the_strings(scenarios):
    """What simulate_ssp gets from us for car_dtfl_poly: no String (it
    cannot set them: speed_ref and the path keep the FMU defaults, the
    tests above), the numeric bindings with our values."""
    s = scenarios("car_dtfl_poly")
    given = {p.name: p.value for p in fmpy_parameter_set(s.ssp).parameters}
    assert {"controller.speed_ref", "controller.path_x", "controller.path_y",
            "controller.path_implicit"}.isdisjoint(given)
    assert {"plant.x0", "plant.y0", "plant.theta0", "controller.v_nominal"} <= set(given)
    assert float(given["plant.x0"]) == s.plant_params["x0"] == 6.0
    assert float(given["controller.v_nominal"]) == s.law_params["v_nominal"]


# -- the controller FMUs on their own ------------------------------------------------

@pytest.mark.parametrize("model", ["UnicycleDTFL", "CarDTFL"])
def test_dtfl_fmu_validates_clean(fmu_dir, model):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(fmu_dir / f"{model}.fmu")) == []


@pytest.mark.parametrize("law", [UnicycleDTFL, CarDTFL])
def test_dtfl_fmu_runs_standalone_with_held_inputs(fmu_dir, law):
    """simulate_fmu with the inputs held at a point off the default unit
    circle: every output finite at every row, row 0 the law at t = 0, and
    row k the law at t_k with zeta advanced k times by the held rate, given
    the step (the steering limit's time constant), to 1e-9: the robot does
    not move, so the speed keeps changing."""
    from fmpy import simulate_fmu

    state = [1.2, 0.3, 1.9] + ([0.1] if law is CarDTFL else [])
    names = list(law.inputs)
    inputs = np.array([(0.0, *state)], dtype=[("time", float)] + [(n, float) for n in names])
    h, stop = 0.1, 1.0
    result = simulate_fmu(str(fmu_dir / f"{law.model_name}.fmu"), stop_time=stop,
                          step_size=h, output_interval=h, input=inputs,
                          output=[o.name for o in law.outputs])
    assert len(result) == round(stop / h) + 1
    instance = law(law.defaults())
    z = instance.initial_state()
    evaluation = instance.evaluate(0.0, state, z)
    expected = [evaluation.values]
    for k in range(round(stop / h)):
        z = instance.advance(z, evaluation.hold, h)
        evaluation = instance.evaluate((k + 1) * h, state, z, step=h,
                                       previous=evaluation.values)
        expected.append(evaluation.values)
    expected = np.array(expected)
    for i, out in enumerate(law.outputs):
        assert np.all(np.isfinite(result[out.name])), out.name
        assert np.abs(result[out.name] - expected[:, i]).max() < 1e-9, out.name
    assert result["zeta1"][-1] != result["zeta1"][0]
