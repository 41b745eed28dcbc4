"""The master on FMUs that are not ours: every FMI 2.0 type, validate and run agreeing.

The FMUs are the hand-written C ones of ``tests/data/fmus`` (``Counter``:
Integer, Boolean, Real and String outputs, no inputs; ``Gain``: direct
feedthrough of one input of each type), compiled for the session with the
system's C compiler (``native_fmus``). The systems are hand-written
``.ssd`` files (``tests/data/ssd/counter_gain*.ssd``) and edits of them.

Expected values are computed by hand: Counter's ``counter`` is
``start_count + k`` at row ``k`` (3 + k here), ``even`` its parity,
``ramp = slope * counter`` (0.25 counter); Gain's ``y = k u`` (8 ramp =
2 counter), ``int_out = int_in + 1``, ``bool_out = not bool_in``,
``str_out = prefix + str_in``. Gain reads Counter's outputs of the same
row in Gauss-Seidel order (Counter, without feedthrough, steps first), and
of the row before in Jacobi order (at ``t0`` both read the initialization).
"""
from __future__ import annotations

import csv
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from fmpy.validation import validate_fmu

import native_fmus
from pathfollow.validate import check_fmu
from pathfollow.results import read_csv, read_csv_strings
from pathfollow.scenarios import open_target
from pathfollow.ssp.errors import SimulationError
from pathfollow.ssp.master import RunOptions, simulate

pytestmark = pytest.mark.integration

DATA = Path(__file__).resolve().parents[1] / "data" / "ssd"
PREFIX = 'count, "parity": '  # gain.prefix in counter_gain.ssd: a comma and quotes for the CSV
MODES = ("gauss-seidel", "jacobi")


@pytest.fixture(scope="session")
def native_fmus_dir(c_fmus) -> Path:
    """The folder of Counter.fmu and Gain.fmu (the session's, ``conftest.c_fmus``)."""
    return c_fmus["Counter"].parent


def _system(tmp_path: Path, fmus: Path, ssd: str = "counter_gain.ssd",
            edits: tuple[tuple[str, str], ...] = ()) -> Path:
    """Copy an SSD (edited) next to ``resources/`` with the test FMUs; return it."""
    text = (DATA / ssd).read_text()
    for old, new in edits:
        assert old in text, old
        text = text.replace(old, new)
    (tmp_path / "resources").mkdir(exist_ok=True)
    for fmu in fmus.glob("*.fmu"):
        shutil.copy(fmu, tmp_path / "resources" / fmu.name)
    path = tmp_path / ssd
    path.write_text(text)
    return path


