"""The pythonfmu adapters in-process: model description, stepping, logging.

The slave classes of the generated FMU scripts (``fmus.build.fmu_script``)
are executed from their text and instantiated directly, the way pythonfmu's own ``tests/test_fmi2slave.py``
does; no FMU is built.
"""
from __future__ import annotations

import math

import pytest
from pythonfmu.enums import Fmi2Status

from pathfollow.controllers.tfl import UnicycleTFL as UnicycleLaw
from pathfollow.fmus.adapter import escape_log
from pathfollow.fmus.build import fmu_script
from pathfollow.plants import TRAILER, step_held

def load_slave(model: str):
    """The slave class of ``model``'s FMU script, run against the installed package."""
    namespace: dict = {"__name__": f"_test_adapter_{model}"}
    exec(compile(fmu_script(model, "pathfollow"), f"<{model} script>", "exec"), namespace)
    return namespace[model]


Unicycle = load_slave("Unicycle")
Trailer = load_slave("Trailer")
UnicycleTFL = load_slave("UnicycleTFL")


def make(cls):
    return cls(instance_name="t", resources="/tmp")


def refs(slave):
    return {v.name: vr for vr, v in slave.vars.items()}


def get(slave, *names):
    r = refs(slave)
    return slave.get_real([r[n] for n in names])


def set_reals(slave, **values):
    r = refs(slave)
    slave.set_real([r[n] for n in values], list(values.values()))


def describe(slave):
    """(variables by 1-based index, Outputs, InitialUnknowns) of to_xml()."""
    root = slave.to_xml()
    variables = {i + 1: v for i, v in enumerate(root.find("ModelVariables"))}
    structure = root.find("ModelStructure")

    def unknowns(tag):
        node = structure.find(tag)
        assert node is not None, tag
        return [(int(u.get("index")), u.get("dependencies")) for u in node]
    return variables, unknowns("Outputs"), unknowns("InitialUnknowns")


def names_of(variables, dependencies):
    assert dependencies is not None  # absent would mean "depends on everything"
    return {variables[int(i)].get("name") for i in dependencies.split()}


def messages(slave):
    return [(m.status, m.msg) for m in slave._get_log_queue()]


# ---------------------------------------------------------------------------
# model description
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("cls, names", [
    (Unicycle, ["x", "y", "theta", "px", "py"]),
    (Trailer, ["x", "y", "theta", "phi", "theta_trailer", "px", "py"]),
    (UnicycleTFL, ["v", "omega", "xi1", "xi2", "margin"]),
], ids=lambda c: getattr(c, "__name__", None))
def test_model_structure_lists_every_output(cls, names):
    slave = make(cls)
    variables, outputs, initial = describe(slave)
    output_indices = [i for i, v in variables.items() if v.get("causality") == "output"]
    # Unknown indices are 1-based positions in ModelVariables, in order.
    assert [variables[i].get("name") for i, _ in outputs] == names
    assert [i for i, _ in outputs] == output_indices
    assert [i for i, _ in initial] == output_indices  # ordered, complete, nothing else
    for i in output_indices:
        assert variables[i].get("initial") == "calculated"
        assert variables[i].get("variability") == "continuous"


@pytest.mark.parametrize("cls", [Unicycle, Trailer], ids=lambda c: c.__name__)
def test_plant_outputs_do_not_depend_on_inputs(cls):
    variables, outputs, _ = describe(make(cls))
    assert all(deps == "" for _, deps in outputs)


def test_controller_outputs_depend_on_its_inputs():
    variables, outputs, initial = describe(make(UnicycleTFL))
    inputs = {v.get("name") for v in variables.values() if v.get("causality") == "input"}
    assert inputs == {"x", "y", "theta"}
    parameters = {v.get("name") for v in variables.values() if v.get("causality") == "parameter"}
    for _, deps in outputs:
        assert names_of(variables, deps) == inputs
    for _, deps in initial:
        assert names_of(variables, deps) == inputs | parameters


