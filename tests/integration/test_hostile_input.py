"""A catalogue of hostile input: what a hostile user tried, and the one line each now gets.

Every case runs the command as a subprocess, as a user would (a traceback
would show), with its own TMPDIR, and checks the structured outcome: the
exit status, one line on stderr naming the file, element or parameter, no
traceback, nothing lost or overwritten, no temporary folder left behind.
Before this work: devices and links were replaced by regular files, bad
FMU files and plot names crashed with tracebacks, interrupts lost the rows,
steps below the time resolution ran collapsed, ``1_0`` read as 10, a
``--set`` on a connected input was silently overwritten, and a duplicate
component name was reported as an unknown parameter.
"""
from __future__ import annotations

import os
import re
import signal
import stat
import subprocess
import sys
import threading
import time
import zipfile
from pathlib import Path

import numpy as np
import psutil
import pytest

from pathfollow.results import read_csv
from pathfollow.scenarios import SCENARIO_DIR
from support import one_line, place  # noqa: F401 - place is a fixture

pytestmark = pytest.mark.integration

LINE = "unicycle_tfl_line"
SHORT = ["--stop-time", "0.05"]


def pathfollow(*args: str, cwd: Path, fmu_dir: Path, tmp: Path,
               **popen) -> subprocess.CompletedProcess:
    command = [sys.executable, "-m", "pathfollow.cli", *args]
    if args and args[0] in ("run", "pack", "validate"):
        command += ["--build-dir", str(fmu_dir)]
    env = dict(os.environ, TMPDIR=str(tmp))
    return subprocess.run(command, cwd=cwd, capture_output=True, text=True, timeout=300,
                          env=env, **popen)


def test_a_symlink_is_followed_never_replaced(place, fmu_dir):
    work, scratch = place
    target = work / "real.csv"
    (work / "link.csv").symlink_to(target)
    done = pathfollow("run", LINE, *SHORT, "--output", "link.csv", cwd=work, fmu_dir=fmu_dir,
                      tmp=scratch)
    assert done.returncode == 0, done.stderr
    assert (work / "link.csv").is_symlink()
    assert read_csv(target)[1].shape[0] == 6
    done = pathfollow("pack", LINE, "--output", "link.csv", cwd=work, fmu_dir=fmu_dir,
                      tmp=scratch)
    assert done.returncode == 0 and (work / "link.csv").is_symlink()
    assert zipfile.is_zipfile(target)


def test_a_fifo_is_written_through(place, fmu_dir):
    work, scratch = place
    fifo = work / "pipe"
    os.mkfifo(fifo)
    received: list[bytes] = []
    reader = threading.Thread(target=lambda: received.append(fifo.read_bytes()))
    reader.start()
    time.sleep(0.2)
    done = pathfollow("run", LINE, *SHORT, "--output", str(fifo), cwd=work, fmu_dir=fmu_dir,
                      tmp=scratch)
    reader.join(60)
    assert done.returncode == 0, done.stderr
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)               # still a FIFO
    assert received[0].decode().count("\n") == 7              # header + 6 rows


def test_a_fifo_nobody_reads_is_refused_not_waited_for(place, fmu_dir):
    work, scratch = place
    os.mkfifo(work / "pipe")
    done = pathfollow("run", LINE, *SHORT, "--output", "pipe", cwd=work, fmu_dir=fmu_dir,
                      tmp=scratch)
    one_line(done, 2, r"pipe")
    assert stat.S_ISFIFO(os.stat(work / "pipe").st_mode)


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="no /dev/full on this system")
def test_a_full_device_is_exit_2_and_stays_a_device(place, fmu_dir):
    work, scratch = place
    done = pathfollow("run", LINE, *SHORT, "--output", "/dev/full", cwd=work, fmu_dir=fmu_dir,
                      tmp=scratch)
    one_line(done, 2, r"/dev/full")
    assert stat.S_ISCHR(os.stat("/dev/full").st_mode)


def test_dev_null_stays_a_device(place, fmu_dir):
    work, scratch = place
    for args in (["run", LINE, *SHORT, "--output", "/dev/null"],
                 ["pack", LINE, "--output", "/dev/null"]):
        done = pathfollow(*args, cwd=work, fmu_dir=fmu_dir, tmp=scratch)
        assert done.returncode == 0, done.stderr
        assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


def test_output_dash_is_standard_output(place, fmu_dir):
    work, scratch = place
    done = pathfollow("run", LINE, *SHORT, "--output", "-", cwd=work, fmu_dir=fmu_dir,
                      tmp=scratch)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert lines[0].startswith("time,plant.x") and len(lines) == 7
    assert list(work.iterdir()) == []                         # no file named "-"


