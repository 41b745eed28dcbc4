"""The master without FMUs: time grid, stepping order, loops, value conversion."""
from __future__ import annotations

import ctypes
import math
import pickle
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from pathfollow.scenarios import SCENARIO_DIR
from pathfollow.ssp import master
from pathfollow.ssp.description import DefaultExperiment
from pathfollow.ssp.errors import SimulationError, SystemDescriptionError
from pathfollow.ssp.master import (AlgebraicLoopError, RunOptions, Simulation, convert_value,
                                   dependency_order, time_grid)
from pathfollow.ssp.reader import read_ssd
from pathfollow.ssp.start_values import bound_values, check_override_components, start_values


# -- the time grid ---------------------------------------------------------------

@pytest.mark.parametrize("start, stop, h, points", [
    (0.0, 1.0, 0.1, 11),
    (0.0, 20.0, 0.01, 2001),
    (2.5, 3.0, 0.1, 6),
    (0.0, 1.0, 0.3, 5),       # last step shortened to 0.1
    (0.0, 0.9, 0.3, 4),       # 3 * 0.3 = 0.8999999999999999: the last point is still 0.9
    (1e6, 1e6 + 1.0, 0.1, 11),
])
def test_grid_is_t0_plus_k_h_and_ends_on_the_stop_time(start, stop, h, points):
    times = time_grid(start, stop, h)
    assert len(times) == points
    # computed from k, not accumulated: exactly the same doubles
    assert times[:-1].tolist() == [start + k * h for k in range(points - 1)]
    assert times[-1] == stop
    assert np.all(np.diff(times) > 0)


def test_accumulating_the_step_would_add_a_row():
    # fmpy's simulate_ssp adds h and gets 11 steps in 1 s at h = 0.1
    t, steps = 0.0, 0
    while t < 1.0:
        t += 0.1
        steps += 1
    assert steps == 11
    assert len(time_grid(0.0, 1.0, 0.1)) - 1 == 10


def test_a_remainder_of_rounding_size_is_no_extra_step():
    times = time_grid(0.0, 1.0 + 1e-13, 0.1)
    assert len(times) == 11 and times[-1] == 1.0 + 1e-13 and times[-2] == 0.9


@pytest.mark.parametrize("start, stop, h, match", [
    (0.0, 1.0, 0.0, "step size must be positive"),
    (0.0, 1.0, -0.1, "step size must be positive"),
    (0.0, 1.0, math.nan, "step size must be positive"),
    (0.0, 0.0, 0.1, "must be after the start time"),
    (1.0, 0.5, 0.1, "must be after the start time"),
    (0.0, math.inf, 0.1, "must be after the start time"),
])
def test_bad_grid_is_refused(start, stop, h, match):
    with pytest.raises(SystemDescriptionError, match=match):
        time_grid(start, stop, h)


def test_too_many_steps_are_refused_before_allocating(monkeypatch):
    monkeypatch.setattr(master, "MAX_STEPS", 100)
    assert len(time_grid(0.0, 1.0, 0.01)) == 101
    with pytest.raises(SystemDescriptionError, match=r"^1e\+03 steps .*\b100\b"):
        time_grid(0.0, 1.0, 0.001)


@pytest.mark.parametrize("stop", [1e300, 1e308])
def test_a_grid_of_any_length_is_refused_in_a_few_digits(stop):
    """The count is printed in scientific notation (not 300 digits), inf included."""
    with pytest.raises(SystemDescriptionError) as refused:
        time_grid(-1e308, stop, 0.01)
    assert len(str(refused.value)) < 120


def _system(stop_time=20.0, start_time=0.0):
    return SimpleNamespace(file=Path("fake.ssd"),
                           default_experiment=DefaultExperiment(start_time, stop_time))


def test_run_options_override_the_default_experiment():
    sim = Simulation(_system(20.0, 1.0), {}, RunOptions(step_size=0.5))
    times = sim._time_grid()
    assert times[0] == 1.0 and times[-1] == 20.0 and len(times) == 39
    sim = Simulation(_system(20.0), {}, RunOptions(step_size=0.5, stop_time=2.0,
                                                   start_time=0.5))
    assert sim._time_grid().tolist() == [0.5, 1.0, 1.5, 2.0]


