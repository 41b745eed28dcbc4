"""The reference cases on disk: the FMI Cross-Check layout, one folder per case.

``CASES/<Model>/<case>/`` holds the files of the FMI Cross-Check rules,

- ``<Model>_in.csv``: the input signals (``"time"`` then one column per
  input, as :func:`fmpy.util.read_csv` reads them), covering the run;
- ``<Model>_ref.csv``: the reference outputs at ``StartTime + k StepSize``
  up to ``StopTime`` (checked: a reference off that grid is refused);
- ``<Model>_ref.opt``: ``StartTime``, ``StopTime``, ``StepSize`` and
  ``RelTol`` (:func:`fmpy.util.read_ref_opt_file`). ``RelTol`` is the
  half-width of the tolerance band, as a fraction of each output's range;
- ``ReadMe.txt``: what the case pins and how it was made;

and one file the rules have no place for, since a case needs the FMU's
parameters and not only its defaults: ``<Model>_start.json``, the start
values set before initialization (``{"name": value}``; strings, numbers,
booleans).
"""
from __future__ import annotations

import io
import json
import math
import os
import re
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..controllers.errors import one_line
from ..ssp.output_files import open_regular, read_bounded

__all__ = ["Case", "CaseFileError", "read_case", "read_cases", "write_case", "case_models"]


class CaseFileError(ValueError):
    """A case file that cannot be read: the message names the file and the reason."""


@dataclass(frozen=True)
class Case:
    """One open-loop reference case of one FMU model.

    Attributes
    ----------
    model : str
        FMU model name (the folder above the case's).
    name : str
        Case name (the case's folder).
    folder : Path
        Where its files are.
    start_values : dict
        Variable name -> value set before initialization.
    inputs : ndarray or None
        Structured array, ``time`` then the inputs; None for an FMU without inputs.
    reference : ndarray
        Structured array, ``time`` then the reference outputs.
    start_time, stop_time, step_size, rel_tol, abs_tol : float
        The ``_ref.opt`` entries.
    """

    model: str
    name: str
    folder: Path
    start_values: dict[str, Any]
    inputs: np.ndarray | None
    reference: np.ndarray
    start_time: float
    stop_time: float
    step_size: float
    rel_tol: float
    abs_tol: float = 0.0

    @property
    def label(self) -> str:
        """``Model/case``, as reports name it."""
        return f"{self.model}/{self.name}"

    @property
    def outputs(self) -> tuple[str, ...]:
        """The reference's output names, in file order."""
        return _column_names(self.reference)[1:]

    @property
    def input_names(self) -> tuple[str, ...]:
        """The input table's input names, in file order (none without a table)."""
        return _column_names(self.inputs)[1:] if self.inputs is not None else ()


def _column_names(table: np.ndarray) -> tuple[str, ...]:
    """The column names of a case's table (a structured array, ``time`` first)."""
    names = table.dtype.names
    if names is None:
        raise TypeError(f"a case's table has named columns (a structured array), not "
                        f"{table.dtype}")
    return names


MAX_ROWS = 1_000_000
"""Most communication points a case may have (a tiny ``StepSize`` would never end)."""

OPT_KEYS = ("StartTime", "StopTime", "StepSize", "RelTol", "AbsTol")
"""The ``_ref.opt`` entries read; any other is refused (a misspelt ``AbsTol`` must not be
silently ignored)."""

MAX_REL_TOL = 0.1
"""The widest band accepted, fmpy's own default (``dy = 0.1``)."""

_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.+-]*")
"""A model or case name that is one plain folder name (reports print it on one line)."""


def plain_name(name: str) -> bool:
    """Whether ``name`` can be a model's or a case's folder (no separators, no ``..``)."""
    return bool(_NAME.fullmatch(name)) and name not in (".", "..")


def _file(folder: Path, model: str, suffix: str) -> Path:
    return folder / f"{model}{suffix}"


