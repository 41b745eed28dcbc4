"""Safe extraction and packing of ``.ssp`` and ``.fmu`` zips.

Archives come from elsewhere, so :func:`safe_extract` checks every
entry before it writes anything: no path may leave the destination,
no symlink or special file is created, no two entries may land on
the same file (also on case-insensitive file systems), and size
limits stop zip bombs, including ones whose headers lie.
"""

from __future__ import annotations

import contextlib
import os
import pathlib
import re
import shutil
import stat
import tempfile
import unicodedata
import zipfile
import zlib
from collections.abc import Iterator

from .errors import ArchiveError

__all__ = ["extracted", "safe_extract", "check_entry_name", "write_entry", "plain_names",
           "ZIP_DATE", "CHUNK"]

MiB = 1024 * 1024

# entries smaller than this skip the ratio check: small text files
# (or a few KiB of zeros) legitimately compress far better than 200:1
# and cannot expand into anything harmful
_RATIO_MIN_SIZE = 1 * MiB
CHUNK = 64 * 1024

ZIP_DATE = (1980, 1, 1, 0, 0, 0)
"""The date of every entry we write: the earliest a zip can hold, so equal
contents give equal archives whenever and wherever they are written."""


def check_entry_name(name: str, archive: pathlib.Path) -> str:
    """Return the entry's path without a trailing '/', or refuse it."""

    def refuse(reason: str) -> ArchiveError:
        return ArchiveError(reason, file=archive, entry=name)

    if not name:
        raise refuse("empty name")
    if re.search(r"[\x00-\x1f\x7f]", name):
        raise refuse("control character in name")
    if "\\" in name:
        raise refuse("backslash in name")
    if name.startswith("/"):
        raise refuse("absolute path")
    if ":" in name:
        raise refuse("drive letter or ':' in name")
    path = name[:-1] if name.endswith("/") else name
    parts = path.split("/")
    if ".." in parts:
        raise refuse("'..' path component")
    # '.' and empty components would let two spellings name one file
    if any(p in ("", ".") for p in parts):
        raise refuse("empty or '.' path component")
    return path


def _check_entries(
    archive: pathlib.Path,
    infos: list[zipfile.ZipInfo],
    *,
    max_entries: int,
    max_total_size: int,
    max_entry_size: int,
    max_ratio: float,
) -> list[tuple[zipfile.ZipInfo, str]]:
    """Check all entries; return (info, path) pairs to extract."""
    if len(infos) > max_entries:
        raise ArchiveError(
            f"{len(infos)} entries, more than the limit of {max_entries}", file=archive
        )
    checked = []
    seen: dict[str, str] = {}  # casefolded path -> entry name
    files: set[str] = set()
    folders: set[str] = set()
    total = 0
    for info in infos:
        # orig_filename: on Windows zipfile turns '\\' into '/' already
        name = info.orig_filename

        def refuse(reason: str) -> ArchiveError:
            return ArchiveError(reason, file=archive, entry=name)

        path = check_entry_name(name, archive)
        # NFC and casefold: macOS and Windows file systems equate these
        key = unicodedata.normalize("NFC", path).casefold()
        if key in seen:
            raise refuse(f"duplicate of entry {seen[key]!r}")
        seen[key] = name
        mode = info.external_attr >> 16
        if stat.S_ISLNK(mode):
            raise refuse("symbolic link")
        is_dir = info.is_dir() or stat.S_ISDIR(mode)
        if stat.S_IFMT(mode) and not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)):
            raise refuse("special file (device, FIFO or socket)")
        if info.flag_bits & 0x1:
            raise refuse("encrypted")
        if is_dir:
            folders.add(key)
        else:
            files.add(key)
            if info.file_size > max_entry_size:
                raise refuse(
                    f"declares {info.file_size} bytes, more than the limit of "
                    f"{max_entry_size}"
                )
            total += info.file_size
            if total > max_total_size:
                raise refuse(
                    f"brings the declared total to {total} bytes, more than the "
                    f"limit of {max_total_size}"
                )
            if info.file_size >= _RATIO_MIN_SIZE and (
                info.compress_size == 0 or info.file_size / info.compress_size > max_ratio
            ):
                raise refuse(
                    f"compression ratio {info.file_size}:{info.compress_size} "
                    f"exceeds {max_ratio:g}:1"
                )
        parents = key.split("/")[:-1]
        folders.update("/".join(parents[: i + 1]) for i in range(len(parents)))
        checked.append((info, path))
    clash = files & folders
    if clash:
        entry = seen.get(min(clash), min(clash))
        raise ArchiveError("used both as a file and as a folder", file=archive, entry=entry)
    return checked


