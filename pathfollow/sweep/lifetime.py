"""A local sweep's processes and temporary folders end with the sweep's process.

A local sweep runs in four kinds of process: the sweep's own (the parent),
and three it starts through :mod:`multiprocessing`: the resource tracker
and the fork server (the parent's children), and the worker processes (the
fork server's children). When the parent ends without running its exit
code (``kill -9``, the OOM killer) none of the others notices: each worker
holds write ends of the executor's queues, of the fork server's "alive"
pipe and of the resource tracker's pipe, so none of them ever reads
end-of-file, and they wait for work forever.

So each worker is tied to the parent twice:

* On Linux, ``prctl(PR_SET_PDEATHSIG, SIGKILL)`` (:func:`die_with_parent`)
  in the fork server, whose parent is the sweep's process, and in each
  worker, whose parent is the fork server: the kernel kills the fork
  server when the parent dies, and then the workers, even a worker stuck
  in an FMU's native code. The signal is tied to the *thread* that forked:
  the fork server is started by the thread that starts the first worker.
* Everywhere, a thread of each worker (:func:`watch_parent`) blocks on a
  pipe whose only write end the parent holds; end-of-file means the
  parent is gone, and the worker ends. This also covers a fork server
  started before the sweep's (without :func:`die_with_parent`), and
  systems without ``prctl``.

Once the workers are gone the fork server and the resource tracker read
end-of-file on their pipes and end by themselves.

The temporary folders of a process's local sweeps are all in one folder
of the system's temporary directory, ``pathfollow-sweep-<pid>-*``
(:func:`process_folder`), which lives as long as the process (the fork
server does) and names multiprocessing's own folder (``pymp-*``, beside
it: inside, the fork server's socket path could pass the 107 bytes a Unix
socket's may have). Both are removed at the process's exit by
multiprocessing's exit function (:func:`pathfollow.cli.end_process` runs
it before it ends the process). What a ``kill -9`` left is removed by the
next local sweep (:func:`remove_stale`): a folder whose process is dead,
and the ``pymp-*`` folder it names.
"""
from __future__ import annotations

import ctypes
import errno
import os
import re
import shutil
import signal
import sys
import tempfile
import threading
from pathlib import Path as FilePath
from typing import Any

__all__ = ["die_with_parent", "watch_parent", "process_folder", "remove_stale", "PREFIX",
           "ORPHANED", "MAX_TEMPORARY_DIRECTORY", "check_temporary_directory"]

PREFIX = "pathfollow-sweep-"
"""Start of the name of a process's folder: ``pathfollow-sweep-<pid>-<random>``."""
ORPHANED = 70
"""Exit status of a worker that ended because the sweep's process was gone."""
MAX_TEMPORARY_DIRECTORY = 107 - len("/pymp-xxxxxxxx/listener-xxxxxxxx")
"""Longest temporary directory [bytes] a local sweep can work in: the fork server's socket,
``<TMPDIR>/pymp-*/listener-*``, must fit the 107 bytes of a Unix socket's path."""


def check_temporary_directory() -> None:
    """Refuse a temporary directory too long for the fork server's socket.

    Raises
    ------
    OSError
        ``ENAMETOOLONG``, naming the directory and the limit.
    """
    directory = tempfile.gettempdir()
    size = len(os.fsencode(directory))
    if size > MAX_TEMPORARY_DIRECTORY:
        raise OSError(errno.ENAMETOOLONG,
                      f"is {size} bytes; a local sweep needs a temporary directory (TMPDIR) of "
                      f"at most {MAX_TEMPORARY_DIRECTORY}, for its fork server's socket: set "
                      "TMPDIR to a shorter folder", directory)

_PR_SET_PDEATHSIG = 1  # linux/prctl.h
_NAME = re.compile(re.escape(PREFIX) + r"(\d+)-[A-Za-z0-9_]+")
_MULTIPROCESSING = "multiprocessing-folder"  # in a process folder: the name of its pymp-*
_CLOCK_SLACK = 2.0  # s: process start times are known to about a second (boot time, jiffies)
_folder: dict[str, Any] = {"path": None, "pid": None}


