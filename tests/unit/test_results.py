"""The result CSV: the block writer writes the bytes of the csv module, and reads back."""
from __future__ import annotations

import csv
import io
import math

import numpy as np
import pytest

from pathfollow import results
from pathfollow.results import read_csv, read_csv_strings, write_csv
from pathfollow.ssp.master import SimulationResult


def _csv_module_text(result: SimulationResult) -> str:
    """The file as the csv module writes it, one ``writerow`` per row."""
    handle = io.StringIO(newline="")
    integers = [k for k, name in enumerate(result.columns)
                if result.types.get(name, "Real") in ("Integer", "Enumeration", "Boolean")]
    csv.writer(handle).writerow([*result.columns, *result.strings])
    writer = csv.writer(handle, quoting=csv.QUOTE_NONNUMERIC)
    for k, row in enumerate(result.rows.tolist()):
        for j in integers:
            row[j] = int(row[j])
        writer.writerow([*row, *(values[k] for values in result.strings.values())])
    return handle.getvalue()


def _result(rows: int, strings: bool, seed: int = 0) -> SimulationResult:
    """Reals over the whole double range (shortest reprs, exponents, -0.0, subnormals),
    Integer, Enumeration and Boolean columns, and String columns if asked."""
    rng = np.random.default_rng(seed)
    reals = rng.standard_normal((rows, 3)) * 10.0 ** rng.integers(-320, 308, (rows, 3))
    specials = [0.0, -0.0, 5e-324, -2.2250738585072014e-308, 1e-5, 1e-4, 1e15, 1e16,
                1.7976931348623157e308, 0.1, 1 / 3, -123456789012345.67]
    reals[:len(specials), 1] = specials[:rows]
    table = np.column_stack([
        0.01 * np.arange(rows), reals,
        rng.integers(-2**31, 2**31, rows).astype(float),   # Integer
        rng.integers(1, 4, rows).astype(float),            # Enumeration
        rng.integers(0, 2, rows).astype(float)])           # Boolean
    columns = ["time", "a.x", "a.y,z", 'a."q"', "a.n", "a.e", "a.b"]
    types = {"a.n": "Integer", "a.e": "Enumeration", "a.b": "Boolean"}
    texts = {}
    if strings:
        words = ["", "plain", 'say "hi"', "a,b", "two\nlines", "cr\r\nlf", "ünï ☃", '"']
        texts = {"a.s": [words[k % len(words)] for k in range(rows)],
                 "a.t": [f"{k}" for k in range(rows)]}
        types.update({"a.s": "String", "a.t": "String"})
    return SimulationResult(columns, table, types=types, strings=texts)


@pytest.mark.parametrize("strings", [False, True])
@pytest.mark.parametrize("rows", [0, 1, 7, 2 * 1024 + 3])
def test_the_block_writer_writes_the_bytes_of_the_csv_module(tmp_path, rows, strings):
    result = _result(rows, strings)
    assert all(math.isfinite(v) for v in result.rows.ravel())
    path = write_csv(result, tmp_path / "r.csv")
    assert path.read_bytes() == _csv_module_text(result).encode()


def test_blocks_of_any_size_join_into_one_file(tmp_path, monkeypatch):
    result = _result(50, True, seed=1)
    expected = _csv_module_text(result).encode()
    for block in (1, 3, 49, 50, 51):
        monkeypatch.setattr(results, "_BLOCK_ROWS", block)
        assert write_csv(result, tmp_path / f"r{block}.csv").read_bytes() == expected


def test_what_is_written_reads_back_exactly(tmp_path):
    result = _result(300, True, seed=2)
    path = write_csv(result, tmp_path / "r.csv")
    columns, rows = read_csv(path)
    assert columns == result.columns
    assert np.array_equal(rows, result.rows)  # repr round-trips every double
    assert np.array_equal(np.signbit(rows), np.signbit(result.rows))
    assert read_csv_strings(path) == result.strings
