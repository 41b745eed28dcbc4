"""Build the hand-written C test FMUs of ``tests/data/fmus`` with the system compiler.

Each model folder holds its ``modelDescription.xml`` and its C source; the
generic FMI 2.0 co-simulation slave they share is ``common/slave.c``. The
FMI 2.0 headers are fmpy's (``fmpy/c-code``). A build compiles one shared
library per model with ``cc -shared -fPIC`` (warnings are errors) and zips
it with the model description into ``<Model>.fmu``; nothing is downloaded.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import zipfile
from pathlib import Path

import fmpy
import pytest

SOURCES = Path(__file__).resolve().parents[1] / "data" / "fmus"
MODELS = ("Counter", "Gain")
HEADERS = Path(fmpy.__file__).resolve().parent / "c-code"


def compiler() -> str | None:
    """The C compiler to use: ``$CC``, else ``cc`` or ``gcc`` on the PATH."""
    if os.environ.get("CC"):
        return shutil.which(os.environ["CC"]) or os.environ["CC"]
    return shutil.which("cc") or shutil.which("gcc")


def require_compiler() -> str:
    """Return the compiler; without one fail under ``CI=true``, else skip.

    ``.ci/run`` installs gcc, so on CI a missing compiler is a broken
    machine, not a reason to drop the tests of the master's non-Real paths.
    """
    cc = compiler()
    if cc is None:
        reason = ("no C compiler (cc or gcc, or $CC) to build the test FMUs of "
                  "tests/data/fmus; .ci/run installs gcc")
        if os.environ.get("CI", "").strip().lower() in ("true", "1", "yes"):
            pytest.fail(reason)
        pytest.skip(reason)
    return cc


def build_fmu(model: str, out_dir: Path, cc: str, load_seconds: int = 0) -> Path:
    """Compile one model of :data:`MODELS` and return its ``.fmu`` in ``out_dir``.

    ``load_seconds > 0``: its library sleeps that long when a process loads it
    (``common/slow_load.c``), once per process.
    """
    folder = SOURCES / model
    stage = out_dir / f".{model}-build"
    binary_dir = stage / "binaries" / fmpy.platform
    binary_dir.mkdir(parents=True, exist_ok=True)
    library = binary_dir / f"{model}{fmpy.sharedLibraryExtension}"
    slow = [f"-DSLOW_LOAD_SECONDS={int(load_seconds)}",
            str(SOURCES / "common" / "slow_load.c")] if load_seconds > 0 else []
    command = [cc, "-shared", "-fPIC", "-std=c99", "-O1", "-Wall", "-Wextra", "-Werror",
               "-I", str(HEADERS), "-I", str(SOURCES / "common"),
               str(SOURCES / "common" / "slave.c"), *map(str, sorted(folder.glob("*.c"))),
               *slow, "-o", str(library)]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"building {model} failed ({' '.join(command)}):\n{done.stderr}")
    fmu = out_dir / f"{model}.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.write(folder / "modelDescription.xml", "modelDescription.xml")
        archive.write(library, f"binaries/{fmpy.platform}/{library.name}")
    shutil.rmtree(stage)
    return fmu


def build_all(out_dir: Path, cc: str) -> dict[str, Path]:
    """Build every model; return model name -> ``.fmu``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    return {model: build_fmu(model, out_dir, cc) for model in MODELS}
