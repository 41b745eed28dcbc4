"""FMUs in a process without Python: the minimal C host.

``tests/data/c_host/host.c`` is compiled with the system's C compiler and
runs the hand-written C test FMUs of ``tests/data/fmus`` (``native_fmus``) in
a subprocess with a clean environment; :mod:`c_host` resolves the variable
names and parses what it prints. Only exit codes, ``CHECK`` lines, numbers
and log *statuses* are asserted, never log text.

Expected values, from ``counter.c`` and ``gain.c``: Counter's
``ramp = slope * (start_count + steps taken)``, Gain's ``y = k u``; with
``start_count = 3`` and ``slope = 0.25`` every value is a multiple of 0.25
(exact). In the Gauss-Seidel loop a component stepped after its source reads
the source's output of the same row, one stepped before it the output of
the row before.
"""
from __future__ import annotations

import dataclasses
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import c_host
from c_host import DISCARD, ERROR, EXIT_FAILED, EXIT_LOAD, EXIT_USAGE, Check
from pathfollow.scenarios import open_target
from pathfollow.ssp.master import RunOptions, simulate

pytestmark = pytest.mark.integration

SSD = Path(__file__).resolve().parents[1] / "data" / "ssd" / "counter_gain.ssd"
PARAMETERS = {"counter.start_count": 3, "counter.slope": 0.25, "gain.k": 2.0}
REFUSED = (DISCARD, ERROR)

LIFECYCLE = ["instantiate_a", "step_before_initialization", "step_in_initialization_mode",
             "get_real_bad_vr", "set_real_bad_vr", "initialize_a", "instantiate_b",
             "initialize_b", "interleaved_steps", "instances_independent", "terminate_a",
             "step_after_terminate", "reset_a", "step_after_reset", "initialize_after_reset",
             "steps_after_reset", "reset_matches_fresh_instance", "invalid_parameter",
             "invalid_then_reset", "nan_set_real", "nan_input_step", "nan_step_time",
             "nan_recovers", "terminate", "free_instances"]
NAN_CHECKS = ["nan_set_real", "nan_input_step", "nan_step_time", "nan_recovers"]
INVALID_CHECKS = ["invalid_parameter", "invalid_then_reset"]