# -- bad destinations and bad FMU files: refused before anything runs -----------------------
def _with_fmu(folder: Path, make) -> Path:
    """``unicycle_tfl_line.ssd`` next to a ``resources/Unicycle.fmu`` that ``make`` writes."""
    (folder / "resources").mkdir()
    ssd = folder / "system.ssd"
    ssd.write_text((SCENARIO_DIR / f"{LINE}.ssd").read_text())
    make(folder / "resources" / "Unicycle.fmu")
    return ssd


def _zip(entries: dict[str, str]):
    def make(path: Path) -> None:
        with zipfile.ZipFile(path, "w") as archive:
            for name, text in entries.items():
                archive.writestr(name, text)
    return make


BAD_FMUS = {
    "text file renamed .fmu": lambda p: p.write_text("not an FMU"),
    "empty file": lambda p: p.write_bytes(b""),
    "zip without modelDescription.xml": _zip({"binaries/x": "x"}),
    "malformed modelDescription.xml": _zip({"modelDescription.xml": "<fmiModelDescription"}),
}


@pytest.mark.parametrize("case", sorted(BAD_FMUS))
@pytest.mark.parametrize("command", ["run", "pack"])
def test_an_unreadable_fmu_is_one_line_naming_it(place, fmu_dir, case, command):
    work, scratch = place
    inputs = work.parent / "inputs"
    inputs.mkdir()
    ssd = _with_fmu(inputs, BAD_FMUS[case])
    args = [command, str(ssd), "--output", "out"]
    done = pathfollow(*args, cwd=work, fmu_dir=fmu_dir, tmp=scratch)
    one_line(done, 2, r"system\.ssd.*plant.*Unicycle\.fmu")
    assert list(work.iterdir()) == []


def test_an_unreadable_fmu_inside_an_ssp_is_one_line_naming_it(place, fmu_dir):
    work, scratch = place
    good = work.parent / "good.ssp"
    done = pathfollow("pack", LINE, "--output", str(good), cwd=work, fmu_dir=fmu_dir,
                      tmp=scratch)
    assert done.returncode == 0, done.stderr
    bad = work.parent / "bad.ssp"
    with zipfile.ZipFile(good) as source, zipfile.ZipFile(bad, "w") as target:
        for info in source.infolist():
            data = b"not an FMU" if info.filename == "resources/Unicycle.fmu" \
                else source.read(info)
            target.writestr(info, data)
    done = pathfollow("run", str(bad), "--output", "r.csv", cwd=work, fmu_dir=fmu_dir,
                      tmp=scratch)
    one_line(done, 2, r"plant.*Unicycle\.fmu")
    assert list(work.iterdir()) == []


def test_validate_reports_an_unreadable_fmu_as_a_problem(place, fmu_dir):
    work, scratch = place
    ssd = _with_fmu(work.parent, BAD_FMUS["text file renamed .fmu"])
    done = pathfollow("validate", str(ssd), cwd=work, fmu_dir=fmu_dir, tmp=scratch)
    assert done.returncode == 1 and "Traceback" not in done.stderr
    assert re.search(r"Unicycle\.fmu", done.stdout)


REFUSED = {
    "output onto a directory": (["run", LINE, "--output", "."], r"\."),
    "pack onto a directory": (["pack", LINE, "--output", "."], r"\."),
    "plot onto a directory": (["run", LINE, "--plot", "."], r"--plot"),
    "plot with an unknown extension": (["run", LINE, "--plot", "r.xyz"], r"--plot.*r\.xyz"),
    "plot without an extension": (["run", LINE, "--plot", "r"], r"--plot"),
    "a digit group separator": (["run", LINE, "--set", "controller.v_nominal=1_0"],
                                r"controller\.v_nominal"),
    "non-ASCII digits": (["run", LINE, "--set", "controller.v_nominal=\u0661"],
                         r"controller\.v_nominal"),
    "a set on a connected input": (["run", LINE, "--set", "plant.v=2"], r"plant\.v"),
    "pack to standard output": (["pack", LINE, "--output", "-"], r"--output"),
}


@pytest.mark.parametrize("case", sorted(REFUSED))
def test_refused_before_the_run_in_one_line(place, fmu_dir, case):
    work, scratch = place
    args, names = REFUSED[case]
    done = pathfollow(*args, cwd=work, fmu_dir=fmu_dir, tmp=scratch)
    one_line(done, 2, names)
    assert list(work.iterdir()) == []


def _edited(folder: Path, old: str, new: str) -> Path:
    text = (SCENARIO_DIR / f"{LINE}.ssd").read_text()
    assert old in text
    path = folder / "edited.ssd"
    path.write_text(text.replace(old, new))
    return path


