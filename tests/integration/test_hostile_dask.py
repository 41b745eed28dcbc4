"""``pathfollow sweep --scheduler`` against a cluster that dies, and addresses that are not dask.

A cluster here is real: a ``dask scheduler`` and ``dask worker`` processes
(or a :class:`distributed.LocalCluster` of processes with nannies), killed
with SIGKILL once the sweep's first row is on disk, so the kill always
lands mid-sweep. The sweep runs as a subprocess, as a user runs it.
Before this work a sweep whose workers all died (or whose scheduler died)
exited 0 with most runs missing ("3 of 150 runs finished"), because the
scattered job died with the workers and dask cancelled every run that
needed it; a server that accepted and never answered kept the sweep
waiting for dask's handshake for ever, and one that answered with other
bytes (junk, HTTP) ended in a traceback (numpy asked for exabytes).
"""
from __future__ import annotations

import contextlib
import json
import os
import random
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from pathfollow.sweep import read_table
from pathfollow.sweep.engine import CONNECT_TIMEOUT
from pathfollow.sweep.output import TABLE_PARQUET
from support import one_line

pytestmark = pytest.mark.integration

RUNS = 40
SWEEP = ["unicycle_tfl_circle", "--vary", f"plant.y0=lin:0.2:1.8:{RUNS}", "--stop-time", "2",
         "--no-progress"]
"""Forty runs of 2 s: a few seconds on two workers, so a kill at the first row is mid-sweep."""
MISSING = re.compile(r"(\d+) of (\d+) runs missing")


FAULTHANDLER = {**os.environ, "PYTHONFAULTHANDLER": "1"}
"""The sweep's environment: a hang ended with SIGABRT prints every thread's stack."""


def command(address: str, folder: Path, fmu_dir: Path) -> list[str]:
    return [sys.executable, "-m", "pathfollow.cli", "sweep", *SWEEP, "--scheduler", address,
            "--output", str(folder), "--build-dir", str(fmu_dir)]


def rows_on_disk(folder: Path) -> dict[str, int]:
    """Row file name -> its mtime [ns]."""
    return {p.name: p.stat().st_mtime_ns for p in (folder / "rows").glob("run-*.json")}


def until_first_row(process: subprocess.Popen, folder: Path) -> None:
    deadline = time.monotonic() + 120
    while not ((folder / "rows").is_dir() and rows_on_disk(folder)):
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, "no row within 120 s"
        time.sleep(0.02)


def kill(processes) -> None:
    for p in processes:
        with contextlib.suppress(ProcessLookupError):
            p.kill()
    for p in processes:
        p.wait(30)


