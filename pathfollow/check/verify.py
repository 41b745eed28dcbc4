"""Run an FMU open-loop on its reference cases and judge it with fmpy's band (``pathfollow check``).

Each case is one :func:`fmpy.simulate_fmu` call: the case's start values,
its input table (applied at every communication point, as fmpy's
cross-check does), fixed steps of ``StepSize`` from ``StartTime`` to
``StopTime``. Every reference output is then compared with
:func:`fmpy.util.validate_signal`'s band around the reference: ``dy =
RelTol`` of the output's range either side, sampled on the reference's own
grid (``num`` = its rows) and one sample wide (``dx = 1``), so that the
band is the reference itself widened by ``RelTol``, not by the signal's
slope over fmpy's default 20 of 1000 samples, which would hide a changed
gain; and at least ``AbsTol`` wide. An output whose reference is constant
gets ``RelTol`` of its value (fmpy would give ``+-0.5`` to a zero), at
least ``AbsTol``. Unlike fmpy's outlier count, the first and last rows are judged too.

A case applies to an FMU of its model whose variables take its start
values: a variable fixed in the FMU (a native FMU's strings, constants at
export) must already have the case's value; otherwise the case is skipped,
with the reason. Any FMU with the model's variables can be checked: ours,
one rebuilt elsewhere, or a native export.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Sequence

import numpy as np
from fmpy import read_model_description
from fmpy.util import validate_signal

from .. import fmus as fmus_package
from ..controllers.errors import one_line
from ..ssp import fmi_logger
from ..ssp.archive import extracted
from ..ssp.errors import ArchiveError
from .layout import Case, CaseFileError, case_models, read_cases

__all__ = ["Outcome", "CheckInputError", "check_case", "check_fmu", "check_fmus", "FMUS_CASES"]

FMUS_CASES = Path(fmus_package.__file__).resolve().parent / "cases"
"""The cases shipped with the project (``fmus/cases``)."""

Status = Literal["passed", "failed", "skipped"]


class CheckInputError(ValueError):
    """An FMU or a cases folder that cannot be checked at all (the command's exit 2)."""


@dataclass(frozen=True)
class Outcome:
    """The verdict on one case.

    Attributes
    ----------
    fmu : str
        The FMU's file name.
    case : str
        ``Model/case``.
    status : {"passed", "failed", "skipped"}
    reason : str
        Why it failed or was skipped; empty when passed.
    variable : str or None
        The output that left the band first (a failed comparison).
    time : float or None
        Where it left the band first.
    value, expected, band : float or None
        The FMU's value there, the reference there, the band's half-width.
    worst : float or None
        Largest ``|FMU - reference| / band`` over every output and row (passed
        and failed comparisons).
    rows, outputs : int
        Rows and outputs compared.
    """

    fmu: str
    case: str
    status: Status
    reason: str = ""
    variable: str | None = None
    time: float | None = None
    value: float | None = None
    expected: float | None = None
    band: float | None = None
    worst: float | None = None
    rows: int = 0
    outputs: int = 0
    log: tuple[str, ...] = field(default=(), repr=False)

    def line(self) -> str:
        """The one line ``pathfollow check`` prints."""
        head = f"{self.fmu}: {self.case}: {self.status}"
        if self.status == "passed":
            return (f"{head} ({self.outputs} outputs x {self.rows} rows, largest deviation "
                    f"{self.worst:.2g} of the band)")
        if self.variable is not None:
            return (f"{head}: '{self.variable}' leaves the band at t = {self.time:.6g}: "
                    f"{self.value:.10g}, reference {self.expected:.10g} (band +-{self.band:.3g})")
        return f"{head}: {self.reason}"


def _band(t: np.ndarray, y: np.ndarray, t_ref: np.ndarray, y_ref: np.ndarray,
          rel_tol: float, abs_tol: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """fmpy's band on the reference grid, at least ``abs_tol`` either side; return the
    lower and upper limits at ``t`` and the half-width."""
    t_band, low, high, _ = validate_signal(t=t, y=y, t_ref=t_ref.copy(), y_ref=y_ref,
                                           num=len(t_ref), dx=1, dy=rel_tol)
    centre = np.interp(t_band, t_ref, y_ref)
    if np.ptp(y_ref) == 0:  # fmpy's band is then +-0.5 around 0, or rel_tol |y|: not ours
        low, high = centre - rel_tol * np.abs(centre), centre + rel_tol * np.abs(centre)
    low, high = np.minimum(low, centre - abs_tol), np.maximum(high, centre + abs_tol)
    low_t, high_t = np.interp(t, t_band, low), np.interp(t, t_band, high)
    return low_t, high_t, 0.5 * (high_t - low_t)


def _compare(fmu: str, case: Case, result: np.ndarray, log: tuple[str, ...]) -> Outcome:
    t_ref = case.reference["time"]
    t = result["time"]
    if len(t) != len(t_ref) or not np.allclose(t, t_ref, rtol=0, atol=1e-9 * case.step_size):
        why = (f"the run gave {len(t)} rows from t = {t[0]:g} to {t[-1]:g}, the reference "
               f"{len(t_ref)} from {t_ref[0]:g} to {t_ref[-1]:g}")
        if log:
            why += f" (log: {log[-1]})"
        return Outcome(fmu, case.label, "failed", why, log=log)
    first: tuple[float, int, str] | None = None
    worst = 0.0
    for name in case.outputs:
        y, y_ref = np.asarray(result[name], dtype=float), case.reference[name]
        low, high, half = _band(t, y, t_ref, y_ref, case.rel_tol, case.abs_tol)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(np.isfinite(y), np.abs(y - y_ref) / half, np.inf)
        worst = max(worst, float(np.max(ratio)))
        outside = ~((y >= low) & (y <= high))  # NaN is outside
        if outside.any():
            k = int(np.argmax(outside))
            if first is None or t[k] < first[0]:
                first = (float(t[k]), k, name)
    rows, outputs = len(t), len(case.outputs)
    if first is None:
        return Outcome(fmu, case.label, "passed", worst=worst, rows=rows, outputs=outputs,
                       log=log)
    time, k, name = first
    _, _, half = _band(t, np.asarray(result[name], dtype=float), t_ref, case.reference[name],
                       case.rel_tol, case.abs_tol)
    return Outcome(fmu, case.label, "failed", "outside the band", variable=name, time=time,
                   value=float(result[name][k]), expected=float(case.reference[name][k]),
                   band=float(half[k]), worst=worst, rows=rows, outputs=outputs, log=log)


def _same(var: Any, value: Any) -> bool:
    """Whether a fixed variable's start value (XML text) is ``value``."""
    fixed = var.start
    if fixed is None:
        return False
    try:
        if var.type in ("Real", "Integer", "Enumeration"):
            return float(fixed) == float(value)
        if var.type == "Boolean":
            return (fixed.strip().lower() in ("true", "1")) == bool(value)
    except (TypeError, ValueError):
        return False
    return fixed == str(value)


def _settable(case: Case, variables: dict[str, Any]) -> tuple[dict[str, Any], str | None]:
    """The start values to set, or why the case does not apply to this FMU."""
    values: dict[str, Any] = {}
    for name, value in case.start_values.items():
        var = variables[name]
        if var.causality in ("parameter", "input"):
            values[name] = value
        elif not _same(var, value):
            return {}, (f"'{name}' is fixed in this FMU to {var.start!r}; the case needs "
                        f"{value!r}")
    return values, None


_INT32 = 2 ** 31


def _type_problem(var: Any, value: Any) -> str | None:
    """Why ``value`` cannot be the start value of ``var``, if it cannot."""
    kind = var.type
    if kind == "Real":
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        try:
            ok = ok and math.isfinite(float(value))
        except OverflowError:
            ok = False
    elif kind in ("Integer", "Enumeration"):
        ok = isinstance(value, int) and not isinstance(value, bool) and -_INT32 <= value < _INT32
    elif kind == "Boolean":
        ok = isinstance(value, bool)
    else:
        ok = isinstance(value, str)
    return None if ok else f"'{var.name}' is {'a finite ' if kind == 'Real' else ''}{kind}, " \
        f"got {value!r}"


def _missing(case: Case, variables: dict[str, Any]) -> str | None:
    """What the case needs of the FMU and does not find, or gives it that it cannot take."""
    for name in case.start_values:
        if name not in variables:
            return f"the FMU has no variable '{name}'"
        var = variables[name]
        if var.causality in ("output", "calculatedParameter", "independent") or (
                var.causality == "local" and var.variability != "constant"):
            return f"the case sets '{name}', which is not a parameter ({var.causality})"
    for name in case.outputs:
        if name not in variables or variables[name].causality != "output":
            return f"the FMU has no output '{name}'"
        if variables[name].type not in ("Real", "Integer", "Enumeration", "Boolean"):
            return (f"the FMU's output '{name}' is a {variables[name].type}; the reference "
                    "holds numbers")
    given = case.input_names
    for name in given:
        if name not in variables or variables[name].causality != "input":
            return f"the FMU has no input '{name}'"
    for var in variables.values():
        if var.causality == "input" and var.name not in given:
            return f"the case gives no values for the input '{var.name}'"
    return None


def _check_types(case: Case, variables: dict[str, Any]) -> None:
    for name, value in case.start_values.items():
        problem = _type_problem(variables[name], value)
        if problem:
            raise CaseFileError(f"{case.folder / (case.model + '_start.json')}: {problem}")


class _Messages:
    """The messages of one case's run that are not fmi2OK, each on one line."""

    def __init__(self) -> None:
        self.lines: list[str] = []

    def record(self, status: int, category: bytes | None, message: bytes | None) -> None:
        if status != 0:
            self.lines.append(one_line((message or b"").decode("utf-8", "replace")))


def check_case(fmu: Path, folder: Path, model_description: Any, case: Case) -> Outcome:
    """Run one case on an unpacked FMU and judge it.

    Parameters
    ----------
    fmu : Path
        The FMU file (for the report).
    folder : Path
        Where it is unpacked.
    model_description : fmpy ModelDescription
        Its model description.
    case : Case
        The case.

    Returns
    -------
    Outcome

    Raises
    ------
    CaseFileError
        A start value that does not fit its variable's type.
    """
    variables = {v.name: v for v in model_description.modelVariables}
    missing = _missing(case, variables)
    if missing:
        return Outcome(fmu.name, case.label, "failed", missing)
    _check_types(case, variables)
    values, reason = _settable(case, variables)
    if reason:
        return Outcome(fmu.name, case.label, "skipped", reason)
    log = _Messages()
    try:
        result = fmi_logger.simulate_fmu(str(folder), log, model_description=model_description,
                                         start_time=case.start_time, stop_time=case.stop_time,
                                         step_size=case.step_size,
                                         output_interval=case.step_size, start_values=values,
                                         input=case.inputs, output=list(case.outputs))
    except Exception as error:  # noqa: BLE001 - fmpy raises FMICallException and bare errors
        why = one_line(str(error)) or type(error).__name__
        if log.lines:
            why += f" (log: {log.lines[-1]})"
        return Outcome(fmu.name, case.label, "failed", f"the run failed: {why}",
                       log=tuple(log.lines))
    return _compare(fmu.name, case, result, tuple(log.lines))


def check_fmu(fmu: Path, cases: Path = FMUS_CASES) -> list[Outcome]:
    """Check one FMU file on every case of its model.

    Parameters
    ----------
    fmu : Path
        An FMI 2.0 co-simulation FMU.
    cases : Path
        The cases folder (``<Model>/<case>/``).

    Returns
    -------
    list of Outcome
        One per case of the FMU's model. If every case was skipped, one more
        failed outcome says that none applies.

    Raises
    ------
    CheckInputError
        The FMU cannot be read, or there are no cases for its model.
    CaseFileError
        A case file is malformed.
    """
    fmu = Path(fmu)
    if not fmu.is_file():
        raise CheckInputError(f"{fmu}: {'not a file' if fmu.exists() else 'file not found'}")
    try:
        with extracted(fmu) as folder:
            try:
                md = read_model_description(str(folder), validate=False)
            except Exception as error:  # noqa: BLE001 - fmpy raises bare Exceptions
                raise CheckInputError(f"{fmu}: cannot read the model description: "
                                      f"{one_line(str(error))}") from None
            if md.fmiVersion != "2.0" or md.coSimulation is None:
                raise CheckInputError(f"{fmu}: not an FMI 2.0 co-simulation FMU")
            if md.modelName is None:  # required, but fmpy reads it unvalidated
                raise CheckInputError(f"{fmu}: the model description has no modelName")
            model_cases = read_cases(cases, md.modelName)
            if not model_cases:
                known = ", ".join(case_models(cases)) or "none"
                raise CheckInputError(f"{fmu}: no reference cases for model "
                                      f"'{md.modelName}' in {cases} (cases exist for: {known})")
            outcomes = [check_case(fmu, Path(folder), md, case) for case in model_cases]
    except ArchiveError as error:
        raise CheckInputError(str(error)) from None
    if all(o.status == "skipped" for o in outcomes):
        outcomes.append(Outcome(fmu.name, md.modelName, "failed",
                                f"none of its {len(outcomes)} cases applies to this FMU"))
    return outcomes


def check_fmus(fmus: Sequence[Path], cases: Path = FMUS_CASES) -> list[Outcome]:
    """:func:`check_fmu` on each FMU, in order."""
    return [outcome for fmu in fmus for outcome in check_fmu(fmu, cases)]
