"""A local sweep's processes and temporary folders, on every way its command ends.

Each sweep runs as ``python -m pathfollow.cli sweep`` in a subprocess whose
``TMPDIR`` is a fresh scratch folder (the ``place`` fixture, which also
checks that it is empty at the end), so that whatever the command leaves
there is seen. The scratch folder is made in the system's temporary
directory, not under pytest's: the fork server's socket is made in it,
and a Unix socket's path may have at most 107 bytes; its processes (the resource tracker, the fork server, the
workers) are found with psutil while it runs.

Before this work every local sweep left multiprocessing's ``pymp-*``
folder (its fork server's socket) in ``TMPDIR``, because the command ends
with ``os._exit`` and skipped multiprocessing's exit function; and a
``kill -9`` of the command left its workers, the fork server and the
resource tracker running forever, and its ``pathfollow-sweep-*`` folder,
which no later sweep removed.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from pathfollow.sweep import lifetime
from support import one_line

pytestmark = pytest.mark.integration

SCENARIO = "unicycle_tfl_circle"
LONG = ["--vary", "plant.y0=lin:0.2:1.8:60", "--stop-time", "20", "--workers", "2"]
"""60 runs of 20 s on 2 workers: still running when the test acts on it."""
SHORT = ["--vary", "plant.y0=0.5,1.5", "--stop-time", "1", "--workers", "2"]
"""Two runs of 1 s."""
GONE_WITHIN = 5.0
"""Seconds within which every process of a killed sweep must be gone (measured: 0.1 s)."""


def command(output: Path, fmu_dir: Path, runs: list[str]) -> list[str]:
    return [sys.executable, "-m", "pathfollow.cli", "sweep", SCENARIO, *runs, "--no-progress",
            "--output", str(output), "--build-dir", str(fmu_dir)]


def start(scratch: Path, output: Path, fmu_dir: Path, runs: list[str] = LONG
          ) -> subprocess.Popen:
    return subprocess.Popen(command(output, fmu_dir, runs), cwd=output.parent,
                            env={**os.environ, "TMPDIR": str(scratch)},
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def run(scratch: Path, output: Path, fmu_dir: Path, runs: list[str] = SHORT
        ) -> subprocess.CompletedProcess:
    return subprocess.run(command(output, fmu_dir, runs), cwd=output.parent,
                          env={**os.environ, "TMPDIR": str(scratch)}, capture_output=True,
                          text=True, timeout=300)


def wait_for_rows(process: subprocess.Popen, output: Path, count: int) -> None:
    """Until the sweep has written ``count`` rows (its workers are running more)."""
    rows = output / "rows"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        assert process.poll() is None, process.communicate()
        if rows.is_dir() and len(list(rows.glob("run-*.json"))) >= count:
            return
        time.sleep(0.02)
    raise AssertionError(f"no {count} rows within 120 s")


def alive(process: psutil.Process) -> bool:
    try:
        return process.status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def descendants(pid: int) -> list[psutil.Process]:
    """The sweep's processes: resource tracker, fork server, workers (the fork server's)."""
    found = psutil.Process(pid).children(recursive=True)
    workers = [p for p in found if p.ppid() != pid]
    assert len(found) >= 4 and len(workers) == 2, [(p.pid, p.ppid(), p.name()) for p in found]
    return found


def wait_gone(processes: list[psutil.Process], bound: float) -> float:
    """Seconds until every process has ended; fails past ``bound`` (and kills the rest)."""
    started = time.monotonic()
    while time.monotonic() - started < bound:
        if not any(alive(p) for p in processes):
            return time.monotonic() - started
        time.sleep(0.01)
    left = [p for p in processes if alive(p)]
    for p in left:
        p.kill()
    raise AssertionError(f"{len(left)} processes alive {bound} s after: {[p.pid for p in left]}")


@pytest.fixture
def place(tmp_path):
    """``(work folder, scratch TMPDIR)``; the scratch must be empty at the end."""
    import tempfile
    work, scratch = tmp_path / "work", Path(tempfile.mkdtemp(prefix="procs-"))
    work.mkdir()
    try:
        yield work, scratch
        assert list(scratch.iterdir()) == []
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def folders(scratch: Path) -> list[str]:
    return sorted(p.name for p in scratch.iterdir())


def left_by(scratch: Path, pid: int) -> tuple[Path, Path]:
    """The folder of the sweep of process ``pid``, and multiprocessing's that it names."""
    (ours,) = scratch.glob(f"{lifetime.PREFIX}{pid}-*")
    theirs = Path((ours / "multiprocessing-folder").read_text())
    assert theirs.parent == scratch and theirs.name.startswith("pymp-") and theirs.is_dir()
    return ours, theirs


