"""Shared fixtures: the real FMUs, built once per test session."""
from __future__ import annotations

from pathlib import Path

import pytest

from pathfollow.cli import end_process
from pathfollow.fmus.build import build_all


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Build every FMU with pythonfmu into a session folder; return it."""
    folder = tmp_path_factory.mktemp("fmus")
    build_all(folder)
    return folder


_EXIT_STATUS: list[int] = []


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    _EXIT_STATUS.append(int(exitstatus))


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config: pytest.Config) -> None:
    """End the process with pytest's status once everything is reported.

    pythonfmu's native library has been seen to abort the interpreter's
    teardown ("corrupted double-linked list") after a session that loaded
    many FMUs, which would turn a passing run into SIGABRT after its summary
    was printed (the `pathfollow` command ends the same way, for the same
    reason, :func:`pathfollow.cli.end_process`). Everything is written by now.
    """
    if _EXIT_STATUS:
        end_process(_EXIT_STATUS[-1])
