"""One FMI 2.0 logger callback for the whole process.

fmpy formats an FMU's printf-style log message in C (``fmpy.logging``,
``addLoggerProxy``) and forwards it to ONE process-wide function pointer:
the logger of the callbacks handed to ``addLoggerProxy`` last. FMUs
instantiated with fmpy's default callbacks log through that same pointer.
Whoever registers a ctypes callback that can later be freed (the bound
method of an object that the garbage collector reclaims, a closure passed
to ``fmpy.simulate_fmu(logger=...)``, which lives only during the call)
therefore leaves the pointer dangling: the next FMU that logs anywhere in
the process jumps into freed memory and the process dies (SIGSEGV or
SIGILL). Valgrind and AddressSanitizer do not see it, because the memory
belongs to libffi's closure allocator.

This module registers one callback, created at import and never freed.
Each instance's callbacks carry a distinct ``componentEnvironment`` token,
which FMI 2.0 requires the FMU to pass back with every message; the token
routes the message to its sink through a registry that holds the sinks
weakly, so a sink's life is its owner's. A message with a token that no
live sink holds (an FMU instantiated with fmpy's default callbacks, or one
that does not return the environment) is printed as fmpy's default
logger prints it.
"""
from __future__ import annotations

import itertools
import sys
import threading
import weakref
from ctypes import byref, c_void_p
from typing import Any, Protocol

from fmpy.fmi2 import (defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy.logging import addLoggerProxy
from fmpy.model_description import ModelDescription

__all__ = ["LogSink", "callbacks", "install", "simulate_fmu"]

_LABELS = ("OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING")


class LogSink(Protocol):
    """What receives the messages of one FMU instance."""

    def record(self, status: int, category: bytes | None, message: bytes | None) -> None:
        """Keep one message: FMI 2.0 status code, category and text (raw bytes)."""


_sinks: "weakref.WeakValueDictionary[int, LogSink]" = weakref.WeakValueDictionary()
_tokens = itertools.count(1)  # 0 would be NULL, which some FMUs pass for "no environment"
_lock = threading.Lock()


def _print(status: int, message: bytes | None) -> None:
    """Print as fmpy's default logger does (``fmpy.fmi1.printLogMessage``)."""
    label = _LABELS[status] if 0 <= status < len(_LABELS) else str(status)
    print(f"[{label}] {(message or b'').decode('utf-8', 'replace')}", file=sys.stdout)


def _route(environment: int | None, instance_name: bytes | None, status: int,
           category: bytes | None, message: bytes | None) -> None:
    sink = _sinks.get(environment or 0)
    if sink is None:
        _print(status, message)
    else:
        sink.record(status, category, message)


# Module globals live until the interpreter ends, so the C proxy's pointer
# never dangles. The structure only carries the thunk to addLoggerProxy.
_THUNK = fmi2CallbackLoggerTYPE(_route)
_REGISTRATION = fmi2CallbackFunctions()


def install() -> None:
    """Make the process-wide logger pointer ours again.

    Cheap and idempotent. Called before every instantiation, because any
    other code in the process (fmpy's ``simulate_fmu(logger=...)``, for
    one) may have replaced the pointer since; its callback may already be
    freed.
    """
    with _lock:
        _REGISTRATION.logger = _THUNK  # the proxy replaces it by itself each time
        addLoggerProxy(byref(_REGISTRATION))


def callbacks(sink: LogSink) -> fmi2CallbackFunctions:
    """Return FMI 2.0 callbacks whose log messages reach ``sink``.

    Parameters
    ----------
    sink : LogSink
        Receives every message of the instance created with these
        callbacks, for as long as the sink lives; it is held weakly, so
        keep it alive as long as the instance (it is usually the object
        that owns the instance).

    Returns
    -------
    fmi2CallbackFunctions
        Pass to ``fmi2Instantiate`` (``FMU2Slave.instantiate(callbacks=...)``)
        and keep alive until the instance is freed, as FMI 2.0 requires.
        Its ``logger`` is fmpy's C formatter, which forwards to this
        module's one callback.
    """
    install()
    with _lock:
        token = next(_tokens)
        _sinks[token] = sink
    functions = fmi2CallbackFunctions()
    functions.logger = _REGISTRATION.logger  # fmpy's C formatter, never freed
    functions.allocateMemory = defaultCallbacks.allocateMemory  # module globals of fmpy
    functions.freeMemory = defaultCallbacks.freeMemory
    functions.componentEnvironment = c_void_p(token)
    return functions


def simulate_fmu(filename: str, sink: LogSink,
                 model_description: ModelDescription | None = None, **options: Any) -> Any:
    """:func:`fmpy.simulate_fmu` with the FMU's messages sent to ``sink``.

    Use it instead of ``fmpy.simulate_fmu(logger=...)``, whose callback is
    freed when the call returns while fmpy's C formatter keeps pointing at
    it. The FMU is instantiated here, with :func:`callbacks`, and freed
    after the run.

    Parameters
    ----------
    filename : str
        An FMU file or the folder it was extracted to.
    sink : LogSink
        Receives every message of the run.
    model_description : fmpy.model_description.ModelDescription, optional
        Read from ``filename`` when not given.
    **options
        Passed to :func:`fmpy.simulate_fmu` (``stop_time``, ``start_values``,
        ``input``, ...); not ``fmu_instance`` or ``logger``.

    Returns
    -------
    numpy structured array
        What :func:`fmpy.simulate_fmu` returns. Its exceptions pass through.

    Raises
    ------
    ValueError
        If the FMU has no co-simulation interface.
    """
    import os
    import shutil

    from fmpy import extract, read_model_description
    from fmpy import simulate_fmu as fmpy_simulate
    from fmpy.fmi2 import FMU2Slave

    folder = filename if os.path.isdir(filename) else extract(filename)
    try:
        md = model_description or read_model_description(folder, validate=False)
        if md.coSimulation is None:
            raise ValueError(f"{filename}: not a co-simulation FMU (no CoSimulation element)")
        slave = FMU2Slave(guid=md.guid, unzipDirectory=folder,
                          modelIdentifier=md.coSimulation.modelIdentifier,
                          instanceName=md.modelName)
        slave.instantiate(callbacks=callbacks(sink), loggingOn=True)
        try:
            return fmpy_simulate(folder, model_description=md, fmu_instance=slave, **options)
        finally:
            slave.freeInstance()
    finally:
        if folder != filename:
            shutil.rmtree(folder, ignore_errors=True)
