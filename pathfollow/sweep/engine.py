"""Executing a sweep's runs: local processes or a Dask cluster, one loop.

Two backends behind one small interface (``submit``, ``wait``, ``close``):

:class:`LocalBackend`
    A :class:`concurrent.futures.ProcessPoolExecutor` of ``workers``
    processes (``forkserver``: clean processes, and a worker that ends skips
    the interpreter's teardown). Each process receives the job once, in its
    initializer. The workers and the fork server die with the sweep's
    process, however it ends, and their temporary files are in a folder of
    that process (:mod:`.lifetime`). A worker process that dies breaks the executor (that is
    how ``concurrent.futures`` reports it); the backend then starts a new
    one and :func:`execute` sends the runs that were in flight again: a
    run whose watchdog said it timed out is recorded as ``timeout``; the
    others are re-run one at a time first, so a run that kills its worker
    is found and recorded as ``crashed`` without blaming the runs beside it.
    Each worker tells the backend when its start-up (:mod:`.worker`) begins
    and ends, and the backend ends a worker whose start-up passes its bound
    and the sweep with it (:meth:`LocalBackend.gone`): no run is to blame,
    and no worker would run one. The bound is kept here, not by the
    worker's own watchdog thread, because a start-up can hang where no
    other thread of its process runs: in loading a library, which holds
    Python's global lock.
:class:`DaskBackend`
    An existing ``dask.distributed`` scheduler (``Client(address)``). The job
    is sent once, as a task of its own that returns it: the scheduler keeps
    it, the worker that computes it holds it and it is copied to every
    other worker (dask runs a task only where its data is, so a job on one
    worker would keep the others idle; copied again when workers join),
    and each worker process opens it once. Dask
    itself replaces a worker that dies and re-runs its tasks; a task that
    keeps killing workers ends as ``KilledWorker``, recorded as ``crashed``.
    The job is computed, not scattered, so that it survives its holders:
    scattered data that every holder lost cannot be recovered, and dask
    cancels every run that needs it; a computed job is computed again on
    the next worker to come (a worker that a nanny restarts, or a new one)
    and the runs wait for it. Two things still end such a sweep before its
    end: a cluster that has had no worker for ``timeout`` seconds (the
    runs would wait forever), and a run cancelled by anything but the
    sweep itself (the client lost the scheduler, which cancels every
    future). Then no new run starts, the rows that arrived are kept, the
    others are missing, and :attr:`Outcome.lost` says why; the same sweep
    run again runs the missing ones. Each run's row is fetched from the
    cluster on the client's event loop, never by the loop of
    :func:`execute`, which only waits for rows that have arrived: a row lost
    with its worker after its run finished is computed again, or the
    cluster without workers ends the sweep, but the sweep never waits for
    it unseen.

:func:`execute` keeps a few runs per worker in flight, hands every finished
row to a callback as it arrives (the sweep writes it to disk at once), and
draws a progress bar on standard error (tqdm: runs done, failures, rate,
ETA). A pending SIGINT or SIGTERM (:mod:`pathfollow.interrupts`) stops it:
no new run starts, local runs in flight stop at their next step (not
recorded: the next sweep reruns them), and it returns. So does a backend
that can no longer run anything (``gone``: a cluster without workers or
without its scheduler), or a run lost without being asked to stop: the
runs not finished are missing and :attr:`Outcome.lost` says why.
"""
from __future__ import annotations

import asyncio
import concurrent.futures as cf
import math
import multiprocessing
import os
import queue
import shutil
import sys
import tempfile
import time
import warnings
from collections import deque
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Awaitable, Callable, Iterable, Sequence, cast

from .. import interrupts
from . import lifetime
from .specs import SpecError
from .worker import FINISHED, INTERRUPTED, Job, Task, dask_call, init_local, local_call

if TYPE_CHECKING:
    from multiprocessing.synchronize import Event

__all__ = ["LocalBackend", "DaskBackend", "SchedulerError", "Outcome", "execute",
           "default_workers", "connect", "CONNECT_TIMEOUT"]

CONNECT_TIMEOUT = 5.0
"""Seconds to wait for a scheduler's answer before giving up."""
IN_FLIGHT_PER_WORKER = 2
"""Runs queued per worker: the next is there when one ends."""
PRELOAD = ["pathfollow.sweep._forkserver", "pathfollow.sweep.worker", "pathfollow.scenarios", "pathfollow.metrics",
           "pathfollow.ssp.master"]