def test_no_stop_time_is_refused_naming_the_file():
    sim = Simulation(_system(None), {}, RunOptions())
    with pytest.raises(SystemDescriptionError, match=r"^fake.ssd: no stop time"):
        sim._time_grid()


# -- dependency order and algebraic loops ------------------------------------------

def test_plant_steps_before_the_controller_whatever_the_system_order():
    # controller (feedthrough) first in the file, plant second
    order = dependency_order(["controller", "plant"], [True, False], [(1, 0), (0, 1)])
    assert order == [1, 0]
    assert dependency_order(["plant", "controller"], [False, True], [(0, 1), (1, 0)]) == [0, 1]


def test_feedthrough_chain_is_ordered_from_its_source():
    # plant -> filter -> controller, all but the plant with feedthrough
    names = ["controller", "filter", "plant"]
    order = dependency_order(names, [True, True, False], [(2, 1), (1, 0), (0, 2)])
    assert [names[i] for i in order] == ["plant", "filter", "controller"]


def test_unconnected_components_keep_the_system_order():
    assert dependency_order(["a", "b", "c"], [True, False, True], []) == [0, 1, 2]


def test_self_loop_and_cycles_through_a_plant_are_no_algebraic_loop():
    assert dependency_order(["c"], [True], [(0, 0)]) == [0]
    assert dependency_order(["p", "q"], [False, False], [(0, 1), (1, 0)]) == [0, 1]


def test_feedthrough_cycle_is_an_algebraic_loop():
    with pytest.raises(AlgebraicLoopError) as caught:
        dependency_order(["plant", "law_a", "law_b"], [False, True, True],
                         [(0, 1), (1, 2), (2, 1)], Path("/some/loop.ssd"))
    error = caught.value
    assert isinstance(error, SystemDescriptionError)
    assert error.components == ("law_a", "law_b")
    assert error.file == Path("/some/loop.ssd")
    assert str(error) == "loop.ssd: algebraic loop between components law_a, law_b"
    copy = pickle.loads(pickle.dumps(error))
    assert (copy.components, copy.file, str(copy)) == (error.components, error.file, str(error))


# -- the stepping order, with in-process fake components ---------------------------

class _FakeChannel(master._Channel):
    """A channel of a fake component: the master's own buffers, its calls routed to the owner."""

    def __init__(self, owner, names, n_in, kind="Real"):
        super().__init__(kind, lambda *args: owner.c_get(*args),
                         lambda *args: owner.c_set(*args), names, range(len(names)),
                         range(n_in))
        self.owner = owner


def _connect(*channels):
    """Plan the input copies once the sources are set, as the master's bind does."""
    for channel in channels:
        channel.connect()


class _Fake:
    """A component with the per-step C interface the master binds.

    ``law(inputs, state) -> outputs`` is evaluated when the outputs are read;
    ``rate(inputs, state) -> state rate`` is integrated (explicit Euler) by
    ``c_step``. Every call is appended to ``calls``.
    """

    def __init__(self, name, calls, state, rate, law, n_in, n_out, feedthrough):
        self.name, self.calls, self.state = name, calls, list(state)
        self.rate, self.law, self.feedthrough = rate, law, feedthrough
        self.slave = SimpleNamespace(component=name)
        self.handle, self.step_from, self.step_size = name, ctypes.c_double(), ctypes.c_double()
        self.channel = _FakeChannel(self, [f"out{j}" for j in range(n_out)], n_in)
        self.readers = [self.channel] if n_out else []
        self.writers = [self.channel] if n_in else []
        self.last_error = None
        self.errors = 0  # error messages logged (none: failures are statuses here)
        self.fail_at: float | None = None
        self.received: list[list[float]] = []

    @property
    def out(self):
        return self.channel.out

    def c_set(self, component, vrs, n, buffer):
        self.calls.append((self.name, "set"))
        self.received.append(list(buffer[:n.value]))  # n: a C size_t
        return 0

    def c_step(self, component, t, h, no_set_prior):
        self.calls.append((self.name, "step"))
        t, h = t.value, h.value  # the master passes C doubles
        if self.fail_at is not None and t >= self.fail_at:
            self.last_error = "the law cannot be evaluated"
            return 3
        self.state = [s + h * r for s, r in zip(self.state, self.rate(self.received[-1],
                                                                      self.state))]
        return 0

    def c_get(self, component, vrs, n, out):
        self.calls.append((self.name, "get"))
        out[:] = self.law(self.received[-1] if self.received else self.channel.inputs,
                          self.state)
        return 0


