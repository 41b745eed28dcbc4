"""Hostile files around ``pathfollow check`` inputs and every command's outputs.

As in ``test_hostile_input.py``, each command runs as a subprocess with its
own TMPDIR and a timeout, so that a hang or an endless read fails the test
instead of the suite. Before this work: a case file linked to ``/dev/zero``
or ``/dev/urandom`` was read until the kernel killed the process, a FIFO
case file hung, a 96 MB reference was read whole (1.4 GB) before being
refused, a link loop as input file was taken for "no inputs", a String
output ended in a traceback; ``compare`` hung on a FIFO nobody reads and a
plot onto a FIFO failed ("not seekable") after the CSV was written.
"""
from __future__ import annotations

import os
import re
import shutil
import stat
import subprocess
import sys
import tempfile
import threading
import time
import zipfile
from pathlib import Path

import pytest

from pathfollow.check import FMUS_CASES
from pathfollow.results import read_csv
from support import one_line, place  # noqa: F401 - place is a fixture

pytestmark = pytest.mark.integration

LINE = "unicycle_tfl_line"
SHORT = ["--stop-time", "0.05"]
COMPARED = ["unicycle_tracking_circle", "unicycle_tfl_circle", "--set", "plant.x0=0", "--set",
            "plant.y0=1.2", "--set", "plant.theta0=0"]  # one plant, two laws
TIMEOUT = 240  # a regression reads or waits forever: fail instead


def pathfollow(*args: str, cwd: Path, fmu_dir: Path, tmp: Path) -> subprocess.CompletedProcess:
    command = [sys.executable, "-m", "pathfollow.cli", *args]
    if args and args[0] in ("run", "compare"):
        command += ["--build-dir", str(fmu_dir)]
    env = dict(os.environ, TMPDIR=str(tmp))
    return subprocess.run(command, cwd=cwd, capture_output=True, text=True, timeout=TIMEOUT,
                          env=env)


def peak_memory(command: list[str], cwd: Path, tmp: Path) -> tuple[subprocess.CompletedProcess,
                                                                  int]:
    """Run ``command``; return its outcome and its peak resident memory in bytes."""
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        process = subprocess.Popen(command, cwd=cwd, stdout=out, stderr=err,
                                   env=dict(os.environ, TMPDIR=str(tmp)))
        timer = threading.Timer(TIMEOUT, process.kill)
        timer.start()
        _, status, usage = os.wait4(process.pid, 0)
        timer.cancel()
        process.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        done = subprocess.CompletedProcess(command, process.returncode, out.read().decode(),
                                           err.read().decode())
    return done, usage.ru_maxrss * 1024  # kilobytes on Linux


# -- pathfollow check: case files that are not regular files, or too long -------------
def _arc(root: Path) -> Path:
    """A copy of the Unicycle ``arc`` case (StartTime 0, StopTime 4, StepSize 0.01: 401
    rows) under ``root``; return its folder."""
    folder = root / "Unicycle" / "arc"
    shutil.copytree(FMUS_CASES / "Unicycle" / "arc", folder)
    return folder


def _to(target: str):
    def make(path: Path) -> None:
        path.unlink()
        path.symlink_to(target)
    return make


def _fifo(path: Path) -> None:
    path.unlink()
    os.mkfifo(path)


def _loop(path: Path) -> None:
    path.unlink()
    path.symlink_to(path.name)  # relative: the link points at itself


def _padded(path: Path) -> None:
    with open(path, "r+b") as handle:  # the real rows, then 96 MB more (sparse)
        handle.truncate(96 * 2 ** 20)


HOSTILE_CASE_FILES = {
    "reference linked to /dev/zero": ("Unicycle_ref.csv", _to("/dev/zero")),
    "inputs linked to /dev/urandom": ("Unicycle_in.csv", _to("/dev/urandom")),
    "options linked to /dev/zero": ("Unicycle_ref.opt", _to("/dev/zero")),
    "start values linked to /dev/urandom": ("Unicycle_start.json", _to("/dev/urandom")),
    "reference as a FIFO": ("Unicycle_ref.csv", _fifo),
    "options as a FIFO": ("Unicycle_ref.opt", _fifo),
    "inputs as a link loop": ("Unicycle_in.csv", _loop),
    "start values as a link loop": ("Unicycle_start.json", _loop),
    "a 96 MB reference for 401 rows": ("Unicycle_ref.csv", _padded),
}


@pytest.mark.parametrize("case", sorted(HOSTILE_CASE_FILES))
def test_a_case_file_that_is_no_bounded_regular_file_is_exit_2_naming_it(place, fmu_dir,
                                                                         case):
    work, scratch = place
    name, make = HOSTILE_CASE_FILES[case]
    folder = _arc(work / "cases")
    make(folder / name)
    before = sorted(p.name for p in folder.iterdir())
    done, memory = peak_memory([sys.executable, "-m", "pathfollow.cli", "check",
                                str(fmu_dir / "Unicycle.fmu"), "--cases", str(work / "cases")],
                               cwd=work, tmp=scratch)
    one_line(done, 2, re.escape(name))
    assert done.stdout == ""                                   # no case was judged
    # Read no further than 401 rows can take: about 135 MB in all, as without the file.
    assert memory < 2 ** 29, memory
    assert sorted(p.name for p in folder.iterdir()) == before  # nothing written or removed
    if make is _fifo:
        assert stat.S_ISFIFO(os.lstat(folder / name).st_mode)