class Sweeps:
    """The sweeps a test starts; what is left of them at its end is killed."""

    def __init__(self) -> None:
        self.started: list[subprocess.Popen] = []
        self.seen: list[psutil.Process] = []

    def start(self, scratch: Path, output: Path, fmu_dir: Path, runs: list[str] = LONG
              ) -> subprocess.Popen:
        process = start(scratch, output, fmu_dir, runs)
        self.started.append(process)
        return process

    def processes(self, process: subprocess.Popen) -> list[psutil.Process]:
        found = descendants(process.pid)
        self.seen += found
        return found

    def close(self) -> None:
        for process in [*self.started, *self.seen]:
            if process.poll() is None if isinstance(process, subprocess.Popen) \
                    else alive(process):
                process.kill()
        for process in self.started:
            try:  # orphans holding its pipes must not make the test wait for them
                process.communicate(timeout=30)
            except subprocess.TimeoutExpired:
                pass


@pytest.fixture
def sweeps():
    """A :class:`Sweeps`, closed at the end of the test."""
    found = Sweeps()
    yield found
    found.close()


# -- every end that runs code leaves nothing -----------------------------------------------

def test_a_finished_sweep_leaves_nothing(place, fmu_dir):
    work, scratch = place
    done = run(scratch, work / "s", fmu_dir)
    assert done.returncode == 0, done.stderr
    assert "2 of 2 runs finished (2 ok)" in done.stdout
    assert folders(scratch) == []


def test_a_sweep_whose_runs_fail_leaves_nothing(place, fmu_dir):
    work, scratch = place
    # k1 = 1 does not stabilize the chain: the law refuses the first step of every run.
    done = run(scratch, work / "s", fmu_dir, ["--vary", "controller.k1=1,2", *SHORT[2:]])
    assert done.returncode == 0, done.stderr
    assert "2 of 2 runs finished (2 discarded)" in done.stdout
    assert folders(scratch) == []


def test_a_sweep_that_fails_while_running_leaves_nothing(place, fmu_dir, sweeps):
    work, scratch = place
    output = work / "s"
    process = sweeps.start(scratch, output, fmu_dir)
    wait_for_rows(process, output, 2)
    shutil.rmtree(output / "rows")
    (output / "rows").write_text("")  # the next row cannot be written: the command fails
    out, err = process.communicate(timeout=120)
    assert process.returncode == 2, err
    assert folders(scratch) == []


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupted_sweep_leaves_nothing(place, fmu_dir, sweeps, signum):
    work, scratch = place
    output = work / "s"
    process = sweeps.start(scratch, output, fmu_dir)
    wait_for_rows(process, output, 2)
    processes = sweeps.processes(process)
    process.send_signal(signum)
    out, err = process.communicate(timeout=120)
    assert process.returncode == 128 + signum, err
    wait_gone(processes, GONE_WITHIN)
    assert folders(scratch) == []


def test_a_run_that_kills_its_worker_leaves_nothing(place, fmu_dir, sweeps):
    work, scratch = place
    output = work / "s"
    runs = ["--vary", "plant.y0=lin:0.2:1.8:8", "--stop-time", "20", "--workers", "2"]
    process = sweeps.start(scratch, output, fmu_dir, runs)
    wait_for_rows(process, output, 1)
    first = sweeps.processes(process)
    worker = next(p for p in first if p.ppid() != process.pid)
    worker.kill()  # as a crash in an FMU's native code would end it
    out, err = process.communicate(timeout=300)
    assert process.returncode == 0, err
    assert "8 of 8 runs finished" in out
    ran_on = {int(json.loads(path.read_text())["worker"].rpartition(":")[2])
              for path in (output / "rows").glob("run-*.json")}
    assert ran_on - {p.pid for p in first}  # the executor was replaced: new workers ran
    assert folders(scratch) == []


# -- kill -9 of the sweep's process ------------------------------------------------------