"""Imported once in the fork server, so that every worker starts with them loaded; the
first ties the fork server's life to this process's (:mod:`.lifetime`)."""
_DIED = "its worker process died during the run (a crash in an FMU's native code?)"
_POLL = 0.2  # s: how often the loop looks at signals and notes
_STOP_GRACE = 15.0  # s to let runs in flight stop after an interrupt
_LOOK = 1.0  # s between two looks at a cluster's workers


def _the_job(job: Job) -> Job:
    """The task that holds the job on the cluster (see :class:`DaskBackend`)."""
    return job


class _RowLost(cf.CancelledError):
    """A run's row that could not be fetched from the cluster: the run is missing."""

    def __init__(self, lost: str) -> None:
        super().__init__(lost)
        self.lost = lost


class SchedulerError(SpecError):
    """A scheduler that cannot be used (bad address, no answer): bad input."""


def default_workers() -> int:
    """The number of cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def crashed_row(task: Task, message: str, status: str = "crashed") -> dict[str, Any]:
    """The row of a run whose worker died (no metrics)."""
    return {"run": task.index, "status": status, "message": message, "ended_early": True}


class LocalBackend:
    """Runs on ``workers`` local processes (see the module docstring)."""

    def __init__(self, job: Job, workers: int) -> None:
        self.workers = workers
        self._job = job
        self._context = multiprocessing.get_context("forkserver")
        # Loaded once in the fork server, inherited by every worker it forks.
        self._context.set_forkserver_preload(PRELOAD)
        self._root = tempfile.mkdtemp(prefix="local-", dir=lifetime.process_folder())
        # Only this process holds the write end: the workers read end-of-file when it ends.
        self._lifeline, self._alive = self._context.Pipe(duplex=False)
        self.stop: Event | None = self._context.Event()
        """Set to stop the runs in flight; None once the backend is closed."""
        self._executor: cf.ProcessPoolExecutor | None = None
        self._notes: Any = None
        self.restarts = 0
        """Executors started after a worker died."""
        self._start()

    def _start(self) -> None:
        self._notes = self._context.Queue()
        # Written by the worker itself, not by a feeder thread: the report that a start-up
        # begins is in the pipe before the start-up can hang.
        self._startups = self._context.SimpleQueue()
        self._starting: dict[int, tuple[int, float, float]] = {}  # pid: run, deadline, bound
        self._executor = cf.ProcessPoolExecutor(
            max_workers=self.workers, mp_context=self._context, initializer=init_local,
            initargs=(self._job, self.stop, self._notes, self._root, self._lifeline,
                      self._startups))

    @property
    def capacity(self) -> int:
        return self.workers * IN_FLIGHT_PER_WORKER

    def submit(self, task: Task) -> cf.Future:
        assert self._executor is not None
        return self._executor.submit(local_call, task)

    @staticmethod
    def wait(futures: Iterable[cf.Future], timeout: float) -> set:
        """The futures done within ``timeout`` seconds (at least one, unless none is)."""
        done, _ = cf.wait(list(futures), timeout=timeout, return_when=cf.FIRST_COMPLETED)
        return done

    @staticmethod
    def is_broken(error: BaseException | None) -> bool:
        return isinstance(error, cf.process.BrokenProcessPool)

    def gone(self) -> str | None:
        """Why the sweep cannot go on: a worker's start-up passed its bound (it is ended).

        A worker that dies otherwise is replaced (:meth:`restart`).
        """
        while not self._startups.empty():
            pid, index, bound = self._startups.get()
            if bound is None:
                self._starting.pop(pid, None)
            else:
                self._starting[pid] = (index, time.monotonic() + bound, bound)
        now = time.monotonic()
        for pid, (index, deadline, bound) in self._starting.items():
            if now > deadline:
                # Killed, the worker breaks the executor, which terminates the others.
                process = getattr(self._executor, "_processes", {}).get(pid)
                if process is not None:
                    process.kill()
                return (f"a worker's start-up (opening the system, loading its FMUs, one step "
                        f"of run {index}) took longer than {bound:g} s; it was ended")
        return None

    def notes(self) -> list[tuple[int, str, str]]:
        """What dying workers said: ``(run index, status, message)``."""
        found = []
        while True:
            try:
                found.append(self._notes.get(timeout=0.05))
            except (queue.Empty, OSError, ValueError, EOFError):
                return found

    def restart(self) -> None:
        """A new executor after a worker died (the old one is unusable)."""
        self._shutdown(kill=True)
        self.restarts += 1
        self._start()

    def _shutdown(self, kill: bool) -> None:
        executor, self._executor = self._executor, None
        if executor is None:
            return
        if kill:
            processes = list(getattr(executor, "_processes", {}).values())
            executor.shutdown(wait=False, cancel_futures=True)
            for process in processes:
                if process.is_alive():
                    process.terminate()
            for process in processes:
                process.join(5)
        else:
            executor.shutdown(wait=True, cancel_futures=True)
        if self._notes is not None:
            self._notes.close()
            self._notes.join_thread()
            self._notes = None
        self._startups.close()

    def interrupt(self) -> None:
        """Tell the runs in flight to stop at their next step."""
        if self.stop is not None:  # None: closed, no run left in flight
            self.stop.set()

    def close(self, kill: bool = False) -> None:
        try:
            self._shutdown(kill)
        finally:
            # After the shutdown: a worker still there then ends on its lifeline.
            self._alive.close()
            self._lifeline.close()
            shutil.rmtree(self._root, ignore_errors=True)
            # Release the event's semaphores now: the command ends with os._exit,
            # which would leave them to the resource tracker's warning.
            self.stop = None
            import gc
            gc.collect()


def connect(address: str, timeout: float = CONNECT_TIMEOUT):
    """A ``distributed.Client`` of the scheduler at ``address``, or :class:`SchedulerError`.

    Before the client, one connection asks the address for its identity, the
    connection, dask's handshake and the answer all within ``timeout``
    seconds. The client alone would wait for a handshake forever from a
    server that accepts and stays silent, and read another protocol's bytes
    as the length of a frame (an allocation of exabytes): whatever fails
    there is a scheduler that cannot be used, said in one line.
    """
    import logging

    from distributed import Client
    from distributed.comm.addressing import parse_address
    from distributed.comm.registry import get_backend
    for name in ("distributed", "distributed.client", "distributed.comm", "distributed.core"):
        logging.getLogger(name).setLevel(logging.CRITICAL)  # one line of ours, not theirs
    try:
        scheme, location = parse_address(address)
        get_backend(scheme).get_address_host_port(location)
    except (ValueError, TypeError) as error:
        raise SchedulerError(f"--scheduler {address}: not a scheduler address "
                             f"({_describe(error)})") from None
    try:
        identity = _identity(address, timeout)
    except (OSError, TimeoutError) as error:  # nobody listens, or no answer in time
        raise SchedulerError(f"--scheduler {address}: no scheduler answered within "
                             f"{timeout:g} s ({_describe(error)})") from None
    except Exception as error:  # noqa: BLE001 - any other protocol's bytes, read as dask's
        raise SchedulerError(f"--scheduler {address}: what answers there does not speak "
                             f"dask's protocol ({_describe(error)})") from None
    kind = identity.get("type") if isinstance(identity, dict) else None
    if kind != "Scheduler":
        raise SchedulerError(f"--scheduler {address}: a dask {kind or 'server'} answers there, "
                             "not a scheduler")
    try:
        return Client(address, timeout=timeout, set_as_default=False)
    except Exception as error:  # noqa: BLE001 - it answered, then failed the client
        raise SchedulerError(f"--scheduler {address}: the scheduler refused the client "
                             f"({_describe(error)})") from None


def _identity(address: str, timeout: float) -> Any:
    """What the dask server at ``address`` says it is, within ``timeout`` seconds."""
    import asyncio

    from distributed.comm.core import connect as open_comm
    from distributed.core import send_recv

    async def ask() -> Any:
        comm = await open_comm(address, timeout=timeout)
        try:
            return await send_recv(comm, op="identity")
        finally:
            comm.abort()

    async def bounded() -> Any:
        return await asyncio.wait_for(ask(), timeout)

    # A loop of its own in a thread of its own: the caller may be inside an event loop.
    with cf.ThreadPoolExecutor(1, thread_name_prefix="pathfollow-scheduler") as pool:
        return pool.submit(asyncio.run, bounded()).result()


class DaskBackend:
    """Runs on an existing dask.distributed cluster (see the module docstring)."""

    def __init__(self, job: Job, address: str, timeout: float = CONNECT_TIMEOUT) -> None:
        self.address = address
        self.timeout = timeout
        self.client = connect(address, timeout)
        # Client.wait_for_workers and scheduler_info ask the scheduler with no time
        # limit: a scheduler that stops answering after the handshake would hold the
        # sweep here for ever. Each question below is bounded by ``timeout``.
        until = time.monotonic() + timeout
        while True:
            try:
                workers = {name: w for name, w in self._ask(-1).get("workers", {}).items()
                           if w.get("status", "running") == "running"}
            except Exception:  # noqa: BLE001 - no answer, in whatever way it fails
                self.client.close()
                raise SchedulerError(f"--scheduler {address}: the scheduler did not answer "
                                     f"within {timeout:g} s") from None
            if workers:
                break
            if time.monotonic() > until:
                self.client.close()
                raise SchedulerError(f"--scheduler {address}: the scheduler has no workers "
                                     f"(none joined within {timeout:g} s)")
            time.sleep(0.1)
        self.workers = max(1, sum(int(w.get("nthreads", 1)) for w in workers.values()))
        self._prefix = f"pathfollow-sweep-{job.digest[:12]}-{os.getpid()}-{time.time_ns()}"
        self._submitted: list[Any] = []
        with warnings.catch_warnings():
            # Dask warns of a graph over 10 MB: a large system is sent once all the same.
            warnings.simplefilter("ignore", UserWarning)
            self._job = self.client.submit(_the_job, job, pure=False, key=f"{self._prefix}-job")
        self._look_at = 0.0             # monotonic time of the next look at the cluster
        self._alone_since: float | None = None  # since when no worker or no answer
        self._spread_to = len(workers)  # workers when the job was last copied to all
        self._spread()

    def _ask(self, n_workers: int) -> dict[str, Any]:
        """The scheduler's identity (with ``n_workers`` workers' detail), within ``timeout`` s."""
        scheduler = self.client.scheduler
        if scheduler is None:  # the client closed
            raise ConnectionError(f"--scheduler {self.address}: the client has no scheduler")
        identity = self.client.sync(scheduler.identity, n_workers=n_workers,
                                    callback_timeout=self.timeout)
        if not isinstance(identity, dict):
            raise TypeError(f"--scheduler {self.address}: the scheduler's identity is a "
                            f"{type(identity).__name__}, not a dict")
        return identity

    def _spread(self) -> None:
        """Copy the job to every worker, within ``timeout`` seconds."""
        try:
            self.client.replicate([self._job], callback_timeout=self.timeout)
        except Exception:  # noqa: BLE001 - the runs then go where the job is; gone() says more
            pass

    @property
    def capacity(self) -> int:
        return self.workers * IN_FLIGHT_PER_WORKER

    def submit(self, task: Task) -> cf.Future:
        """The run's row: a future done once the row is in this process.

        Not dask's future: a dask future is done when the run has finished
        on a worker, and its ``result()`` then fetches the row with no time
        limit. A worker that dies between the two (every worker killed just
        as a run finished) loses the row; dask then resets the future and
        waits, without end, for a worker to compute it again, and the
        caller, blocked in ``result()``, never looks at the cluster again.
        So the row is fetched on the client's event loop, and the caller
        only waits, with a timeout, for this future.
        """
        row: cf.Future = cf.Future()
        loop = self.client.loop
        try:
            if loop is None:  # no event loop to fetch the row on: the client is closed
                raise ConnectionError("the client has no event loop")
            future = self.client.submit(dask_call, self._job, task, pure=False,
                                        key=f"{self._prefix}-{task.index}")
        except Exception:  # noqa: BLE001 - dask's ClosedClientError
            if self.client.status == "running":
                raise
            # The scheduler was lost since the last look: a run cancelled, as dask's are.
            row.cancel()
            return row
        self._submitted.append(future)

        def settle(fetched: asyncio.Future) -> None:
            # Every outcome is read, so that asyncio has no "exception never retrieved".
            error = None if fetched.cancelled() else fetched.exception()
            if fetched.cancelled():
                row.cancel()
            elif row.set_running_or_notify_cancel():  # False: the sweep gave the row up
                if error is None:
                    row.set_result(fetched.result())
                else:
                    row.set_exception(error)

        def start() -> None:
            asyncio.ensure_future(self._fetch(future, task)).add_done_callback(settle)

        # Not run_coroutine_threadsafe: a row given up (an interrupt) would cancel
        # dask's gather, which other rows' gathers may be sharing.
        loop.add_callback(start)
        return row

    async def _fetch(self, future: Any, task: Task) -> dict[str, Any]:
        """The row of ``future``, when dask has it (computed again if its worker died)."""
        try:
            # distributed's gather is not annotated: with asynchronous=True it
            # returns an awaitable, which its inferred return type does not say.
            gathered = cast(Awaitable[dict[str, Any]],
                            self.client.gather(future, asynchronous=True))
            return await gathered
        except cf.CancelledError:
            raise  # the sweep cancelled it, or the client lost the scheduler
        except Exception as error:  # noqa: BLE001 - the run's end, or the row's way here
            if future.status == "error":
                raise  # the run's own end (e.g. KilledWorker): a row says so
            # The run may have finished; its row did not arrive: not a row, a run lost.
            raise _RowLost(f"run {task.index}: its row could not be fetched "
                           f"({_describe(error)})") from None

    wait = staticmethod(LocalBackend.wait)

    @staticmethod
    def is_broken(error: BaseException | None) -> bool:
        return False

    def gone(self) -> str | None:
        """Why the cluster can no longer run the sweep, or None while it can.

        The client lost the scheduler (which cancels every future), or the
        scheduler has had no worker, or has not answered, for ``timeout``
        seconds: dask would keep the runs waiting for a worker forever.
        """
        if self.client.status != "running":
            return f"--scheduler {self.address}: the connection to the scheduler was lost"
        if self._job.status == "error":  # e.g. a scheduler of another pathfollow version
            error = _exception(self._job)
            cause = "" if error is None else f" ({_describe(error)})"
            return (f"--scheduler {self.address}: the cluster could not take the sweep's "
                    f"system{cause}")
        now = time.monotonic()
        if now < self._look_at:
            return None
        self._look_at = now + _LOOK
        try:
            # The scheduler's identity with no per-worker detail: its worker count.
            workers = int(self._ask(0).get("n_workers", 0))
        except Exception:  # noqa: BLE001 - no answer, in whatever way it fails
            workers = None
        if workers:
            self._alone_since = None
            if workers > self._spread_to:  # workers joined: they need the job too
                self._spread()
            self._spread_to = workers
            return None
        self._spread_to = 0
        if self._alone_since is None:
            self._alone_since = now
        if now - self._alone_since < self.timeout:
            return None
        what = "had no worker" if workers == 0 else "not answered"
        return f"--scheduler {self.address}: the scheduler has {what} for {self.timeout:g} s"

    def notes(self) -> list[tuple[int, str, str]]:
        return []

    def restart(self) -> None:  # dask replaces its workers itself
        pass

    def interrupt(self) -> None:
        pass  # remote runs cannot be told; their futures are cancelled

    def close(self, kill: bool = False) -> None:
        try:
            pending = [f for f in self._submitted if not f.done()]
            if pending:
                self.client.cancel(pending, force=True)
            self.client.cancel([self._job], force=True)
        except Exception:  # noqa: BLE001 - closing must not mask what ended the sweep
            pass
        self.client.close()


@dataclass
class Outcome:
    """How :func:`execute` ended.

    Attributes
    ----------
    finished : int
        Rows handed to the callback.
    failed : int
        Of those, the rows whose status is not ``ok``.
    signum : int or None
        The signal that stopped it, if one did.
    elapsed : float
        Wall time [s].
    first_row : float or None
        Seconds from the start to the first finished row (worker start-up
        and the first run).
    statuses : dict of str to int
        Status -> rows handed to the callback.
    lost : str or None
        Why it ended with runs neither finished nor stopped by a signal
        (the backend is gone, or lost a run), else None.
    """

    finished: int = 0
    failed: int = 0
    signum: int | None = None
    elapsed: float = 0.0
    first_row: float | None = None
    statuses: dict[str, int] = field(default_factory=dict)
    lost: str | None = None


def _progress(total: int, initial: int, enabled: bool):
    from tqdm import tqdm
    return tqdm(total=total, initial=initial, unit="run", desc="sweep", file=sys.stderr,
                dynamic_ncols=True, mininterval=0.5, smoothing=0.1, disable=not enabled)


def execute(backend, tasks: Sequence[Task], on_row: Callable[[dict[str, Any]], None], *,
            total: int | None = None, done_before: int = 0, failed_before: int = 0,
            progress: bool = True) -> Outcome:
    """Run every task on the backend; hand each finished row to ``on_row``.

    Parameters
    ----------
    backend : LocalBackend or DaskBackend
    tasks : sequence of Task
        The runs still to do.
    on_row : callable
        Called in this process with each finished row (status in
        :data:`~pathfollow.sweep.worker.FINISHED`), as it arrives.
    total, done_before, failed_before : int
        For the progress bar: the sweep's size and what earlier sweeps finished.
    progress : bool
        Draw the bar.

    Returns
    -------
    Outcome
    """
    outcome = Outcome()
    started = time.monotonic()
    todo = deque(tasks)
    suspects: deque[Task] = deque()  # in flight when a worker died: re-run one at a time
    alone: Task | None = None        # the suspect running alone now
    inflight: dict[Any, Task] = {}
    bar = _progress(total if total is not None else len(tasks) + done_before, done_before,
                    progress)
    failures = failed_before
    bar.set_postfix(failed=failures, refresh=False)
    stopping, stop_by = False, math.inf

    def finish(row: dict[str, Any]) -> None:
        nonlocal failures
        on_row(row)
        outcome.finished += 1
        outcome.statuses[row["status"]] = outcome.statuses.get(row["status"], 0) + 1
        if outcome.first_row is None:
            outcome.first_row = time.monotonic() - started
        if row["status"] != "ok":
            outcome.failed += 1
            failures += 1
        bar.update(1)
        bar.set_postfix(failed=failures, refresh=False)

    def collect(future, task: Task, lost: list[Task]) -> None:
        try:
            row = future.result()
        except cf.CancelledError as error:
            if not stopping and outcome.lost is None:  # not by us: the backend lost it
                why = getattr(error, "reason", None)  # dask's FutureCancelledError says why
                outcome.lost = backend.gone() or getattr(error, "lost", None) or (
                    f"run {task.index} was cancelled" + (f" ({why})" if why else ""))
            return
        except BaseException as error:  # noqa: BLE001 - a run's end, recorded
            if backend.is_broken(error):
                lost.append(task)
            else:
                finish(crashed_row(task, _describe(error)))
            return
        if row.get("status") in FINISHED:
            finish(row)
        # else interrupted: not finished, the next sweep runs it

    try:
        with interrupts.deferred():
            while todo or suspects or inflight:
                if outcome.lost is None and not stopping:
                    outcome.lost = backend.gone()
                if outcome.lost is not None:
                    # Nothing more will run: keep the rows that arrived, the rest is missing.
                    for future, task in list(inflight.items()):
                        if future.done():
                            del inflight[future]
                            collect(future, task, [])
                    break
                signum = interrupts.pending()
                if signum is not None and not stopping:
                    stopping, outcome.signum = True, signum
                    stop_by = time.monotonic() + _STOP_GRACE
                    backend.interrupt()
                    for future in list(inflight):
                        if future.cancel():
                            del inflight[future]
                if stopping:
                    if not inflight or time.monotonic() > stop_by:
                        break
                elif suspects or alone is not None:
                    if alone is None and not inflight:
                        alone = suspects.popleft()
                        inflight[backend.submit(alone)] = alone
                else:
                    while todo and len(inflight) < backend.capacity:
                        task = todo.popleft()
                        inflight[backend.submit(task)] = task
                if not inflight:
                    continue
                lost: list[Task] = []
                for future in backend.wait(inflight, _POLL):
                    task = inflight.pop(future)
                    if task is alone:
                        alone = None
                        if backend.is_broken(_exception(future)) and not stopping:
                            # It ran alone and its worker died: it is the one.
                            said = {i: (st, m) for i, st, m in backend.notes()}
                            status, message = said.get(task.index, ("crashed", _DIED))
                            backend.restart()
                            finish(crashed_row(task, message, status))
                            continue
                    collect(future, task, lost)
                if not lost:
                    continue
                # A worker died: the executor is broken, every run in flight is lost with it.
                for future, task in list(inflight.items()):
                    del inflight[future]
                    if future.done() and not backend.is_broken(_exception(future)):
                        collect(future, task, lost)
                    else:
                        lost.append(task)
                said = {index: (status, message) for index, status, message in backend.notes()}
                if stopping:
                    break
                backend.restart()
                for task in lost:
                    if task.index in said:
                        status, message = said[task.index]
                        finish(crashed_row(task, message, status))
                    else:
                        suspects.append(task)
    finally:
        bar.close()
    outcome.elapsed = time.monotonic() - started
    return outcome


def _exception(future) -> BaseException | None:
    try:
        return future.exception(timeout=0)
    except (cf.CancelledError, cf.TimeoutError):
        return None
    except Exception as error:  # noqa: BLE001 - dask futures raise other kinds
        return error


def _describe(error: BaseException) -> str:
    name = type(error).__name__
    text = " ".join(str(error).split())
    if name == "KilledWorker":
        return (f"its worker process died during the run, on every worker dask tried "
                f"(KilledWorker: {text})")
    return f"{name}: {text}" if text else name