MAX_SMALL_FILE = 1 << 20
"""Most bytes of a ``_ref.opt`` or ``_start.json`` (a few entries: a megabyte is plenty)."""

MAX_HEADER = 1 << 16
"""Most bytes of a CSV's header line."""

MAX_FIELD = 40
"""Most bytes of one CSV field with its comma: a double's shortest repr has at most 24."""

INPUT_ROWS_PER_STEP = 10
"""Most input rows per communication step: the FMU reads the inputs only at the
communication points, so a table ten times finer than them is already more than a case
can use."""


def _read_bytes(path: Path, limit: int) -> bytes:
    """The whole regular file ``path``, at most ``limit`` bytes."""
    with open_regular(path) as handle:
        return read_bounded(handle, limit, path)


def _refusal(path: Path, error: OSError) -> CaseFileError:
    if isinstance(error, FileNotFoundError):
        return CaseFileError(f"{path}: file not found")
    return CaseFileError(f"{path}: cannot be read ({one_line(error.strerror or str(error))})")


def _read_table(path: Path, rows: int) -> np.ndarray:
    """A cross-check CSV of at most ``rows`` rows, read no further than they can take."""
    try:
        with open_regular(path) as handle:
            header = handle.readline(MAX_HEADER + 1)
            if len(header) > MAX_HEADER:
                raise CaseFileError(f"{path}: a header line longer than {MAX_HEADER} bytes")
            columns = header.count(b",") + 1
            body = read_bounded(handle, rows * columns * MAX_FIELD, path)
    except OSError as error:
        raise _refusal(path, error) from None
    try:
        names = [name.strip().strip('"') for name in header.decode("utf-8").split(",")]
        with warnings.catch_warnings():  # an empty table is refused below, not warned about
            warnings.simplefilter("ignore")
            values = np.loadtxt(io.StringIO(body.decode("utf-8")), delimiter=",", dtype=float,
                                ndmin=2)
        if values.size and values.shape[1] != len(names):
            raise ValueError(f"{values.shape[1]} values per row, {len(names)} names")
        table = np.zeros(len(values), dtype=[(name, float) for name in names])
    except (UnicodeDecodeError, ValueError) as error:  # numpy's bad-number or bad-name errors
        raise CaseFileError(f"{path}: not a cross-check CSV ({one_line(str(error))})") from None
    for k, name in enumerate(names):
        table[name] = values[:, k]
    names = table.dtype.names
    if not names or names[0] != "time" or len(table) < 2:
        raise CaseFileError(f"{path}: needs a 'time' column first and at least two rows")
    if not all(np.all(np.isfinite(table[name])) for name in names):
        bad = next(name for name in names if not np.all(np.isfinite(table[name])))
        raise CaseFileError(f"{path}: column '{bad}' is not one finite number per row")
    if np.any(np.diff(table["time"]) <= 0):  # the rules' duplicate times (events): none here
        raise CaseFileError(f"{path}: the times do not increase")
    return table


def _refuse_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    names = [name for name, _ in pairs]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ValueError(f"'{twice[0]}' is given twice")
    return dict(pairs)


def _no_constant(text: str) -> Any:
    raise ValueError(f"{text} is not a finite number")


def _read_start(path: Path) -> dict[str, Any]:
    if not os.path.lexists(path):  # a link to nowhere or a link loop is bad, not absent
        return {}
    try:
        values = json.loads(_read_bytes(path, MAX_SMALL_FILE).decode("utf-8"),
                            object_pairs_hook=_refuse_duplicates, parse_constant=_no_constant)
    except OSError as error:
        raise _refusal(path, error) from None
    except (UnicodeDecodeError, ValueError) as error:  # JSONDecodeError is one
        raise CaseFileError(f"{path}: not a JSON object of start values "
                            f"({one_line(str(error))})") from None
    if not isinstance(values, dict) or not all(
            isinstance(v, (str, bool, int, float)) for v in values.values()):
        raise CaseFileError(f"{path}: needs one object of name -> string, number or boolean")
    for name, value in values.items():
        if isinstance(value, float) and not math.isfinite(value):
            raise CaseFileError(f"{path}: '{name}' = {value} is not a finite number")
    return values