def test_unicycle_initial_unknowns():
    variables, _, initial = describe(make(Unicycle))
    deps = {variables[i].get("name"): names_of(variables, d) for i, d in initial}
    assert deps == {"x": {"x0"}, "y": {"y0"}, "theta": {"theta0"},
                    "px": {"x0"}, "py": {"y0"}}


def test_trailer_initial_unknowns():
    variables, _, initial = describe(make(Trailer))
    deps = {variables[i].get("name"): names_of(variables, d) for i, d in initial}
    assert deps["px"] == {"x0", "theta_trailer0", "hitch_length"}
    assert deps["py"] == {"y0", "theta_trailer0", "hitch_length"}
    assert deps["theta_trailer"] == {"theta_trailer0"}
    assert deps["phi"] == {"phi0"}


# ---------------------------------------------------------------------------
# plant slave
# ---------------------------------------------------------------------------
STATE_NAMES = ("x", "y", "theta", "phi", "theta_trailer")


def test_plant_initial_state_and_steps():
    slave = make(Trailer)
    initial = {"x0": 0.3, "y0": -0.2, "theta0": 0.4, "phi0": 0.1, "theta_trailer0": 0.9}
    params = {"wheelbase": 0.8, "hitch_length": 0.6}
    set_reals(slave, **initial, **params)
    x0 = [initial[f"{s}0"] for s in STATE_NAMES]
    out0 = list(TRAILER.output(x0, params))
    assert get(slave, *STATE_NAMES, "px", "py") == [*x0, *out0]  # in initialization mode
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    assert get(slave, *STATE_NAMES, "px", "py") == [*x0, *out0]
    u = [0.9, -0.2]
    set_reals(slave, v=u[0], omega=u[1])
    assert get(slave, *STATE_NAMES) == x0  # inputs act only through do_step
    x, h = x0, 0.05
    for k in range(5):
        assert slave.do_step(k * h, h) is True
        x = step_held(TRAILER, k * h, x, u, params, h)
        assert get(slave, *STATE_NAMES) == x
        assert get(slave, "px", "py") == list(TRAILER.output(x, params))
    assert x != x0
    assert not [m for m in messages(slave) if m[0] != Fmi2Status.ok]


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_plant_non_finite_input_fails_the_step(bad):
    slave = make(Unicycle)
    set_reals(slave, x0=1.0, y0=2.0, theta0=0.5)
    slave.exit_initialization_mode()
    set_reals(slave, v=1.0, omega=bad)
    assert slave.do_step(0.0, 0.1) is False
    assert get(slave, "x", "y", "theta") == [1.0, 2.0, 0.5]  # state kept
    errors = [msg for status, msg in messages(slave) if status == Fmi2Status.error]
    assert len(errors) == 1
    assert errors[0].startswith("t: ") and "non-finite input" in errors[0]
    assert "omega" in errors[0] and "t = 0" in errors[0]
    assert slave._get_log_queue() is slave.log_queue


def test_plant_invalid_parameter_fails_the_first_step():
    """No exception at exitInitializationMode (it would be fmi2Fatal): the
    reason is logged and every step is refused (fmi2Discard)."""
    slave = make(Trailer)
    set_reals(slave, hitch_length=0.0)
    slave.exit_initialization_mode()
    errors = [msg for status, msg in messages(slave) if status == Fmi2Status.error]
    assert len(errors) == 1 and "hitch_length" in errors[0]
    assert slave.do_step(0.0, 0.1) is False
    assert "hitch_length" in messages(slave)[-1][1]


def test_plant_instances_are_independent():
    a, b = make(Unicycle), make(Unicycle)
    set_reals(a, x0=5.0)
    a.exit_initialization_mode()
    b.exit_initialization_mode()
    set_reals(a, v=1.0)
    assert a.do_step(0.0, 1.0) and b.do_step(0.0, 1.0)
    assert get(a, "x") == [6.0] and get(b, "x") == [0.0]


# ---------------------------------------------------------------------------
# controller slave
# ---------------------------------------------------------------------------
OUTPUTS = ("v", "omega", "xi1", "xi2", "margin")


