"""The native FMUs follow the co-simulation state machine of FMI 2.0, seen from the C host.

The host's ``matrix`` (``tests/data/c_host/host.c``) brings a fresh instance
to each state of FMI 2.0's co-simulation state machine (section 4.2.4) that
an FMU without asynchronous steps can be in, calls one function there, and
tells the status, the state the call left the instance in and the worst
status the FMU logged in it. The expectation is the standard's table of
which function may be called in which state, written here on its own
(not read from the FMUs' C), and its transitions: a call the state does not
allow is fmi2Error, as is anything that returns fmi2Error, and leaves the
instance in the error state, where only fmi2Reset, fmi2FreeInstance,
fmi2SetDebugLogging and the getters are allowed. Every native FMU is checked
with its start values, and with one parameter value of each law family (and
plant) that its checks refuse: then fmi2ExitInitializationMode itself
returns fmi2Error, and the host's lifecycle shows the instance reset after
it running bit for bit as a fresh one.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import NamedTuple

import pytest

import c_host
from c_host import DISCARD, ERROR, OK, WARNING
from pathfollow.export import export_system
from pathfollow.fmus import registry
from pathfollow.fmus.native.export import export_fmu
from pathfollow.scenarios import open_target
from pathfollow.ssp.master import RunOptions, simulate

pytestmark = pytest.mark.integration

EVERY = frozenset(c_host.STATES)
AFTER_INSTANTIATION = EVERY - {"instantiated"}
SETTABLE = frozenset({"instantiated", "initializationMode", "stepComplete"})
STEPPED = frozenset({"stepComplete", "stepFailed", "terminated"})

ALLOWED = {
    "fmi2SetDebugLogging": EVERY,
    "fmi2SetupExperiment": {"instantiated"},
    "fmi2EnterInitializationMode": {"instantiated"},
    "fmi2ExitInitializationMode": {"initializationMode"},
    "fmi2Terminate": {"stepComplete", "stepFailed"},
    "fmi2Reset": EVERY,
    **dict.fromkeys(["fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString"],
                    AFTER_INSTANTIATION),
    **dict.fromkeys(["fmi2SetReal", "fmi2SetInteger", "fmi2SetBoolean", "fmi2SetString"],
                    SETTABLE),
    **dict.fromkeys(["fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate",
                     "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate",
                     "fmi2DeSerializeFMUstate"], EVERY),
    "fmi2GetDirectionalDerivative": AFTER_INSTANTIATION,
    "fmi2SetRealInputDerivatives": SETTABLE,
    "fmi2GetRealOutputDerivatives": STEPPED | {"error"},
    "fmi2DoStep": {"stepComplete"},
    "fmi2CancelStep": set(),  # stepInProgress: a step that returned fmi2Pending
    **dict.fromkeys(["fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus",
                     "fmi2GetBooleanStatus", "fmi2GetStringStatus"], STEPPED),
}
"""FMI 2.0's table (section 4.2.4): the states each function may be called in."""

NOT_SUPPORTED = frozenset({"fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate",
                           "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate",
                           "fmi2DeSerializeFMUstate", "fmi2GetDirectionalDerivative",
                           "fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives"})
"""What the model descriptions declare absent (no FMU state, no derivatives): fmi2Error."""

NOT_AVAILABLE = frozenset({"fmi2GetStatus", "fmi2GetIntegerStatus", "fmi2GetStringStatus"})
"""Status inquiries the FMUs have nothing for (no asynchronous step): fmi2Discard."""

ENTERS = {"fmi2Reset": "instantiated", "fmi2EnterInitializationMode": "initializationMode",
          "fmi2ExitInitializationMode": "stepComplete", "fmi2Terminate": "terminated",
          "fmi2DoStep": "stepComplete"}
"""The state a call that passes leads to (any other call stays where it is)."""

PASSED = frozenset({OK, WARNING})