class Cluster:
    """A ``dask scheduler`` and ``dask worker`` processes (no nanny: a killed worker stays dead)."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.workers: list[subprocess.Popen] = []
        info = folder / "scheduler.json"
        self.scheduler = subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
             "--port", "0", "--no-dashboard", "--scheduler-file", str(info)],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 60
        while not (info.exists() and info.read_text().strip()):
            assert self.scheduler.poll() is None and time.monotonic() < deadline
            time.sleep(0.05)
        time.sleep(0.1)  # written at once, but read whole
        self.address = json.loads(info.read_text())["address"]

    def add_workers(self, n: int, preload: Path | None = None) -> None:
        from distributed import Client
        extra = ["--preload", str(preload)] if preload is not None else []
        for _ in range(n):
            self.workers.append(subprocess.Popen(
                [sys.executable, "-m", "distributed.cli.dask_worker", self.address,
                 "--no-nanny", "--nthreads", "1", "--no-dashboard",
                 "--local-directory", str(self.folder), *extra],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        with Client(self.address, set_as_default=False, timeout=30) as client:
            client.wait_for_workers(len([w for w in self.workers if w.poll() is None]),
                                    timeout=60)

    def kill_workers(self) -> None:
        kill(self.workers)

    def close(self) -> None:
        kill([*self.workers, self.scheduler])


@pytest.fixture
def cluster(tmp_path):
    c = Cluster(tmp_path)
    yield c
    c.close()


def ended(process: subprocess.Popen) -> tuple[str, str]:
    """The sweep's output once it has exited; a failure with every thread's stack if it hangs."""
    try:
        return process.communicate(timeout=120)
    except subprocess.TimeoutExpired:  # a hang: SIGABRT makes faulthandler show where
        process.send_signal(signal.SIGABRT)
        out, err = process.communicate(timeout=60)
        pytest.fail(f"no exit within 120 s:\n{err}")
    finally:
        kill([process])  # not left running if it hangs


def ends_with_runs_missing(process: subprocess.Popen, folder: Path, killed_at: float,
                           some_kept: bool = True):
    """The sweep's exit: status 1 within a bound, its last line naming the runs missing.

    ``some_kept``: rows finished before the kill are on disk (else none is).
    """
    out, err = ended(process)
    took = time.monotonic() - killed_at
    assert process.returncode == 1, (process.returncode, out, err)
    assert "Traceback" not in err, err
    last = err.strip().splitlines()[-1]
    assert "--scheduler" in last, last
    missing, total = map(int, MISSING.search(last).groups())
    kept = rows_on_disk(folder)
    assert total == RUNS and (0 < len(kept) < RUNS if some_kept else not kept)
    assert len(kept) + missing == RUNS
    if kept:
        assert read_table(folder).num_rows == len(kept)      # the table of the rows kept
    else:
        assert not (folder / TABLE_PARQUET).exists()
    print(f"exit {process.returncode} {took:.2f} s after the kill; {len(kept)} kept")
    assert took < CONNECT_TIMEOUT + 25, took                 # bounded, not a hang
    return kept


def resumes(cluster: Cluster, folder: Path, kept: dict[str, int], fmu_dir: Path) -> None:
    """The same command, on a fresh worker, runs the missing runs and keeps the rows."""
    done = subprocess.run(command(cluster.address, folder, fmu_dir), capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert {name: rows_on_disk(folder)[name] for name in kept} == kept   # not run again
    assert read_table(folder).column("run").to_pylist() == list(range(RUNS))


def test_a_cluster_that_loses_every_worker_ends_with_the_runs_missing(cluster, tmp_path,
                                                                      fmu_dir):
    cluster.add_workers(2)
    folder = tmp_path / "sweep"
    process = subprocess.Popen(command(cluster.address, folder, fmu_dir),
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               env=FAULTHANDLER)
    until_first_row(process, folder)
    cluster.kill_workers()                  # SIGKILL: the job's every copy is gone with them
    kept = ends_with_runs_missing(process, folder, time.monotonic())
    cluster.workers.clear()
    cluster.add_workers(1)
    resumes(cluster, folder, kept, fmu_dir)


def test_an_interrupted_sweep_on_a_cluster_keeps_its_rows_and_resumes(cluster, tmp_path,
                                                                       fmu_dir):
    """SIGINT mid-sweep: exit 130 at once, the rows that arrived kept, the rerun runs the rest."""
    cluster.add_workers(2)
    folder = tmp_path / "sweep"
    process = subprocess.Popen(command(cluster.address, folder, fmu_dir),
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               env=FAULTHANDLER)
    until_first_row(process, folder)
    process.send_signal(signal.SIGINT)
    signalled = time.monotonic()
    out, err = ended(process)
    took = time.monotonic() - signalled
    assert process.returncode == 128 + signal.SIGINT, (process.returncode, err)
    assert "Traceback" not in err, err
    kept = rows_on_disk(folder)
    assert 0 < len(kept) < RUNS
    assert read_table(folder).num_rows == len(kept)
    print(f"exit {process.returncode} {took:.2f} s after SIGINT; {len(kept)} kept")
    assert took < CONNECT_TIMEOUT + 25, took
    resumes(cluster, folder, kept, fmu_dir)


DIES_WHEN_ASKED = Path(__file__).with_name("dask_dies_when_asked.py")


def test_a_worker_that_dies_before_its_finished_row_is_fetched_ends_the_sweep(cluster,
                                                                            tmp_path, fmu_dir):
    """The run finished, the client was told, the worker died with the row: no hang.

    The lone worker kills itself when the first row is asked of it, so that
    row is gone and no worker is left to compute it again. The sweep must
    see the cluster without workers and end with every run missing; it used
    to wait for that row forever. The same command on a sound worker then
    runs them all.
    """
    cluster.add_workers(1, preload=DIES_WHEN_ASKED)
    folder = tmp_path / "sweep"
    process = subprocess.Popen(command(cluster.address, folder, fmu_dir),
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               env=FAULTHANDLER)
    worker = cluster.workers[0]
    deadline = time.monotonic() + 120
    while worker.poll() is None:
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, "the worker was never asked for a row"
        time.sleep(0.02)
    assert worker.returncode == -signal.SIGKILL      # it died as a row was asked of it
    ends_with_runs_missing(process, folder, time.monotonic(), some_kept=False)
    cluster.workers.clear()
    cluster.add_workers(1)
    resumes(cluster, folder, {}, fmu_dir)


def test_a_cluster_that_loses_its_scheduler_ends_with_the_runs_missing(cluster, tmp_path,
                                                                       fmu_dir):
    cluster.add_workers(2)
    folder = tmp_path / "sweep"
    process = subprocess.Popen(command(cluster.address, folder, fmu_dir),
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               env=FAULTHANDLER)
    until_first_row(process, folder)
    kill([cluster.scheduler])
    ends_with_runs_missing(process, folder, time.monotonic())


def test_workers_that_their_nannies_restart_finish_the_sweep(tmp_path, fmu_dir):
    """Every worker process killed at once, then restarted: the job is computed again."""
    from distributed import Client, LocalCluster

    folder = tmp_path / "sweep"
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=":0") as local, \
            Client(local, set_as_default=False) as client:
        pids = list(client.run(os.getpid).values())
        process = subprocess.Popen(command(local.scheduler_address, folder, fmu_dir),
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               env=FAULTHANDLER)
        until_first_row(process, folder)
        for pid in pids:
            os.kill(pid, signal.SIGKILL)
        try:
            out, err = process.communicate(timeout=300)
        finally:
            kill([process])  # not left running if it hangs
        assert set(client.run(os.getpid).values()).isdisjoint(pids)  # they were replaced
    assert process.returncode == 0, err
    assert read_table(folder).column("run").to_pylist() == list(range(RUNS))
    assert len(rows_on_disk(folder)) == RUNS


# -- addresses where something that is not a dask scheduler answers -------------------


def _serve(answer) -> tuple[socket.socket, int]:
    """A loopback server that gives each connection to ``answer`` in a thread of its own."""
    server = socket.create_server(("127.0.0.1", 0))
    held: list[socket.socket] = []

    def accept() -> None:
        while True:
            try:
                conn, _ = server.accept()
            except OSError:  # closed at the test's end
                for c in held:
                    c.close()
                return
            held.append(conn)
            threading.Thread(target=answer, args=(conn,), daemon=True).start()

    threading.Thread(target=accept, daemon=True).start()
    return server, server.getsockname()[1]


def _silent(conn: socket.socket) -> None:
    pass  # accepts, never answers, never closes


def _junk(conn: socket.socket) -> None:
    with contextlib.suppress(OSError):
        conn.sendall(b"\xff" * 8 + os.urandom(4096))


def _random(conn: socket.socket) -> None:
    with contextlib.suppress(OSError):  # seeded: the same bytes every time
        conn.sendall(random.Random(0).randbytes(4096))


def _http(conn: socket.socket) -> None:
    with contextlib.suppress(OSError):
        conn.recv(65536)
        conn.sendall(b"HTTP/1.1 400 Bad Request\r\nContent-Type: text/plain\r\n"
                     b"Content-Length: 11\r\nConnection: close\r\n\r\nBad Request")


SERVERS = {"silent": _silent, "junk": _junk, "random": _random, "http": _http}


@pytest.mark.parametrize("kind", sorted(SERVERS))
def test_a_server_that_is_not_a_scheduler_is_refused_in_one_line(kind, tmp_path, fmu_dir):
    server, port = _serve(SERVERS[kind])
    folder = tmp_path / "sweep"
    try:
        started = time.monotonic()
        done = subprocess.run(command(f"tcp://127.0.0.1:{port}", folder, fmu_dir),
                              capture_output=True, text=True, timeout=120)
        took = time.monotonic() - started
    finally:
        server.close()
    one_line(done, 2, rf"--scheduler tcp://127\.0\.0\.1:{port}\b")
    assert done.stdout == ""
    print(f"{kind}: exit {done.returncode} after {took:.2f} s")
    assert took < 30, took
    assert not folder.exists()                                   # nothing written


def test_a_scheduler_without_workers_is_refused_in_one_line(cluster, tmp_path, fmu_dir):
    """No worker joins within the connect timeout: refused (exit 2), nothing written."""
    folder = tmp_path / "sweep"
    started = time.monotonic()
    done = subprocess.run(command(cluster.address, folder, fmu_dir), capture_output=True,
                          text=True, timeout=120)
    took = time.monotonic() - started
    one_line(done, 2, rf"--scheduler {re.escape(cluster.address)}\b")
    assert CONNECT_TIMEOUT <= took < CONNECT_TIMEOUT + 25, took  # it waited, and no longer
    assert not folder.exists()


def test_a_dask_worker_is_not_a_scheduler(cluster, tmp_path, fmu_dir):
    from distributed import Client
    cluster.add_workers(1)
    with Client(cluster.address, set_as_default=False, timeout=30) as client:
        worker = next(iter(client.scheduler_info()["workers"]))
    folder = tmp_path / "sweep"
    done = subprocess.run(command(worker, folder, fmu_dir), capture_output=True, text=True,
                          timeout=120)
    one_line(done, 2, rf"--scheduler {re.escape(worker)}\b")
    assert not folder.exists()
