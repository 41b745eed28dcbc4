"""pyproject's dependencies: what only ``pathfollow sweep`` needs is its extra.

``tests/integration/test_sweep_extra.py`` shows the other commands run
without those packages; this keeps them out of the base install.
"""
from __future__ import annotations

import tomllib
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[2]
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
SWEEP_ONLY = {"dask", "distributed", "pyarrow", "tqdm", "psutil"}


def names(requirements: list[str]) -> set[str]:
    return {canonicalize_name(Requirement(text).name) for text in requirements}


def test_the_base_install_holds_none_of_the_sweep_only_packages():
    assert names(PROJECT["dependencies"]) & SWEEP_ONLY == set()
    assert "platformdirs" in names(PROJECT["dependencies"])  # the FMUs' cache folder


def test_the_sweep_extra_holds_them_and_the_tests_install_it():
    extras = PROJECT["optional-dependencies"]
    assert names(extras["sweep"]) == SWEEP_ONLY - {"distributed"}
    dask = [Requirement(text) for text in extras["sweep"] if text.startswith("dask")]
    assert [r.extras for r in dask] == [{"distributed"}]  # dask.distributed: --scheduler
    own = [Requirement(text) for text in extras["test"]
           if canonicalize_name(Requirement(text).name) == canonicalize_name(PROJECT["name"])]
    assert [r.extras for r in own] == [{"sweep"}]
