"""Shared fixtures of the integration tests that need more than the built FMUs."""
from __future__ import annotations

import fcntl
import os
from pathlib import Path

import pytest

import native_fmus


@pytest.fixture(scope="session")
def c_fmus(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The C test FMUs of ``tests/data/fmus`` (model -> ``.fmu``), compiled once per
    session in one folder; tests read them, or copy them to change them."""
    return native_fmus.build_all(tmp_path_factory.mktemp("c-fmus"),
                                 native_fmus.require_compiler())


@pytest.fixture(scope="session")
def exported(tmp_path_factory: pytest.TempPathFactory, fmu_dir: Path,
             testrun_uid: str) -> dict[str, Path]:
    """Scenario -> its native SSP (``pathfollow export``), exported once per test run, on
    demand.

    A scenario's tests run on several xdist workers; they share one folder
    (beside the workers' own), where the first to ask exports the scenario
    under a lock that the others wait on. (An export does not depend on
    which build of the Python FMUs it reads: test_export_fidelity.)
    """
    from pathfollow.export import export_system

    base = tmp_path_factory.getbasetemp()
    shared = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base
    folder = shared / f"native-exports-{testrun_uid}"
    folder.mkdir(exist_ok=True)

    class Exported(dict):
        def __missing__(self, name: str) -> Path:
            path = folder / f"{name}.ssp"
            with open(folder / f"{name}.lock", "w") as lock:
                fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
                if not path.exists():
                    partial = folder / f"{name}.part.ssp"
                    export_system(name, partial, build_dir=fmu_dir)
                    os.replace(partial, path)
            self[name] = path
            return path
    return Exported()
