"""A sweep's folder: manifest, one file per finished run, the table, the plots.

Layout of ``DIR``::

    manifest.json      what the sweep is (target, specs, seed, options)
    rows/run-000000.json  one finished run each, written as it finishes
    runs/run-000000.csv   its recorded outputs (--keep-series), written before its row
    sweep.parquet      the table: one row per finished run, in run order
    sweep.csv          the same table
    plots/*.png        a metric against each varied number; a map over two
    sweep.lock         held (``flock``) by the sweep writing in the folder

The manifest, rows and table are written to a temporary name and renamed
(:func:`pathfollow.ssp.output_files.open_output`, with the mode the umask
gives), so a run is either finished (its row file is there, whole) or not;
a rerun of the same sweep reads them and runs the others. A row file that
is not a row of this plan is run again. The manifest says what a row
means: a folder whose manifest differs in anything that changes a result
is refused before anything is written, and so is one where a name the
sweep writes is taken by something it cannot write there (a folder named
``sweep.csv``, a file named ``rows``).

One sweep at a time writes in a folder (:func:`locked_folder`): from the
manifest's check to the table's last write it holds an exclusive ``flock``
on ``sweep.lock``, and a second sweep started meanwhile is refused instead of
interleaving its rows and table with the first's. The lock file stays (a
lock removed by its holder races with the next sweep opening it); the
kernel releases the lock when the process ends, however it ends.
"""
from __future__ import annotations

import contextlib
import csv
import errno
import fcntl
import json
import os
from pathlib import Path as FilePath
from typing import Any, Iterable, Iterator, Mapping, Sequence

from ..ssp.output_files import check_output, open_output
from .specs import SpecError
from .worker import METRIC_COLUMNS

__all__ = ["MANIFEST", "TABLE_PARQUET", "TABLE_CSV", "ROWS", "RUNS", "PLOTS", "LOCK",
           "FORMAT", "IDENTITY", "SweepFolderError", "locked_folder", "prepare_folder",
           "read_rows",
           "write_row", "row_path", "series_path", "table_columns", "write_table",
           "read_table"]

MANIFEST, TABLE_PARQUET, TABLE_CSV = "manifest.json", "sweep.parquet", "sweep.csv"
LOCK = "sweep.lock"
ROWS, RUNS, PLOTS = "rows", "runs", "plots"
DIAGNOSTICS = ("warnings", "elapsed_s", "sim_s", "metrics_s", "worker", "worker_maxrss_mb")
FORMAT = 1
"""Version of the folder's layout and row format."""
IDENTITY = ("format", "target", "system_sha256", "fmus_sha256", "vary", "samples",
            "sampling", "seed", "set", "stop_time", "step_size", "master", "settle_time",
            "timeout", "keep_series", "runs")
"""The manifest's fields that must match for a folder to be resumed."""


class SweepFolderError(SpecError):
    """An output folder that cannot hold this sweep (bad input, exit status 2)."""


def _write_text(path: FilePath, text: str) -> None:
    with open_output(path) as stream:
        stream.write(text)


@contextlib.contextmanager
def locked_folder(folder: FilePath) -> Iterator[None]:
    """Hold the sweep folder's lock for the block; refuse a folder another sweep holds.

    A missing folder is created, a folder with files but no manifest is
    refused before anything is written in it (:func:`prepare_folder`
    repeats that check under the lock).

    Raises
    ------
    SweepFolderError
        The folder is not one, cannot be created, or another sweep holds it.
    """
    where = f"--output {folder}"
    if folder.exists() and not folder.is_dir():
        raise SweepFolderError(f"{where}: not a folder")
    _check_sweep_folder(folder)
    lock = folder / LOCK
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o666)
    except OSError as error:
        raise SweepFolderError(f"{where}: cannot take its lock {LOCK} "
                               f"({error.strerror or error})") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as error:
            if error.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise SweepFolderError(f"{where}: another sweep is writing in this folder "
                                       "(it holds the folder's lock); wait for it to end or "
                                       "give another folder") from None
            raise SweepFolderError(f"{where}: cannot take its lock {LOCK} "
                                   f"({error.strerror or error})") from None
        yield
    finally:
        os.close(fd)  # releases the lock


