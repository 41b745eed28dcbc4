"""The geometric laws at the centre of curvature: refused alike by the Python and native FMUs.

At the centre of the default unit circle every path point is closest and the
closest point's rate, which sliding mode's theta_ref' and the steering laws'
speed along the path divide by ``1 - kappa d``, is unbounded. Both FMUs
refuse to evaluate there (fmi2Error in the log, from the frame of the path
the laws share: ``GeometricPathLaw.frame`` and its C twin ``geo_frame``); a
point next to it is evaluated. (Their messages name the closest point
each found, which differ there: C searches by golden section where Python
calls SciPy's Brent, and every point of the circle is closest.)
"""
from __future__ import annotations

import pytest

from pathfollow.fmus import registry
from pathfollow.fmus.native.export import export_fmu
from test_fmi_lifecycle import ERROR, Instance

pytestmark = pytest.mark.integration


def _centred(model: str, shift: float) -> dict[str, float]:
    """The robot's state with the point the law projects ``shift`` from the circle's centre:
    the unicycle's position, the rear axle (pure pursuit) or the front axle (Stanley)."""
    law = registry.entry(model).load()
    wheelbase = float(law.defaults().get("wheelbase", 0.0))
    x = -wheelbase if model == "CarStanley" else 0.0
    return {name: 0.0 for name in law.inputs} | {"x": x + shift}


@pytest.fixture(scope="module")
def native(fmu_dir, tmp_path_factory):
    folder = tmp_path_factory.mktemp("centre")
    return {model: export_fmu(model, {}, folder / f"{model}.fmu", build_dir=fmu_dir)
            for model in ("UnicycleSlidingMode", "CarPurePursuit", "CarStanley")}


def _log(fmu_file, state: dict[str, float], folder) -> list[tuple[int, str]]:
    fmu = Instance(fmu_file, folder)
    try:
        fmu.slave.setupExperiment(startTime=0.0)
        fmu.slave.enterInitializationMode()
        fmu.set(**state)
        fmu.slave.dll.fmi2ExitInitializationMode(fmu.slave.component)
        fmu.step(0.0, 0.01)
        return [(s, m.split(": ", 1)[1]) for s, m in fmu.log]
    finally:
        fmu.slave.fmi2FreeInstance(fmu.slave.component)


@pytest.mark.parametrize("model, shift", [
    ("UnicycleSlidingMode", 0.0), ("CarPurePursuit", 0.0), ("CarStanley", 0.0),
    ("UnicycleSlidingMode", 0.25),  # next to it: evaluated (the frame is the laws' one)
])
def test_the_centre_is_refused_alike(native, fmu_dir, tmp_path, model, shift):
    state = _centred(model, shift)
    python = _log(fmu_dir / f"{model}.fmu", state, tmp_path)
    errors = [m for s, m in python if s >= ERROR]
    assert bool(errors) == (shift == 0.0), python
    native_log = _log(native[model], state, tmp_path)
    assert [s for s, _ in native_log[:1]] == [s for s, _ in python[:1]], (native_log, python)
    assert bool([m for s, m in native_log if s >= ERROR]) == (shift == 0.0), native_log