def pathfollow(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    command = [sys.executable, "-m", "pathfollow.cli", *args, "--build-dir", str(cwd / "build")]
    return subprocess.run(command, cwd=cwd, capture_output=True, text=True, timeout=120)


def _expected(mode: str, rows: int) -> dict[str, list]:
    n = [3 + k for k in range(rows)]
    m = n if mode == "gauss-seidel" else [n[0]] + n[:-1]  # what Gain read
    parity = lambda x: "even" if x % 2 == 0 else "odd"  # noqa: E731
    return {
        "counter.counter": n,
        "counter.even": [int(x % 2 == 0) for x in n],
        "counter.ramp": [0.25 * x for x in n],
        "counter.parity": [parity(x) for x in n],
        "gain.y": [2.0 * x for x in m],
        "gain.int_out": [x + 1 for x in m],
        "gain.bool_out": [int(x % 2 == 1) for x in m],
        "gain.str_out": [PREFIX + parity(x) for x in m],
    }


# -- the fixtures themselves ------------------------------------------------------

def test_the_c_fmus_pass_fmpys_validation_and_ours(native_fmus_dir, tmp_path):
    for model in native_fmus.MODELS:
        fmu = native_fmus_dir / f"{model}.fmu"
        assert validate_fmu(str(fmu)) == []
        assert check_fmu(fmu) == []
    done = pathfollow("validate", *(str(native_fmus_dir / f"{m}.fmu")
                                    for m in native_fmus.MODELS), cwd=tmp_path)
    assert (done.returncode, done.stdout) == (0, "no problems found\n"), done.stdout


# -- a system over every type: validate and run accept it --------------------------

@pytest.mark.parametrize("mode", MODES)
def test_integer_boolean_and_string_connections_run_and_are_recorded(native_fmus_dir,
                                                                      tmp_path, mode):
    ssd = _system(tmp_path, native_fmus_dir)
    done = pathfollow("validate", str(ssd), cwd=tmp_path)
    assert (done.returncode, done.stdout) == (0, "no problems found\n"), done.stdout
    done = pathfollow("run", ssd.name, "--step-size", "0.1", "--master", mode,
                      "--output", "r.csv", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stdout == "wrote r.csv (6 rows)\n"
    expected = _expected(mode, 6)

    columns, rows = read_csv(tmp_path / "r.csv")
    assert columns == ["time", "gain.y", "gain.int_out", "gain.bool_out", "counter.counter",
                       "counter.even", "counter.ramp"]
    assert rows[:, 0].tolist() == [k * 0.1 for k in range(6)]
    for k, name in enumerate(columns[1:], 1):
        assert rows[:, k].tolist() == expected[name], name
    assert read_csv_strings(tmp_path / "r.csv") == {
        "gain.str_out": expected["gain.str_out"], "counter.parity": expected["counter.parity"]}

    # Integers and Booleans as integers, Strings always quoted
    lines = (tmp_path / "r.csv").read_text().splitlines()
    assert lines[0] == ("time,gain.y,gain.int_out,gain.bool_out,counter.counter,counter.even,"
                        "counter.ramp,gain.str_out,counter.parity")
    assert lines[1] == '0.0,6.0,4,1,3,0,0.75,"count, ""parity"": odd","odd"'
    for k, fields in enumerate(csv.reader(lines[1:])):
        for name in ("gain.int_out", "gain.bool_out", "counter.counter", "counter.even"):
            assert fields[columns.index(name)] == str(expected[name][k])
    assert lines[2].endswith(',"even"')


def test_the_master_records_the_same_through_its_api(native_fmus_dir, tmp_path):
    ssd = _system(tmp_path, native_fmus_dir)
    with open_target(str(ssd), tmp_path / "build") as target:
        result = simulate(target.system, target.fmus, RunOptions(step_size=0.1))
    assert result.error is None
    expected = _expected("gauss-seidel", 6)
    for name, values in expected.items():
        assert result.column(name).tolist() == values, name
    assert result.types == {"gain.y": "Real", "gain.int_out": "Integer",
                            "gain.bool_out": "Boolean", "gain.str_out": "String",
                            "counter.counter": "Integer", "counter.even": "Boolean",
                            "counter.ramp": "Real", "counter.parity": "String"}


# -- refused by both, in the same words -------------------------------------------

INT_IN = '<ssd:Connection startElement="counter" startConnector="counter" endElement="gain" ' \
    'endConnector="int_in"/>'
BOOL_IN = '<ssd:Connection startElement="counter" startConnector="even" endElement="gain" ' \
    'endConnector="bool_in"/>'
U = '<ssd:Connection startElement="counter" startConnector="ramp" endElement="gain" ' \
    'endConnector="u"/>'
GAIN2 = """<ssd:Component name="gain2" source="resources/Gain.fmu">
        <ssd:Connectors>
          <ssd:Connector name="u" kind="input"/>
          <ssd:Connector name="y" kind="output"/>
        </ssd:Connectors>
      </ssd:Component>
    </ssd:Elements>"""
REFUSED = {  # (ssd, edits, the one problem)
    "Integer to Real": (
        "counter_gain_mismatch.ssd", (),
        "counter_gain_mismatch.ssd:48: connection counter.counter -> gain.u: type mismatch, "
        "Integer -> Real"),
    "Boolean to Integer": (
        "counter_gain.ssd", ((INT_IN, INT_IN.replace('"counter" endElement', '"even" endElement')),
                             (BOOL_IN, "")),
        "counter_gain.ssd:50: connection counter.even -> gain.int_in: type mismatch, "
        "Boolean -> Integer"),
    "algebraic loop": (  # gain.y -> gain2.u, gain2.y -> gain.u: both with feedthrough
        "counter_gain.ssd",
        (("</ssd:Elements>", GAIN2),
         (U, U.replace('"counter" startConnector="ramp" endElement="gain"',
                       '"gain" startConnector="y" endElement="gain2"')
          + U.replace('"counter" startConnector="ramp"', '"gain2" startConnector="y"'))),
        "counter_gain.ssd: algebraic loop between components gain, gain2"),
    "a connection to the system's own connector": (
        "counter_gain.ssd",
        (('<ssd:System name="system">',
          '<ssd:System name="system"><ssd:Connectors><ssd:Connector name="ramp" '
          'kind="output"><ssc:Real/></ssd:Connector></ssd:Connectors>'),
         (U, U + '<ssd:Connection startElement="counter" startConnector="ramp" '
          'endConnector="ramp"/>')),
        "counter_gain.ssd:52: connection counter.ramp -> ramp: connections to the system's "
        "own connectors are not supported"),
}


@pytest.mark.parametrize("ssd, edits, problem", REFUSED.values(), ids=REFUSED.keys())
def test_validate_and_run_refuse_the_same_files_with_the_same_problem(native_fmus_dir,
                                                                       tmp_path, ssd, edits,
                                                                       problem):
    path = _system(tmp_path, native_fmus_dir, ssd, edits)
    done = pathfollow("validate", str(path), cwd=tmp_path)
    assert done.returncode == 1, done.stdout
    assert done.stdout.splitlines() == [problem]
    run = pathfollow("run", path.name, "--step-size", "0.1", "--output", "r.csv",
                     cwd=tmp_path)
    assert run.returncode == 2, run.stderr
    assert run.stderr == f"pathfollow: {problem}\n"
    assert not (tmp_path / "r.csv").exists()


def test_several_problems_are_all_listed_and_the_run_names_the_first(native_fmus_dir,
                                                                    tmp_path):
    path = _system(tmp_path, native_fmus_dir, edits=(
        (INT_IN, INT_IN.replace('"counter" endElement', '"even" endElement')),
        (BOOL_IN, BOOL_IN.replace('endConnector="bool_in"', 'endConnector="str_in"'))))
    done = pathfollow("validate", str(path), cwd=tmp_path)
    assert done.returncode == 1
    assert done.stdout.splitlines() == [
        "counter_gain.ssd:50: connection counter.even -> gain.int_in: type mismatch, "
        "Boolean -> Integer",
        "counter_gain.ssd:51: connection counter.even -> gain.str_in: type mismatch, "
        "Boolean -> String",
        "counter_gain.ssd:53: connection counter.parity -> gain.str_in: 'str_in' is "
        "connected more than once",
    ]
    run = pathfollow("run", path.name, "--step-size", "0.1", cwd=tmp_path)
    assert (run.returncode, run.stderr) == (
        2, f"pathfollow: {done.stdout.splitlines()[0]} (and 2 more problems)\n")


# -- a non-finite output stops the run ----------------------------------------------

@pytest.mark.parametrize("mode, t_stop, rows", [("gauss-seidel", 0.5, 5), ("jacobi", 0.6, 6)])
def test_an_output_that_becomes_infinite_stops_the_run(native_fmus_dir, tmp_path, mode,
                                                       t_stop, rows):
    # y = k * 0.25 * counter overflows once counter reaches 8 (2e308 > DBL_MAX):
    # at row 5 in Gauss-Seidel order, row 6 in Jacobi's (Gain reads a row late)
    ssd = _system(tmp_path, native_fmus_dir)
    done = pathfollow("run", ssd.name, "--step-size", "0.1", "--stop-time", "1",
                      "--master", mode, "--set", "gain.k=1e308", "--output", "r.csv",
                      cwd=tmp_path)
    assert done.returncode == 1
    assert done.stderr == (f"pathfollow: run stopped early: component 'gain': output 'y' is "
                           f"inf at t = {t_stop:g} during doStep: outputs must be finite\n")
    assert done.stdout == f"wrote r.csv ({rows} rows)\n"
    columns, table = read_csv(tmp_path / "r.csv")
    assert table.shape == (rows, len(columns))
    assert all(math.isfinite(v) for v in table.ravel())
    expected = _expected(mode, rows)
    assert table[:, columns.index("counter.counter")].tolist() == expected["counter.counter"]
    assert table[:, columns.index("gain.y")].tolist() == [
        1e308 * (0.25 * (y / 2.0)) for y in expected["gain.y"]]
    assert len(read_csv_strings(tmp_path / "r.csv")["gain.str_out"]) == rows


def test_the_api_reports_the_failure_with_the_rows_so_far(native_fmus_dir, tmp_path):
    ssd = _system(tmp_path, native_fmus_dir)
    with open_target(str(ssd), tmp_path / "build") as target:
        result = simulate(target.system, target.fmus,
                          RunOptions(step_size=0.1, overrides={("gain", "k"): "1e308"}))
    assert result.error == ("component 'gain': output 'y' is inf at t = 0.5 during doStep: "
                            "outputs must be finite")
    assert result.rows.shape[0] == 5 and result.column("time")[-1] == 0.4
    assert len(result.strings["counter.parity"]) == 5


def test_no_compiler_fails_on_ci_and_skips_elsewhere(monkeypatch):
    monkeypatch.setattr(native_fmus, "compiler", lambda: None)
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match="no C compiler"):
        native_fmus.require_compiler()
    monkeypatch.delenv("CI")
    with pytest.raises(pytest.skip.Exception, match="no C compiler"):
        native_fmus.require_compiler()
    assert os.environ.get("CI") is None


# -- an FMU ends the simulation -------------------------------------------------------

@pytest.mark.parametrize("mode", MODES)
def test_an_fmu_that_ends_the_simulation_ends_the_run_cleanly_with_its_last_row(
        native_fmus_dir, tmp_path, mode):
    """Counter's step [0.5, 0.6] stops at its end_time 0.55 and is discarded with
    fmi2Terminated: the run succeeds, its last row is at 0.55 with Counter's outputs
    there. Gain, later in the order, has not stepped; its outputs (direct
    feedthrough) are those of the inputs it holds: Counter's row 5 in both modes
    (in Gauss-Seidel it read them in step 5, in Jacobi they were set for step 6)."""
    ssd = _system(tmp_path, native_fmus_dir)
    done = pathfollow("run", ssd.name, "--step-size", "0.1", "--stop-time", "1",
                      "--master", mode, "--set", "counter.end_time=0.55",
                      "--output", "r.csv", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    note, = done.stderr.splitlines()  # one line, naming the component and the time
    assert "'counter'" in note and "0.55" in note
    columns, rows = read_csv(tmp_path / "r.csv")
    assert rows[:, 0].tolist() == [k * 0.1 for k in range(6)] + [0.55]
    expected = _expected(mode, 6)
    counter = rows[:, columns.index("counter.counter")].tolist()
    assert counter == expected["counter.counter"] + [expected["counter.counter"][-1] + 1]
    assert rows[:-1, columns.index("gain.y")].tolist() == expected["gain.y"]
    assert rows[-1, columns.index("gain.y")] == 2.0 * expected["counter.counter"][-1]
    assert read_csv_strings(tmp_path / "r.csv")["counter.parity"][-1] == "odd"  # 9


def test_the_api_reports_who_ended_the_simulation_and_when(native_fmus_dir, tmp_path):
    from pathfollow.ssp.master import Termination

    ssd = _system(tmp_path, native_fmus_dir)
    with open_target(str(ssd), tmp_path / "build") as target:
        ended = simulate(target.system, target.fmus,
                         RunOptions(step_size=0.1, stop_time=1.0,
                                    overrides={("counter", "end_time"): "0.3"}))
        whole = simulate(target.system, target.fmus, RunOptions(step_size=0.1, stop_time=1.0))
    assert ended.error is None and ended.termination == Termination("counter", 0.3)
    assert ended.column("time").tolist() == [0.0, 0.1, 0.2, 0.3]  # the step to 0.4 ended at 0.3
    assert whole.error is None and whole.termination is None and len(whole.rows) == 11
    assert not [r for r in ended.log if r.status in ("error", "fatal")]


# -- outputs that declare no dependencies ------------------------------------------

def _without_dependencies(fmu: Path, out: Path) -> Path:
    """``fmu`` with every output's ``dependencies`` attribute removed."""
    import re
    import zipfile

    with zipfile.ZipFile(fmu) as source, zipfile.ZipFile(out, "w") as target:
        for item in source.infolist():
            data = source.read(item)
            if item.filename == "modelDescription.xml":
                text, n = re.subn(r'(<Unknown index="\d+") dependencies="[^"]*"', r"\1",
                                  data.decode())
                assert n > 0
                data = text.encode()
            target.writestr(item, data)
    return out


def test_outputs_without_dependencies_are_legal_and_validate_and_run_agree(native_fmus_dir,
                                                                           tmp_path):
    """FMI 2.0: an output that lists no dependencies depends on every input. Counter has
    no inputs, so there is nothing to say; Gain has inputs, so it is a note; validate
    passes both and run runs them (Gain still after Counter)."""
    stripped = tmp_path / "stripped"
    stripped.mkdir()
    for model in ("Counter", "Gain"):
        _without_dependencies(native_fmus_dir / f"{model}.fmu", stripped / f"{model}.fmu")
    done = pathfollow("validate", str(stripped / "Counter.fmu"), cwd=tmp_path)
    assert (done.returncode, done.stdout) == (0, "no problems found\n"), done.stdout
    done = pathfollow("validate", str(stripped / "Gain.fmu"), cwd=tmp_path)
    assert done.returncode == 0, done.stdout
    lines = done.stdout.splitlines()
    assert lines[-1] == "no problems found"
    assert len(lines) - 1 == 4 and all("note" in line for line in lines[:-1])  # four outputs

    (tmp_path / "sys").mkdir()
    ssd = _system(tmp_path / "sys", stripped)
    assert pathfollow("validate", str(ssd), cwd=tmp_path).returncode == 0
    done = pathfollow("run", str(ssd), "--step-size", "0.1", "--output", "r.csv", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    columns, rows = read_csv(tmp_path / "r.csv")
    expected = _expected("gauss-seidel", 6)
    assert rows[:, columns.index("gain.y")].tolist() == expected["gain.y"]


# -- an FMU that refuses to be instantiated -------------------------------------------

def _with_guid(fmu: Path, out: Path, guid: str) -> Path:
    """``fmu`` with another GUID in its model description than its library checks."""
    import re
    import zipfile

    with zipfile.ZipFile(fmu) as source, zipfile.ZipFile(out, "w") as target:
        for item in source.infolist():
            data = source.read(item)
            if item.filename == "modelDescription.xml":
                text, n = re.subn(r'guid="[^"]*"', f'guid="{guid}"', data.decode())
                assert n == 1
                data = text.encode()
            target.writestr(item, data)
    return out


def test_an_fmu_that_returns_no_instance_stops_the_run_naming_it(native_fmus_dir, tmp_path):
    """fmi2Instantiate returns NULL (Gain's library checks the GUID it is given): the API
    raises SimulationError naming the component, with the FMU's own message; the command
    line says so in one line, exit 1, and writes no result."""
    ssd = _system(tmp_path, native_fmus_dir)
    _with_guid(native_fmus_dir / "Gain.fmu", tmp_path / "resources" / "Gain.fmu",
               "{00000000-0000-0000-0000-000000000000}")
    with open_target(str(ssd), tmp_path / "build") as target:
        with pytest.raises(SimulationError) as info:
            simulate(target.system, target.fmus, RunOptions(step_size=0.1))
    assert (info.value.component, info.value.time) == ("gain", 0.0)
    assert "{00000000-0000-0000-0000-000000000000}" in str(info.value)  # Gain's own message
    done = pathfollow("run", ssd.name, "--step-size", "0.1", "--output", "r.csv",
                      cwd=tmp_path)
    assert done.returncode == 1 and "Traceback" not in done.stderr, done.stderr
    echoed, last = done.stderr.splitlines()  # the FMU's error as logged, then the run's line
    assert echoed.startswith("[error] fmi2Instantiate") and last.startswith("pathfollow: ")
    assert "'gain'" in last and "fmi2Instantiate" in last, last
    assert not (tmp_path / "r.csv").exists()
