"""The native runtime's numbers are the Python's: emitted from one table, not copied.

``fmus.native.constants`` prints the numbers the hand-written runtime shares
with the Python it mirrors at the head of every ``model.c``. Here, read from
the sources: the runtime defines no number of its own beyond a short list of
C-only ones, writes no tolerance or limit inline beyond a short list, and
what the table prints is, digit for digit, the value of the Python module
that owns it.
"""
from __future__ import annotations

import math
import re

import pytest

from pathfollow.controllers import atfl, geometric, paths, policy, sliding_mode, tracking
from pathfollow.fmus import adapter
from pathfollow.fmus.native.constants import RUNTIME_CONSTANTS, runtime_defines
from pathfollow.fmus.native.export import RUNTIME_DIR
from pathfollow.plants import integrate, unicycle

RUNTIME_FILES = sorted([*RUNTIME_DIR.glob("*.c"), *RUNTIME_DIR.glob("*.h")])

OWNERS = {  # C name -> the Python module and name that own the value
    "MAX_SUBSTEP": (integrate, "MAX_SUBSTEP"), "MAX_TURN": (integrate, "MAX_TURN"),
    "MAX_SUBSTEPS": (integrate, "MAX_SUBSTEPS"), "SERIES_TURN": (unicycle, "_SERIES_TURN"),
    "STEERING_TIME": (policy, "STEERING_TIME"), "STEERING_STEPS": (policy, "STEERING_STEPS"),
    "DAMPING": (policy, "_DAMPING"), "DAMPING_FLOOR": (policy, "_DAMPING_FLOOR"),
    "NEWTON_ITERS": (paths, "_NEWTON_ITERS"), "NEWTON_STEP_TOL": (paths, "_NEWTON_STEP_TOL"),
    "L_ROUNDING": (paths, "_L_ROUNDING"), "BRACKET_ITERS": (paths, "_BRACKET_ITERS"),
    "REFINE_TOL": (paths, "_REFINE_TOL"), "POLISH_SLACK": (paths, "_POLISH_SLACK"),
    "GLOBAL_CANDIDATES": (paths, "_GLOBAL_CANDIDATES"), "QUAD_ORDER": (paths, "_QUAD_ORDER"),
    "QUAD_EPSABS": (paths, "_QUAD_EPSABS"), "QUAD_EPSREL": (paths, "_QUAD_EPSREL"),
    "ARC_NEWTON_ITERS": (geometric, "_ARC_NEWTON_ITERS"), "ARC_TOL": (geometric, "_ARC_TOL"),
    "GRADIENT_FLOOR": (atfl, "_GRADIENT_FLOOR"),
    "REACHING_CLEARS": (sliding_mode, "_REACHING_CLEARS"),
    "MIN_SPEED": (tracking, "_MIN_SPEED"), "TIME_TOLERANCE": (adapter, "TIME_TOLERANCE"),
}

C_ONLY_DEFINES = {  # what the runtime may define as a number itself, and why C alone needs it
    "NOTES_SIZE": "buffer size", "MESSAGE_SIZE": "buffer size",
    "MAX_RATES": "array bound: the most rate limits a law has",
    "STAGES": "DOP853's stage count, the size of the tableau the export prints",
    "QUAD_MAX_PIECES": "C's own quadrature beyond a path's ends (Python calls SciPy's quad)",
    "GOLDEN_ITERS": "C's golden-section search (Python calls SciPy's bounded Brent)",
    **{m: "the math.h constant where the C library leaves it out"
       for m in ("M_PI", "M_PI_2", "M_PI_4", "M_1_PI", "M_2_PI", "M_E", "M_SQRT2", "M_LN2",
                 "M_LN10")},
    "PLANT_FLOW": "flag: the model's exact flow is there",
    "MAX_HOLD": "flag: the law holds a command over the step",
    **{m: "enumeration" for m in ("STEERING_PURE_PURSUIT", "STEERING_STANLEY", "TROUBLE_NONE",
                                  "TROUBLE_STATE", "TROUBLE_TUBE", "TROUBLE_CHAIN")},
    "N_EXTRAS": "count of a law's extra outputs",
}

STRUCTURAL = {"0", "1", "2", "3", "4", "5", "0.0", "0.5", "1.0", "2.0", "3.0"}
"""Literals that are indices, small counts and exact arithmetic, never a tolerance."""

