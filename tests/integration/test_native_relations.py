"""A law's relations and choices: one declaration, the same verdict in Python and native FMUs.

:class:`~pathfollow.controllers.law.Relation` (a condition among Real
parameters, as SymPy) and ``LawParameter.choices`` are what the Python law
checks and what the native export prints as C. Both FMUs are given the
same values at the boundary of each condition (equal, one ulp either side,
products that overflow or underflow) through FMI calls, and must agree on
the verdict and on the message, which comes from the same source. The
native FMU refuses with fmi2ExitInitializationMode's status; pythonfmu 0.7
has no way for a Python slave to return fmi2Error there, so the Python FMU
says it with an fmi2Error log line (and refuses the first step).
"""
from __future__ import annotations

import math

import pytest

from pathfollow.controllers.law import ControlLaw
from pathfollow.fmus import registry
from pathfollow.fmus.native.export import export_fmu
from test_fmi_lifecycle import ERROR, Instance

pytestmark = pytest.mark.integration

WARNING = 1  # fmi2Warning

BELOW_HALF = math.nextafter(0.5, 0.0)

START = {"x": 1.5, "y": 0.0, "theta": math.pi / 2}
"""The robot's pose the law is first evaluated at: off the default unit circle's centre,
heading along it (the trailer straight behind), where every accepted law has a command."""

CASES = {
    # switch_off < switch_on (both 0.5 by default is refused; an ulp below is not)
    "TrailerATFL equal switches": ("TrailerATFL", {"switch_on": 0.5, "switch_off": 0.5}, False),
    "TrailerATFL switches an ulp apart": ("TrailerATFL", {"switch_on": 0.5,
                                                          "switch_off": BELOW_HALF}, True),
    "TrailerATFL switch_off above": ("TrailerATFL", {"switch_off": 2.0}, False),
    # v_nominal^2 / (wheelbase hitch_length) in (0, inf): each length is positive and finite
    "TrailerATFL scale overflows": ("TrailerATFL", {"v_nominal": 1e200,
                                                    "wheelbase": 1e-200}, False),
    "TrailerATFL scale underflows": ("TrailerATFL", {"v_nominal": 1e-200}, False),
    # M <= omega_max, the bound included
    "SlidingMode M at omega_max": ("UnicycleSlidingMode", {"M": 10.0, "omega_max": 10.0}, True),
    "SlidingMode M an ulp above": ("UnicycleSlidingMode", {
        "M": math.nextafter(10.0, math.inf), "omega_max": 10.0}, False),
    # path_direction is 1 or -1
    "SlidingMode direction -1": ("UnicycleSlidingMode", {"path_direction": -1}, True),
    "SlidingMode direction 0": ("UnicycleSlidingMode", {"path_direction": 0}, False),
    "SlidingMode direction 2": ("UnicycleSlidingMode", {"path_direction": 2}, False),
}


def test_the_cases_cover_every_relation_and_choice():
    """A law that declares a relation or choices has a case here (a new one needs its own)."""
    declaring = set()
    for model in registry.model_names():
        entry = registry.entry(model)
        if entry.kind != "controller":
            continue
        law: type[ControlLaw] = entry.load()
        if law.relations or any(p.choices for p in law.parameters):
            declaring.add(model)
    assert declaring == {model for model, _, _ in CASES.values()}


@pytest.fixture(scope="module")
def fmus(fmu_dir, tmp_path_factory) -> dict[tuple[str, str], object]:
    """``(kind, model)`` -> the FMU file; the native ones exported with the start values."""
    folder = tmp_path_factory.mktemp("relations")
    made = {}
    for model in {model for model, _, _ in CASES.values()}:
        made["python", model] = fmu_dir / f"{model}.fmu"
        made["native", model] = export_fmu(model, {}, folder / f"{model}.fmu",
                                           build_dir=fmu_dir)
    return made


def _exit_status(fmu: Instance, values: dict[str, float]) -> int:
    """fmi2ExitInitializationMode's status with ``values`` set in initialization mode."""
    fmu.slave.setupExperiment(startTime=0.0)
    fmu.slave.enterInitializationMode()
    integers = {k: v for k, v in values.items() if isinstance(v, int)}
    reals = {k: v for k, v in values.items() if k not in integers}
    reals.update((k, v) for k, v in START.items() if k in fmu.vr)
    if "theta_trailer" in fmu.vr:
        reals["theta_trailer"] = START["theta"]
    fmu.set(**reals)
    if integers:
        fmu.slave.setInteger([fmu.vr[n] for n in integers], list(integers.values()))
    return fmu.slave.dll.fmi2ExitInitializationMode(fmu.slave.component)


@pytest.mark.parametrize("case", CASES)
def test_python_and_native_fmus_agree(fmus, tmp_path, case):
    """The same verdict and the same log (warnings of the first evaluation included)."""
    model, values, accepted = CASES[case]
    seen = {}
    for kind in ("python", "native"):
        fmu = Instance(fmus[kind, model], tmp_path)
        try:
            status = _exit_status(fmu, values)
            seen[kind] = status, [(s, m.split(": ", 1)[1]) for s, m in fmu.log]
        finally:
            fmu.slave.fmi2FreeInstance(fmu.slave.component)
    (python, python_log), (native, native_log) = seen["python"], seen["native"]
    refused = any(s >= ERROR for s, _ in python_log)
    assert (python <= WARNING, refused, native >= ERROR) == (True, not accepted, not accepted)
    assert native_log == python_log