@pytest.fixture(scope="session")
def host(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The C host, compiled once per session (-Wall -Wextra -Werror)."""
    return c_host.build_host(tmp_path_factory.mktemp("c-host"))


@pytest.fixture(scope="session")
def test_fmus(c_fmus) -> dict[str, Path]:
    """Counter.fmu and Gain.fmu (the session's, ``conftest.c_fmus``)."""
    return c_fmus


@pytest.fixture(scope="session")
def counter(test_fmus, tmp_path_factory) -> c_host.UnpackedFmu:
    return c_host.unpack(test_fmus["Counter"], tmp_path_factory.mktemp("unpacked"), "counter")


@pytest.fixture(scope="session")
def gain(test_fmus, tmp_path_factory) -> c_host.UnpackedFmu:
    return c_host.unpack(test_fmus["Gain"], tmp_path_factory.mktemp("unpacked"), "gain")


def ramp(rows: int) -> np.ndarray:
    return 0.25 * (3 + np.arange(rows))


# -- the host itself ----------------------------------------------------------------

def test_the_host_compiles_without_warnings_unoptimized_and_pedantic(tmp_path):
    flags = ("-std=c99", "-O0", "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wshadow")
    assert c_host.build_host(tmp_path, flags=flags).is_file()


def test_no_libpython_is_linked_to_the_host_or_the_fmus(host, counter, gain):
    ldd = shutil.which("ldd")
    if ldd is None:
        pytest.skip("no ldd")
    for binary in (host, *(f.directory / "binaries" for f in (counter, gain))):
        for path in ([binary] if binary.is_file() else sorted(binary.rglob("*.so"))):
            done = subprocess.run([ldd, str(path)], capture_output=True, text=True,
                                  env=c_host.clean_environment())
            assert done.returncode == 0, done.stderr
            assert "python" not in done.stdout.lower(), done.stdout


def test_usage_errors_exit_2(host, counter):
    fmu = counter.fmu_args()
    for args in ([], ["simulate"], ["loop"], ["loop", *fmu],              # no mode, no --step
                 ["loop", *fmu, "--step", "0.1", "--stop", "1", "--bogus", "1"],
                 ["loop", *fmu, "--step", "0", "--stop", "1"],
                 ["loop", *fmu, "--step", "0.1", "--stop", "1", "--output", "counter.x"],
                 ["loop", *fmu, "--step", "0.1", "--stop", "1", "--output", "other.4"],
                 ["loop", *fmu, "--step", "0.1", "--stop", "1", "--set", "counter.1=half"],
                 ["loop", *fmu, *fmu, "--step", "0.1", "--stop", "1"],  # a name twice
                 ["lifecycle", *fmu, "--output", "counter.4"],          # no --parameter
                 ["matrix", *fmu, "--output", "counter.4", "--bad-vr", "9"]):  # no --input
        done = c_host.run_host(host, args)
        assert done.returncode == EXIT_USAGE, (args, done.stderr)
        assert done.stdout == ""


def test_load_errors_exit_3(host, counter, tmp_path):
    fmu = counter.fmu_args()                 # --fmu NAME DIR MODEL_IDENTIFIER GUID
    no_folder = fmu[:2] + [str(tmp_path / "missing")] + fmu[3:]
    no_library = fmu[:3] + ["Gain"] + fmu[4:]   # no Gain.so in Counter's folder
    for args in (no_folder, no_library):
        done = c_host.run_host(host, ["loop", *args, "--step", "0.1", "--stop", "1"])
        assert done.returncode == EXIT_LOAD, done.stderr
        assert done.stdout == ""


# -- the Gauss-Seidel loop ----------------------------------------------------------

def test_counter_feeds_gain_in_the_same_row(host, counter, gain):
    result = c_host.run_loop(host, [counter, gain], {"counter.ramp": "gain.u"}, PARAMETERS,
                             step_size=0.1, stop_time=0.5)
    assert result.time.tolist() == [k * 0.1 for k in range(6)]
    assert list(result.columns) == ["counter.ramp", "gain.y"]
    assert result.columns["counter.ramp"].tolist() == ramp(6).tolist()
    assert result.columns["gain.y"].tolist() == (2 * ramp(6)).tolist()
    assert [line.status for line in c_host.log_lines(result.stderr)] == [0, 0]  # instantiated


def test_the_last_step_is_shortened_to_end_at_the_stop_time(host, counter, gain):
    result = c_host.run_loop(host, [counter, gain], {"counter.ramp": "gain.u"}, PARAMETERS,
                             step_size=0.1, stop_time=0.45, outputs=["gain.y"])
    assert result.time.tolist() == [0.0, 0.1, 0.2, 0.30000000000000004, 0.4, 0.45]
    assert result.columns["gain.y"].tolist() == (2 * ramp(6)).tolist()   # 5 steps counted


def test_a_component_stepped_first_reads_the_row_before(host, counter, gain):
    result = c_host.run_loop(host, [gain, counter], [("counter.ramp", "gain.u")], PARAMETERS,
                             step_size=0.1, stop_time=0.5)
    r = ramp(6)
    assert result.columns["counter.ramp"].tolist() == r.tolist()
    assert result.columns["gain.y"].tolist() == (2 * np.r_[r[0], r[:-1]]).tolist()


def test_two_instances_of_one_library_in_a_chain(host, counter, gain):
    """gain and gain2 share Gain.so (one dlopen), each with its own k."""
    gain2 = dataclasses.replace(gain, name="gain2")
    result = c_host.run_loop(host, [counter, gain, gain2],
                             {"counter.ramp": "gain.u", "gain.y": "gain2.u"},
                             {**PARAMETERS, "gain2.k": -3.0}, step_size=0.25, stop_time=1.0,
                             start_time=0.5, maps=True)
    assert result.time.tolist() == [0.5, 0.75, 1.0]
    assert result.columns["gain.y"].tolist() == (2 * ramp(3)).tolist()
    assert result.columns["gain2.y"].tolist() == (-6 * ramp(3)).tolist()
    assert result.maps.fmu > 0


def test_the_host_agrees_with_our_master_bit_for_bit(host, counter, gain, test_fmus, tmp_path):
    """counter_gain.ssd through ssp/master.py and the same system through the host."""
    (tmp_path / "resources").mkdir()
    for fmu in test_fmus.values():
        shutil.copy(fmu, tmp_path / "resources" / fmu.name)
    shutil.copy(SSD, tmp_path / SSD.name)
    with open_target(str(tmp_path / SSD.name), tmp_path / "build") as target:
        master = simulate(target.system, target.fmus, RunOptions(step_size=0.1, stop_time=0.45))
    assert master.error is None
    result = c_host.run_loop(host, [counter, gain], {"counter.ramp": "gain.u"},
                             {"counter.start_count": 3, "counter.slope": 0.25, "gain.k": 8.0},
                             step_size=0.1, stop_time=0.45)
    assert result.time.tobytes() == master.column("time").tobytes()
    for name in ("counter.ramp", "gain.y"):
        assert result.columns[name].tobytes() == master.column(name).tobytes(), name


def test_no_python_is_mapped_into_the_host(host, counter, gain):
    result = c_host.run_loop(host, [counter, gain], {"counter.ramp": "gain.u"}, PARAMETERS,
                             step_size=0.1, stop_time=0.2, maps=True)
    maps = result.maps
    assert maps.lines > 0 and maps.fmu >= 2        # the report sees the FMU libraries ...
    assert (maps.python, maps.python_lines) == (0, [])  # ... and no Python at all


def test_a_refused_call_fails_the_loop_with_the_fmus_error_logged(host, counter, gain):
    """Setting an output is refused (fmi2Error): exit 1, nothing on stdout."""
    args, _ = c_host.loop_args([counter, gain], {"counter.ramp": "gain.u"}, PARAMETERS, 0.1, 0.5)
    args += ["--set", f"{gain.ref('y')}=1.0"]
    done = c_host.run_host(host, args)
    assert done.returncode == EXIT_FAILED
    assert done.stdout == ""
    assert [(line.instance, line.status) for line in c_host.log_lines(done.stderr)
            if line.status >= ERROR] == [("gain", ERROR)]


def test_the_wrong_guid_is_refused_at_instantiation(host, counter):
    args, _ = c_host.loop_args([counter], {}, {}, 0.1, 0.5)
    args[args.index(counter.description.guid)] = "{not-the-guid}"
    done = c_host.run_host(host, args)
    assert done.returncode == EXIT_FAILED
    assert [(line.instance, line.status) for line in c_host.log_lines(done.stderr)] == \
        [("counter", ERROR)]


# -- the lifecycle checks -------------------------------------------------------------

def test_counter_lifecycle(host, counter):
    """No inputs: the NaN checks are skipped, every other one behaves."""
    result = c_host.run_lifecycle(host, counter, None, "slope", maps=True)
    assert result.returncode == 0, result.stdout
    assert list(result.checks) == [c for c in LIFECYCLE if c not in NAN_CHECKS + INVALID_CHECKS]
    assert result.failed() == {}
    assert result.skipped == {**dict.fromkeys(INVALID_CHECKS, "no-invalid"),
                              **dict.fromkeys(NAN_CHECKS, "no-input")}
    for name in ("step_before_initialization", "step_in_initialization_mode",
                 "step_after_terminate", "step_after_reset"):
        assert result.checks[name].status in REFUSED, name
    assert result.checks["get_real_bad_vr"] == result.checks["set_real_bad_vr"] == (ERROR, True)
    assert result.maps.python == 0 and result.maps.fmu > 0


def test_gain_lifecycle_flags_the_nan_it_lets_through(host, gain):
    """Gain computes k * NaN and steps on: unlike our Python FMUs it does not
    refuse a NaN input, and that is the one check that fails (exit 1)."""
    result = c_host.run_lifecycle(host, gain, "u", "k", parameter_values=(1.5, 2.0),
                                  input_value=0.5)
    skipped = ["nan_step_time", "nan_recovers"]
    assert list(result.checks) == [c for c in LIFECYCLE if c not in skipped + INVALID_CHECKS]
    assert result.failed() == {"nan_input_step": Check(0, False)}
    assert result.checks["nan_set_real"] == (0, True)
    assert result.skipped == {**dict.fromkeys(INVALID_CHECKS, "no-invalid"),
                              **dict.fromkeys(skipped, "nan-step-not-refused")}
    assert result.returncode == EXIT_FAILED


def test_equal_parameters_fail_the_independence_check(host, gain):
    """The comparison has teeth: with P1 = P2 the two instances agree."""
    result = c_host.run_lifecycle(host, gain, None, "k", parameter_values=(2.0, 2.0))
    assert result.failed() == {"instances_independent": Check(0, False)}
    assert result.checks["reset_matches_fresh_instance"].ok
    assert result.returncode == EXIT_FAILED


def test_a_guid_mismatch_fails_the_first_check_and_ends_the_run(host, counter):
    args = c_host.lifecycle_args(counter, None, "slope")
    args[args.index(counter.description.guid)] = "{not-the-guid}"
    done = c_host.run_host(host, args)
    assert done.returncode == EXIT_FAILED
    assert done.stdout.splitlines() == ["CHECK instantiate_a status=3 ok=0"]


# -- the matrix -------------------------------------------------------------------------

def test_the_matrix_names_the_call_that_kept_it_from_a_state(host, gain):
    """Gain steps with a NaN input (fmi2OK), so stepFailed is not reached; the other states
    are, and every function is called in each of them."""
    result = c_host.run_matrix(host, gain, "u", input_value=0.5)
    assert result.returncode == 0
    assert result.unreached == {"stepFailed": ("fmi2DoStep", 0)}
    functions = result.functions()
    assert len(functions) == 30 and "fmi2DoStep" in functions
    assert set(result.cells) == {(state, f) for state in c_host.STATES
                                 for f in functions if state != "stepFailed"}
    assert result.cells["stepComplete", "fmi2DoStep"].status == 0
    assert result.cells["stepComplete", "fmi2GetFMUstate"] == (ERROR, "stepComplete", ERROR)
