"""SIGINT/SIGTERM handling: raised outside a run, recorded during one."""
from __future__ import annotations

import os
import signal

import pytest

from pathfollow import interrupts


@pytest.fixture
def handlers():
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    interrupts.install()
    yield
    interrupts.clear()
    for signum, handler in saved.items():
        signal.signal(signum, handler)


@pytest.mark.parametrize("signum, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_outside_a_run_the_signal_raises_with_the_shells_status(handlers, signum, status):
    with pytest.raises(interrupts.Interrupted) as caught:
        os.kill(os.getpid(), signum)
        signal.sigtimedwait([], 0)  # give the handler its chance
    assert caught.value.status == status
    assert interrupts.pending() is None


def test_during_a_run_it_is_recorded_and_the_master_is_told(handlers):
    with interrupts.deferred():
        assert interrupts.stop_reason() is None
        os.kill(os.getpid(), signal.SIGTERM)
        os.kill(os.getpid(), signal.SIGINT)   # the first one counts
        assert interrupts.pending() == signal.SIGTERM
        assert "SIGTERM" in interrupts.stop_reason()
    assert interrupts.pending() == signal.SIGTERM   # still there for the caller