def test_controller_feedthrough():
    slave = make(UnicycleTFL)
    law = UnicycleLaw({})
    slave.setup_experiment(0.0, None, None)
    slave.enter_initialization_mode()
    set_reals(slave, x=1.1, y=0.2, theta=1.0)
    assert get(slave, *OUTPUTS) == list(law.evaluate(0.0, [1.1, 0.2, 1.0]).values)
    slave.exit_initialization_mode()
    before = get(slave, *OUTPUTS)
    set_reals(slave, theta=1.4)  # no do_step in between: direct feedthrough
    after = get(slave, *OUTPUTS)
    assert after == list(law.evaluate(0.0, [1.1, 0.2, 1.4]).values)
    assert after[1] != before[1] and after[3] != before[3]
    assert after[2] == before[2]  # xi1 = alpha does not depend on the heading
    assert slave.do_step(0.0, 0.1) is True
    assert get(slave, *OUTPUTS) == after  # time invariant law, same inputs


def test_controller_parameters_reach_the_law():
    slave = make(UnicycleTFL)
    r = refs(slave)
    slave.set_real([r["v_nominal"], r["k1"]], [0.5, -2.0])
    slave.set_string([r["path_implicit"]], ["x**2 + y**2 - 1"])
    slave.exit_initialization_mode()
    set_reals(slave, x=0.9, y=0.1, theta=2.0)
    law = UnicycleLaw({"v_nominal": 0.5, "k1": -2.0})
    assert get(slave, *OUTPUTS) == list(law.evaluate(0.0, [0.9, 0.1, 2.0]).values)
    assert get(slave, "v") == [0.5]


def test_controller_invalid_expression_fails_the_first_step():
    """Logged once (not once per getter), no exception, first step refused;
    a corrected parameter clears the failure."""
    slave = make(UnicycleTFL)
    r = refs(slave)
    slave.set_string([r["path_y"]], ["__import__('os')"])
    slave.exit_initialization_mode()
    for _ in range(3):
        get(slave, "omega")
    errors = [msg for status, msg in messages(slave) if status == Fmi2Status.error]
    assert len(errors) == 1 and "path_y" in errors[0]
    assert slave.do_step(0.0, 0.1) is False
    slave.set_string([r["path_y"]], ["sin(l)"])
    assert slave.do_step(0.1, 0.1) is False  # a refused step did not advance the time ...
    assert slave.do_step(0.0, 0.1) is True   # ... the retry of its point goes on


def test_controller_warning_is_logged_once():
    slave = make(UnicycleTFL)
    r = refs(slave)
    slave.set_string([r["path_x"], r["path_y"], r["path_implicit"]], ["l", "l", "y - x"])
    slave.set_real([r["path_l0"], r["path_l1"]], [-10.0, 40.0])
    slave.set_boolean([r["path_closed"]], [False])
    set_reals(slave, x=2.0, y=-1.0, theta=3 * math.pi / 4)
    slave.exit_initialization_mode()
    assert abs(get(slave, "omega")[0]) == 10.0
    assert slave.do_step(0.0, 0.1) is True
    warnings = [msg for status, msg in messages(slave) if status == Fmi2Status.warning]
    assert len(warnings) == 1 and "margin" in warnings[0]


# ---------------------------------------------------------------------------
# log text
# ---------------------------------------------------------------------------
def test_escape_log():
    assert escape_log("100% done") == "100%% done"
    assert escape_log("%s%n%%") == "%%s%%n%%%%"
    assert escape_log("line one\nline two\r\n\tend  ") == "line one line two end"
    assert escape_log(ValueError("a\nb")) == "a b"


def test_controller_log_escapes_user_text():
    slave = make(UnicycleTFL)
    slave.set_string([refs(slave)["path_x"]], ["cos(l) %s%n"])
    slave.exit_initialization_mode()
    assert slave.do_step(0.0, 0.1) is False
    logged = [msg for _, msg in messages(slave)]
    assert logged and any("%%" in msg for msg in logged)
    for msg in logged:
        assert "%" not in msg.replace("%%", ""), msg  # no lone conversion left
        assert "\n" not in msg


