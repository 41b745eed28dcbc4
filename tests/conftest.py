"""Shared fixtures: the real FMUs, built once per test session."""
from __future__ import annotations

from pathlib import Path

import pytest

from pathfollow.fmus.build import build_all


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Build every FMU with pythonfmu into a session folder; return it."""
    folder = tmp_path_factory.mktemp("fmus")
    build_all(folder)
    return folder
