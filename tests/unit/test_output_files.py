"""Writing outputs: renamed into place, never replacing a device, FIFO or link; figures too."""
from __future__ import annotations

import errno
import json
import os
import stat
import subprocess
import sys
import textwrap
import threading

import pytest

from pathfollow.ssp.output_files import check_output, open_output, write_figure


def test_a_new_file_appears_whole_with_the_usual_mode(tmp_path):
    with open_output(tmp_path / "sub" / "r.csv") as handle:
        handle.write("a,b\n")
        assert not (tmp_path / "sub" / "r.csv").exists()      # renamed in at the end
    path = tmp_path / "sub" / "r.csv"
    assert path.read_text() == "a,b\n"
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    path = tmp_path / "r.csv"
    path.write_text("old")
    path.chmod(0o640)
    with pytest.raises(RuntimeError):
        with open_output(path) as handle:
            handle.write("new")
            raise RuntimeError("interrupted")
    assert path.read_text() == "old" and list(tmp_path.iterdir()) == [path]
    with open_output(path) as handle:
        handle.write("new")
    assert path.read_text() == "new" and stat.S_IMODE(path.stat().st_mode) == 0o640


def test_a_link_is_followed_and_stays_a_link(tmp_path):
    target, link = tmp_path / "real.csv", tmp_path / "link.csv"
    target.write_text("old")
    link.symlink_to(target)
    with open_output(link) as handle:
        handle.write("new")
    assert link.is_symlink() and target.read_text() == "new"
    dangling = tmp_path / "dangling.csv"
    dangling.symlink_to(tmp_path / "later.csv")
    with open_output(dangling, binary=True) as handle:
        handle.write(b"x")
    assert dangling.is_symlink() and (tmp_path / "later.csv").read_bytes() == b"x"


def test_a_character_device_is_written_through():
    with open_output("/dev/null") as handle:
        handle.write("discarded")
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="no /dev/full")
def test_a_full_device_names_itself():
    with pytest.raises(OSError) as caught:
        with open_output("/dev/full") as handle:
            handle.write("x" * 100_000)
    assert caught.value.errno == errno.ENOSPC and caught.value.filename == "/dev/full"


def test_a_fifo_is_written_through_and_one_nobody_reads_is_refused(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    with pytest.raises(OSError) as caught:
        with open_output(fifo):
            pass
    assert caught.value.errno == errno.ENXIO and caught.value.filename == str(fifo)
    got: list[bytes] = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_bytes()))
    reader.start()
    for _ in range(100):  # the reader has opened its end
        try:
            with open_output(fifo) as handle:
                handle.write("through")
            break
        except OSError:
            threading.Event().wait(0.02)
    reader.join(10)
    assert got == [b"through"] and stat.S_ISFIFO(os.stat(fifo).st_mode)


def test_a_directory_is_refused_up_front(tmp_path):
    with pytest.raises(IsADirectoryError) as caught:
        check_output(tmp_path)
    assert caught.value.filename == str(tmp_path)
    assert check_output(tmp_path / "new.csv") == (tmp_path / "new.csv", None)


# -- figures: rendered in memory, then renamed into place like any other output ----------
def _figure():
    import matplotlib
    matplotlib.use("Agg")
    from matplotlib.figure import Figure
    figure = Figure(figsize=(4, 3))
    axes = figure.add_subplot()
    axes.plot(range(100), [k * k % 37 for k in range(100)])
    return figure


def test_a_figure_appears_whole_and_alone_with_the_usual_mode(tmp_path):
    path = tmp_path / "sub" / "f.png"
    assert write_figure(_figure(), path, dpi=50) == path
    assert list(path.parent.iterdir()) == [path]
    assert path.read_bytes().startswith(b"\x89PNG\r\n\x1a\n")
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask


def test_a_figure_matplotlib_cannot_render_leaves_nothing(tmp_path):
    with pytest.raises(ValueError):
        write_figure(_figure(), tmp_path / "f.nosuchformat", dpi=50)
    assert list(tmp_path.iterdir()) == []


# The child renders the figure first, then limits the size of any file it writes to
# fewer bytes than the PNG has: the write itself fails, mid-file, with EFBIG (Python
# ignores SIGXFSZ), as a full disk would fail it with ENOSPC.
_LIMITED_WRITE = textwrap.dedent("""
    import io, json, resource, sys
    sys.path[:0] = [sys.argv[3]]
    from test_output_files import _figure
    from pathfollow.ssp.output_files import write_figure
    figure = _figure()
    size = io.BytesIO()
    figure.savefig(size, format="png", dpi=50)
    limit = size.tell() // 2
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    try:
        write_figure(figure, sys.argv[1], dpi=50)
    except OSError as error:
        print(json.dumps({"errno": error.errno, "filename": error.filename, "limit": limit,
                          "size": size.tell()}))
""")


@pytest.mark.parametrize("old", [None, b"the figure of the last run"])
def test_a_figure_write_that_fails_leaves_no_partial_png_and_no_temporary(tmp_path, old):
    path = tmp_path / "f.png"
    if old is not None:
        path.write_bytes(old)
    done = subprocess.run([sys.executable, "-c", _LIMITED_WRITE, str(path), "-",
                           str(os.path.dirname(__file__))],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    failure = json.loads(done.stdout)
    assert 0 < failure["limit"] < failure["size"]
    assert failure["errno"] == errno.EFBIG and failure["filename"] == str(path)
    assert list(tmp_path.iterdir()) == ([] if old is None else [path])
    if old is not None:
        assert path.read_bytes() == old
