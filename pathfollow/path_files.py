"""``--path FILE``: a planner's waypoints in place of a system's path expressions.

The file is a CSV of points: a header ``x,y`` (or none), two numbers per
line, ``#`` comments and blank lines allowed. It is read once, checked row
by row, and handed to every controller that follows a path as its
``path_points`` parameter (full double precision), with the expression
parameters cleared (``path_x``, ``path_y``, ``path_implicit``): the same
start values an SSD with the points inline gives, so a packed or exported
system carries the path itself and another SSP tool reads the same curve.
"""
from __future__ import annotations

import os
from pathlib import Path as FilePath
from typing import Iterable, Mapping

import numpy as np
from fmpy import read_model_description

from .controllers.waypoints import MAX_POINTS, format_points, parse_points_csv
from .scenarios import Target
from .ssp.output_files import open_regular, read_bounded

__all__ = ["MAX_FILE_BYTES", "read_path_file", "path_overrides"]

MAX_FILE_BYTES = 100 * MAX_POINTS
"""Largest waypoint file read [bytes]: 100 bytes a point, the most points a path may have."""

_CLEARED = ("path_x", "path_y", "path_implicit")


def read_path_file(path: str | os.PathLike[str]) -> np.ndarray:
    """The points of a waypoint CSV, shape (n, 2).

    Raises
    ------
    OSError
        The file is missing, not a regular file, or longer than
        :data:`MAX_FILE_BYTES` (``filename`` set).
    controllers.errors.PathError
        Naming the file and line of a row that is not two finite numbers.
    """
    with open_regular(path) as handle:
        data = read_bounded(handle, MAX_FILE_BYTES, path)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        raise OSError(0, f"not UTF-8 text (byte {error.start})", str(path)) from None
    return parse_points_csv(text, FilePath(path).name)


def path_overrides(targets: Iterable[Target], points: np.ndarray,
                   closed: bool) -> dict[tuple[str, str], str]:
    """Start values that make every path-following component of ``targets`` follow ``points``.

    A component follows a path when its FMU has a ``path_points`` parameter.

    Returns
    -------
    dict
        ``(component, variable) -> value`` as ``--set`` gives them.
    """
    text = format_points(points)
    overrides: dict[tuple[str, str], str] = {}
    for target in targets:
        for component, fmu in target.fmus.items():
            names = _variables(fmu)
            if "path_points" not in names:
                continue
            overrides[(component, "path_points")] = text
            overrides[(component, "path_closed")] = "true" if closed else "false"
            for name in _CLEARED:
                if name in names:
                    overrides[(component, name)] = ""
    return overrides


def _variables(fmu: FilePath) -> set[str]:
    description = read_model_description(str(fmu), validate=False)
    return {v.name for v in description.modelVariables}


def merged(path_values: Mapping[tuple[str, str], str],
           given: Mapping[tuple[str, str], str]) -> dict[tuple[str, str], str]:
    """``--path``'s start values, then ``--set``'s (a value set by name wins)."""
    return {**path_values, **given}
