"""The build leaves nothing of its staging folder imported (real pythonfmu builds)."""
from __future__ import annotations

import sys

import pytest

from pathfollow.fmus.build import build_fmu, fingerprint, runtime_package

pytestmark = pytest.mark.integration


def test_builds_in_one_process_import_nothing_from_deleted_staging_folders(tmp_path):
    """pythonfmu imports each script in this process; the staging folder is then
    deleted. A module left cached would point the next build of the same sources
    at the deleted folder (a law module no earlier build imported is not found)."""
    package = runtime_package(fingerprint())
    for model in ("Unicycle", "CarDTFL"):
        assert build_fmu(model, tmp_path).is_file()
        left = [m for m in sys.modules if m == package or m.startswith(package + ".")
                or m.startswith(f"pathfollow_{model.lower()}_")]
        assert left == [], left
