"""Component tests for users: reference cases per FMU and ``pathfollow check``.

Every plant and controller FMU has open-loop reference cases in the FMI
Cross-Check layout under ``fmus/cases/<Model>/<case>/`` (:mod:`.layout`);
:mod:`.cases` says what each pins and where its numbers come from,
:mod:`.generate` writes them (``pathfollow check --regenerate``), and
:mod:`.verify` runs any FMU of the model on them through fmpy and judges
it with fmpy's cross-check band.

Python use::

    from pathfollow.check import check_fmu
    for outcome in check_fmu("fmus/build/CarDTFL.fmu"):
        print(outcome.line())
"""
from __future__ import annotations

from .cases import CASES, ControllerCase, PlantCase, cases_of
from .generate import GenerationError, regenerate
from .layout import Case, CaseFileError, read_case, read_cases
from .verify import FMUS_CASES, CheckInputError, Outcome, check_case, check_fmu, check_fmus

__all__ = ["CASES", "PlantCase", "ControllerCase", "cases_of", "regenerate", "GenerationError",
           "Case", "CaseFileError", "read_case", "read_cases", "FMUS_CASES", "CheckInputError",
           "Outcome", "check_case", "check_fmu", "check_fmus"]