def _read_opt(path: Path) -> dict[str, float]:
    """fmpy's ``read_ref_opt_file``, refusing what it would ignore (unknown or repeated keys).

    Read here, not by fmpy, which opens the name again (a FIFO there would hang it)."""
    try:
        lines = _read_bytes(path, MAX_SMALL_FILE).decode("utf-8").splitlines()
    except OSError as error:
        raise _refusal(path, error) from None
    except UnicodeDecodeError as error:
        raise CaseFileError(f"{path}: cannot be read ({one_line(str(error))})") from None
    keys = [line.split(",")[0].strip() for line in lines if line.strip()]
    unknown = [k for k in keys if k not in OPT_KEYS]
    if unknown or len(set(keys)) != len(keys):
        what = f"unknown entry '{unknown[0]}'" if unknown else "an entry given twice"
        raise CaseFileError(f"{path}: {what} (entries: {', '.join(OPT_KEYS)})")
    opts: dict[str, float] = {}
    for line in lines:
        if line.strip():
            key, _, value = line.partition(",")
            try:
                opts[key.strip()] = float(value)
            except ValueError:
                raise CaseFileError(f"{path}: '{key.strip()}' is not 'name, number'") from None
    missing = [k for k in ("StepSize", "StartTime", "StopTime", "RelTol") if k not in opts]
    if missing:
        raise CaseFileError(f"{path}: missing element '{missing[0]}'")
    if not opts["StartTime"] < opts["StopTime"]:
        raise CaseFileError(f"{path}: StartTime must be < StopTime")
    if opts["StepSize"] > opts["StopTime"] - opts["StartTime"]:
        raise CaseFileError(f"{path}: StepSize must be <= StopTime - StartTime")
    return opts


def _check_grid(path: Path, table: np.ndarray, start: float, stop: float, step: float,
                exact: bool) -> None:
    """The reference is on the grid ``start + k step`` up to ``stop``; the inputs cover it."""
    t = table["time"]
    if exact:
        expected = start + np.arange(len(t)) * step
        if not (np.allclose(t, expected, rtol=0, atol=1e-9 * step)
                and abs(t[-1] - stop) <= 1e-9 * step):
            raise CaseFileError(f"{path}: the times are not StartTime + k StepSize up to "
                                f"StopTime ({start:g}, {step:g}, {stop:g} in the _ref.opt)")
    elif t[0] > start + 1e-9 * step or t[-1] < stop - 1e-9 * step:
        raise CaseFileError(f"{path}: the inputs cover t = {t[0]:g} to {t[-1]:g}, not "
                            f"StartTime {start:g} to StopTime {stop:g}")


