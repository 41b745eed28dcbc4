"""The comparison laws' packed scenarios in ecos and OSP libcosim.

The trajectory tracker, the sliding-mode follower, pure pursuit and Stanley
are packed with :func:`ssp.packing.pack` and run by our master in
``jacobi`` mode, by ecos and by libcosim for the first 8 s (before the
speed reference's step at t = 10, which ecos's accumulated time sees one
step late; ``test_dtfl_interop.py`` covers that). The two engines'
schemes are described in ``test_interop.py``: libcosim's whole table equals
ours row for row, ecos's plant outputs equal ours row for row.
"""
from __future__ import annotations

import numpy as np
import pytest

from pathfollow.ssp.master import RunOptions, simulate
from pathfollow.ssp.packing import pack
from pathfollow.scenarios import open_target
from support import Table, run_ecos
from interop import run_libcosim

pytestmark = pytest.mark.integration

NAMES = ("unicycle_tracking_circle", "unicycle_smc_sine", "car_purepursuit_sine",
         "car_stanley_sine")
H, STOP = 0.01, 8.0
STEPS = round(STOP / H)


@pytest.fixture(scope="module")
def packed(fmu_dir, tmp_path_factory):
    """Scenario name -> (archive, its folder, our jacobi run), computed once."""
    cache = {}

    def get(name: str):
        if name not in cache:
            folder = tmp_path_factory.mktemp(name)
            with open_target(name, fmu_dir) as target:
                ssp = pack(target.system.file, target.resources, folder / f"{name}.ssp")
            with open_target(str(ssp), fmu_dir) as target:
                ours = simulate(target.system, target.fmus,
                                RunOptions(step_size=H, stop_time=STOP, mode="jacobi"))
            assert ours.error is None, ours.error
            cache[name] = ssp, folder, Table(list(ours.columns), np.array(ours.rows))
        return cache[name]

    return get


@pytest.mark.parametrize("name", NAMES)
def test_libcosim_equals_our_jacobi_run_row_by_row(packed, name):
    ssp, folder, ours = packed(name)
    lc = Table(*run_libcosim(ssp, ours.columns, STEPS, H, folder))
    assert lc.columns == ours.columns
    assert lc.rows.shape == ours.rows.shape == (STEPS + 1, len(ours.columns))
    gap = np.abs(lc.rows - ours.rows).max(axis=0)
    assert gap.max() < 1e-9, (ours.columns[int(gap.argmax())], gap.max())


@pytest.mark.parametrize("name", NAMES)
def test_ecos_plant_outputs_equal_our_jacobi_run(packed, name):
    ssp, folder, ours = packed(name)
    ecos = run_ecos(ssp, ours.columns, STEPS, H, folder)
    assert ecos.rows.shape == (STEPS + 1, len(ours.columns))
    plant = [c for c in ours.columns if c.startswith("plant.")]
    assert len(plant) >= 5
    for column in plant:
        gap = np.abs(ecos.column(column) - ours.column(column))
        assert gap[0] == 0.0, column   # both start from the bound start values
        assert gap.max() < 1e-9, (column, gap.max(), int(gap.argmax()))
    # the run moved: not a comparison of two robots standing still
    assert np.ptp(ours.column("plant.x")) > 1.0