# ---------------------------------------------------------------------------
# nothing raises out of the adapters (pythonfmu: an exception is fmi2Fatal)
# ---------------------------------------------------------------------------
def errors(slave):
    return [msg for status, msg in messages(slave) if status == Fmi2Status.error]


def test_law_that_cannot_be_imported_fails_the_first_step():
    """ImportError while the law is built (python-control absent for an
    ``*_lqr`` design, say): exitInitializationMode and the getters return,
    the first step is refused, the failure is in the log."""
    class Unbuildable(UnicycleLaw):
        def __init__(self, params):
            raise ModuleNotFoundError("No module named 'control'")

    slave = make(UnicycleTFL)
    slave.law = Unbuildable
    slave.exit_initialization_mode()
    assert len(errors(slave)) == 1
    get(slave, *OUTPUTS)                      # no exception from a getter either
    assert slave.do_step(0.0, 0.1) is False
    assert slave.do_step(0.0, 0.1) is False   # and again: reported every step
    assert len(errors(slave)) == 3


def test_law_that_raises_while_evaluating_fails_the_step():
    class Broken(UnicycleLaw):
        calls = 0

        def evaluate(self, t, y, z=(), **sampling):
            Broken.calls += 1
            if Broken.calls > 1:
                raise TypeError("unexpected")
            return super().evaluate(t, y, z, **sampling)

    slave = make(UnicycleTFL)
    slave.law = Broken
    set_reals(slave, x=1.1, y=0.2, theta=1.0)
    slave.exit_initialization_mode()
    before = get(slave, *OUTPUTS)
    assert slave.do_step(0.0, 0.1) is False
    assert get(slave, *OUTPUTS) == before     # last finite outputs kept
    assert errors(slave)


def test_plant_integration_that_raises_fails_the_step(monkeypatch):
    import pathfollow.fmus.adapter as adapter

    def broken(*args, **kwargs):
        raise RuntimeError("unexpected")

    slave = make(Unicycle)
    slave.exit_initialization_mode()
    monkeypatch.setattr(adapter, "step_held", broken)
    assert slave.do_step(0.0, 0.1) is False
    assert errors(slave)
    monkeypatch.undo()
    assert slave.do_step(0.0, 0.1) is True    # the refused step changed nothing


def test_plant_getters_never_raise_on_bad_start_values():
    slave = make(Trailer)
    set_reals(slave, theta_trailer0=math.inf)  # cos(inf) raises in the output map
    assert all(math.isnan(v) for v in get(slave, "px", "py"))
    slave.exit_initialization_mode()
    assert any("theta_trailer0" in e for e in errors(slave))
    assert slave.do_step(0.0, 0.1) is False


def test_setup_experiment_sets_the_first_communication_point():
    slave = make(UnicycleTFL)
    set_reals(slave, x=1.1, y=0.2, theta=1.0)
    slave.setup_experiment(2.0, None, None)
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    assert slave.do_step(0.0, 0.1) is False
    assert slave.do_step(2.0, 0.1) is True
    assert slave.do_step(2.1, 0.1) is True


def test_numerical_warnings_go_to_the_fmu_log_once_not_to_python(recwarn):
    """numpy's warnings would print the path of the FMU's temporary copy of our
    sources; the adapter logs them (fmi2Warning), once per message."""
    import warnings

    class Noisy(UnicycleLaw):
        def evaluate(self, t, y, z=(), **sampling):
            warnings.warn("overflow encountered in exp", RuntimeWarning)
            return super().evaluate(t, y, z, **sampling)

    slave = make(UnicycleTFL)
    slave.law = Noisy
    set_reals(slave, x=1.1, y=0.2, theta=1.0)
    slave.exit_initialization_mode()
    for k in range(3):
        assert slave.do_step(0.1 * k, 0.1) is True
    logged = [m for m in messages(slave) if "overflow encountered in exp" in m[1]]
    assert len(logged) == 1 and logged[0][0] == Fmi2Status.warning
    assert len(recwarn) == 0
