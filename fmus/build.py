"""Build the FMUs of this package with pythonfmu.

Each FMU carries its own copy of the :mod:`plants`, :mod:`controllers` and
:mod:`fmus` sources in its resources, so it runs in any FMI host whose
Python has numpy, scipy and sympy. A fingerprint of those sources is
stored in every FMU; :func:`ensure_built` rebuilds an FMU only when its
fingerprint differs (the FMU is stale) or it is missing.
"""
from __future__ import annotations

import contextlib
import hashlib
import io
import logging
import os
import shutil
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

import pythonfmu
from pythonfmu.builder import FmuBuilder

__all__ = ["FMU_SCRIPTS", "DEFAULT_BUILD_DIR", "BuildError", "build_fmu", "build_all",
           "ensure_built", "fingerprint"]

_PACKAGE_DIR = Path(__file__).resolve().parent
_ROOT = _PACKAGE_DIR.parent
_SOURCES = ("plants", "controllers", "fmus")
_FINGERPRINT_ENTRY = "resources/pathfollow_fingerprint.txt"

DEFAULT_BUILD_DIR = _PACKAGE_DIR / "build"
"""Where ``pathfollow build`` writes the FMUs."""

FMU_SCRIPTS: dict[str, Path] = {
    "Unicycle": _PACKAGE_DIR / "scripts" / "pathfollow_unicycle.py",
    "Car": _PACKAGE_DIR / "scripts" / "pathfollow_car.py",
    "Trailer": _PACKAGE_DIR / "scripts" / "pathfollow_trailer.py",
    "UnicycleTFL": _PACKAGE_DIR / "scripts" / "pathfollow_unicycle_tfl.py",
    "CarTFL": _PACKAGE_DIR / "scripts" / "pathfollow_car_tfl.py",
    "UnicycleDTFL": _PACKAGE_DIR / "scripts" / "pathfollow_unicycle_dtfl.py",
    "CarDTFL": _PACKAGE_DIR / "scripts" / "pathfollow_car_dtfl.py",
}
"""Model name -> FMU script, for every FMU this package builds."""


class BuildError(RuntimeError):
    """An FMU could not be built."""


def _source_files() -> list[Path]:
    files = []
    for package in _SOURCES:
        files += sorted(p for p in (_ROOT / package).rglob("*.py")
                        if "build" not in p.relative_to(_ROOT / package).parts[:1])
    return files


def fingerprint() -> str:
    """Return a hash of the sources every FMU embeds, and pythonfmu's version."""
    digest = hashlib.sha256(pythonfmu.__version__.encode())
    for path in _source_files():
        digest.update(str(path.relative_to(_ROOT)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _stage(folder: Path) -> list[Path]:
    """Copy the embedded packages (Python sources only) into ``folder``."""
    staged = []
    for package in _SOURCES:
        target = folder / package
        for path in _source_files():
            rel = path.relative_to(_ROOT)
            if rel.parts[0] != package or "scripts" in rel.parts:
                continue
            (folder / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(path, folder / rel)
        staged.append(target)
    return staged


def build_fmu(model: str, out_dir: Path | str = DEFAULT_BUILD_DIR) -> Path:
    """Build one FMU.

    Parameters
    ----------
    model : str
        Model name, a key of :data:`FMU_SCRIPTS`.
    out_dir : path
        Destination folder (created if missing).

    Returns
    -------
    Path
        The written ``<model>.fmu``.
    """
    if model not in FMU_SCRIPTS:
        raise BuildError(f"unknown FMU model '{model}' (known: {', '.join(FMU_SCRIPTS)})")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / f"{model}.fmu"
    stamp = fingerprint()
    with tempfile.TemporaryDirectory(prefix="pathfollow-build-") as tmp:
        tmp = Path(tmp)
        staged = _stage(tmp / "stage")
        built = tmp / "out"
        built.mkdir()
        # pythonfmu logs and prints while building; keep the user's console clean.
        with contextlib.redirect_stdout(io.StringIO()):
            try:
                path = FmuBuilder.build_FMU(FMU_SCRIPTS[model], dest=built,
                                            project_files=staged,
                                            needsExecutionTool="false")
            except Exception as error:  # pythonfmu raises bare Exceptions
                raise BuildError(f"{model}: pythonfmu build failed: {error}") from error
        with zipfile.ZipFile(path, "a") as archive:
            archive.writestr(_FINGERPRINT_ENTRY, stamp)
        fd, partial = tempfile.mkstemp(prefix=f".{model}.", suffix=".partial", dir=out_dir)
        os.close(fd)
        try:
            shutil.copy2(path, partial)
            os.replace(partial, target)  # atomic: a failed build never leaves half an FMU
        except BaseException:
            Path(partial).unlink(missing_ok=True)
            raise
    return target


def build_all(out_dir: Path | str = DEFAULT_BUILD_DIR) -> list[Path]:
    """Build every FMU of :data:`FMU_SCRIPTS` into ``out_dir``."""
    return [build_fmu(model, out_dir) for model in FMU_SCRIPTS]


def _is_current(path: Path, stamp: str) -> bool:
    try:
        with zipfile.ZipFile(path) as archive:
            return archive.read(_FINGERPRINT_ENTRY).decode() == stamp
    except (OSError, KeyError, zipfile.BadZipFile):
        return False


def ensure_built(models: list[str] | None = None,
                 out_dir: Path | str = DEFAULT_BUILD_DIR) -> dict[str, Path]:
    """Return the FMUs, building those missing or stale.

    Parameters
    ----------
    models : list of str, optional
        Model names; all of :data:`FMU_SCRIPTS` by default.
    out_dir : path
        Build folder.

    Returns
    -------
    dict
        Model name -> FMU path.
    """
    stamp = fingerprint()
    result = {}
    for model in models or list(FMU_SCRIPTS):
        path = Path(out_dir) / f"{model}.fmu"
        if not _is_current(path, stamp):
            logging.getLogger(__name__).info("building %s", path)
            build_fmu(model, out_dir)
        result[model] = path
    return result