def safe_extract(
    archive: str | os.PathLike[str],
    dest: str | os.PathLike[str],
    *,
    max_entries: int = 1000,
    max_total_size: int = 512 * MiB,
    max_entry_size: int = 256 * MiB,
    max_ratio: float = 200,
) -> None:
    """Extract a zip archive into a folder, refusing unsafe entries.

    All entries are checked before any file is written.  Refused:
    names with ``..`` components, absolute names, drive letters or
    ``:``, backslashes, control characters, empty or ``.``
    components; symbolic links, devices and other special files;
    encrypted entries; names that collide (also case-insensitively,
    or a file used as a folder); more than `max_entries` entries,
    a declared size above `max_entry_size` for one entry or above
    `max_total_size` in all, and entries of 1 MiB or more that
    compress better than `max_ratio`.  While writing, the bytes are
    counted, so a header that understates the size is caught too.
    Existing files in `dest` are never overwritten, and on failure
    the files written so far are removed.

    Parameters
    ----------
    archive : str or os.PathLike
        The zip file.
    dest : str or os.PathLike
        Folder to extract into; created if missing.
    max_entries : int, optional
        Largest number of entries (files and folders).
    max_total_size : int, optional
        Largest sum of the uncompressed sizes, in bytes.
    max_entry_size : int, optional
        Largest uncompressed size of one entry, in bytes.
    max_ratio : float, optional
        Largest uncompressed/compressed size ratio of an entry.

    Raises
    ------
    ArchiveError
        Naming the archive and, where one is to blame, the entry.
    """
    archive = pathlib.Path(archive)
    try:
        zf = zipfile.ZipFile(archive)
    except (zipfile.BadZipFile, EOFError, ValueError):
        raise ArchiveError("not a zip archive", file=archive) from None
    except OSError as e:
        raise ArchiveError(f"cannot open: {e.strerror or e}", file=archive) from None
    with zf:
        checked = _check_entries(
            archive,
            zf.infolist(),
            max_entries=max_entries,
            max_total_size=max_total_size,
            max_entry_size=max_entry_size,
            max_ratio=max_ratio,
        )
        root = pathlib.Path(dest)
        root.mkdir(parents=True, exist_ok=True)
        root = root.resolve()
        created: list[pathlib.Path] = []
        try:
            _write_entries(zf, archive, checked, root, created, max_total_size)
        except BaseException:
            # leave dest as it was: newest first, so folders are empty
            for path in reversed(created):
                with contextlib.suppress(OSError):
                    path.rmdir() if path.is_dir() else path.unlink()
            raise


def _make_folders(root: pathlib.Path, relative: str, created: list[pathlib.Path]) -> pathlib.Path:
    """Create root/relative folder by folder, refusing symlinks."""
    folder = root
    for part in relative.split("/") if relative else ():
        folder = folder / part
        if not folder.exists():
            folder.mkdir()
            created.append(folder)
        # an existing symlink in dest could point anywhere
        if folder.is_symlink() or not folder.is_dir():
            raise FileExistsError(f"{folder} exists and is not a folder")
    return folder


def _write_entries(
    zf: zipfile.ZipFile,
    archive: pathlib.Path,
    checked: list[tuple[zipfile.ZipInfo, str]],
    root: pathlib.Path,
    created: list[pathlib.Path],
    max_total_size: int,
) -> None:
    """Write the checked entries, counting the bytes as they come."""
    written_total = 0
    for info, path in checked:
        try:
            if info.is_dir() or stat.S_ISDIR(info.external_attr >> 16):
                _make_folders(root, path, created)
                continue
            parent, _, leaf = path.rpartition("/")
            target = _make_folders(root, parent, created) / leaf
            with zf.open(info) as src:
                # 'x': never overwrite, never follow a symlink at target
                with open(target, "xb") as dst:
                    created.append(target)
                    written = 0
                    while chunk := src.read(CHUNK):
                        written += len(chunk)
                        written_total += len(chunk)
                        if written > info.file_size or written_total > max_total_size:
                            raise ArchiveError(
                                f"holds more data than its header declares "
                                f"({info.file_size} bytes)",
                                file=archive,
                                entry=info.orig_filename,
                            )
                        dst.write(chunk)
                    if written != info.file_size:
                        raise ArchiveError(
                            f"holds {written} bytes, not the {info.file_size} "
                            "its header declares",
                            file=archive,
                            entry=info.orig_filename,
                        )
        except ArchiveError:
            raise
        except (
            zipfile.BadZipFile,  # e.g. a CRC mismatch from a lying header
            zlib.error,
            EOFError,
            OSError,
            RuntimeError,
            NotImplementedError,  # unsupported compression method
        ) as e:
            raise ArchiveError(
                f"cannot extract: {e}", file=archive, entry=info.orig_filename
            ) from e