def _loop(mode, system_order=("plant", "controller")):
    """A plant x' = u and a static controller u = -x, wired both ways."""
    calls: list[tuple[str, str]] = []
    plant = _Fake("plant", calls, [1.0], lambda u, x: [u[0]], lambda u, x: [x[0]], 1, 1, False)
    controller = _Fake("controller", calls, [], lambda y, z: [], lambda y, z: [-y[0]], 1, 1,
                       True)
    by_name = {"plant": plant, "controller": controller}
    sim = Simulation(_system(), {}, RunOptions(mode=mode))
    sim.instances = [by_name[n] for n in system_order]
    index = {n: i for i, n in enumerate(system_order)}
    other = {"plant": "controller", "controller": "plant"}
    for n in system_order:
        by_name[n].channel.sources = [(by_name[other[n]].channel, 0)]
    _connect(plant.channel, controller.channel)
    sim._order = dependency_order(list(system_order), [i.feedthrough for i in sim.instances],
                                  [(index[other[n]], index[n]) for n in system_order])
    plant.out[:] = [1.0]        # as after initialization: x(t0) = 1, u(t0) = -1
    controller.out[:] = [-1.0]
    return sim, plant, controller, calls


@pytest.mark.parametrize("system_order", [("plant", "controller"), ("controller", "plant")])
def test_gauss_seidel_steps_each_component_on_the_newest_outputs(system_order):
    sim, plant, controller, calls = _loop("gauss-seidel", system_order)
    sim._advance(0.0, 0.1)
    assert calls == [("plant", "set"), ("plant", "step"), ("plant", "get"),
                     ("controller", "set"), ("controller", "step"), ("controller", "get")]
    assert plant.received == [[-1.0]]                  # u(t0)
    assert controller.received == [[pytest.approx(0.9)]]  # x(t1), read after the plant's step
    assert controller.out[0] == pytest.approx(-0.9)


@pytest.mark.parametrize("system_order", [("plant", "controller"), ("controller", "plant")])
def test_jacobi_steps_every_component_on_the_start_of_step_values(system_order):
    sim, plant, controller, calls = _loop("jacobi", system_order)
    sim._advance(0.0, 0.1)
    assert calls == [("plant", "set"), ("controller", "set"), ("plant", "step"),
                     ("plant", "get"), ("controller", "step"), ("controller", "get")]
    assert controller.received == [[1.0]]  # x(t0): one step of delay
    assert controller.out[0] == -1.0
    assert plant.out[0] == pytest.approx(0.9)


def test_the_modes_differ_by_one_step_of_delay_over_a_run():
    h, steps = 0.1, 5
    runs = {}
    for mode in ("gauss-seidel", "jacobi"):
        sim, plant, controller, _ = _loop(mode)
        grid = time_grid(0.0, steps * h, h).tolist()
        xs = [plant.out[0]]
        for k in range(steps):
            sim._advance(grid[k], grid[k + 1])
            xs.append(plant.out[0])
        runs[mode] = xs
    # Gauss-Seidel is the sampled loop x_{k+1} = (1 - h) x_k
    assert runs["gauss-seidel"] == pytest.approx([(1 - h) ** k for k in range(steps + 1)])
    # Jacobi: the command applied over step k is -x_{k-1}
    expected = [1.0, 1.0 - h]
    for _ in range(steps - 1):
        expected.append(expected[-1] - h * expected[-2])
    assert runs["jacobi"] == pytest.approx(expected)


