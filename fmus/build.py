"""Build the FMUs of this package with pythonfmu.

Each FMU carries its own copy of the :mod:`plants`, :mod:`controllers` and
:mod:`fmus` sources in its resources, under a package name unique to the
sources' version (:func:`runtime_package`), so it runs in any FMI host
whose Python has numpy, scipy and sympy, beside other versions of itself
and beside the host's own packages. A fingerprint of those sources is
stored in every FMU; :func:`ensure_built` rebuilds an FMU only when its
fingerprint differs (the FMU is stale) or it is missing. :func:`build_dir`
says where the FMUs are built.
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

__all__ = ["CACHE_ENV", "BuildError", "BuildDirError", "build_dir", "build_fmu", "build_all",
           "ensure_built", "fingerprint", "runtime_package", "fmu_script"]

_PACKAGE_DIR = Path(__file__).resolve().parent
_ROOT = _PACKAGE_DIR.parent
_SOURCES = ("plants", "controllers", "fmus")
_FINGERPRINT_ENTRY = "resources/pathfollow_fingerprint.txt"

CACHE_ENV = "PATHFOLLOW_CACHE"
"""The environment variable naming the cache folder that replaces the user's."""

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


class BuildDirError(OSError):
    """The build folder cannot be created or written: bad input, not a failed build."""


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


def _checkout_build_dir() -> Path | None:
    """``fmus/build`` if this is a writable source checkout, else None.

    A checkout has the project's ``pyproject.toml`` beside the package
    folders; an installed package has not, and is often read-only.
    """
    if not (_ROOT / "pyproject.toml").is_file():
        return None
    folder = _PACKAGE_DIR / "build"
    where = folder if folder.is_dir() else _PACKAGE_DIR
    return folder if os.access(where, os.W_OK | os.X_OK) else None


def build_dir(explicit: Path | str | None = None) -> Path:
    """Return the folder the FMUs are built into and taken from.

    The first that applies: ``explicit`` (the command line's
    ``--build-dir``); ``fmus/<key>`` under the folder named by the
    environment variable ``PATHFOLLOW_CACHE``; ``fmus/build`` in a writable
    source checkout (an editable install); ``fmus/<key>`` under the user's
    cache folder (``platformdirs.user_cache_dir("pathfollow")``, e.g.
    ``~/.cache/pathfollow``). ``<key>`` is the start of :func:`fingerprint`,
    so two versions installed side by side never share FMUs.

    Parameters
    ----------
    explicit : path, optional
        A folder chosen by the caller.

    Returns
    -------
    Path
        The folder; it is created only when an FMU is written into it.
    """
    if explicit is not None:
        return Path(explicit)
    cache = os.environ.get(CACHE_ENV)
    if not cache:
        checkout = _checkout_build_dir()
        if checkout is not None:
            return checkout
        import platformdirs  # only here: an editable install never needs it
        cache = platformdirs.user_cache_dir("pathfollow")
    return Path(cache).expanduser() / "fmus" / fingerprint()[:16]


def _writable(folder: Path, model: str) -> str:
    """Create ``folder`` and a partial file in it for ``model``; return the file's name.

    Done before the build, so that a folder the user cannot write is
    refused at once, in one line naming it.
    """
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, partial = tempfile.mkstemp(prefix=f".{model}.", suffix=".partial", dir=folder)
    except OSError as error:
        reason = error.strerror or str(error)
        if error.filename is not None and folder not in Path(error.filename).parents \
                and Path(error.filename) != folder:  # a parent folder could not be made
            reason += f" ({error.filename})"
        raise BuildDirError(f"cannot write the FMU build folder {folder}: {reason}; choose "
                            f"another with --build-dir DIR or the environment variable "
                            f"{CACHE_ENV}") from None
    os.close(fd)
    return partial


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


def build_fmu(model: str, out_dir: Path | str | None = None) -> Path:
    """Build one FMU.

    Parameters
    ----------
    model : str
        Model name (:data:`pathfollow.fmus.registry.FMUS`).
    out_dir : path, optional
        Destination folder (created if missing); :func:`build_dir` by default.

    Returns
    -------
    Path
        The written ``<model>.fmu``.

    Raises
    ------
    BuildDirError
        If ``out_dir`` cannot be created or written.
    BuildError
        If pythonfmu fails.
    """
    if model not in model_names():
        raise BuildError(f"unknown FMU model '{model}' (known: {', '.join(model_names())})")
    out_dir = build_dir(out_dir)
    target = out_dir / f"{model}.fmu"
    stamp = fingerprint()
    partial = _writable(out_dir, model)
    try:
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
            shutil.copy2(path, partial)
        # Atomic: a failed build never leaves half an FMU, and builders in
        # other processes each replace it whole with the same content.
        os.replace(partial, target)
    except BaseException:
        Path(partial).unlink(missing_ok=True)
        raise
    return target


def build_all(out_dir: Path | str | None = None) -> list[Path]:
    """Build every FMU of the registry into ``out_dir`` (:func:`build_dir` by default)."""
    out_dir = build_dir(out_dir)
    return [build_fmu(model, out_dir) for model in model_names()]


def _is_current(path: Path, stamp: str) -> bool:
    try:
        with zipfile.ZipFile(path) as archive:
            return archive.read(_FINGERPRINT_ENTRY).decode() == stamp
    except (OSError, KeyError, zipfile.BadZipFile):
        return False


def ensure_built(models: list[str] | None = None,
                 out_dir: Path | str | None = None) -> dict[str, Path]:
    """Return the FMUs, building those missing or stale.

    Parameters
    ----------
    models : list of str, optional
        Model names; every FMU of the registry by default.
    out_dir : path, optional
        Build folder; :func:`build_dir` by default.

    Returns
    -------
    dict
        Model name -> FMU path.
    """
    stamp = fingerprint()
    out_dir = build_dir(out_dir)
    result = {}
    for model in models or model_names():
        path = out_dir / f"{model}.fmu"
        if not _is_current(path, stamp):
            logging.getLogger(__name__).info("building %s", path)
            build_fmu(model, out_dir)
        result[model] = path
    return result
