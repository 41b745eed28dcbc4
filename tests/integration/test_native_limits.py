"""The numbers the native runtime shares with the Python reach the C as the Python's values.

``fmus.native.constants`` prints them at the head of every ``model.c``. Here
the C compiler reads what it prints (each float the same double, and a
double, not an int), and a native plant, exported and driven through FMI
beside the Python one, draws its limits where the Python draws them: the
doStep time tolerance and the longest step its integrator takes.
"""
from __future__ import annotations

import struct
import subprocess
from pathlib import Path

import pytest

import native_fmus
from pathfollow.fmus.adapter import TIME_TOLERANCE
from pathfollow.fmus.native.constants import RUNTIME_CONSTANTS, runtime_defines
from pathfollow.fmus.native.export import _CFLAGS, export_fmu
from pathfollow.plants.integrate import MAX_STEP
from test_fmi_lifecycle import CAR_START, DISCARD, ERROR, OK, Instance

pytestmark = pytest.mark.integration

_PROGRAM = """#include <inttypes.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>
{defines}
/* Each constant: its name, the size of its C type, its value as a double's bits. */
static void show(const char *name, size_t size, double value)
{{
    uint64_t bits;
    memcpy(&bits, &value, sizeof bits);
    printf("%s %u %016" PRIx64 "\\n", name, (unsigned)size, bits);
}}

int main(void)
{{
{calls}    return 0;
}}
"""


def test_c_reads_each_constant_as_the_python_value(tmp_path):
    calls = "".join(f'    show("{name}", sizeof({name}), (double)({name}));\n'
                    for name in RUNTIME_CONSTANTS)
    source = tmp_path / "constants.c"
    source.write_text(_PROGRAM.format(defines=runtime_defines(), calls=calls))
    program = tmp_path / "constants"
    flags = [f for f in _CFLAGS if f not in ("-shared", "-fPIC")]
    built = subprocess.run([native_fmus.require_compiler(), *flags, "-Werror", str(source),
                            "-o", str(program)], capture_output=True, text=True)
    assert built.returncode == 0, built.stderr[-2000:]
    shown = subprocess.run([str(program)], capture_output=True, text=True, check=True).stdout
    seen = {name: (int(size), int(bits, 16)) for name, size, bits in
            (line.split() for line in shown.splitlines())}
    assert list(seen) == list(RUNTIME_CONSTANTS)
    sizes = {float: struct.calcsize("d"), int: struct.calcsize("i")}
    for name, value in RUNTIME_CONSTANTS.items():
        bits = struct.unpack("<Q", struct.pack("<d", float(value)))[0]
        assert seen[name] == (sizes[type(value)], bits), (name, value)


@pytest.fixture(scope="module")
def plants(fmu_dir, tmp_path_factory) -> dict[str, Path]:
    """``"native Car"``, ``"python Unicycle"``, ...: the plants' FMUs, both kinds."""
    folder = tmp_path_factory.mktemp("native-plants")
    made = {}
    for model in ("Unicycle", "Car"):
        made[f"python {model}"] = fmu_dir / f"{model}.fmu"
        made[f"native {model}"] = export_fmu(model, {}, folder / f"{model}.fmu",
                                             build_dir=fmu_dir)
    return made


@pytest.fixture
def instance(plants, tmp_path):
    made: list[Instance] = []

    def make(name: str) -> Instance:
        made.append(Instance(plants[name], tmp_path))
        return made[-1]
    yield make
    for one in made:  # a native instance a step refused is in the error state: no fmi2Terminate
        one.slave.fmi2FreeInstance(one.slave.component)


def _refused(fmu: Instance, status: int, mark: int) -> bool:
    """A refused step: fmi2Discard or fmi2Error (pythonfmu has no fmi2Error for a step; a
    native FMU refuses a wrong time with it, a step its plant cannot take with fmi2Discard),
    with a log line of that status or worse."""
    return status in (DISCARD, ERROR) and any(s >= DISCARD for s, _ in fmu.log[mark:])


@pytest.mark.parametrize("kind", ["python", "native"])
def test_the_time_tolerance_is_the_adapters(instance, kind):
    """From t = 1000 (the tolerance is relative to max(1, |t|)), a communication point
    half the tolerance away from the end of the last step is that end; twice it is not."""
    end = 1000.5
    for offset, accepted in ((0.5, True), (2.0, False)):
        fmu = instance(f"{kind} Unicycle")
        fmu.initialize(start=1000.0)
        assert fmu.step(1000.0, 0.5) == OK
        mark = len(fmu.log)
        status = fmu.step(end + offset * TIME_TOLERANCE * end, 0.5)
        assert (status == OK) if accepted else _refused(fmu, status, mark), (offset, status)


@pytest.mark.parametrize("kind", ["python", "native"])
def test_the_longest_step_is_the_integrators(instance, kind):
    """A step 1e-6 shorter than MAX_STEP is integrated in MAX_SUBSTEPS substeps (the
    rounding of their sum, 20000 additions near 400 s, stays below 3e-8 of a substep: far
    inside the margin); 1e-6 longer is refused before any."""
    for factor, accepted in ((1 - 1e-6, True), (1 + 1e-6, False)):
        fmu = instance(f"{kind} Car")
        fmu.initialize(**CAR_START)
        fmu.set(v=0.0, omega=0.0)
        mark = len(fmu.log)
        status = fmu.step(0.0, MAX_STEP * factor)
        assert (status == OK) if accepted else _refused(fmu, status, mark), (factor, status)
