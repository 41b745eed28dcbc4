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

    Past the exit handlers, in which pythonfmu 0.7 corrupts the heap of a
    process that ran a Python FMU and glibc may then abort ("corrupted
    double-linked list"), turning a passing run into SIGABRT after its
    summary: :func:`pathfollow.cli.end_process` says why and
    ``tests/integration/test_pythonfmu_teardown.py`` shows it.
    """
    if _EXIT_STATUS:
        end_process(_EXIT_STATUS[-1])