def _check_sweep_folder(folder: FilePath) -> None:
    """Refuse a folder with files of something other than a sweep (nothing written)."""
    if folder.is_dir() and not (folder / MANIFEST).exists() \
            and any(p.name != LOCK for p in folder.iterdir()):
        raise SweepFolderError(f"--output {folder}: the folder has files but no {MANIFEST} (not "
                               "a sweep's folder); give a new or empty folder")


def prepare_folder(folder: FilePath, manifest: Mapping[str, Any]) -> bool:
    """Make ``folder`` hold this sweep; return whether it held it already.

    A new or empty folder gets the manifest. A folder with the same
    manifest (the :data:`IDENTITY` fields) is resumed. Anything else is
    refused, with nothing written: a file, a folder with other files, a
    manifest of another sweep (naming the first field that differs).

    Raises
    ------
    SweepFolderError
    """
    where = f"--output {folder}"
    if folder.exists() and not folder.is_dir():
        raise SweepFolderError(f"{where}: not a folder")
    path = folder / MANIFEST
    if path.exists() and not path.is_file():
        raise SweepFolderError(f"{where}: its {MANIFEST} is not a file")
    if path.is_file():
        try:
            old = json.loads(path.read_text())
        except (OSError, ValueError) as error:
            raise SweepFolderError(f"{where}: its {MANIFEST} cannot be read "
                                   f"({' '.join(str(error).split())})") from None
        if not isinstance(old, dict):
            raise SweepFolderError(f"{where}: its {MANIFEST} is not a sweep's manifest "
                                   f"(a JSON {type(old).__name__}, not an object)")
        for key in IDENTITY:
            if old.get(key) != manifest.get(key):
                raise SweepFolderError(
                    f"{where}: holds another sweep ({key} {_short(old.get(key))} there, "
                    f"{_short(manifest.get(key))} here); give a new folder")
        _check_layout(folder)
        return True
    _check_sweep_folder(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        _write_text(path, json.dumps(dict(manifest), indent=2) + "\n")
    except OSError as error:
        raise SweepFolderError(f"{where}: {error.strerror or error}") from None
    return False


def _check_layout(folder: FilePath) -> None:
    """Refuse a resumed folder where the sweep could not write one of its names.

    Found only when written, such a name would fail the sweep after its runs
    (a row's run lost, the table never written), and again on every resume.
    """
    for name in (ROWS, RUNS, PLOTS):
        if (folder / name).exists() and not (folder / name).is_dir():
            raise SweepFolderError(f"--output {folder}: {name} is not a folder; remove it "
                                   "(the sweep writes its files in it)")
    files = [folder / TABLE_PARQUET, folder / TABLE_CSV,
             *(folder / ROWS).glob("run-*.json"), *(folder / RUNS).glob("run-*.csv"),
             *(folder / PLOTS).glob("*.png")]
    for path in files:
        try:
            check_output(path)
        except OSError as error:
            raise SweepFolderError(f"--output {folder}: {path.relative_to(folder)} "
                                   f"{error.strerror}; remove it") from None


def _short(value: Any) -> str:
    if isinstance(value, list) and all(isinstance(v, dict) and "name" in v for v in value):
        text = " ".join(f"{v['name']}={v.get('spec')}" for v in value) or "nothing"
        return text if len(text) <= 120 else text[:117] + "..."
    text = json.dumps(value)
    return text if len(text) <= 80 else text[:77] + "..."


def row_path(folder: FilePath, index: int) -> FilePath:
    return folder / ROWS / f"run-{index:06d}.json"


def series_path(folder: FilePath, index: int) -> FilePath:
    return folder / RUNS / f"run-{index:06d}.csv"


def write_row(folder: FilePath, row: Mapping[str, Any]) -> FilePath:
    """Write one finished run's row (atomically)."""
    path = row_path(folder, int(row["run"]))
    _write_text(path, json.dumps(dict(row), allow_nan=True) + "\n")
    return path


def read_rows(folder: FilePath, points: Sequence[Sequence[Any]],
              names: Sequence[str]) -> dict[int, dict[str, Any]]:
    """The finished rows of the plan's runs (index -> row).

    A row file that cannot be read, is not a row (a JSON object with the
    table's kinds of values), or whose values are not the plan's for its
    index, is left out (its run is done again, its row written over it).
    """
    found: dict[int, dict[str, Any]] = {}
    rows = folder / ROWS
    if not rows.is_dir():
        return found
    for path in rows.glob("run-*.json"):
        try:
            index = int(path.stem.partition("-")[2])
            row = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        if not (isinstance(row, dict) and _is_row(row)) or not 0 <= index < len(points) \
                or row["run"] != index:
            continue
        if [row.get(name) for name in names] != [_plain(v) for v in points[index]]:
            continue
        found[index] = row
    return found


_INTEGERS = ("run", "seed", "warnings")
_TEXTS = ("status", "message", "worker")


def _is_row(row: Mapping[str, Any]) -> bool:
    """Whether ``row`` has a status and, in each column, a value its table column takes."""
    if not isinstance(row.get("status"), str):
        return False
    for column in table_columns(()):
        value = row.get(column)
        if value is None:
            continue
        if column in _INTEGERS:
            fits = type(value) is int and -2**63 <= value < 2**63
        elif column in _TEXTS:
            fits = isinstance(value, str)
        elif column == "ended_early":
            fits = isinstance(value, bool)
        else:
            # a float column takes an int only where a double holds it exactly
            fits = type(value) is float or (type(value) is int and abs(value) <= 2**53)
        if not fits:
            return False
    return True


def _plain(value: Any) -> Any:
    return float(value) if isinstance(value, float) else value


def table_columns(names: Sequence[str]) -> list[str]:
    """The table's columns: run, the varied names, seed, status, metrics, diagnostics."""
    return ["run", *names, "seed", "status", "ended_early", "message", *METRIC_COLUMNS,
            *DIAGNOSTICS]


def write_table(folder: FilePath, rows: Iterable[Mapping[str, Any]], names: Sequence[str],
                numeric: Mapping[str, bool]) -> list[FilePath]:
    """Write ``sweep.parquet`` and ``sweep.csv`` (rows in run order).

    Parameters
    ----------
    rows : iterable of mapping
        The finished rows.
    names : sequence of str
        The varied names, in ``--vary`` order.
    numeric : mapping
        Varied name -> whether its values are numbers (a float column) or text.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    rows = sorted(rows, key=lambda r: int(r["run"]))
    columns = table_columns(names)
    types: dict[str, Any] = {"run": pa.int64(), "seed": pa.int64(), "status": pa.string(),
                             "ended_early": pa.bool_(), "message": pa.string(),
                             "warnings": pa.int64(), "worker": pa.string()}
    for name in names:
        types[name] = pa.float64() if numeric.get(name, True) else pa.string()
    arrays = []
    for column in columns:
        kind = types.get(column, pa.float64())
        values = [row.get(column) for row in rows]
        arrays.append(pa.array(values, type=kind, from_pandas=False))
    table = pa.Table.from_arrays(arrays, names=columns)
    parquet = folder / TABLE_PARQUET
    with open_output(parquet, binary=True) as stream:
        pq.write_table(table, stream)
    csv_path = folder / TABLE_CSV
    _write_text(csv_path, _csv_text(columns, rows))
    return [parquet, csv_path]


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _csv_text(columns: Sequence[str], rows: Sequence[Mapping[str, Any]]) -> str:
    import io
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        writer.writerow([_cell(row.get(c)) for c in columns])
    return out.getvalue()


def read_table(folder: FilePath):
    """The sweep's table as a :class:`pyarrow.Table` (``sweep.parquet``)."""
    import pyarrow.parquet as pq
    return pq.read_table(FilePath(folder) / TABLE_PARQUET)


