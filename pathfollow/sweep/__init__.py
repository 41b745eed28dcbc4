"""Parameter sweeps: many full co-simulations of one system, one table (``pathfollow sweep``).

A sweep varies ``--set``-style names over lists and ranges (:mod:`.specs`),
as a full grid or a Latin-hypercube / random sample; runs every point as one
co-simulation through the FMUs with our master, in parallel on local worker
processes or on a dask.distributed cluster (:mod:`.engine`), each worker
loading the FMUs once (:mod:`.worker`); and writes one row per run as it
finishes, then the table (Parquet and CSV) and the plots (:mod:`.output`).
Rerunning the same sweep into the same folder runs only what is missing.

Python use::

    from pathfollow.sweep import SweepSettings, parse_vary, run_sweep, read_table
    settings = SweepSettings(parse_vary(["plant.y0=lin:0.5:1.5:5",
                                         "plant.theta0=-0.5,0,0.5"]), stop_time=10)
    report = run_sweep("unicycle_tfl_circle", settings, "results/sweep", workers=2)
    table = read_table("results/sweep")          # a pyarrow.Table
"""
from __future__ import annotations

from .core import SweepReport, SweepSettings, prepare, require_packages, run_sweep
from .engine import SchedulerError, default_workers
from .output import SweepFolderError, read_table, table_columns
from .specs import (Dimension, Plan, SpecError, grid_plan, make_plan, parse_spec, parse_vary,
                    sample_plan)
from .worker import METRIC_COLUMNS, STATUSES, measure

__all__ = ["SweepSettings", "SweepReport", "run_sweep", "prepare", "require_packages", "SpecError",
           "SweepFolderError", "SchedulerError", "Dimension", "Plan", "parse_vary",
           "parse_spec", "grid_plan", "sample_plan", "make_plan", "read_table",
           "table_columns", "METRIC_COLUMNS",
           "STATUSES", "measure", "default_workers"]
