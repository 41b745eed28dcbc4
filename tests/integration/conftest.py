"""Shared fixtures of the integration tests that need more than the built FMUs."""
from __future__ import annotations

from pathlib import Path

import pytest

import native_fmus


@pytest.fixture(scope="session")
def c_fmus(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The C test FMUs of ``tests/data/fmus`` (model -> ``.fmu``), compiled once per
    session in one folder; tests read them, or copy them to change them."""
    return native_fmus.build_all(tmp_path_factory.mktemp("c-fmus"),
                                 native_fmus.require_compiler())