def die_with_parent() -> bool:
    """Have the kernel SIGKILL this process when its parent ends.

    Returns
    -------
    bool
        True if set (Linux ``prctl(PR_SET_PDEATHSIG)``), False where there
        is no such call (the caller relies on :func:`watch_parent`).
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def watch_parent(lifeline) -> threading.Thread:
    """End this process (status :data:`ORPHANED`) when ``lifeline`` reads end-of-file.

    Parameters
    ----------
    lifeline : multiprocessing.connection.Connection
        The read end of a pipe whose write end only the sweep's process
        holds and never writes to: the kernel closes it when that process
        ends, however it ends.

    Returns
    -------
    threading.Thread
        The daemon thread that waits.
    """
    def wait() -> None:
        while True:
            try:
                lifeline.recv_bytes()
            except (EOFError, OSError):
                os._exit(ORPHANED)  # the parent is gone: nobody wants the runs or the files

    thread = threading.Thread(target=wait, name="pathfollow-sweep-lifeline", daemon=True)
    thread.start()
    return thread


def process_folder() -> FilePath:
    """This process's folder for its local sweeps' temporary files, made once.

    Made in the system's temporary directory as ``pathfollow-sweep-<pid>-*``
    after :func:`remove_stale` there. It names multiprocessing's own
    temporary folder (made now if there is none yet), so that what a
    ``kill -9`` leaves of that is known to be ours. It is removed at the
    process's exit by multiprocessing's exit function, after
    multiprocessing's folder (``exitpriority`` below its ``-100``).
    """
    from multiprocessing import util

    path = _folder["path"]
    if path is not None and _folder["pid"] == os.getpid() and path.is_dir():
        return path
    remove_stale()
    path = FilePath(tempfile.mkdtemp(prefix=f"{PREFIX}{os.getpid()}-"))
    util.Finalize(None, shutil.rmtree, args=(str(path),), kwargs={"ignore_errors": True},
                  exitpriority=-101)
    (path / _MULTIPROCESSING).write_text(util.get_temp_dir())
    _folder["path"], _folder["pid"] = path, os.getpid()
    return path


def remove_stale(directory: str | os.PathLike | None = None) -> list[FilePath]:
    """Remove the process folders in ``directory`` whose process is dead.

    A folder is stale when it is this user's, and no process of its pid is
    alive, or the one alive started after the folder was last changed (the
    pid was reused). A folder of a live sweep, in this process or another,
    is never removed.

    Parameters
    ----------
    directory : path, optional
        Default: the system's temporary directory (``tempfile.gettempdir()``).

    Returns
    -------
    list of Path
        The folders removed.
    """
    directory = FilePath(directory if directory is not None else tempfile.gettempdir())
    removed = []
    try:
        entries = list(os.scandir(directory))
    except OSError:
        return removed
    for entry in entries:
        match = _NAME.fullmatch(entry.name)
        if match is None:
            continue
        try:
            info = entry.stat(follow_symlinks=False)
        except OSError:
            continue
        if not entry.is_dir(follow_symlinks=False) or info.st_uid != os.getuid():
            continue
        if _alive(int(match.group(1)), info.st_mtime, FilePath(entry.path)):
            continue
        _remove_multiprocessing_folder(FilePath(entry.path))
        shutil.rmtree(entry.path, ignore_errors=True)
        if not os.path.lexists(entry.path):
            removed.append(FilePath(entry.path))
    return removed


def _remove_multiprocessing_folder(folder: FilePath) -> None:
    """Remove the ``pymp-*`` folder a dead process's folder names, if it is beside it."""
    try:
        named = FilePath((folder / _MULTIPROCESSING).read_text())
    except (OSError, ValueError):
        return
    if named.parent == folder.parent and named.name.startswith("pymp-") \
            and named.is_dir() and not named.is_symlink():
        shutil.rmtree(named, ignore_errors=True)


def _alive(pid: int, changed: float, path: FilePath) -> bool:
    """Whether the process ``pid`` may be the one that made ``path``, last changed at ``changed``."""
    import psutil
    if pid == os.getpid():  # ours, or an earlier process's that had our pid
        return _folder["path"] is not None and path.name == _folder["path"].name
    try:
        process = psutil.Process(pid)
        if process.status() == psutil.STATUS_ZOMBIE:
            return False
        # Its maker started before the folder last changed; a later process only has its pid.
        return process.create_time() <= changed + _CLOCK_SLACK
    except psutil.NoSuchProcess:
        return False
    except psutil.Error:  # not ours to look at: keep the folder
        return True

