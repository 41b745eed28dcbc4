"""Tests of safe zip extraction, temporary folders and SSP packing."""

from __future__ import annotations

import dataclasses
import os
import pathlib
import shutil
import stat
import struct
import tempfile
import warnings
import zipfile

import pytest

from pathfollow.ssp import packing
from pathfollow.ssp.archive import extracted, safe_extract
from pathfollow.ssp.packing import pack
from pathfollow.ssp.errors import ArchiveError, SystemDescriptionError
from pathfollow.ssp.reader import open_system, read_ssd
from pathfollow.ssp.validation import validate_system

DATA = pathlib.Path(__file__).parents[1] / "data" / "ssd"


def make_zip(path: pathlib.Path, entries, compression=zipfile.ZIP_DEFLATED) -> pathlib.Path:
    """Write a zip of (name or ZipInfo, bytes) entries, names unchanged."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # zipfile warns on duplicate names
        with zipfile.ZipFile(path, "w", compression) as zf:
            for name, data in entries:
                info = name if isinstance(name, zipfile.ZipInfo) else zipfile.ZipInfo(name)
                info.compress_type = compression
                zf.writestr(info, data)
    return path


def special(name: str, mode: int) -> zipfile.ZipInfo:
    info = zipfile.ZipInfo(name)
    info.create_system = 3  # Unix, so that the mode bits count
    info.external_attr = mode << 16
    return info


@pytest.fixture
def outer(tmp_path):
    """A folder holding only an empty dest/ folder."""
    (tmp_path / "outer" / "dest").mkdir(parents=True)
    return tmp_path / "outer"


def assert_untouched(outer: pathlib.Path) -> None:
    assert [p.name for p in outer.iterdir()] == ["dest"]
    assert list((outer / "dest").iterdir()) == []


BAD_ARCHIVES = {
    "parent folder": ([("../evil.txt", b"x")], "../evil.txt", "'..' path component"),
    "nested parent folder": ([("a/../../evil.txt", b"x")], "a/../../evil.txt", "'..' path component"),
    "absolute": ([("/abs.txt", b"x")], "/abs.txt", "absolute path"),
    "drive letter": ([("C:/x.txt", b"x")], "C:/x.txt", "drive letter"),
    "backslash": ([("a\\b.txt", b"x")], "a\\b.txt", "backslash"),
    "backslash parent": ([("..\\evil.txt", b"x")], "..\\evil.txt", "backslash"),
    "dot component": ([("./a.txt", b"x")], "./a.txt", "empty or '.' path component"),
    "control character": ([("a\nb.txt", b"x")], "a\nb.txt", "control character"),
    "symlink": ([(special("link", stat.S_IFLNK | 0o777), b"/etc/passwd")], "link", "symbolic link"),
    "device": ([(special("dev", stat.S_IFCHR | 0o600), b"")], "dev", "special file"),
    "duplicate": ([("a.txt", b"1"), ("a.txt", b"2")], "a.txt", "duplicate of entry 'a.txt'"),
    "duplicate by case": ([("A.txt", b"1"), ("a.txt", b"2")], "a.txt", "duplicate of entry 'A.txt'"),
    "file used as folder": ([("a", b"1"), ("a/b.txt", b"2")], "a", "used both as a file and as a folder"),
}


@pytest.mark.parametrize("entries, entry, reason", BAD_ARCHIVES.values(), ids=BAD_ARCHIVES.keys())
def test_unsafe_entry_is_refused(tmp_path, outer, entries, entry, reason):
    # a harmless entry first: nothing may be written before all are checked
    path = make_zip(tmp_path / "bad.zip", [("ok.txt", b"fine"), *entries])
    with pytest.raises(ArchiveError) as info:
        safe_extract(path, outer / "dest")
    assert info.value.entry == entry
    assert reason in str(info.value)
    assert str(info.value).startswith(f"bad.zip: entry {entry!r}: ")
    assert "\n" not in str(info.value)
    assert_untouched(outer)


def test_too_many_entries(tmp_path, outer):
    path = make_zip(tmp_path / "many.zip", [(f"f{i}.txt", b"") for i in range(1001)])
    with pytest.raises(ArchiveError, match=r"^many\.zip: 1001 entries, more than the limit of 1000$"):
        safe_extract(path, outer / "dest")
    assert_untouched(outer)
    safe_extract(path, outer / "dest", max_entries=1001)
    assert len(list((outer / "dest").iterdir())) == 1001


def test_zip_bomb_by_ratio(tmp_path, outer):
    path = make_zip(tmp_path / "bomb.zip", [("zeros.bin", bytes(4 * 1024 * 1024))])
    with pytest.raises(ArchiveError, match=r"^bomb\.zip: entry 'zeros\.bin': compression ratio 4194304:\d+ exceeds 200:1$"):
        safe_extract(path, outer / "dest")
    assert_untouched(outer)


def test_small_entries_skip_the_ratio_check(tmp_path, outer):
    path = make_zip(tmp_path / "small.zip", [("zeros.bin", bytes(100_000))])
    safe_extract(path, outer / "dest")
    assert (outer / "dest" / "zeros.bin").read_bytes() == bytes(100_000)


def test_size_limits(tmp_path, outer):
    path = make_zip(tmp_path / "big.zip", [("a.bin", os.urandom(3000)), ("b.bin", os.urandom(3000))])
    with pytest.raises(ArchiveError, match=r"^big\.zip: entry 'a\.bin': declares 3000 bytes, more than the limit of 2000$"):
        safe_extract(path, outer / "dest", max_entry_size=2000)
    with pytest.raises(ArchiveError, match=r"^big\.zip: entry 'b\.bin': brings the declared total to 6000 bytes, more than the limit of 5000$"):
        safe_extract(path, outer / "dest", max_total_size=5000)
    assert_untouched(outer)


LYING_HEADERS = {
    # stored random data declared as 10 bytes: zipfile stops early and
    # the CRC no longer matches
    "understated stored": (zipfile.ZIP_STORED, os.urandom(100_000), 10, "cannot extract: Bad CRC-32"),
    # a deflate bomb declared as 1000 bytes
    "understated bomb": (zipfile.ZIP_DEFLATED, bytes(20_000_000), 1000, "cannot extract: Bad CRC-32"),
    # 10 bytes declared as 1000: caught by counting the bytes written
    "overstated": (zipfile.ZIP_DEFLATED, bytes(10), 1000, "holds 10 bytes, not the 1000 its header declares"),
}


@pytest.mark.parametrize("compression, data, declared, reason", LYING_HEADERS.values(), ids=LYING_HEADERS.keys())
def test_lying_header_is_caught(tmp_path, outer, compression, data, declared, reason):
    path = make_zip(tmp_path / "liar.zip", [("ok.txt", b"fine"), ("liar.bin", data)], compression)
    raw = bytearray(path.read_bytes())
    # patch the declared uncompressed size of liar.bin in both its local
    # header (offset 22) and its central directory record (offset 24)
    for signature, offset in ((b"PK\x03\x04", 22), (b"PK\x01\x02", 24)):
        start = raw.index(signature, raw.index(signature) + 1)  # second entry
        assert struct.unpack_from("<I", raw, start + offset)[0] == len(data)
        struct.pack_into("<I", raw, start + offset, declared)
    path.write_bytes(bytes(raw))
    with zipfile.ZipFile(path) as zf:
        assert zf.getinfo("liar.bin").file_size == declared
    with pytest.raises(ArchiveError) as info:
        safe_extract(path, outer / "dest")
    assert str(info.value).startswith("liar.zip: entry 'liar.bin': " + reason)
    assert info.value.entry == "liar.bin"
    assert_untouched(outer)  # ok.txt, written first, was removed again


def test_existing_file_is_not_overwritten(tmp_path, outer):
    (outer / "dest" / "a.txt").write_text("mine")
    path = make_zip(tmp_path / "a.zip", [("a.txt", b"theirs")])
    with pytest.raises(ArchiveError, match=r"^a\.zip: entry 'a\.txt': cannot extract: .*File exists"):
        safe_extract(path, outer / "dest")
    assert (outer / "dest" / "a.txt").read_text() == "mine"


def test_symlink_in_dest_is_not_followed(tmp_path, outer):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (outer / "dest" / "sub").symlink_to(elsewhere)
    path = make_zip(tmp_path / "a.zip", [("sub/a.txt", b"x")])
    with pytest.raises(ArchiveError, match=r"^a\.zip: entry 'sub/a\.txt': cannot extract"):
        safe_extract(path, outer / "dest")
    assert list(elsewhere.iterdir()) == []


def test_good_archive_is_extracted(tmp_path, outer):
    path = make_zip(tmp_path / "good.zip", [("resources/", b""), ("resources/a.fmu", b"fmu"), ("b/c/d.txt", b"d")])
    safe_extract(path, outer / "dest")
    dest = outer / "dest"
    assert (dest / "resources" / "a.fmu").read_bytes() == b"fmu"
    assert (dest / "b" / "c" / "d.txt").read_bytes() == b"d"
    assert [p.name for p in outer.iterdir()] == ["dest"]


def test_not_a_zip(tmp_path, outer):
    path = tmp_path / "scenario.ssp"
    path.write_text("<xml/>")
    with pytest.raises(ArchiveError, match=r"^scenario\.ssp: not a zip archive$"):
        safe_extract(path, outer / "dest")
    with pytest.raises(ArchiveError, match=r"^missing\.ssp: cannot open: No such file or directory$"):
        safe_extract(tmp_path / "missing.ssp", outer / "dest")


@pytest.fixture
def tmpdir_root(tmp_path, monkeypatch):
    """Point tempfile at an empty folder that the test can inspect."""
    root = tmp_path / "tmp"
    root.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(root))
    return root


def test_extracted_removes_its_folder(tmp_path, tmpdir_root):
    path = make_zip(tmp_path / "a.fmu", [("modelDescription.xml", b"<x/>")])
    with extracted(path) as folder:
        assert folder.parent == tmpdir_root
        assert folder.name.startswith("pathfollow-") and str(folder).isascii()
        assert (folder / "modelDescription.xml").read_bytes() == b"<x/>"
    assert list(tmpdir_root.iterdir()) == []


def test_extracted_removes_its_folder_when_the_body_raises(tmp_path, tmpdir_root):
    path = make_zip(tmp_path / "a.fmu", [("modelDescription.xml", b"<x/>")])
    with pytest.raises(KeyError):
        with extracted(path):
            raise KeyError("boom")
    assert list(tmpdir_root.iterdir()) == []


def test_extracted_removes_its_folder_when_extraction_fails(tmp_path, tmpdir_root):
    path = make_zip(tmp_path / "a.fmu", [("../evil.txt", b"x")])
    with pytest.raises(ArchiveError, match="'..' path component"):
        with extracted(path):
            pytest.fail("body must not run")
    assert list(tmpdir_root.iterdir()) == []


def test_extracted_refuses_a_hash_in_the_temp_path(tmp_path, monkeypatch):
    root = tmp_path / "tmp#1"
    root.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(root))
    path = make_zip(tmp_path / "a.fmu", [("modelDescription.xml", b"<x/>")])
    with pytest.raises(ArchiveError, match=r"contains '#' or non-ASCII characters; set TMPDIR"):
        with extracted(path):
            pass
    assert list(root.iterdir()) == []
    with pytest.raises(ValueError, match="prefix"):
        with extracted(path, prefix="pfad-ä-"):
            pass


# ------------------------------------------------------------- packing


@pytest.fixture
def scenario(tmp_path):
    """good.ssd, tuning.ssv and two dummy FMUs in a source folder."""
    src = tmp_path / "src"
    src.mkdir()
    shutil.copy(DATA / "good.ssd", src / "good.ssd")
    shutil.copy(DATA / "tuning.ssv", src / "tuning.ssv")
    fmus = {}
    for name in ("Unicycle.fmu", "UnicycleTFL.fmu"):
        fmus[name] = src / name
        fmus[name].write_bytes(os.urandom(1000))
    return src / "good.ssd", fmus


def test_pack_round_trip(tmp_path, scenario, tmpdir_root):
    ssd, fmus = scenario
    output = pack(ssd, fmus, tmp_path / "circle.ssp")
    assert output == tmp_path / "circle.ssp"
    with zipfile.ZipFile(output) as zf:
        assert zf.namelist() == [
            "SystemStructure.ssd",
            "resources/Unicycle.fmu",
            "resources/UnicycleTFL.fmu",
            "tuning.ssv",
        ]
        assert zf.read("SystemStructure.ssd") == ssd.read_bytes()
    original = read_ssd(ssd)
    with open_system(output) as desc:
        assert desc.file.name == "SystemStructure.ssd"
        assert desc.file.parent.parent == tmpdir_root
        assert dataclasses.replace(desc, file=original.file) == original
        for component in desc.components:
            fmu = desc.resolve(component.source)
            assert fmu.read_bytes() == fmus[fmu.name].read_bytes()
        assert validate_system(desc) == []
    assert list(tmpdir_root.iterdir()) == []


def test_pack_is_reproducible(tmp_path, scenario):
    ssd, fmus = scenario
    first = pack(ssd, fmus, tmp_path / "a.ssp").read_bytes()
    assert pack(ssd, fmus, tmp_path / "b.ssp").read_bytes() == first


def test_pack_needs_every_resource(tmp_path, scenario):
    ssd, fmus = scenario
    del fmus["UnicycleTFL.fmu"]
    with pytest.raises(ArchiveError, match=r"^circle\.ssp: entry 'resources/UnicycleTFL\.fmu': no FMU given for source 'resources/UnicycleTFL\.fmu' of component 'controller'$"):
        pack(ssd, fmus, tmp_path / "circle.ssp")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["src"]


def test_pack_refuses_bad_fmu_names(tmp_path, scenario):
    ssd, fmus = scenario
    with pytest.raises(ArchiveError, match=r"'\.\.' path component"):
        pack(ssd, {**fmus, "../x.fmu": fmus["Unicycle.fmu"]}, tmp_path / "circle.ssp")
    with pytest.raises(ArchiveError, match=r"FMU file .* does not exist"):
        pack(ssd, {**fmus, "Unicycle.fmu": tmp_path / "none.fmu"}, tmp_path / "circle.ssp")


def test_pack_failure_leaves_no_half_archive(tmp_path, scenario, monkeypatch):
    ssd, fmus = scenario
    output = tmp_path / "circle.ssp"
    output.write_bytes(b"previous")
    calls = []

    def failing_add(zf, entry, path):
        calls.append(entry)
        if len(calls) == 2:
            raise OSError("disk full")
        zf.writestr(entry, path.read_bytes())

    monkeypatch.setattr(packing, "write_entry", failing_add)
    with pytest.raises(OSError, match="disk full"):
        pack(ssd, fmus, output)
    assert output.read_bytes() == b"previous"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["circle.ssp", "src"]


def test_open_system_needs_system_structure_ssd(tmp_path, tmpdir_root):
    path = make_zip(tmp_path / "empty.ssp", [("resources/a.fmu", b"")])
    with pytest.raises(SystemDescriptionError, match=r"^empty\.ssp: archive has no SystemStructure\.ssd$"):
        with open_system(path):
            pass
    assert list(tmpdir_root.iterdir()) == []


def test_open_system_cleans_up_when_the_body_raises(tmp_path, scenario, tmpdir_root):
    ssd, fmus = scenario
    output = pack(ssd, fmus, tmp_path / "circle.ssp")
    with pytest.raises(RuntimeError):
        with open_system(output):
            raise RuntimeError("master crashed")
    assert list(tmpdir_root.iterdir()) == []