def test_a_killed_sweep_takes_its_processes_with_it(place, fmu_dir, sweeps):
    work, scratch = place
    output = work / "s"
    process = sweeps.start(scratch, output, fmu_dir)
    wait_for_rows(process, output, 2)
    processes = sweeps.processes(process)
    process.kill()
    process.wait()
    took = wait_gone(processes, GONE_WITHIN)
    assert took < GONE_WITHIN
    # What it leaves: its folder, and multiprocessing's, which its folder names.
    ours, theirs = left_by(scratch, process.pid)
    assert folders(scratch) == sorted([ours.name, theirs.name])
    for path in (ours, theirs):
        shutil.rmtree(path)


def test_the_next_sweep_removes_what_a_killed_one_left_but_not_a_running_ones(
        place, fmu_dir, sweeps):
    work, scratch = place
    killed = sweeps.start(scratch, work / "killed", fmu_dir)
    wait_for_rows(killed, work / "killed", 1)
    sweeps.processes(killed)
    killed.kill()
    killed.wait()
    stale = left_by(scratch, killed.pid)
    running = sweeps.start(scratch, work / "running", fmu_dir)
    wait_for_rows(running, work / "running", 1)
    live = left_by(scratch, running.pid)
    # What lasts as long as the sweep: the fork server's socket, the workers' folders.
    lasting = [*live[1].iterdir(), *live[0].glob("local-*/worker-*")]
    assert len(lasting) == 3, lasting
    done = run(scratch, work / "next", fmu_dir)
    assert done.returncode == 0, done.stderr
    assert not any(p.exists() for p in stale)  # the killed sweep's removed, the live one's kept
    assert folders(scratch) == sorted(p.name for p in live)
    assert all(p.exists() for p in lasting) and running.poll() is None
    running.send_signal(signal.SIGINT)
    out, err = running.communicate(timeout=120)
    assert running.returncode == 130, err
    assert folders(scratch) == []


def test_a_leftover_folder_is_removed_only_when_its_process_is_gone(tmp_path):
    """pids are reused (every container starts from 1): a live pid is not enough."""
    def folder(pid: int, changed: float | None = None, uid: int | None = None) -> Path:
        path = tmp_path / f"{lifetime.PREFIX}{pid}-x{len(list(tmp_path.iterdir()))}"
        path.mkdir()
        if changed is not None:
            os.utime(path, (changed, changed))
        if uid is not None:
            os.chown(path, uid, -1)
        return path

    parent = psutil.Process(os.getppid())
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    kept = [folder(parent.pid),                                  # a live process, older
            tmp_path / "pathfollow-sweep-pack-x", tmp_path / "pymp-x"]  # not a process folder
    for path in kept[1:]:
        path.mkdir()
    gone = [folder(int(dead.stdout)),                            # its process ended
            folder(os.getpid()),                                 # our pid, not our folder
            folder(parent.pid, changed=parent.create_time() - 60)]  # the pid of a later process
    if os.getuid() == 0:
        kept.append(folder(int(dead.stdout), uid=os.getuid() + 4242))  # another user's
    removed = lifetime.remove_stale(tmp_path)
    assert sorted(removed) == sorted(gone)
    assert sorted(tmp_path.iterdir()) == sorted(kept)


def test_a_temporary_directory_too_long_for_the_socket_is_refused_naming_it(tmp_path,
                                                                            fmu_dir):
    """The fork server's socket, ``<TMPDIR>/pymp-*/listener-*``, must fit 107 bytes: a
    longer TMPDIR is exit 2 naming it, before anything is written (it was ``pathfollow: :
    AF_UNIX path too long``, after the sweep's folder and manifest were written)."""
    long = tmp_path / ("t" * max(1, lifetime.MAX_TEMPORARY_DIRECTORY - len(str(tmp_path))))
    long.mkdir()
    assert len(str(long)) > lifetime.MAX_TEMPORARY_DIRECTORY
    output = tmp_path / "out"
    done = subprocess.run(command(output, fmu_dir, SHORT), capture_output=True, text=True,
                          timeout=300, env={**os.environ, "TMPDIR": str(long)})
    line = one_line(done, 2, re.escape(str(long)))
    assert str(lifetime.MAX_TEMPORARY_DIRECTORY) in line
    assert not output.exists() and list(long.iterdir()) == []