def read_case(folder: Path) -> Case:
    """Read the case in ``folder`` (``<Model>/<case>``).

    Raises
    ------
    CaseFileError
        For a missing or malformed file, naming it and the reason.
    """
    folder = Path(folder)
    model, name = folder.parent.name, folder.name
    if not (plain_name(model) and plain_name(name)):
        raise CaseFileError(f"{folder!r}: a model or case folder name must be letters, digits "
                            "and _ . + - only")
    opt_path = _file(folder, model, "_ref.opt")
    opts = _read_opt(opt_path)
    start, stop, step = opts["StartTime"], opts["StopTime"], opts["StepSize"]
    abs_tol = opts.get("AbsTol", 0.0)
    if not all(math.isfinite(v) for v in opts.values()) or step <= 0 \
            or not 0 < opts["RelTol"] <= MAX_REL_TOL or abs_tol < 0:
        raise CaseFileError(f"{opt_path}: StepSize must be positive, RelTol in (0, "
                            f"{MAX_REL_TOL:g}], AbsTol not negative, all finite")
    if (stop - start) / step > MAX_ROWS:
        raise CaseFileError(f"{opt_path}: more than {MAX_ROWS} steps from StartTime to "
                            "StopTime")
    rows = round((stop - start) / step) + 1  # the grid _check_grid demands
    ref_path = _file(folder, model, "_ref.csv")
    reference = _read_table(ref_path, rows)
    if len(_column_names(reference)) < 2:
        raise CaseFileError(f"{ref_path}: no output column after 'time'")
    _check_grid(ref_path, reference, start, stop, step, exact=True)
    in_path = _file(folder, model, "_in.csv")
    # A link to nowhere or a link loop is a bad input file, not a missing one.
    inputs = _read_table(in_path, INPUT_ROWS_PER_STEP * rows + 2) \
        if os.path.lexists(in_path) else None
    if inputs is not None:
        _check_grid(in_path, inputs, start, stop, step, exact=False)
    return Case(model, name, folder, _read_start(_file(folder, model, "_start.json")), inputs,
                reference, start, stop, step, opts["RelTol"], abs_tol)


def case_models(root: Path) -> list[str]:
    """The model names that have a folder of cases under ``root``."""
    root = Path(root)
    return sorted(p.name for p in root.iterdir() if p.is_dir() and plain_name(p.name)) \
        if root.is_dir() else []


def read_cases(root: Path, model: str) -> list[Case]:
    """Every case of one model under ``root`` (``root/<model>/<case>/``), by name."""
    if not plain_name(model):
        return []
    folder = Path(root) / model
    if not folder.is_dir():
        return []
    return [read_case(case) for case in sorted(folder.iterdir()) if case.is_dir()]


def _number(value: float) -> str:
    return repr(float(value))  # the shortest text that reads back to the same double


def _write_table(path: Path, time: np.ndarray, columns: Mapping[str, np.ndarray]) -> None:
    names = ["time", *columns]
    data = np.column_stack([time, *columns.values()])
    lines = [",".join(f'"{n}"' for n in names)]
    lines += [",".join(map(_number, row)) for row in data]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def write_case(root: Path, model: str, name: str, *, start_values: Mapping[str, Any],
               time: np.ndarray, step_size: float, inputs: Mapping[str, np.ndarray] | None,
               outputs: Mapping[str, np.ndarray], rel_tol: float, abs_tol: float,
               readme: Sequence[str]) -> Path:
    """Write one case in the layout and return its folder (files replaced whole).

    Parameters
    ----------
    root : Path
        The cases folder.
    model, name : str
        FMU model name and case name.
    start_values : mapping
        Start values set before initialization.
    time : ndarray
        The communication points, start to stop.
    step_size : float
        The communication step.
    inputs : mapping or None
        Input name -> values at ``time``.
    outputs : mapping
        Output name -> reference values at ``time``.
    rel_tol : float
        Half-width of the band as a fraction of each output's range.
    abs_tol : float
        The band's least half-width.
    readme : sequence of str
        Lines of ``ReadMe.txt``.
    """
    folder = Path(root) / model / name
    folder.mkdir(parents=True, exist_ok=True)
    _file(folder, model, "_ref.opt").write_text(
        f"StartTime, {_number(time[0])}\nStopTime, {_number(time[-1])}\n"
        f"StepSize, {_number(step_size)}\nRelTol, {rel_tol:g}\nAbsTol, {abs_tol:g}\n", encoding="utf-8")
    if inputs:
        _write_table(_file(folder, model, "_in.csv"), time, inputs)
    _write_table(_file(folder, model, "_ref.csv"), time, outputs)
    _file(folder, model, "_start.json").write_text(
        json.dumps(dict(start_values), indent=1) + "\n", encoding="utf-8")
    (folder / "ReadMe.txt").write_text("\n".join(readme) + "\n", encoding="utf-8")
    return folder
