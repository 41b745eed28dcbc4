"""Zips we write are the same bytes for the same contents; entry names from user names are plain."""
from __future__ import annotations

import io
import os
import stat
import zipfile
from pathlib import Path

import pytest

from pathfollow.ssp.archive import ZIP_DATE, plain_names, write_entry


def zipped(*entries: tuple[str, bytes | Path, bool]) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as zf:
        for name, content, executable in entries:
            write_entry(zf, name, content, executable=executable)
    return buffer.getvalue()


def test_the_files_date_and_mode_do_not_reach_the_zip(tmp_path):
    one, two = tmp_path / "one.c", tmp_path / "two.c"
    for path, when, mode in ((one, 1_000_000_000, 0o600), (two, 1_700_000_000, 0o755)):
        path.write_bytes(b"int x;\n")
        os.utime(path, (when, when))
        path.chmod(mode)
    assert zipped(("a.c", one, False)) == zipped(("a.c", two, False)) \
        == zipped(("a.c", b"int x;\n", False))
    with zipfile.ZipFile(io.BytesIO(zipped(("a.c", one, False), ("b.so", two, True)))) as zf:
        infos = zf.infolist()
        assert [i.date_time for i in infos] == [ZIP_DATE, ZIP_DATE]
        assert [stat.S_IMODE(i.external_attr >> 16) for i in infos] == [0o644, 0o755]
        assert [i.compress_type for i in infos] == [zipfile.ZIP_DEFLATED] * 2
        assert zf.read("a.c") == b"int x;\n"


@pytest.mark.parametrize("names, stems", [
    (["plant", "controller", "observer"], ["plant", "controller", "observer"]),
    (["Plant", "plant", "PLANT"], ["Plant", "plant_2", "PLANT_3"]),
    (["a b", "a/b", "a_b"], ["a_b", "a_b_2", "a_b_3"]),
    (["", "ü"], ["component", "_"]),
    (["../x", "C:y"], ["___x", "C_y"]),
])
def test_plain_names_are_plain_and_distinct_ignoring_case(names, stems):
    assert plain_names(names) == stems
    assert len({s.lower() for s in stems}) == len(stems)
