"""The FMI 2.0 lifecycle of our FMUs, through the built FMUs and fmpy.

Every illegal call is refused with a status (never fmi2Fatal, never a
crash) and an fmi2Error log line; the instance stays usable. pythonfmu 0.7
gives a Python slave no way to return fmi2Error from fmi2DoStep (True is
fmi2OK, False fmi2Discard, an exception fmi2Fatal and the end of the Python
instance), so a refused step is fmi2Discard: :data:`REFUSED`. Only statuses,
values and the names of variables and parameters in the log are asserted.
"""
from __future__ import annotations

import math
import re
import sys
from itertools import count
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from pathfollow.ssp import fmi_logger

pytestmark = pytest.mark.integration

OK, DISCARD, ERROR, FATAL = 0, 2, 3, 4
REFUSED = DISCARD  # see the module docstring and fmus/adapter.py

_NAMES = count()


class Instance:
    """One FMU instance driven by raw FMI calls, with its log captured.

    ``step``, ``reset`` return the FMI status itself (fmpy's wrappers would
    raise above fmi2Warning); ``log`` holds ``(status, message)`` pairs.
    """

    def __init__(self, fmu: Path, folder: Path) -> None:
        self.description = read_model_description(str(fmu))
        self.vr = {v.name: v.valueReference for v in self.description.modelVariables}
        self.name = f"i{next(_NAMES)}"
        unzipped = extract(str(fmu), unzipdir=str(folder / self.name))
        self.slave = FMU2Slave(guid=self.description.guid, unzipDirectory=unzipped,
                               modelIdentifier=self.description.coSimulation.modelIdentifier,
                               instanceName=self.name)
        self.log: list[tuple[int, str]] = []
        self._callbacks = fmi_logger.callbacks(self)
        self.slave.instantiate(callbacks=self._callbacks, loggingOn=True)

    def record(self, status: int, category: bytes | None, message: bytes | None) -> None:
        self.log.append((status, (message or b"").decode("utf-8", "replace")))

    def outputs(self) -> list[str]:
        return [v.name for v in self.description.modelVariables if v.causality == "output"]

    def get(self, *names: str) -> list[float]:
        return self.slave.getReal([self.vr[n] for n in names])

    def set(self, **values: float) -> None:
        self.slave.setReal([self.vr[n] for n in values], [float(v) for v in values.values()])

    def set_strings(self, **values: str) -> None:
        self.slave.setString([self.vr[n] for n in values], list(values.values()))

    def initialize(self, start: float = 0.0, **values: float) -> None:
        self.slave.setupExperiment(startTime=start)
        self.slave.enterInitializationMode()
        self.set(**values)
        self.slave.exitInitializationMode()

    def step(self, t: float, h: float) -> int:
        return self.slave.dll.fmi2DoStep(self.slave.component, t, h, 1)

    def reset(self) -> int:
        return self.slave.dll.fmi2Reset(self.slave.component)

    def errors_since(self, mark: int) -> list[str]:
        return [m for s, m in self.log[mark:] if s >= ERROR]

    def free(self) -> None:
        self.slave.terminate()
        self.slave.fmi2FreeInstance(self.slave.component)  # as our master frees them


@pytest.fixture
def instances(fmu_dir, tmp_path):
    """``make(model)`` -> a fresh :class:`Instance`; all freed afterwards."""
    made: list[Instance] = []

    def make(model: str) -> Instance:
        made.append(Instance(fmu_dir / f"{model}.fmu", tmp_path))
        return made[-1]
    yield make
    for instance in made:
        instance.free()


def refused(instance: Instance, call, *names: str) -> None:
    """``call()`` returns REFUSED with an error line (naming ``names``), not Fatal."""
    mark = len(instance.log)
    status = call()
    assert status == REFUSED, status
    errors = instance.errors_since(mark)
    assert errors, instance.log[mark:]
    assert not [s for s, _ in instance.log[mark:] if s == FATAL]
    for name in names:
        assert any(re.search(rf"\b{re.escape(name)}\b", e) for e in errors), (name, errors)


CAR_START = {"x0": 1.2, "y0": 0.2, "theta0": 1.9, "phi0": 0.1}
CAR_STATE = {"x": 1.2, "y": 0.2, "theta": 1.9, "phi": 0.1}


# -- doStep out of order -------------------------------------------------------

@pytest.mark.parametrize("model", ["Unicycle", "UnicycleTFL"])
def test_do_step_before_initialization_is_refused(instances, model):
    fmu = instances(model)
    refused(fmu, lambda: fmu.step(0.0, 0.1))                  # instantiated
    fmu.slave.setupExperiment(startTime=0.0)
    fmu.slave.enterInitializationMode()
    refused(fmu, lambda: fmu.step(0.0, 0.1))                  # initialization mode
    fmu.slave.exitInitializationMode()
    assert fmu.step(0.0, 0.1) == OK                           # the instance is fine