def expected(state: str, function: str) -> tuple[frozenset[int], str]:
    """The statuses FMI 2.0 allows for ``function`` in ``state``, and the state after it."""
    if state not in ALLOWED[function] or function in NOT_SUPPORTED:
        return frozenset({ERROR}), "error"
    if function in NOT_AVAILABLE:
        return frozenset({DISCARD}), state
    return PASSED, ENTERS.get(function, state)


class Case(NamedTuple):
    """How one model is driven: its input, a parameter whose two values (1.25 and 1.5 times
    its start) change the outputs at once, a value its checks refuse, and the step."""

    input: str
    parameter: str
    refused: tuple[str, float]
    step: float = 0.01


CASES = {
    "Unicycle": Case("v", "x0", ("x0", math.nan), 0.1),        # a start value is not finite
    "Car": Case("v", "x0", ("wheelbase", -1.0), 0.1),          # a length is not positive
    "Trailer": Case("v", "x0", ("hitch_length", 0.0), 0.1),
    "UnicycleTFL": Case("x", "v_nominal", ("k1", 9.0)),        # the chain is not stable
    "CarTFL": Case("x", "v_nominal", ("k1", -8.0)),
    "UnicycleDTFL": Case("x", "v_nominal", ("k1", 9.0)),
    "CarDTFL": Case("x", "v_nominal", ("k1", 8.0)),
    "TrailerATFL": Case("x", "v_nominal", ("switch_off", 1.0)),  # above switch_on
    "TrailerADTFL": Case("x", "v_nominal", ("k1", 16.0)),
    "UnicycleTracking": Case("x", "k_x", ("k_x", -2.0)),        # below its declared bound
    "UnicycleSlidingMode": Case("x", "v_nominal", ("M", 20.0)),  # above omega_max
    "CarPurePursuit": Case("x", "k_speed", ("lookahead", 0.0)),
    "CarStanley": Case("x", "k_speed", ("k_stanley", -1.0)),
}
"""Every model of the registry (the law families and the plants)."""

REFUSED = [pytest.param(model, CASES[model].refused, id=model) for model in CASES]
REFUSED.append(pytest.param("CarTFL", ("phi_max", 2.0), id="CarTFL-phi_max"))  # above pi/2


def test_every_model_has_a_case():
    assert set(CASES) == set(registry.model_names())


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    return c_host.build_host(tmp_path_factory.mktemp("host"))


@pytest.fixture(scope="module")
def native(tmp_path_factory) -> dict[str, c_host.UnpackedFmu]:
    """Model -> its native FMU with the start values, exported and unzipped on demand."""
    folder = tmp_path_factory.mktemp("native")

    class Exported(dict):
        def __missing__(self, model: str) -> c_host.UnpackedFmu:
            fmu = export_fmu(model, {}, folder / f"{model}.fmu")
            self[model] = c_host.unpack(fmu, folder / "unpacked", model.lower())
            return self[model]
    return Exported()


def _matrix(host: Path, fmu: c_host.UnpackedFmu, model: str,
            parameters: dict | None = None) -> c_host.MatrixResult:
    case = CASES[model]
    result = c_host.run_matrix(host, fmu, case.input, parameters=parameters,
                               step_size=case.step)
    assert result.returncode == 0, result.stderr[-2000:]
    return result


def _assert_cell(result: c_host.MatrixResult, state: str, function: str,
                 statuses: frozenset[int], then: str) -> None:
    cell = result.cells[state, function]
    assert (cell.status in statuses, cell.then) == (True, then), (state, function, cell)
    # A call returns at least the status of what it logged, and says why it returns fmi2Error.
    assert cell.logged <= cell.status, (state, function, cell)
    if cell.status == ERROR:
        assert cell.logged == ERROR, (state, function, cell)


@pytest.mark.parametrize("model", list(CASES))
def test_every_function_in_every_state_answers_as_the_standard(host, native, model):
    result = _matrix(host, native[model], model)
    assert result.unreached == {}
    assert set(result.cells) == {(s, f) for s in c_host.STATES for f in ALLOWED}
    for state, function in result.cells:
        _assert_cell(result, state, function, *expected(state, function))