def test_a_string_output_fails_the_case_naming_the_variable(place, fmu_dir):
    work, scratch = place
    _arc(work / "cases")
    fmu = work / "Unicycle.fmu"
    with zipfile.ZipFile(fmu_dir / "Unicycle.fmu") as source, zipfile.ZipFile(fmu, "w") as out:
        for info in source.infolist():
            data = source.read(info)
            if info.filename == "modelDescription.xml":
                text = data.decode()
                head, sep, tail = text.partition('name="x"')
                assert sep
                element = tail.index("<Real")
                end = tail.index("/>", element) + 2
                data = (head + sep + tail[:element] + "<String/>" + tail[end:]).encode()
            out.writestr(info, data)
    done = pathfollow("check", str(fmu), "--cases", str(work / "cases"), cwd=work,
                      fmu_dir=fmu_dir, tmp=scratch)
    assert done.returncode == 1, (done.stdout, done.stderr)
    assert "Traceback" not in done.stderr and done.stderr == "", done.stderr
    lines = done.stdout.splitlines()
    assert len(lines) == 2 and lines[-1] == "0 passed, 1 failed, 0 skipped"
    assert lines[0].startswith("Unicycle.fmu: Unicycle/arc: failed") and "'x'" in lines[0]


# -- every output of every command: checked before the run, written like run --output -----
def _read_in_background(fifo: Path) -> tuple[threading.Thread, list[bytes]]:
    received: list[bytes] = []
    reader = threading.Thread(target=lambda: received.append(fifo.read_bytes()), daemon=True)
    reader.start()
    time.sleep(0.2)
    return reader, received


def test_a_plot_onto_a_fifo_is_written_through_with_the_csv(place, fmu_dir):
    work, scratch = place
    fifo = work / "plot.png"
    os.mkfifo(fifo)
    reader, received = _read_in_background(fifo)
    done = pathfollow("run", LINE, *SHORT, "--output", "r.csv", "--plot", str(fifo), cwd=work,
                      fmu_dir=fmu_dir, tmp=scratch)
    reader.join(60)
    assert done.returncode == 0, done.stderr
    assert received and received[0].startswith(b"\x89PNG\r\n\x1a\n")  # the whole image
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)                       # still a FIFO
    assert read_csv(work / "r.csv")[1].shape[0] == 6
    assert sorted(p.name for p in work.iterdir()) == ["plot.png", "r.csv"]  # no temporary


def test_a_plot_onto_a_socket_is_refused_before_the_run(place, fmu_dir):
    import socket
    work, scratch = place
    with socket.socket(socket.AF_UNIX) as server:
        server.bind(str(work / "plot.png"))
        done = pathfollow("run", LINE, *SHORT, "--output", "r.csv", "--plot", "plot.png",
                          cwd=work, fmu_dir=fmu_dir, tmp=scratch)
    one_line(done, 2, re.escape("plot.png"))
    assert sorted(p.name for p in work.iterdir()) == ["plot.png"]    # no CSV: nothing ran


def test_a_plot_is_renamed_into_place(place, fmu_dir):
    work, scratch = place
    (work / "plot.png").write_bytes(b"old")
    (work / "plot.png").chmod(0o640)
    done = pathfollow("run", LINE, *SHORT, "--plot", "plot.png", cwd=work, fmu_dir=fmu_dir,
                      tmp=scratch)
    assert done.returncode == 0, done.stderr
    assert (work / "plot.png").read_bytes().startswith(b"\x89PNG")
    assert stat.S_IMODE((work / "plot.png").stat().st_mode) == 0o640  # the file's own mode
    assert sorted(p.name for p in work.iterdir()) == ["plot.png"]


def test_compare_refuses_a_fifo_nobody_reads_instead_of_waiting(place, fmu_dir):
    work, scratch = place
    out = work / "out"
    out.mkdir()
    os.mkfifo(work / "pipe")
    (out / "comparison.csv").symlink_to(work / "pipe")
    done = pathfollow("compare", *COMPARED, *SHORT, "--output-dir", "out",
                      cwd=work, fmu_dir=fmu_dir, tmp=scratch)
    one_line(done, 2, re.escape("comparison.csv"))
    assert (out / "comparison.csv").is_symlink()
    assert stat.S_ISFIFO(os.stat(work / "pipe").st_mode)              # still a FIFO
    assert not [p for p in out.rglob("*") if p.name.endswith(".tmp")]  # no temporary left


def test_compare_refuses_a_directory_output_before_the_runs(place, fmu_dir):
    work, scratch = place
    (work / "out" / "comparison.png").mkdir(parents=True)
    done = pathfollow("compare", *COMPARED, *SHORT, "--output-dir", "out",
                      cwd=work, fmu_dir=fmu_dir, tmp=scratch)
    one_line(done, 2, re.escape("comparison.png"))
    assert [p.name for p in (work / "out").iterdir()] == ["comparison.png"]  # nothing written
