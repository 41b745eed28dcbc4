"""What OSP libcosim (libcosimpy) makes of our packed ``.ssp`` archives.

The runs themselves are compared with our jacobi master in
``test_interop.py`` and ``test_dtfl_interop.py`` (equal on every row).
Here: that the engine loads (a missing one fails, never skips), which
parameter set it applies and how, and that it reports an FMU failure.

libcosimpy 0.0.6 bundles libcosim 0.11.2 as one shared library
(``libcosimpy/libcosimc/libcosimc.so``) that needs, on Debian 12, only
``libstdc++6``, ``libgcc-s1`` and ``libc6`` (always installed: apt needs
them) and ``libatomic1`` (optional priority: ``.ci/run`` installs it).
Its C API (``cosim_ssp_fixed_step_execution_create``) loads the SSD with
``cosim::ssp_loader`` and applies the parameter set named ``""``, which
the loader fills with the *first* component-level parameter set of each
component (inline ``ssd:ParameterValues`` or an ``.ssv`` file), whatever
its name: a set cannot be selected by name, and system-level bindings
are not read. Values of every SSP type are applied (Real, Integer,
Boolean, String), parameters before ``fmi2EnterInitializationMode``.
"""
from __future__ import annotations

import re
import zipfile
from pathlib import Path as FilePath

import pytest

from interop import libcosim_values, run_libcosim
from pathfollow.scenarios import component_parameters, open_target, scenario_names
from pathfollow.ssp.packing import pack

pytestmark = pytest.mark.integration

H = 0.01
LIBCOSIMPY_MISSING = ("libcosimpy or its native library does not load ({error}); install "
                      "the test extra with pip install -e '.[test]' and Debian's libatomic1: "
                      "the interoperability tests must run, they are never skipped")


@pytest.fixture(scope="module")
def packed(fmu_dir, tmp_path_factory):
    """Scenario name -> its ``.ssp``, packed into a pytest folder once."""
    folder = tmp_path_factory.mktemp("libcosim")
    cache: dict[str, FilePath] = {}

    def get(name: str) -> FilePath:
        if name not in cache:
            with open_target(name, fmu_dir) as target:
                cache[name] = pack(target.system.file, target.resources,
                                   folder / f"{name}.ssp")
        return cache[name]

    return get


def rewritten(ssp: FilePath, out: FilePath, edit) -> FilePath:
    """Copy an archive with its ``SystemStructure.ssd`` text passed through ``edit``."""
    with zipfile.ZipFile(ssp) as source, zipfile.ZipFile(out, "w") as target:
        for item in source.infolist():
            data = source.read(item)
            if item.filename == "SystemStructure.ssd":
                text = edit(data.decode())
                assert text != data.decode(), "the edit changed nothing"
                data = text.encode()
            target.writestr(item, data)
    return out


def test_libcosimpy_and_its_native_library_load():
    """libcosimpy imports and its bundled libcosim answers (0.11 or newer):
    a missing engine or system library fails here, it does not skip."""
    try:
        import ctypes

        from libcosimpy._internal import libcosimc

        class Version(ctypes.Structure):
            _fields_ = [("major", ctypes.c_int), ("minor", ctypes.c_int),
                        ("patch", ctypes.c_int)]

        function = libcosimc().cosim_libcosim_version
        function.restype = Version
        version = function()
    except Exception as error:  # noqa: BLE001 - ImportError or OSError of the native library
        pytest.fail(LIBCOSIMPY_MISSING.format(error=f"{type(error).__name__}: {error}"),
                    pytrace=False)
    assert (version.major, version.minor) >= (0, 11), (version.major, version.minor)


# One scenario per controller model (the others differ only in values; all
# run in libcosim in test_interop.py and test_dtfl_interop.py).
ONE_PER_MODEL = ("unicycle_tfl_line", "car_tfl_sine", "unicycle_dtfl_circle", "car_dtfl_sine",
                 "trailer_atfl_circle", "trailer_adtfl_circle", "unicycle_tracking_circle",
                 "unicycle_smc_sine", "car_purepursuit_sine", "car_stanley_sine")