def test_a_failing_step_names_component_function_and_time():
    sim, plant, controller, _ = _loop("gauss-seidel")
    controller.fail_at = 0.2
    sim._advance(0.0, 0.1)
    sim._advance(0.1, 0.2)
    with pytest.raises(SimulationError, match=r"^component 'controller': fmi2DoStep returned "
                                              r"error at t = 0.2 during doStep: the law cannot"):
        sim._advance(0.2, 0.3)
    try:
        sim._advance(0.2, 0.3)
    except SimulationError as error:
        assert (error.component, error.time) == ("controller", 0.2)


@pytest.mark.parametrize("mode", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_non_finite_output_stops_the_run_naming_component_variable_and_time(mode, bad):
    sim, plant, controller, calls = _loop(mode)
    sim._advance(0.0, 0.1)
    controller.law = lambda y, z: [bad]
    with pytest.raises(SimulationError) as caught:
        sim._advance(0.1, 0.2)
    error = caught.value
    assert str(error) == (f"component 'controller': output 'out0' is {bad} at t = 0.2 during "
                          "doStep: outputs must be finite")
    assert (error.component, error.variable, error.time) == ("controller", "out0", 0.2)
    copy = pickle.loads(pickle.dumps(error))
    assert (str(copy), copy.component, copy.variable, copy.time) == (
        str(error), "controller", "out0", 0.2)
    assert calls[-1] == ("controller", "get")  # stopped right after the read


def test_finite_outputs_whose_sum_overflows_run_on():
    sim, plant, controller, _ = _loop("gauss-seidel")
    controller.channel = _FakeChannel(controller, ["a", "b"], 1)
    controller.readers = controller.writers = [controller.channel]
    controller.channel.sources = [(plant.channel, 0)]
    _connect(controller.channel)
    controller.law = lambda y, z: [1e308, 1e308]
    sim._read(1, 0.1, "doStep")  # 2e308 overflows; both values are finite
    assert list(controller.out) == [1e308, 1e308]


class _Typed:
    """A fake component with one channel per kind, values by output name."""

    def __init__(self, name, calls, outputs, inputs, feedthrough=False):
        self.name, self.calls, self.feedthrough = name, calls, feedthrough
        self.slave = SimpleNamespace(component=name)
        self.handle, self.step_from, self.step_size = name, ctypes.c_double(), ctypes.c_double()
        self.last_error = None
        self.errors = 0
        self.outputs = dict(outputs)          # name -> (kind, value)
        self.set_values: dict[str, list] = {}
        kinds = dict.fromkeys([k for k, _ in outputs.values()] + [k for k, _ in inputs])
        self.channels = {}
        for kind in kinds:
            channel = _FakeChannel(self, [n for n, (k, _) in outputs.items() if k == kind],
                                   sum(k == kind for k, _ in inputs), kind)
            channel.set = self._setter(channel)
            channel.get = self._getter(channel)
            self.channels[kind] = channel
        self.readers = [c for c in self.channels.values() if c.n_out]
        self.writers = [c for c in self.channels.values() if c.n_in]

    def _setter(self, channel):
        def set_(component, vrs, n, buffer):
            self.calls.append((self.name, channel.set_name))
            self.set_values.setdefault(channel.kind, []).append(list(buffer[:n.value]))
            return 0
        return set_

    def _getter(self, channel):
        def get(component, vrs, n, out):
            self.calls.append((self.name, channel.get_name))
            out[:] = [self.outputs[name][1] for name in channel.out_names]
            return 0
        return get

    def c_step(self, component, t, h, no_set_prior):
        self.calls.append((self.name, "fmi2DoStep"))
        return 0


def test_every_kind_is_read_and_written_with_its_own_call():
    calls: list[tuple[str, str]] = []
    counter = _Typed("counter", calls, {"ramp": ("Real", 1.5), "count": ("Integer", 3),
                                        "even": ("Boolean", 0), "parity": ("String", b"odd")},
                     [])
    gain = _Typed("gain", calls, {"y": ("Real", 0.0)},
                  [("Real", "u"), ("Integer", "i"), ("Boolean", "b"), ("String", "s")], True)
    for kind, slot in (("Real", 0), ("Integer", 0), ("Boolean", 0), ("String", 0)):
        gain.channels[kind].sources = [(counter.channels[kind], slot)]
    _connect(*gain.channels.values())
    sim = Simulation(_system(), {}, RunOptions())
    sim.instances, sim._order = [counter, gain], [0, 1]
    sim._advance(0.0, 0.1)
    assert calls == [("counter", "fmi2DoStep"), ("counter", "fmi2GetReal"),
                     ("counter", "fmi2GetInteger"), ("counter", "fmi2GetBoolean"),
                     ("counter", "fmi2GetString"),
                     ("gain", "fmi2SetReal"), ("gain", "fmi2SetInteger"),
                     ("gain", "fmi2SetBoolean"), ("gain", "fmi2SetString"),
                     ("gain", "fmi2DoStep"), ("gain", "fmi2GetReal")]
    assert gain.set_values == {"Real": [[1.5]], "Integer": [[3]], "Boolean": [[0]],
                               "String": [[b"odd"]]}
    # Strings are copied right after the get: the FMU's buffer may change at its next call
    assert counter.channels["String"].values == [b"odd"]
    assert counter.channels["String"].values is not counter.channels["String"].out


def test_a_failing_set_names_the_function_of_its_kind():
    calls: list[tuple[str, str]] = []
    counter = _Typed("counter", calls, {"count": ("Integer", 3)}, [])
    gain = _Typed("gain", calls, {}, [("Integer", "i")], True)
    gain.channels["Integer"].sources = [(counter.channels["Integer"], 0)]
    _connect(gain.channels["Integer"])
    gain.channels["Integer"].set = lambda *args: 3
    gain.last_error = "'i' is out of range"
    sim = Simulation(_system(), {}, RunOptions())
    sim.instances, sim._order = [counter, gain], [0, 1]
    with pytest.raises(SimulationError, match=r"^component 'gain': fmi2SetInteger returned "
                                              r"error at t = 0 during doStep: 'i' is out of "):
        sim._advance(0.0, 0.1)


@pytest.mark.parametrize("dependencies, feedthrough", [
    ([None], True),        # no dependencies attribute: on every input
    ([[]], False),         # dependencies="": on none
    ([[], [3]], True),
    ([], False),           # no outputs
])
def test_feedthrough_is_read_from_the_output_dependencies(dependencies, feedthrough):
    from pathfollow.ssp.ordering import has_feedthrough
    md = SimpleNamespace(outputs=[SimpleNamespace(dependencies=d) for d in dependencies])
    assert has_feedthrough(md) is feedthrough


def test_string_outputs_are_columns_beside_the_table():
    result = master.SimulationResult(["time", "c.n"], np.array([[0.0, 1.0], [0.1, 2.0]]),
                                     types={"c.n": "Integer", "c.s": "String"},
                                     strings={"c.s": ["a", "b"]})
    assert result.column("c.n").tolist() == [1.0, 2.0]
    assert result.column("c.s").tolist() == ["a", "b"]
    with pytest.raises(KeyError, match="no column 'c.x'"):
        result.column("c.x")


# -- value conversion ----------------------------------------------------------

@pytest.mark.parametrize("text, type_name, value", [
    ("1.5", "Real", 1.5), ("-2", "Real", -2.0), ("1e-3", "Real", 1e-3),
    ("3", "Integer", 3), ("-0", "Integer", 0), ("2", "Enumeration", 2),
    ("true", "Boolean", True), (" TRUE ", "Boolean", True), ("1", "Boolean", True),
    ("false", "Boolean", False), ("0", "Boolean", False),
    ("cos(l)", "String", "cos(l)"), ("", "String", ""),
])
def test_convert_value(text, type_name, value):
    converted = convert_value(text, type_name, "--set c.v")
    assert converted == value and type(converted) is type(value)


@pytest.mark.parametrize("text, type_name", [
    ("inf", "Real"), ("-inf", "Real"), ("nan", "Real"), ("abc", "Real"), ("", "Real"),
    ("1.5", "Integer"), ("one", "Integer"), ("yes", "Boolean"), ("2", "Boolean"),
    # float() and int() take these; a user means neither
    ("1_0", "Real"), ("1_0", "Integer"), ("\u0661", "Real"), ("\u0661", "Integer"),
    ("\uff11.5", "Real"), ("0x10", "Integer"), ("1e400", "Real"),
])
def test_bad_value_text_is_refused(text, type_name):
    with pytest.raises(SystemDescriptionError) as caught:
        convert_value(text, type_name, "--set controller.k1")
    assert caught.value.reason == f"--set controller.k1: '{text}' is not a valid {type_name}"
    assert caught.value.file is None


def test_master_still_offers_convert_value():
    from pathfollow.ssp.start_values import convert_value as shared
    assert master.convert_value is shared


# -- start values: one resolution for the master and the tools ------------------------

def _var(name, type_name, causality, start=None, variability=None):
    variability = variability or ("fixed" if causality == "parameter" else "continuous")
    return SimpleNamespace(name=name, type=type_name, causality=causality, start=start,
                           variability=variability)


UNICYCLE = {v.name: v for v in (
    _var("v", "Real", "input", "0.0"), _var("omega", "Real", "input", "0.0"),
    _var("x", "Real", "output"), _var("x0", "Real", "parameter", "0.0"),
    _var("y0", "Real", "parameter", "0.0"), _var("theta0", "Real", "parameter", "0.0"),
    _var("wheelbase", "Real", "parameter", "1.0"))}


@pytest.fixture(scope="module")
def circle():
    return read_ssd(SCENARIO_DIR / "unicycle_tfl_circle.ssd")


def test_start_values_are_fmu_starts_then_bindings_then_overrides(circle):
    values = start_values(circle, "plant", UNICYCLE, "scenario",
                          {("plant", "y0"): "-2", ("controller", "v_nominal"): "3"})
    assert values == {"x0": 0.3, "y0": -2.0, "theta0": 0.0, "wheelbase": 1.0}
    assert bound_values(circle, "plant", UNICYCLE, None, {("plant", "v"): 0.5}) == {
        "x0": 0.3, "y0": -1.5, "theta0": 0.0, "v": 0.5}


def test_start_values_include_the_constants_fixed_at_export(circle):
    """A native export's path strings are constants: tools building the path from the
    start values must see them, not the law's defaults."""
    exported = {**UNICYCLE, "wheelbase": _var("wheelbase", "Real", "local", "2.5", "constant")}
    assert start_values(circle, "plant", exported, "scenario")["wheelbase"] == 2.5


@pytest.mark.parametrize("overrides, match", [
    ({("plant", "z0"): "1"}, r"^--set: 'z0' is not a variable of component 'plant'$"),
    ({("plant", "x"): "1"}, r"^--set plant.x: variable has causality output, not parameter$"),
    ({("plant", "x0"): "north"}, r"^--set plant.x0: 'north' is not a valid Real$"),
])
def test_bad_override_is_refused_as_the_master_refuses_it(circle, overrides, match):
    for resolve in (bound_values, start_values):
        with pytest.raises(SystemDescriptionError, match=match):
            resolve(circle, "plant", UNICYCLE, None, overrides)


def test_binding_of_an_unknown_variable_is_refused(circle):
    variables = {k: v for k, v in UNICYCLE.items() if k != "theta0"}
    with pytest.raises(SystemDescriptionError, match=r"^unicycle_tfl_circle.ssd: component "
                                                     r"'plant': parameter binding: 'theta0' is "
                                                     r"not a variable of component 'plant'$"):
        bound_values(circle, "plant", variables)


def test_override_of_an_unknown_component_is_refused():
    check_override_components({("plant", "x0"): "1"}, ["plant", "controller"])
    with pytest.raises(SystemDescriptionError, match=r"^--set: no component named 'robot' "
                                                     r"\(components: plant, controller\)$"):
        check_override_components({("robot", "x0"): "1", ("plant", "x0"): "1"},
                                  ["plant", "controller"])


def test_a_step_below_the_time_resolution_is_refused():
    """At t = 1e16 doubles are 2 s apart: h = 0.01 would give steps of 0 and 2 s."""
    from pathfollow.ssp.master import time_grid
    with pytest.raises(SystemDescriptionError, match=r"step size"):
        time_grid(1e16, 1e16 + 100.0, 0.01)
    grid = time_grid(1e6, 1e6 + 1.0, 0.01)   # ulp 1.2e-10: fine
    assert len(grid) == 101


def test_an_override_of_a_connected_input_is_refused():
    from pathfollow.ssp.description import Connection
    from pathfollow.ssp.start_values import check_override_inputs

    class System:
        connections = (Connection("controller", "v", "plant", "v"),)

    check_override_inputs({("plant", "x0"): "1", ("controller", "v"): "2"}, System())
    with pytest.raises(SystemDescriptionError, match=r"plant\.v.*controller\.v"):
        check_override_inputs({("plant", "v"): "2"}, System())


# -- ReusableSimulation: checked, unpacked and loaded once, instantiated per run ----

class _Reused(master.ReusableSimulation):
    """Counts the set-up calls; one fake instance, no FMI."""

    def __init__(self):
        super().__init__(SimpleNamespace(file=Path("fake.ssd"), components=["plant"],
                                         default_experiment=DefaultExperiment(0.0, 1.0)), {})
        self.calls: list[str] = []
        self.fail_step: str | None = None  # "fatal" or "error" at the first step

    def _check(self):
        self.calls.append("check")

    def _open(self):
        self.calls.append("open")
        instance = SimpleNamespace(name="plant", description=SimpleNamespace(modelVariables=[]),
                                   _log=self.log, last_error=None, readers=[])
        instance.free = lambda: self.calls.append("free")
        self.instances = [instance]
        self._opened = True

    def _bind(self):
        pass

    def _initialize(self, start):
        self.calls.append("instantiate")
        self.instances[0]._log.append(f"run {len(self.calls)}")

    def _advance(self, t, t_next):
        if self.fail_step is not None:
            if self.fail_step == "fatal":
                self._fatal = True
            raise SimulationError("component 'plant': fmi2DoStep returned fatal",
                                  component="plant", time=t)

    def close(self):
        super().close()
        self.calls.append("close")


def test_a_reusable_simulation_sets_up_once_and_instantiates_every_run():
    sim = _Reused()
    for _ in range(3):
        result = sim.run(RunOptions(step_size=0.5))
        assert result.error is None and len(result.rows) == 3
        assert len(result.log) == 1  # this run's messages only
    assert sim.calls == ["check", "open", "instantiate", "free",
                         "instantiate", "free", "instantiate", "free"]
    sim.close()
    assert sim.calls[-2:] == ["free", "close"] and sim.instances == []
    sim.run(RunOptions(step_size=0.5))  # after close(): from the files again
    assert sim.calls[-4:] == ["check", "open", "instantiate", "free"]


def test_after_a_fatal_the_next_run_starts_from_the_files():
    sim = _Reused()
    sim.run(RunOptions(step_size=0.5))
    sim.fail_step = "fatal"
    result = sim.run()
    assert result.error and "fatal" in result.error
    assert sim.calls[-2:] == ["instantiate", "close"]  # a fatal instance is never freed
    sim.fail_step = None
    assert sim.run().error is None
    assert sim.calls[-4:] == ["check", "open", "instantiate", "free"]


def test_a_failed_run_keeps_the_loaded_fmus():
    sim = _Reused()
    sim.fail_step = "error"
    assert sim.run(RunOptions(step_size=0.5)).error
    sim.fail_step = None
    assert sim.run().error is None
    assert sim.calls == ["check", "open", "instantiate", "free", "instantiate", "free"]
