"""``pathfollow validate``: every problem of FMUs and system descriptions.

FMUs get fmpy's validation, and a note on outputs that declare no
dependencies in an FMU with inputs (legal in FMI 2.0: they depend on every
input; masters order the FMU after its sources). System descriptions get the SSP 1.0
XSD and the semantic checks of :mod:`ssp.validation` against the FMUs
they reference, with what our master needs to run them (``for_master``):
the checks the master makes before a run, so that ``validate`` and ``run``
accept and refuse the same files with the same one-line problem. Problems are collected, one line each, never stopping at
the first.
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

from fmpy import read_model_description
from fmpy.validation import validate_fmu

from .controllers.errors import one_line
from .fmus.build import BuildDirError, BuildError, ensure_built

from .ssp.archive import extracted
from .ssp.errors import ArchiveError, SystemDescriptionError
from .scenarios import SCENARIO_DIR, open_target, scenario_names
from .ssp.validation import read_interfaces, validate_system

__all__ = ["check_fmu", "check_system", "validate_paths"]


def check_fmu(path: Path, notes: list[str] | None = None) -> list[str]:
    """Return the problems of one FMU, each prefixed with its file name.

    Parameters
    ----------
    path : Path
        The ``.fmu``.
    notes : list of str, optional
        Receives what is legal but worth knowing, one line each: an output
        of an FMU with inputs that declares no ``dependencies`` (FMI 2.0:
        it then depends on every input, so a master must step the FMU
        after its sources). Without inputs there is nothing to depend on.

    Returns
    -------
    list of str
        The problems; empty when the FMU is fine.
    """
    try:
        with extracted(path) as folder:  # refuses unsafe or oversized archives first
            problems = [f"{path.name}: {p}" for p in validate_fmu(str(folder))]
            if problems:
                return problems
            md = read_model_description(str(folder), validate=False)
    except ArchiveError as error:
        return [str(error)]
    except Exception as error:  # noqa: BLE001 - fmpy raises bare Exceptions
        return [f"{path.name}: cannot read the FMU: {one_line(str(error))}"]
    has_inputs = any(v.causality == "input" for v in md.modelVariables)
    for unknown in md.outputs:
        if unknown.dependencies is None and has_inputs and notes is not None:
            # fmpy's reader gives every Unknown it reads its variable (a bad index raises)
            assert unknown.variable is not None
            notes.append(f"{path.name}: note: output '{unknown.variable.name}' declares no "
                         "dependencies, so it depends on every input")
    if md.coSimulation is None:
        problems.append(f"{path.name}: no CoSimulation interface")
    return problems


def check_system(path: Path, build_dir: Path | None = None) -> list[str]:
    """Return the problems of one ``.ssd`` or ``.ssp``."""
    try:
        with open_target(str(path), build_dir) as target:
            # What the master checks before a run, in its words: validate and
            # run accept and refuse the same files.
            interfaces = read_interfaces(target.system, target.fmus)
            return validate_system(target.system, interfaces, for_master=True)
    except BuildDirError:
        raise  # the build folder is the user's setting, not this file's problem: exit 2
    except (SystemDescriptionError, ArchiveError, BuildError) as error:
        return [str(error)]
    except Exception as error:  # noqa: BLE001 - a broken FMU inside: report, go on
        return [f"{path.name}: {one_line(str(error)) or type(error).__name__}"]


def validate_paths(paths: Sequence[Path], build_dir: Path | None,
                   notes: list[str] | None = None) -> list[str]:
    """Validate the given files, or every scenario and FMU when none is given.

    Returns the problems; ``notes``, when given, receives the FMUs' notes
    (:func:`check_fmu`).
    """
    problems: list[str] = []
    if not paths:
        for fmu in ensure_built(out_dir=build_dir).values():
            problems += check_fmu(fmu, notes)
        paths = [SCENARIO_DIR / f"{name}.ssd" for name in scenario_names()]
    for path in paths:
        path = Path(path)
        if not path.is_file():
            problems.append(f"{path}: file not found")
        elif path.suffix.lower() == ".fmu":
            problems += check_fmu(path, notes)
        elif path.suffix.lower() in (".ssd", ".ssp"):
            problems += check_system(path, build_dir)
        else:
            problems.append(f"{path}: not an .fmu, .ssd or .ssp file")
    return problems