def test_do_step_after_terminate_is_refused(instances):
    fmu = instances("Unicycle")
    fmu.initialize()
    assert fmu.step(0.0, 0.1) == OK
    fmu.slave.terminate()
    refused(fmu, lambda: fmu.step(0.1, 0.1))


@pytest.mark.parametrize("model", ["Car", "CarTFL"])
@pytest.mark.parametrize("h", [0.0, -0.1, math.nan, math.inf])
def test_step_size_must_be_positive_and_finite(instances, model, h):
    fmu = instances(model)
    fmu.initialize(**(CAR_START if model == "Car" else CAR_STATE))
    before = fmu.get(*fmu.outputs())
    refused(fmu, lambda: fmu.step(0.0, h))
    assert fmu.get(*fmu.outputs()) == before
    assert fmu.step(0.0, 0.1) == OK                           # nothing was lost


@pytest.mark.parametrize("model", ["Unicycle", "UnicycleDTFL"])
@pytest.mark.parametrize("t", [0.0, 0.05, 0.2 + 1e-6, 0.3, math.nan])
def test_communication_point_must_be_the_end_of_the_last_step(instances, model, t):
    """After steps to 0.2: 0.2 goes on; a repeated, earlier, skipped or NaN point is refused."""
    fmu = instances(model)
    fmu.initialize(start=0.0, **({"v": 1.0} if model == "Unicycle" else
                                 {"x": 1.2, "y": 0.3, "theta": 1.9}))
    assert fmu.step(0.0, 0.1) == OK
    assert fmu.step(0.1, 0.1) == OK
    refused(fmu, lambda: fmu.step(t, 0.1))
    assert fmu.step(0.2, 0.1) == OK


def test_start_time_sets_the_first_communication_point(instances):
    fmu = instances("Unicycle")
    fmu.initialize(start=5.0)
    refused(fmu, lambda: fmu.step(0.0, 0.1))
    assert fmu.step(5.0, 0.1) == OK


@pytest.mark.parametrize("grid", ["accumulated", "multiplied"])
def test_masters_rounding_of_the_time_is_accepted(instances, grid):
    """ecos accumulates t += h, our master and libcosim compute t0 + k h: both
    differ from the FMU's t + h by rounding only, over thousands of steps."""
    fmu = instances("Unicycle")
    t0, h, steps = 3.7, 0.01, 3000
    fmu.initialize(start=t0, v=1.0)
    t = t0
    for k in range(steps):
        if grid == "multiplied":
            t, t_next = t0 + k * h, t0 + (k + 1) * h
            assert fmu.step(t, t_next - t) == OK, k
        else:
            assert fmu.step(t, h) == OK, k
            t += h
    assert fmu.get("x")[0] == pytest.approx(steps * h, rel=1e-9)
    assert not fmu.errors_since(0)


def test_time_within_the_tolerance_is_accepted(instances):
    fmu = instances("Unicycle")
    fmu.initialize(start=1000.0)
    assert fmu.step(1000.0, 0.5) == OK
    assert fmu.step(1000.5 * (1 + 1e-12), 0.5) == OK       # rounding-sized: accepted
    refused(fmu, lambda: fmu.step(1001.0 * (1 + 1e-8), 0.5))  # not rounding: refused


# -- non-finite inputs ------------------------------------------------------------

@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("name", ["v", "omega"])
def test_plant_non_finite_input_is_refused_and_recovers(instances, name, bad):
    """The step is refused naming the input and changes nothing; a master that
    sets a finite input and retries the same point goes on as if it had not
    happened (outputs equal to a fresh instance's)."""
    fmu, fresh = instances("Car"), instances("Car")
    for instance in (fmu, fresh):
        instance.initialize(**CAR_START)
        instance.set(v=1.0, omega=0.2)
        assert instance.step(0.0, 0.1) == OK
    fmu.set(**{name: bad})
    before = fmu.get(*fmu.outputs())
    refused(fmu, lambda: fmu.step(0.1, 0.1), name)
    assert fmu.get(*fmu.outputs()) == before
    refused(fmu, lambda: fmu.step(0.2, 0.1))                  # the time did not advance
    fmu.set(v=1.0, omega=0.2)
    assert fmu.step(0.1, 0.1) == OK and fresh.step(0.1, 0.1) == OK
    assert fmu.get(*fmu.outputs()) == fresh.get(*fresh.outputs())