def test_one_per_model_covers_every_model(fmu_dir):
    models = set()
    for name in scenario_names():
        with open_target(name, fmu_dir) as target:
            models.add(tuple(FilePath(c.source).stem for c in target.system.components))
    chosen = set()
    for name in ONE_PER_MODEL:
        with open_target(name, fmu_dir) as target:
            chosen.add(tuple(FilePath(c.source).stem for c in target.system.components))
    assert chosen == models


@pytest.mark.parametrize("name", ONE_PER_MODEL)
def test_libcosim_applies_every_binding_of_every_type(packed, fmu_dir, name):
    """After initialization the FMUs hold, as libcosim reads them back, every
    parameter of both components exactly as our master resolves it (FMU
    defaults, then the SSD's set): Reals, Integers, Booleans ("false" too)
    and Strings (the path and speed reference expressions)."""
    ssp = packed(name)
    with open_target(str(ssp), fmu_dir) as target:
        expected = {f"{c}.{k}": v for c in ("plant", "controller")
                    for k, v in component_parameters(target, c).items()}
    got = libcosim_values(ssp, list(expected), H, ssp.parent)
    assert got == expected
    assert any(isinstance(v, str) and v for v in got.values())


def test_libcosim_applies_the_first_parameter_set_whatever_its_name(packed, tmp_path):
    """unicycle_tfl_line's plant set renamed: libcosim still applies it (its
    C API applies the first set of each component and cannot select one by
    name). With another set placed before it, libcosim applies that one."""
    ssp = packed("unicycle_tfl_line")
    columns = ["time", "plant.x", "plant.y", "plant.theta"]
    _, rows = run_libcosim(ssp, columns, 1, H, tmp_path)
    assert list(rows[0, 1:]) == [0.0, -2.0, 0.0]  # the scenario's start

    def rename(text: str) -> str:
        return text.replace('name="scenario"', 'name="not the scenario"')

    _, rows = run_libcosim(rewritten(ssp, tmp_path / "renamed.ssp", rename), columns, 1, H,
                           tmp_path)
    assert list(rows[0, 1:]) == [0.0, -2.0, 0.0]

    first = ('<ssd:ParameterBinding><ssd:ParameterValues>'
             '<ssv:ParameterSet version="1.0" name="first"><ssv:Parameters>'
             '<ssv:Parameter name="y0"><ssv:Real value="5.0"/></ssv:Parameter>'
             '</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues>'
             '</ssd:ParameterBinding>')

    def prepend(text: str) -> str:  # before the plant's (the first component's) binding
        return text.replace("<ssd:ParameterBindings>", "<ssd:ParameterBindings>" + first, 1)

    _, rows = run_libcosim(rewritten(ssp, tmp_path / "two_sets.ssp", prepend), columns, 1, H,
                           tmp_path)
    assert list(rows[0, 1:]) == [0.0, 5.0, 0.0]  # x0, theta0 at the FMU defaults (0)


def test_libcosim_reports_a_controller_that_fails_to_initialize(packed, tmp_path):
    """A speed reference that is not an expression: the controller FMU
    refuses it at initialization and libcosim's first step fails (ecos
    would carry on): run_libcosim raises with libcosim's message."""
    ssp = packed("unicycle_dtfl_circle")

    def break_speed_ref(text: str) -> str:
        return re.sub(r'(name="speed_ref"><ssv:String value=")[^"]*"',
                      r'\1__import__(os)"', text)

    broken = rewritten(ssp, tmp_path / "broken.ssp", break_speed_ref)
    with pytest.raises(RuntimeError, match=r"broken\.ssp: libcosim failed at t = 0"):
        run_libcosim(broken, ["time", "plant.x"], 5, H, tmp_path)
