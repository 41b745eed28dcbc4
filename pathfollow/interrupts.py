"""SIGINT and SIGTERM: stop cleanly, keep every row, leave nothing behind.

Outside a run the signals raise :class:`Interrupted`, which unwinds every
context (temporary folders, FMU instances) and ends the command with
``128 + signal number`` (130 for SIGINT, 143 for SIGTERM) and one line.

During a run the FMUs execute Python code inside the same interpreter
(pythonfmu): an exception raised there would surface as the FMU's fatal
error instead. So while :func:`deferred` is active the handler only
records the signal; the master asks :func:`pending` between steps, stops,
and the command writes the rows computed so far before it ends.
"""
from __future__ import annotations

import contextlib
import signal
from dataclasses import dataclass
from typing import Iterator

__all__ = ["Interrupted", "install", "deferred", "pending", "describe", "stop_reason",
           "clear"]

_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@dataclass
class _State:
    deferred: int = 0  # how many deferred() blocks are open
    pending: int | None = None  # the first signal received while deferred


_state = _State()


class Interrupted(BaseException):
    """A SIGINT or SIGTERM outside a run (a BaseException, as KeyboardInterrupt)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum

    @property
    def status(self) -> int:
        """The exit status a shell expects: ``128 + signal number``."""
        return 128 + self.signum


def _handler(signum: int, frame: object) -> None:
    if _state.deferred:
        if _state.pending is None:
            _state.pending = signum
        return
    raise Interrupted(signum)


def install() -> None:
    """Handle SIGINT and SIGTERM as this module says (call once, in the main thread)."""
    for signum in _SIGNALS:
        signal.signal(signum, _handler)


def pending() -> int | None:
    """The first signal received while deferred, or None."""
    return _state.pending


def stop_reason() -> str | None:
    """For :attr:`~pathfollow.ssp.master.RunOptions.stop_requested`: why to stop, or None."""
    signum = pending()
    return None if signum is None else describe(signum)


def describe(signum: int) -> str:
    """``"interrupted (SIGINT)"``, for the run's message."""
    return f"interrupted ({signal.Signals(signum).name})"


def clear() -> None:
    """Forget a pending signal (for a caller that goes on after handling one)."""
    _state.pending = None


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """Record the signals instead of raising them, for the span of a run.

    A signal received meanwhile stays pending afterwards: the caller reads
    :func:`pending`, writes what it has, and ends with its status.
    """
    _state.deferred += 1
    try:
        yield
    finally:
        _state.deferred -= 1
