"""Result files: a run's CSV (``time``, then ``component.variable`` columns) and its path errors."""
from __future__ import annotations

import csv
import os
import sys
from pathlib import Path as FilePath
from typing import cast

import numpy as np
from numpy.typing import ArrayLike

from .controllers.paths import Path
from .metrics import closest_points, path_speed
from .ssp.master import SimulationResult
from .ssp.output_files import open_output

__all__ = ["write_csv", "read_csv", "read_csv_strings", "path_distance", "tangential_speed"]


_INTEGER_TYPES = ("Integer", "Enumeration", "Boolean")


def write_csv(result: SimulationResult, path: str | os.PathLike) -> FilePath:
    """Write the result as CSV (``time``, then ``component.variable``, ...).

    Real values are written as Python's shortest round-trip ``repr``;
    Integer and Enumeration values as integers, Booleans as 0 or 1 (their
    types are the result's :attr:`~SimulationResult.types`). String outputs
    follow the numeric columns, always in double quotes (a quote inside
    doubled, as CSV does), so that a String "1" is not the number 1; their
    header names are not quoted.

    The file is written next to its destination and renamed into place, so
    an interrupted write never leaves a truncated file behind; a device, a
    FIFO or a symbolic link is written through, never replaced
    (:func:`pathfollow.ssp.output_files.open_output`). ``"-"`` is the
    standard output.

    Parameters
    ----------
    result : SimulationResult
        Columns and rows to write (all rows reached, also after a failure).
    path : path-like
        Destination file, or ``"-"``.

    Returns
    -------
    pathlib.Path
    """
    path = FilePath(path)
    if str(path) == "-":
        _write_rows(result, sys.stdout)
        sys.stdout.flush()
        return path
    with open_output(path) as handle:
        _write_rows(result, handle)
    return path


_BLOCK_ROWS = 1024
"""Rows formatted and written at once: one ``%`` operation and one write per block."""


def _write_rows(result: SimulationResult, handle) -> None:
    """Write the header with :mod:`csv`, the rows in blocks of the text it would write.

    The ``csv`` writer (``QUOTE_NONNUMERIC``, the excel dialect) writes a
    float as ``str`` (its shortest round-trip ``repr``), an int as digits,
    a str in double quotes with each quote doubled, and ends each row with
    ``\\r\\n``. A ``%`` format of ``%r``, ``%d`` and ``"%s"`` fields writes
    the same bytes for a whole block of rows at once, at about half the
    cost of the writer's call per row.
    """
    integers = {k for k, name in enumerate(result.columns)
                if result.types.get(name, "Real") in _INTEGER_TYPES}
    csv.writer(handle).writerow([*result.columns, *result.strings])
    fields = ["%d" if k in integers else "%r" for k in range(len(result.columns))]
    line = ",".join(fields + ['"%s"'] * len(result.strings)) + "\r\n"
    quoted = [[value.replace('"', '""') for value in values]
              for values in result.strings.values()]
    rows = result.rows
    for start in range(0, len(rows), _BLOCK_ROWS):
        block = rows[start:start + _BLOCK_ROWS]
        if quoted:
            text = "".join([line % (*row, *(values[start + k] for values in quoted))
                            for k, row in enumerate(block.tolist())])
        else:
            text = (line * len(block)) % tuple(block.ravel().tolist())
        handle.write(text)


def _read_fields(path: str | os.PathLike) -> tuple[list[str], list[list[float | str]]]:
    with open(path, newline="") as handle:
        columns = next(csv.reader(handle))
        # Unquoted fields are numbers, quoted ones (String outputs) text. typeshed types
        # every csv.reader row as list[str], whatever the quoting.
        rows = cast(list[list[float | str]],
                    list(csv.reader(handle, quoting=csv.QUOTE_NONNUMERIC)))
    return columns, rows


def read_csv(path: str | os.PathLike) -> tuple[list[str], np.ndarray]:
    """Read a result CSV back: ``(columns, rows)`` of its numeric columns.

    Integer and Boolean columns come back as floats (exactly); String
    columns (quoted values) are left out, :func:`read_csv_strings` reads
    them.
    """
    columns, rows = _read_fields(path)
    keep = [k for k in range(len(columns)) if not rows or not isinstance(rows[0][k], str)]
    table = np.array([[row[k] for k in keep] for row in rows], dtype=float)
    return [columns[k] for k in keep], table.reshape(-1, len(keep))


def read_csv_strings(path: str | os.PathLike) -> dict[str, list[str]]:
    """Read the String columns of a result CSV: name -> one value per row."""
    columns, rows = _read_fields(path)
    if not rows:
        return {}
    # write_csv quotes a String column's every value: each row reads back as text.
    return {name: [str(row[k]) for row in rows] for k, name in enumerate(columns)
            if isinstance(rows[0][k], str)}


def path_distance(path: Path, px: ArrayLike, py: ArrayLike) -> np.ndarray:
    """Return the distance of each output point to the closest point it follows.

    The projection is warm-started from the previous point, as a robot's
    controller would do, after a global search for the first point: within
    the tubular neighbourhood of the path this is the point-to-set distance
    (:func:`pathfollow.metrics.path_error`, which searches globally at every
    point), outside it a local minimum. Computed by
    :func:`pathfollow.metrics.closest_points` with ``exact=False``.

    Parameters
    ----------
    path : controllers.paths.Path
        The path.
    px, py : array_like, shape (n,)
        Output-point trajectory.

    Returns
    -------
    ndarray, shape (n,)
    """
    return closest_points(path, px, py, exact=False).distance


def tangential_speed(path: Path, time: ArrayLike, px: ArrayLike, py: ArrayLike
                     ) -> np.ndarray:
    """Return the speed along the path, d(arc length of projection)/dt.

    Parameters
    ----------
    path : controllers.paths.Path
        The path.
    time, px, py : array_like, shape (n,)
        Time and output-point trajectory.

    Returns
    -------
    ndarray, shape (n,)
        Central differences of the arc length ``eta1`` of the closest point
        followed as :func:`path_distance` follows it
        (:func:`pathfollow.metrics.path_speed`).
    """
    return path_speed(time, closest_points(path, px, py, exact=False).eta1)


