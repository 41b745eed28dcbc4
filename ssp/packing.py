"""Packing an SSD and its FMUs into a standard SSP 1.0 archive."""

from __future__ import annotations

import io
import os
import pathlib
import zipfile
from collections.abc import Mapping

from .archive import check_entry_name, write_entry
from .errors import ArchiveError, SystemDescriptionError
from .output_files import open_output
from .reader import read_ssd

__all__ = ["pack"]


def pack(
    ssd_path: str | os.PathLike[str],
    fmus: Mapping[str, pathlib.Path],
    output: str | os.PathLike[str],
) -> pathlib.Path:
    """Write an SSP 1.0 archive of an SSD and its FMUs.

    The archive holds ``SystemStructure.ssd`` (the SSD's bytes
    unchanged), ``resources/<name>`` for each FMU, and the external
    ``.ssv`` files the SSD references, at their relative paths (the SSD
    first, the others sorted by name), each with a fixed date and
    mode (:func:`~ssp.archive.write_entry`): the same files give a
    byte-identical archive wherever and whenever it is written.  It
    is written to a temporary file next to `output` and renamed, so
    a failure never leaves a partial archive behind; a device, FIFO or
    symbolic link is written through, never replaced
    (:func:`~ssp.output_files.open_output`).

    Parameters
    ----------
    ssd_path : str or os.PathLike
        The ``.ssd`` file; it is read and validated first.
    fmus : Mapping of str to pathlib.Path
        Archive name under ``resources/`` (e.g. ``"Unicycle.fmu"``)
        to the FMU file.
    output : str or os.PathLike
        The ``.ssp`` file to write (replaced if it exists).

    Returns
    -------
    pathlib.Path
        `output`.

    Raises
    ------
    ArchiveError
        If a component source is not under ``resources/`` or is not
        provided in `fmus`, or an FMU file is missing.
    SystemDescriptionError
        If the SSD cannot be read.
    """
    ssd_path = pathlib.Path(ssd_path)
    output = pathlib.Path(output)
    desc = read_ssd(ssd_path)
    base = ssd_path.parent.resolve()
    members: dict[str, pathlib.Path] = {}
    for name, path in fmus.items():
        entry = check_entry_name(f"resources/{name}", output)
        if not pathlib.Path(path).is_file():
            raise ArchiveError(f"FMU file {str(path)!r} does not exist", file=output, entry=entry)
        members[entry] = pathlib.Path(path)
    for component in desc.components:
        # compare decoded paths: sources are URIs ("My%20FMU.fmu")
        try:
            entry = desc.resolve(component.source).relative_to(base).as_posix()
        except SystemDescriptionError as e:
            raise ArchiveError(e.reason, file=output) from None
        if not entry.startswith("resources/"):
            raise ArchiveError(
                f"source {component.source!r} of component {component.name!r} is not "
                "under resources/, so it cannot be packed",
                file=output,
            )
        if entry not in members:
            raise ArchiveError(
                f"no FMU given for source {component.source!r} of component "
                f"{component.name!r}",
                file=output,
                entry=entry,
            )
    bindings = list(desc.parameter_bindings)
    for component in desc.components:
        bindings.extend(component.parameter_bindings)
    for binding in bindings:
        if binding.source is not None:
            # read_ssd has read it, so it is a file inside the folder
            path = desc.resolve(binding.source)
            members.setdefault(path.relative_to(base).as_posix(), path)

    # zipfile needs a seekable file: a device or FIFO gets the archive built in memory.
    with open_output(output, binary=True) as f:
        memory = None if f.seekable() else io.BytesIO()
        with zipfile.ZipFile(f if memory is None else memory, "w", zipfile.ZIP_DEFLATED) as zf:
            write_entry(zf, "SystemStructure.ssd", ssd_path)
            for entry in sorted(members):
                write_entry(zf, entry, members[entry])
        if memory is not None:
            f.write(memory.getvalue())
    return output