@pytest.mark.parametrize("model, refused", REFUSED)
def test_refused_parameters_fail_the_initialization_itself(host, native, model, refused):
    """fmi2ExitInitializationMode is fmi2Error (the error state after it); a controller also
    refuses the read in initialization mode that builds its law with them."""
    name, value = refused
    result = _matrix(host, native[model], model, {name: value})
    exit_ = ("fmi2ExitInitializationMode", ERROR)
    assert result.unreached == dict.fromkeys(
        ["stepComplete", "stepFailed", "terminated", "error"], exit_)
    controller = registry.entry(model).kind == "controller"
    for (state, function), cell in result.cells.items():
        statuses, then = expected(state, function)
        if state == "initializationMode" and (function == "fmi2ExitInitializationMode"
                                              or function == "fmi2GetReal" and controller):
            statuses, then = frozenset({ERROR}), "error"
        _assert_cell(result, state, function, statuses, then)


@pytest.mark.parametrize("model, refused", REFUSED)
def test_an_instance_reset_after_refused_parameters_runs_as_a_fresh_one(host, native, model,
                                                                       refused):
    case = CASES[model]
    fmu = native[model]
    start = float(fmu.variable(case.parameter).start or 0.0)
    values = (1.25 * start, 1.5 * start) if start else (0.5, 0.75)
    result = c_host.run_lifecycle(host, fmu, case.input, case.parameter,
                                  parameter_values=values, step_size=case.step,
                                  invalid=refused)
    assert result.failed() == {}, result.stdout
    assert result.skipped == {}
    assert result.checks["invalid_parameter"] == (ERROR, True)
    assert result.checks["invalid_then_reset"].ok
    # Numerical trouble in a step is fmi2Discard: stepFailed, still at the step's start,
    # and no request to end the simulation (fmi2Terminated false).
    assert result.checks["nan_input_step"] == (DISCARD, True)
    assert result.checks["nan_step_time"] == (OK, True)
    assert result.returncode == 0


def test_a_step_the_native_plant_cannot_take_fails_the_run(fmu_dir, tmp_path):
    """Our master takes a discarded step with fmi2Terminated for the FMU ending the
    simulation; a native FMU's discarded step is a failure (fmi2Terminated false)."""
    ssp = tmp_path / "car.ssp"
    export_system("car_tfl_sine", ssp, build_dir=fmu_dir)
    singular = {("plant", "wheelbase"): "1e-6", ("plant", "phi0"): "0.5"}  # rates unbounded
    with open_target(str(ssp), fmu_dir) as target:
        result = simulate(target.system, target.fmus,
                          RunOptions(stop_time=1.0, overrides=singular))
    assert result.termination is None and result.error is not None
    assert len(result.rows) == 1  # the first step failed
    assert [(r.component, r.status) for r in result.log] == [("plant", "discard")]


def test_the_master_frees_an_fmu_in_its_error_state_without_terminating_it(fmu_dir, tmp_path):
    """Refused gains fail fmi2ExitInitializationMode with fmi2Error; FMI 2.0 then allows
    only fmi2Reset or fmi2FreeInstance, so the master does not call fmi2Terminate (the
    FMU would log a refusal for it)."""
    from pathfollow.ssp.errors import SimulationError
    from pathfollow.ssp.master import Simulation

    ssp = tmp_path / "unicycle.ssp"
    export_system("unicycle_tfl_circle", ssp, build_dir=fmu_dir)
    with open_target(str(ssp), fmu_dir) as target:
        run = Simulation(target.system, target.fmus,
                         RunOptions(stop_time=0.1, overrides={("controller", "k1"): "9"}))
        with pytest.raises(SimulationError):
            run.run()
    assert [(r.component, r.status) for r in run.log] == [("controller", "error")]