@contextlib.contextmanager
def extracted(
    archive: str | os.PathLike[str], prefix: str = "pathfollow-"
) -> Iterator[pathlib.Path]:
    """Extract an archive into a temporary folder for a while.

    The folder is created by us (``tempfile.mkdtemp``), filled by
    :func:`safe_extract` and removed when the context exits, also
    when the body or the extraction raises.

    Parameters
    ----------
    archive : str or os.PathLike
        The zip file (``.ssp`` or ``.fmu``).
    prefix : str, optional
        Start of the folder's name; ASCII without '#'.

    Yields
    ------
    pathlib.Path
        The folder holding the extracted entries.

    Raises
    ------
    ArchiveError
        If the archive is refused, or if the temporary folder's path
        would contain '#' or non-ASCII characters (pythonfmu FMUs
        fail to load from such paths; set TMPDIR to a plain path).
    ValueError
        If `prefix` itself is not plain ASCII.
    """
    if not prefix.isascii() or "#" in prefix or "/" in prefix or "\\" in prefix:
        raise ValueError(f"prefix must be ASCII without '#' or separators: {prefix!r}")
    folder = pathlib.Path(tempfile.mkdtemp(prefix=prefix))
    try:
        if not str(folder).isascii() or "#" in str(folder):
            raise ArchiveError(
                f"temporary folder {str(folder)!r} contains '#' or non-ASCII "
                "characters; set TMPDIR to a plain ASCII path",
                file=archive,
            )
        safe_extract(archive, folder)
        yield folder
    finally:
        # ignore_errors: a failed clean-up must not hide the body's error
        shutil.rmtree(folder, ignore_errors=True)


def write_entry(
    zf: zipfile.ZipFile,
    entry: str,
    content: bytes | os.PathLike[str],
    *,
    executable: bool = False,
) -> None:
    """Add a file to a zip being written, reproducibly.

    The entry gets :data:`ZIP_DATE`, deflate compression and the mode
    ``0o644`` (``0o755`` if `executable`), never the file's own date or
    mode, so equal contents give byte-identical archives.

    Parameters
    ----------
    zf : zipfile.ZipFile
        Open for writing.
    entry : str
        The name in the archive (``resources/plant.fmu``).
    content : bytes or os.PathLike
        The bytes, or the file to copy them from (streamed in chunks).
    executable : bool, optional
        Mark the entry executable (shared libraries).
    """
    info = zipfile.ZipInfo(entry, date_time=ZIP_DATE)
    info.compress_type = zipfile.ZIP_DEFLATED
    info.external_attr = (stat.S_IFREG | (0o755 if executable else 0o644)) << 16
    if isinstance(content, (bytes, bytearray)):
        zf.writestr(info, bytes(content))
        return
    path = pathlib.Path(content)
    info.file_size = path.stat().st_size  # lets zipfile pick zip64 if needed
    with open(path, "rb") as src, zf.open(info, "w") as dst:
        shutil.copyfileobj(src, dst, CHUNK)


def plain_names(names: list[str], default: str = "component") -> list[str]:
    """One plain, distinct file name stem per name, in order.

    Characters other than ASCII letters, digits, ``_`` and ``-`` become
    ``_``; a stem already taken (ignoring case, as Windows and macOS file
    systems do) gets ``_2``, ``_3``, ... appended. For archive entries made
    from user-given names (component names of an SSD).

    Parameters
    ----------
    names : list of str
        The names, e.g. the components of a system.
    default : str, optional
        The stem of a name with no character left.

    Returns
    -------
    list of str
        As many stems as `names`, pairwise distinct ignoring case.
    """
    stems: list[str] = []
    for name in names:
        base = "".join(c if c.isascii() and (c.isalnum() or c in "_-") else "_" for c in name)
        stem, n = base or default, 1
        while stem.lower() in (s.lower() for s in stems):
            n += 1
            stem = f"{base or default}_{n}"
        stems.append(stem)
    return stems