def test_a_step_below_the_time_resolution_is_refused(place, fmu_dir):
    work, scratch = place
    ssd = _edited(work.parent, 'startTime="0"', 'startTime="1e16"')
    ssd.write_text(ssd.read_text().replace('stopTime="20"', 'stopTime="1.00000000000001e16"'))
    done = pathfollow("run", str(ssd), cwd=work, fmu_dir=fmu_dir, tmp=scratch)
    one_line(done, 2, r"step size")
    assert list(work.iterdir()) == []


def test_a_duplicate_component_name_is_named_as_such(place, fmu_dir):
    work, scratch = place
    ssd = _edited(work.parent, 'name="controller"', 'name="plant"')
    done = pathfollow("run", str(ssd), "--output", "r.csv", cwd=work, fmu_dir=fmu_dir,
                      tmp=scratch)
    line = one_line(done, 2, r"edited\.ssd.*'plant'")
    assert "theta0" not in line                # not what the duplicate breaks first


# -- 5. interrupts --------------------------------------------------------------------
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupt_keeps_every_row_and_ends_with_the_signals_status(place, fmu_dir, signum):
    work, scratch = place
    command = [sys.executable, "-m", "pathfollow.cli", "run", "car_dtfl_sine", "--output",
               "r.csv", "--stop-time", "400", "--build-dir", str(fmu_dir)]  # 40000 steps
    process = subprocess.Popen(command, cwd=work, env=dict(os.environ, TMPDIR=str(scratch)),
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    # Interrupt mid-run: once the FMUs have started (their unpack folder exists) and the
    # process has then worked 3 s of CPU, well into the stepping (instantiating both takes
    # under a second). Wall time would not tell: on a loaded machine 3 s of it may all go
    # to other processes, and the signal would come before the first step.
    while not any(scratch.iterdir()) and time.monotonic() < deadline:
        time.sleep(0.05)
    running = psutil.Process(process.pid)
    started = sum(running.cpu_times()[:2])
    while (sum(running.cpu_times()[:2]) < started + 3.0 and process.poll() is None
           and time.monotonic() < deadline):
        time.sleep(0.05)
    process.send_signal(signum)
    out, err = process.communicate(timeout=120)
    assert process.returncode == 128 + signum, (out, err)
    lines = [l for l in err.splitlines() if not l.startswith("[warning]")]
    assert len(lines) == 1 and "Traceback" not in err and "Fatal" not in err, err
    columns, rows = read_csv(work / "r.csv")
    assert 1 <= len(rows) < 40001                              # the rows so far, kept
    assert rows[:, 0] == pytest.approx(0.01 * np.arange(len(rows)))
    assert list(work.iterdir()) == [work / "r.csv"]             # no temporary file left



def test_a_signal_during_the_csv_write_waits_for_its_last_row(place, fmu_dir):
    """The CSV goes to a FIFO that is read only once its first bytes came: the write
    (some 380 kB, past the pipe's 64 kB) then cannot end before the SIGTERM sent at that
    moment, and must go on to the last row before the command ends with 143."""
    work, scratch = place
    fifo = work / "r.csv"
    os.mkfifo(fifo)
    reader = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)  # a reader: the FIFO is not refused
    command = [sys.executable, "-m", "pathfollow.cli", "run", LINE, "--output", "r.csv",
               "--stop-time", "20", "--build-dir", str(fmu_dir)]  # 2001 rows
    process = subprocess.Popen(command, cwd=work, env=dict(os.environ, TMPDIR=str(scratch)),
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    received = []
    try:
        deadline = time.monotonic() + 120
        while not received and time.monotonic() < deadline and process.poll() is None:
            try:
                chunk = os.read(reader, 1 << 16)  # b"": no writer yet
            except BlockingIOError:
                chunk = b""
            if chunk:
                received.append(chunk)
            else:
                time.sleep(0.02)
        assert received, "no CSV bytes came"
        process.send_signal(signal.SIGTERM)
        os.set_blocking(reader, True)
        while chunk := os.read(reader, 1 << 16):  # to the writer's close
            received.append(chunk)
    finally:
        os.close(reader)
        out, err = process.communicate(timeout=120)
    assert process.returncode == 128 + signal.SIGTERM, (out, err)
    lines = [l for l in err.splitlines() if not l.startswith("[warning]")]
    assert len(lines) == 1 and "Traceback" not in err, err
    (work / "copy.csv").write_bytes(b"".join(received))
    columns, rows = read_csv(work / "copy.csv")
    assert len(rows) == 2001 and len(b"".join(received)) > 4 * (1 << 16)
    assert rows[:, 0] == pytest.approx(0.01 * np.arange(2001))
