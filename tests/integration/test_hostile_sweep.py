"""``pathfollow sweep`` against a hostile folder or seed, and the modes of what it writes.

Each case runs the command in-process (:func:`pathfollow.cli.main`, as
``tests/integration/test_sweep.py`` does) on a copy of one finished two-run
sweep and checks the structured outcome: the exit status, the one line on
stderr naming the file or parameter, the rows kept and the files left.
Before this work the manifest, rows and table were created 0600 whatever
the umask.
"""
from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from pathfollow.cli import main

pytestmark = pytest.mark.integration

SWEEP = ["unicycle_tfl_circle", "--vary", "plant.y0=0.5,1.0", "--stop-time", "1",
         "--keep-series", "--workers", "1", "--no-progress"]
"""Two runs of 1 s, with their series kept (a run done again rewrites its CSV)."""
UMASK = 0o027
"""Not the usual 022, so that neither mkstemp's 0600 nor a fixed 0644 passes."""


@pytest.fixture(scope="module")
def finished(fmu_dir, tmp_path_factory):
    """A finished two-run sweep, written under :data:`UMASK`."""
    folder = tmp_path_factory.mktemp("hostile-sweep") / "done"
    old = os.umask(UMASK)
    try:
        status = main(["sweep", *SWEEP, "--output", str(folder), "--build-dir", str(fmu_dir)])
    finally:
        os.umask(old)
    assert status == 0
    return folder


def test_every_file_of_a_sweep_follows_the_umask(finished):
    files = sorted(p for p in finished.rglob("*") if p.is_file())
    names = {str(p.relative_to(finished)) for p in files}
    assert {"manifest.json", "sweep.csv", "sweep.parquet", "rows/run-000000.json",
            "rows/run-000001.json", "runs/run-000000.csv"} <= names
    assert any(name.startswith("plots/") for name in names)
    modes = {str(p.relative_to(finished)): stat.S_IMODE(p.stat().st_mode) for p in files}
    assert modes == {name: 0o666 & ~UMASK for name in names}
    assert not [name for name in names if Path(name).name.startswith(".")]  # no temporaries