C_ONLY_LITERALS = {  # file -> literal -> why it is the C's own
    "base.h": {"134217729.0": "Veltkamp's split 2**27 + 1, a property of binary64",
               "1023": "binary64's exponent range (CPython's hypot for subnormals)"},
    "integrate.c": {"1e15": "C's test for a substep count that is not finite"},
    "geometric.c": {"6": "the six numbers of a path jet"},
    "law_tracking.c": {"6": "the six numbers of the reference's targets"},
    "path.c": {"0.6180339887498949": "the golden section's ratio, (sqrt(5) - 1) / 2",
               "8": "the eight numbers of Path._eval at a point"},
    "policy.c": {"10": "episodes logged on the 1st, 10th, 100th, ..."},
    "unicycle_flow.c": {"6.0": "3!", "24.0": "4!", "120.0": "5!: the series' factorials"},
}

_NUMBER = r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?"
_DEFINE = re.compile(rf"^\s*#\s*define\s+(\w+)\s+\(?\s*({_NUMBER})\s*\)?\s*(?:/\*.*)?$", re.M)
_LITERAL = re.compile(r"(?<![\w.])(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?(?![\w.])")


def _code(text: str) -> str:
    """C source without comments, string and character literals."""
    text = re.sub(r"/\*.*?\*/", " ", text, flags=re.S)
    text = re.sub(r"//[^\n]*", " ", text)
    text = re.sub(r'"(?:\\.|[^"\\\n])*"', '""', text)
    return re.sub(r"'(?:\\.|[^'\\\n])*'", "''", text)


def test_the_runtime_defines_only_c_only_numbers():
    defined = {(path.name, name) for path in RUNTIME_FILES
               for name, _ in _DEFINE.findall(path.read_text())}
    assert defined, "no #define of a number found: the pattern no longer reads the runtime"
    unexplained = sorted((f, n) for f, n in defined if n not in C_ONLY_DEFINES)
    assert not unexplained, (f"numbers defined in the runtime and not in the C-only list: "
                             f"{unexplained} (a number the Python also has belongs in "
                             "fmus/native/constants.py)")
    assert {n for _, n in defined} == set(C_ONLY_DEFINES), "a C-only entry nothing defines"


def test_no_runtime_file_defines_a_table_constant():
    for path in RUNTIME_FILES:
        names = set(re.findall(r"^\s*#\s*define\s+(\w+)", path.read_text(), re.M))
        assert not names & set(RUNTIME_CONSTANTS), (path.name, sorted(names & set(RUNTIME_CONSTANTS)))


def test_no_tolerance_or_limit_is_written_inline():
    for path in RUNTIME_FILES:
        code = _code(path.read_text())
        code = _DEFINE.sub(" ", code)  # checked above
        code = re.sub(r"\[[\w\s+*/-]*\]", "[]", code)  # array bounds and indices
        found = set(_LITERAL.findall(code)) - STRUCTURAL
        allowed = C_ONLY_LITERALS.get(path.name, {})
        assert found <= set(allowed), (f"{path.name}: numbers written inline: "
                                       f"{sorted(found - set(allowed))} (a tolerance or limit the "
                                       "Python has belongs in fmus/native/constants.py)")
        assert set(allowed) <= found, f"{path.name}: {sorted(set(allowed) - found)} no longer there"


def test_the_table_holds_the_owning_modules_values():
    assert set(RUNTIME_CONSTANTS) == set(OWNERS)
    for name, (module, attribute) in OWNERS.items():
        # the object itself, not an equal literal
        assert RUNTIME_CONSTANTS[name] is getattr(module, attribute), name


def test_the_emitted_values_are_the_python_values():
    emitted = dict(re.findall(r"^#define (\w+) (.+)$", runtime_defines(), re.M))
    assert list(emitted) == list(RUNTIME_CONSTANTS)
    for name, text in emitted.items():
        value = getattr(*OWNERS[name])
        literal = text.removeprefix("(").removesuffix(")")
        if isinstance(value, float):
            # C reads the literal as a double (a point or an exponent), the same one
            assert "." in literal or "e" in literal, (name, text)
            assert float(literal) == value and math.isfinite(value), (name, text)
        else:
            assert type(value) is int and literal == str(value), (name, text)


def test_a_whole_float_is_written_as_a_double(monkeypatch):
    """400.0 as (400.0): C would divide (400) as an int."""
    from pathfollow.fmus.native import constants

    monkeypatch.setattr(constants, "RUNTIME_CONSTANTS", {"MAX_STEP": integrate.MAX_STEP})
    assert constants.runtime_defines() == f"#define MAX_STEP ({integrate.MAX_STEP!r})\n"
    assert "." in repr(integrate.MAX_STEP)


def test_the_runtime_uses_every_table_constant():
    used = set().union(*(re.findall(r"\b[A-Z][A-Z0-9_]*\b", _code(path.read_text()))
                         for path in RUNTIME_FILES))
    assert set(RUNTIME_CONSTANTS) <= used, sorted(set(RUNTIME_CONSTANTS) - used)