@pytest.mark.parametrize("bad", [math.nan, math.inf])
@pytest.mark.parametrize("name", ["x", "theta", "phi"])
def test_controller_non_finite_input_is_refused_and_recovers(instances, name, bad):
    """CarDTFL (internal states zeta): refused naming the input; the retry
    with finite inputs gives a fresh instance's outputs, zeta included."""
    fmu, fresh = instances("CarDTFL"), instances("CarDTFL")
    inputs = [dict(CAR_STATE), dict(CAR_STATE, x=1.25, theta=1.92)]
    for instance in (fmu, fresh):
        instance.initialize(**CAR_STATE)
        assert instance.step(0.0, 0.1) == OK
    fmu.set(**{name: bad})
    fmu.get(*fmu.outputs())                     # a read in between changes nothing either
    refused(fmu, lambda: fmu.step(0.1, 0.1), name)
    for instance in (fmu, fresh):
        instance.set(**inputs[1])
        assert instance.step(0.1, 0.1) == OK
    assert fmu.get(*fmu.outputs()) == fresh.get(*fresh.outputs())
    assert fmu.get("zeta1") != [0.0]            # the extension did move


# -- reset ----------------------------------------------------------------------------

def test_plant_reset_is_a_fresh_instance(instances):
    fmu, fresh = instances("Trailer"), instances("Trailer")
    start = dict(CAR_START, theta_trailer0=1.7, hitch_length=0.6)
    fmu.initialize(**start)
    fmu.set(v=0.8, omega=0.1)
    for k in range(5):
        assert fmu.step(0.1 * k, 0.1) == OK
    assert fmu.reset() == OK
    refused(fmu, lambda: fmu.step(0.5, 0.1))    # back to instantiated
    assert fmu.get("hitch_length") == [1.0]     # start values back too
    for instance in (fmu, fresh):
        instance.initialize(**start)
    assert fmu.get(*fmu.outputs()) == fresh.get(*fresh.outputs())
    for instance in (fmu, fresh):
        instance.set(v=-0.5, omega=0.3)
        assert instance.step(0.0, 0.2) == OK
    assert fmu.get(*fmu.outputs()) == fresh.get(*fresh.outputs())


def test_controller_with_internal_states_reset_is_a_fresh_instance(instances):
    """CarDTFL: its extension states and law (path, gains) start over."""
    fmu, fresh = instances("CarDTFL"), instances("CarDTFL")
    fmu.slave.setupExperiment(startTime=0.0)
    fmu.slave.enterInitializationMode()
    fmu.set_strings(speed_ref="0.5")
    fmu.set(zeta1_0=0.3, **CAR_STATE)
    fmu.slave.exitInitializationMode()
    for k, dx in enumerate([0.0, 0.02, 0.05, 0.09]):
        fmu.set(x=CAR_STATE["x"] + dx)
        assert fmu.step(0.1 * k, 0.1) == OK
    assert fmu.get("zeta1") != [0.3]
    assert fmu.reset() == OK
    for instance in (fmu, fresh):
        instance.initialize(**CAR_STATE)
    assert fmu.get("zeta1_0", "v_nominal") == fresh.get("zeta1_0", "v_nominal")
    assert fmu.get(*fmu.outputs()) == fresh.get(*fresh.outputs())
    for k, dx in enumerate([0.01, 0.03, 0.06]):
        for instance in (fmu, fresh):
            instance.set(x=CAR_STATE["x"] + dx, theta=CAR_STATE["theta"] - dx)
            assert instance.step(0.1 * k, 0.1) == OK
        assert fmu.get(*fmu.outputs()) == fresh.get(*fresh.outputs())


# -- failures while the law is built -------------------------------------------------

def test_lqr_option_without_python_control_fails_the_first_step(instances, monkeypatch):
    """The FMU runs in this interpreter: with ``control`` unimportable, a
    ``transversal_lqr`` design raises ImportError while the law is built.
    exitInitializationMode stays fmi2OK; the first step is refused naming the option."""
    monkeypatch.setitem(sys.modules, "control", None)
    fmu = instances("CarDTFL")
    fmu.slave.setupExperiment(startTime=0.0)
    fmu.slave.enterInitializationMode()
    fmu.set_strings(transversal_lqr="1, 1, 1, 1")
    fmu.set(**CAR_STATE)
    mark = len(fmu.log)
    assert fmu.slave.dll.fmi2ExitInitializationMode(fmu.slave.component) == OK
    assert fmu.errors_since(mark)                # reported at once, in the log ...
    refused(fmu, lambda: fmu.step(0.0, 0.1), "transversal_lqr")  # ... and by the step
    refused(fmu, lambda: fmu.step(0.0, 0.1), "transversal_lqr")  # every time


def test_extreme_poles_fail_the_first_step(instances):
    """Inside an FMU (a host that runs it without our preflight) the poles
    -1e200 are refused by the first step, naming the parameter."""
    fmu = instances("CarTFL")
    fmu.slave.setupExperiment(startTime=0.0)
    fmu.slave.enterInitializationMode()
    fmu.set_strings(transversal_poles="-1e200, -1, -1")
    fmu.set(**CAR_STATE)
    assert fmu.slave.dll.fmi2ExitInitializationMode(fmu.slave.component) == OK
    refused(fmu, lambda: fmu.step(0.0, 0.1), "transversal_poles")
