"""The comparison laws' commands: the printed C computes what the lambdified Python does.

Each command (Kanayama's law, the sliding-mode law for each switching
function, the steering laws' speed loop and steering angles) is one SymPy
expression, compiled by the Python law with ``lambdify_math`` and printed as
C by the native export. Here each is printed with
:func:`~fmus.native.codegen.c_function` (the arithmetic of the export's bound
function), compiled with the export's flags and called through ctypes on
random and edge arguments, and compared with the Python function bit for
bit: the same operations in the same order, not only the same values to
rounding.
"""
from __future__ import annotations

import ctypes
import math
import subprocess
from typing import Callable

import numpy as np
import pytest

import native_fmus
from pathfollow.controllers.compiled import symbolic_source
from pathfollow.controllers.pursuit import pure_pursuit_command, speed_loop, stanley_command
from pathfollow.controllers.sliding_mode import SWITCHING, sliding_mode_command
from pathfollow.controllers.tracking import kanayama_command
from pathfollow.fmus.native.codegen import c_function
from pathfollow.fmus.native.export import _CFLAGS

pytestmark = pytest.mark.integration

COMMANDS: dict[str, Callable[[], Callable[..., list[float]]]] = {
    "kanayama": kanayama_command,
    **{f"smc_{kind}": (lambda kind=kind: sliding_mode_command(kind)) for kind in SWITCHING},
    "speed_loop": speed_loop,
    "pure_pursuit": pure_pursuit_command,
    "stanley": stanley_command,
}

POSITIVE = {"k_x", "k_y", "k_theta", "v_nominal", "M", "c", "boundary", "tube", "k_speed",
            "speed_max", "wheelbase", "k_steer", "phi_max", "k_stanley", "k_soft", "speed"}
"""Arguments the laws only meet positive (gains, limits, 1 - kappa d, the speed)."""


def _random_arguments(names: list[str], rng: np.random.Generator, n: int) -> np.ndarray:
    columns = []
    for name in names:
        if name == "direction":
            columns.append(rng.choice([-1.0, 1.0], n))
        elif name in POSITIVE:
            columns.append(rng.uniform(0.05, 5.0, n))
        else:  # states, angles, frame quantities, references: both signs, a few units
            columns.append(rng.uniform(-4.0, 4.0, n))
    return np.column_stack(columns)


def _edge_arguments(names: list[str]) -> list[dict[str, float]]:
    """Each branch's boundary: at the goal, on the surface, v at its bounds, a still reference."""
    return [
        {},                                                       # every argument 1
        {"goal_x": 1.0, "x": 1.0, "goal_y": -2.0, "y": -2.0},     # pure pursuit at the goal
        {"offset": 0.0, "theta": 1.0, "psi": 1.0},                # s_theta = 0, e = 0
        {"eta2_ref": 0.5, "zeta": -0.5},                          # v at 0
        {"eta2_ref": -0.5, "zeta": -2.0},                         # v below 0: clipped
        {"eta2_ref": 0.0, "zeta": 0.0},                           # v at 0, rate 0
        {"eta2_ref": 2.0, "zeta": 1.0, "speed_max": 3.0},         # v at speed_max
        {"eta2_ref": 9.0, "speed_max": 3.0, "tube": 50.0},        # above it, rate > 0
        {"dx_r": 0.0, "dy_r": 0.0},                               # a reference at rest
        {"k_soft": 0.0, "speed": 0.0, "offset": 0.0},             # Stanley at standstill
        {"k_soft": 0.0, "speed": 0.0, "offset": -0.3},
        {"theta": math.pi, "psi": -math.pi},                      # the wrap's seam
        {"phi_max": 1e-3},                                        # the steering angle clipped
    ]


@pytest.fixture(scope="module")
def compiled(tmp_path_factory) -> dict[str, Callable[[list[float]], list[float]]]:
    """Name -> the command's printed C, compiled as the export compiles, called by ctypes."""
    cc = native_fmus.require_compiler()
    folder = tmp_path_factory.mktemp("commands")
    code = ["#include <math.h>\n"]
    sizes = {}
    for name, command in COMMANDS.items():
        args, exprs = symbolic_source(command())
        sizes[name] = (len(args), len(exprs))
        code.append(c_function(f"{name}_printed", args, exprs, name))
        code.append(f"void {name}(const double *in, double *out) {{ {name}_printed(in, out); }}\n")
    source, library = folder / "commands.c", folder / "commands.so"
    source.write_text("".join(code))
    built = subprocess.run([cc, *_CFLAGS, "-Werror", str(source), "-o", str(library), "-lm"],
                           capture_output=True, text=True)
    assert built.returncode == 0, built.stderr[-2000:]
    shared = ctypes.CDLL(str(library))

    def caller(name: str) -> Callable[[list[float]], list[float]]:
        n_in, n_out = sizes[name]
        function = getattr(shared, name)
        function.restype = None

        def call(values: list[float]) -> list[float]:
            out = (ctypes.c_double * n_out)()
            function((ctypes.c_double * n_in)(*values), out)
            return list(out)
        return call
    return {name: caller(name) for name in COMMANDS}


@pytest.mark.parametrize("name", list(COMMANDS))
def test_printed_command_is_the_lambdified_one_bit_for_bit(name, compiled):
    function = COMMANDS[name]()
    names = [str(a) for a in symbolic_source(function)[0]]
    # Python floats, as the laws pass them (not NumPy scalars, whose arithmetic is NumPy's).
    rows = [[float(v) for v in row]
            for row in _random_arguments(names, np.random.default_rng(2024), 2000)]
    rows += [[edge.get(n, 1.0) for n in names] for edge in _edge_arguments(names)]
    for row in rows:
        python = [float(v).hex() for v in function(*row)]
        native = [float(v).hex() for v in compiled[name](row)]
        assert native == python, dict(zip(names, row))


def test_the_edges_take_the_guarded_branches():
    """The edge arguments reach the branches they are meant to (not a vacuous edge set)."""
    pursuit = pure_pursuit_command()(1.0, -2.0, 1.0, -2.0, 0.3, 1.0, 0.0, 1.0, 1.0)
    assert pursuit == [0.0, 0.0]                                 # at the goal: wheels straight
    omega, s, _, _ = sliding_mode_command("sign")(1.0, 1.0, 0.0, 1.0, 1.0, 1.0, 2.0, 1.0, 1.0)
    assert (s, omega) == (0.0, 0.0)                              # on the surface: sgn(0) = 0
    v, _, rate = speed_loop()(0.5, -2.0, 1.0, 1.0, 1.0, 1.0, 1.0, 3.0)
    assert (v, rate) == (0.0, 0.5)                               # v = 0: the rate raises it
    v, _, rate = speed_loop()(9.0, 1.0, 1.0, 1.0, 50.0, 1.0, 1.0, 3.0)
    assert (v, rate) == (3.0, 0.0)                               # anti-windup at speed_max
    values = kanayama_command()(1.0, 0.0, 1.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0)
    assert values[7] == 0.0 and math.isfinite(values[1])         # still: omega_r guarded
