"""Writing an output file without ever destroying what the name points at.

A result or archive is written to a temporary file next to its destination
and renamed into place, so an interrupted write leaves no truncated file.
Renaming onto a name that is not a regular file would replace it, though:
``--output /dev/null`` run as root would turn the device into a plain file,
and a symbolic link would become a file instead of updating its target.
So:

* a **symbolic link** is followed: its target is written (and renamed
  into place there), the link stays a link;
* a **character device or FIFO** (``/dev/null``, ``/dev/stdout``, a named
  pipe) is written through, in place; a FIFO without a reader is refused
  instead of blocking forever;
* a **directory, block device or socket** is refused.

An input file is read the other way round (:func:`open_regular`,
:func:`read_bounded`): only a regular file is opened (a link is followed
to one), never a device or FIFO that would never end or never start, and
no more bytes are read than the caller can use.
"""
from __future__ import annotations

import contextlib
import errno
import os
import stat
import tempfile
from pathlib import Path
from typing import IO, BinaryIO, Iterator

__all__ = ["open_output", "check_output", "write_figure", "open_regular", "read_bounded"]


@contextlib.contextmanager
def open_output(path: str | os.PathLike[str], binary: bool = False) -> Iterator[IO]:
    """Open ``path`` for writing a whole file; commit it when the block ends.

    Parameters
    ----------
    path : path-like
        The destination. A missing parent folder is created.
    binary : bool
        Binary (``"wb"``) or text (``"w"``, no newline translation).

    Yields
    ------
    file object
        Written to a temporary file renamed onto the destination at the
        end of the block (removed if the block raises), or the special file
        itself.

    Raises
    ------
    OSError
        With the destination as ``filename``: a directory, a block device
        or socket, a FIFO nobody reads, or the write's own failure (a full
        device: ``ENOSPC``).
    """
    given = Path(path)
    target, info = check_output(given)
    mode, newline = ("wb", None) if binary else ("w", "")
    if info is not None and not stat.S_ISREG(info.st_mode):  # a device or FIFO
        with _open_special(target, given, info) as fd:
            with open(fd, mode, newline=newline, closefd=False) as handle:
                yield handle
        return
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        # The mode a plain open() would give (or the replaced file's), not mkstemp's 0600.
        if info is not None:
            os.chmod(tmp, stat.S_IMODE(info.st_mode))
        else:
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o666 & ~umask)
        with os.fdopen(fd, mode, newline=newline) as handle:
            yield handle
        os.replace(tmp, target)
    except BaseException as error:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(error, OSError) and error.errno is not None and error.filename is None:
            # A failed write (ENOSPC, EFBIG, EIO) names no file: name the destination.
            raise OSError(error.errno, error.strerror, str(given)) from None
        raise


def write_figure(figure, path: str | os.PathLike[str], dpi: int) -> Path:
    """Write a matplotlib figure as :func:`open_output` writes a file.

    The image is rendered in memory first, since a PNG writer seeks and a
    FIFO cannot; then it is written through :func:`open_output`, so an
    interrupted or failed write leaves no truncated image. The format is
    the file name's extension.

    Parameters
    ----------
    figure : matplotlib.figure.Figure
    path : path-like
    dpi : int

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    import io

    output = Path(path)
    image = io.BytesIO()
    figure.savefig(image, format=output.suffix.lstrip(".").lower() or None, dpi=dpi)
    with open_output(output, binary=True) as handle:
        handle.write(image.getvalue())
    return output


def check_output(path: str | os.PathLike[str]) -> tuple[Path, os.stat_result | None]:
    """Refuse, before anything is computed, a destination :func:`open_output` cannot write.

    Returns
    -------
    target : pathlib.Path
        What will be written: the link's target for a symbolic link.
    info : os.stat_result or None
        Its status, None if it does not exist yet.

    Raises
    ------
    OSError
        With ``path`` as ``filename``: a directory, a block device or a socket.
    """
    given = Path(path)
    target = Path(os.path.realpath(given))  # a link's target; the name itself otherwise
    try:
        info = os.stat(target)
    except FileNotFoundError:
        return target, None
    if stat.S_ISDIR(info.st_mode):
        raise IsADirectoryError(errno.EISDIR, "is a directory, not a file", str(given))
    if not (stat.S_ISREG(info.st_mode) or stat.S_ISCHR(info.st_mode)
            or stat.S_ISFIFO(info.st_mode)):
        raise OSError(errno.EINVAL, "is a special file (block device or socket); refusing "
                      "to write to it", str(given))
    return target, info


@contextlib.contextmanager
def _open_special(target: Path, given: Path, info: os.stat_result) -> Iterator[int]:
    """A descriptor on a character device or FIFO, opened without blocking on a FIFO."""
    flags = os.O_WRONLY
    if stat.S_ISFIFO(info.st_mode):
        flags |= os.O_NONBLOCK  # ENXIO at once when nobody reads, instead of a hang
    try:
        fd = os.open(target, flags)
    except OSError as error:
        if error.errno == errno.ENXIO:
            raise OSError(errno.ENXIO, "is a FIFO that nobody reads", str(given)) from None
        raise OSError(error.errno, error.strerror, str(given)) from None
    try:
        if flags & os.O_NONBLOCK:
            os.set_blocking(fd, True)
        yield fd
    except OSError as error:
        if error.filename is None:  # a failed write (ENOSPC on /dev/full): name the file
            raise OSError(error.errno, error.strerror, str(given)) from None
        raise
    finally:
        os.close(fd)


@contextlib.contextmanager
def open_regular(path: str | os.PathLike[str]) -> Iterator[BinaryIO]:
    """Open an input file for binary reading if it is a regular file.

    A symbolic link is followed (a folder of links to files is a fair way to
    share inputs); what is refused is decided on the opened descriptor, so a
    file swapped in between cannot slip past.

    Parameters
    ----------
    path : path-like
        The file.

    Yields
    ------
    file object
        Binary, buffered, closed when the block ends.

    Raises
    ------
    OSError
        With ``path`` as ``filename``: missing (``FileNotFoundError``), a
        link loop, a directory, a device, a FIFO or a socket.
    """
    given = str(path)
    # O_NONBLOCK: opening a FIFO to read would otherwise wait for a writer.
    try:
        fd = os.open(given, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as error:
        raise type(error)(error.errno, error.strerror, given) from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            kind = "a directory" if stat.S_ISDIR(info.st_mode) else \
                "a device, FIFO or socket"
            raise OSError(errno.EINVAL, f"is {kind}, not a regular file; refusing to read it",
                          given)
        os.set_blocking(fd, True)
        handle = open(fd, "rb", closefd=False)
    except BaseException:
        os.close(fd)
        raise
    try:
        with handle:
            yield handle
    finally:
        os.close(fd)


def read_bounded(handle: BinaryIO, limit: int, path: str | os.PathLike[str]) -> bytes:
    """The rest of ``handle``, refused if it is longer than ``limit`` bytes.

    Raises
    ------
    OSError
        ``EFBIG`` with ``path`` as ``filename``: more than ``limit`` bytes
        (only ``limit + 1`` are ever read).
    """
    data = handle.read(limit + 1)
    if len(data) > limit:
        raise OSError(errno.EFBIG, f"longer than the {limit} bytes it can need", str(path))
    return data
