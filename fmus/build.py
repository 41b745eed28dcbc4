"""Build the FMUs of this package with pythonfmu.

Each FMU carries its own copy of the :mod:`plants`, :mod:`controllers` and
:mod:`fmus` sources in its resources, under a package name unique to the
sources' version (:func:`runtime_package`), so it runs in any FMI host
whose Python has numpy, scipy and sympy, beside other versions of itself
and beside the host's own packages. A fingerprint of those sources is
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
import sys
import tempfile
import zipfile
from pathlib import Path

import pythonfmu
from pythonfmu.builder import FmuBuilder

from .registry import entry, model_names

__all__ = ["DEFAULT_BUILD_DIR", "BuildError", "build_fmu", "build_all", "ensure_built",
           "fingerprint", "runtime_package", "fmu_script"]

_PACKAGE_DIR = Path(__file__).resolve().parent
_ROOT = _PACKAGE_DIR.parent
_SOURCES = ("plants", "controllers", "fmus")
_FINGERPRINT_ENTRY = "resources/pathfollow_fingerprint.txt"

DEFAULT_BUILD_DIR = _PACKAGE_DIR / "build"
"""Where ``pathfollow build`` writes the FMUs."""

_SCRIPT = '''"""{model} as an FMI 2.0 co-simulation FMU (written by pathfollow.fmus.build)."""
from {package}.fmus.adapter import {adapter}
from {package}.fmus.registry import entry


class {model}({adapter}):
    {slot} = entry({model!r}).load()

    # pythonfmu 0.7 crashes the host at the second instantiation in a
    # process unless the slave class defines a method in this very script
    # (a base class from another module is not enough). Keep this.
    def do_step(self, current_time: float, step_size: float) -> bool:
        return super().do_step(current_time, step_size)
'''


class BuildError(RuntimeError):
    """An FMU could not be built."""


def _source_files() -> list[Path]:
    files = []
    for package in _SOURCES:
        # Not the build folder, nor the native export (the Python FMUs do not run it).
        files += sorted(p for p in (_ROOT / package).rglob("*.py")
                        if not {"build", "native"} & set(p.relative_to(_ROOT / package).parts[:1]))
    return files


def fingerprint() -> str:
    """Return a hash of the sources every FMU embeds, and pythonfmu's version."""
    digest = hashlib.sha256(pythonfmu.__version__.encode())
    for path in _source_files():
        digest.update(str(path.relative_to(_ROOT)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def runtime_package(stamp: str) -> str:
    """Return the name under which an FMU embeds our sources.

    The name is unique per version of the sources: FMUs of different
    versions, and a host's own packages called ``plants`` or
    ``controllers``, can then share one Python process without one
    silently running the other's code.
    """
    return f"pathfollow_rt_{stamp[:12]}"


def fmu_script(model: str, package: str) -> str:
    """Return the pythonfmu script of one FMU of the registry.

    Parameters
    ----------
    model : str
        Model name (:data:`pathfollow.fmus.registry.FMUS`).
    package : str
        The name the FMU embeds our sources under (:func:`runtime_package`).
    """
    kind = entry(model).kind
    adapter, slot = ("PlantSlave", "model") if kind == "plant" else ("ControllerSlave", "law")
    return _SCRIPT.format(model=model, package=package, adapter=adapter, slot=slot)


def _stage(folder: Path, package: str) -> Path:
    """Copy the runtime sources into ``folder/<package>``.

    Every import inside the sources is relative, so the copy runs under
    any package name unchanged.
    """
    root = folder / package
    root.mkdir(parents=True)
    (root / "__init__.py").write_text('"""pathfollow-fmu runtime embedded in an FMU."""\n')
    for path in _source_files():
        rel = path.relative_to(_ROOT)
        if rel == Path("fmus", "build.py"):
            continue  # the build is not runtime
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(path, root / rel)
    return root


def _forget(package: str, script: str) -> None:
    """Drop the modules a build imported from its staging folder.

    pythonfmu imports the script in this process to read its variables; the
    staging folder is deleted afterwards, so a later build of the same
    sources must not find those modules cached (a module the first build
    did not import would then be looked for in the deleted folder).
    """
    for name in [m for m in sys.modules
                 if m == package or m.startswith(package + ".") or m == script]:
        del sys.modules[name]


def build_fmu(model: str, out_dir: Path | str = DEFAULT_BUILD_DIR) -> Path:
    """Build one FMU.

    Parameters
    ----------
    model : str
        Model name (:data:`pathfollow.fmus.registry.FMUS`).
    out_dir : path
        Destination folder (created if missing).

    Returns
    -------
    Path
        The written ``<model>.fmu``.
    """
    if model not in model_names():
        raise BuildError(f"unknown FMU model '{model}' (known: {', '.join(model_names())})")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / f"{model}.fmu"
    stamp = fingerprint()
    with tempfile.TemporaryDirectory(prefix="pathfollow-build-") as tmp:
        tmp = Path(tmp)
        package = runtime_package(stamp)
        staged = _stage(tmp / "stage", package)
        # The script's module name is unique per version too: pythonfmu
        # imports it by name, and a cached module of another version would win.
        script = tmp / "stage" / f"pathfollow_{model.lower()}_{stamp[:12]}.py"
        script.write_text(fmu_script(model, package))
        built = tmp / "out"
        built.mkdir()
        # pythonfmu logs and prints while building; keep the user's console clean.
        with contextlib.redirect_stdout(io.StringIO()):
            try:
                path = FmuBuilder.build_FMU(script, dest=built, project_files=[staged],
                                            needsExecutionTool="false")
            except Exception as error:  # pythonfmu raises bare Exceptions
                raise BuildError(f"{model}: pythonfmu build failed: {error}") from error
            finally:
                _forget(package, script.stem)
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
    """Build every FMU of the registry into ``out_dir``."""
    return [build_fmu(model, out_dir) for model in model_names()]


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
        Model names; every FMU of the registry by default.
    out_dir : path
        Build folder.

    Returns
    -------
    dict
        Model name -> FMU path.
    """
    stamp = fingerprint()
    result = {}
    for model in models or model_names():
        path = Path(out_dir) / f"{model}.fmu"
        if not _is_current(path, stamp):
            logging.getLogger(__name__).info("building %s", path)
            build_fmu(model, out_dir)
        result[model] = path
    return result
