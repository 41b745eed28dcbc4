"""Native exports of paths from waypoints: ``pathfollow export --path FILE``.

A waypoint path is a spline (controllers/waypoints.py) that SymPy sees as
opaque functions; the native export prints them as calls of
``spline_value`` (fmus/native/runtime/spline.c) over the spline's tables,
printed exactly into model.c. Here: that C evaluation (through the shim of
native_twins, as test_native_twins compares the rest of the runtime) equals
``Spline.value`` bit for bit, at random parameters and at every edge (the
knots and their neighbours, the ends, beyond them, wrapped periods, signed
zeros, non-finite values); and for every family of path-following law the
native run of the exported .ssp equals ``pathfollow run`` of the same
scenario with the same ``--path`` to the bar of every native export
(test_native_export), on closed paths, open ones and smoothed ones.
"""
from __future__ import annotations

import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

import native_fmus
import native_twins
from native_twins import same_double
from pathfollow.cli import main
from pathfollow.controllers.waypoints import DEGREE, fit_spline, format_points
from pathfollow.fmus.native.export import export_fmu
from test_native_export import TOLERANCE

pytestmark = pytest.mark.integration

STOP_TIME = "6"
"""Seconds of each run: hundreds of steps through the law, the path's pieces and (open) an end."""


# -- the C evaluation, bit for bit ------------------------------------------------------

def _c_values(spline, ls: list[float], folder: Path) -> list[float]:
    """py_mod's l modulo the length and spline_value's every axis and order (one past the
    degree) at each of ``ls``, from the shim of spline.c over the export's tables
    (native_twins: compiled as the native FMUs are)."""
    shim = native_twins.build({"spline": native_twins.spline_source(spline)}, folder)["spline"]
    assert shim.twin_spline_length() == spline.length
    return [value for l in ls for value in (
        shim.twin_py_mod(l, spline.length),
        *(shim.twin_spline_value(axis, order, l) for axis in range(2)
          for order in range(spline.degree + 2)))]


def _edges(spline) -> list[float]:
    breaks = np.asarray(spline.breaks)
    length = spline.length
    near = np.concatenate([np.nextafter(breaks, -np.inf), breaks, np.nextafter(breaks, np.inf)])
    beyond = [-0.0, 0.0, -1e-300, 1e-300, -length, 2.0 * length, 3.5 * length + 0.1,
              -2.25 * length, length + 1e-12, -1.0, 1e6, -1e6, 5e-324, -5e-324,
              math.inf, -math.inf, math.nan]
    wrapped = [float(b + k * length) for b in breaks[:: max(1, len(breaks) // 8)]
               for k in (-3, -1, 1, 2)]
    return [float(v) for v in near] + beyond + wrapped


@pytest.mark.parametrize("closed", [True, False])
@pytest.mark.parametrize("smoothing", [0.0, 0.05])
def test_c_spline_equals_python_bit_for_bit(closed, smoothing, tmp_path):
    rng = np.random.default_rng(7)
    turns = np.sort(rng.uniform(0.0, 2.0 * np.pi, 40))
    radius = 2.0 + 0.3 * np.sin(3.0 * turns)
    points = np.stack([radius * np.cos(turns), 0.7 * radius * np.sin(turns)], axis=1)
    spline = fit_spline(points if closed else points[:30], closed, smoothing)
    length = spline.length
    ls = _edges(spline) + [float(v) for v in rng.uniform(-1.5 * length, 2.5 * length, 400)]
    got = _c_values(spline, ls, tmp_path)
    expected = [value for l in ls for value in (
        l % length, *(spline.value(axis, order, l) for axis in range(2)
                      for order in range(DEGREE + 2)))]
    assert len(got) == len(expected)
    different = [k for k, (a, b) in enumerate(zip(got, expected)) if not same_double(a, b)]
    per_l = 1 + 2 * (DEGREE + 2)
    assert not different, [(ls[k // per_l], k % per_l, got[k], expected[k])
                           for k in different[:5]]


# -- the closed loop, every family ---------------------------------------------------------

def _circle(n: int, radius: float = 1.0, centre=(0.0, 0.0), clockwise: bool = False,
            turn: float = 2.0 * np.pi, start: float = 0.0) -> np.ndarray:
    """``n`` points on an arc of ``turn`` radians (a full circle: its loop, without the end)."""
    full = math.isclose(turn, 2.0 * np.pi)
    angles = start + np.linspace(0.0, turn, n, endpoint=not full)
    if clockwise:
        angles = -angles
    return np.stack([centre[0] + radius * np.cos(angles),
                     centre[1] + radius * np.sin(angles)], axis=1)


def _cosine(l0: float, l1: float, n: int) -> np.ndarray:
    x = np.linspace(l0, l1, n)
    return np.stack([x, np.cos(x)], axis=1)


# A scenario of each family with waypoints near its start: (scenario, points, closed, smoothing).
CASES = {
    "UnicycleTFL closed": ("unicycle_tfl_circle", _circle(40), True, 0.0),
    "UnicycleTFL open": ("unicycle_tfl_circle", _circle(30, turn=1.5 * np.pi, start=-0.5 * np.pi),
                         False, 0.0),
    "UnicycleTFL smoothed": ("unicycle_tfl_circle", _circle(40), True, 0.02),
    "UnicycleDTFL closed": ("unicycle_dtfl_circle", _circle(40), True, 0.0),
    "CarTFL closed": ("car_tfl_circle", _circle(40), True, 0.0),
    "CarDTFL closed": ("car_dtfl_sine", _circle(48, radius=4.0, centre=(0.0, -3.7)), True, 0.0),
    "CarDTFL open": ("car_dtfl_sine", _cosine(-12.0, 4.0, 60), False, 0.0),
    "CarDTFL smoothed": ("car_dtfl_sine", _cosine(-12.0, 4.0, 60), False, 0.01),
    "TrailerATFL closed": ("trailer_atfl_circle", _circle(40), True, 0.0),
    "TrailerADTFL closed": ("trailer_adtfl_circle", _circle(40, clockwise=True), True, 0.0),
    "UnicycleSlidingMode closed": ("unicycle_smc_sine",
                                   _circle(48, radius=4.0, centre=(0.0, -3.0), clockwise=True),
                                   True, 0.0),
    "CarPurePursuit closed": ("car_purepursuit_sine",
                              _circle(48, radius=4.0, centre=(0.0, -3.7)), True, 0.0),
    "CarStanley closed": ("car_stanley_sine", _circle(48, radius=4.0, centre=(0.0, -3.7)),
                          True, 0.0),
}


def _write_points(points: np.ndarray, path: Path) -> Path:
    path.write_text("x,y\n" + "".join(f"{x!r},{y!r}\n" for x, y in points.tolist()))
    return path


def _read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    lines = path.read_text().splitlines()
    columns = lines[0].split(",")
    return columns, np.array([[float(v) for v in line.split(",")] for line in lines[1:]])


def _cli(args: list[str], capsys) -> None:
    status = main(args)
    err = capsys.readouterr().err
    assert status == 0, err


@pytest.mark.parametrize("case", sorted(CASES))
def test_native_waypoint_run_matches_python(case, fmu_dir, tmp_path, capsys):
    scenario, points, closed, smoothing = CASES[case]
    path = ["--path", str(_write_points(points, tmp_path / "points.csv"))]
    path += ["--path-closed"] if closed else []
    if smoothing:
        path += ["--set", f"controller.path_smoothing={smoothing!r}"]
    build = ["--build-dir", str(fmu_dir)]
    ssp = tmp_path / "native.ssp"
    _cli(["export", scenario, *path, "--output", str(ssp), *build], capsys)
    runs = {}
    for name, target, extra in (("python", scenario, path), ("native", str(ssp), [])):
        csv = tmp_path / f"{name}.csv"
        _cli(["run", target, *extra, "--stop-time", STOP_TIME, "--output", str(csv), *build],
             capsys)
        runs[name] = _read_csv(csv)
    (columns, python), (native_columns, native) = runs["python"], runs["native"]
    assert native_columns == columns
    assert native.shape == python.shape and len(python) > 500
    difference = np.abs(native - python).max(axis=0)
    worst = int(np.argmax(difference))
    assert difference[worst] <= TOLERANCE, (columns[worst], difference[worst])


def test_ten_thousand_points_export_build_and_run_as_the_python_fmu(fmu_dir, tmp_path):
    """The largest path a planner is likely to hand over: its FMU builds from its sources,
    gives its points back whole, and computes what the Python FMU does."""
    from fmpy import simulate_fmu

    points = _circle(10_000, radius=80.0, centre=(0.3, 78.5), start=-0.5 * np.pi)
    text = format_points(points)
    values = {"path_points": text, "path_x": "", "path_y": "", "path_implicit": "",
              "path_closed": True}
    native = export_fmu("UnicycleTFL", values, tmp_path / "UnicycleTFL.fmu", build_dir=fmu_dir)
    assert _string_after_initialization(native, "path_points", tmp_path / "unzipped") == text
    # A source FMU: its sources build alone, -pedantic clean (no literal or line beyond C99's).
    sources = tmp_path / "unzipped" / "sources"
    built = subprocess.run(
        [native_fmus.require_compiler(), "-c", "-std=c99", "-O0", "-Wall", "-Wextra",
         "-pedantic", "-Werror", "-I", str(native_fmus.HEADERS), str(sources / "model.c"),
         "-o", str(tmp_path / "model.o")], capture_output=True, text=True)
    assert built.returncode == 0, built.stderr[-2000:]
    inputs = {"x": 0.3, "y": -1.4, "theta": 0.1}
    runs = [simulate_fmu(str(fmu), start_values={**given, **inputs}, stop_time=0.5,
                         output_interval=0.01)
            for fmu, given in ((native, {}), (fmu_dir / "UnicycleTFL.fmu", values))]
    names = [n for n in runs[0].dtype.names if n != "time"]
    assert names and len(runs[0]) == len(runs[1]) > 40
    for name in names:
        assert np.abs(runs[0][name] - runs[1][name]).max() <= TOLERANCE, name


def _string_after_initialization(fmu: Path, name: str, folder: Path) -> str:
    """fmi2GetString of ``name`` once the FMU is initialized (fmpy's slave)."""
    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu), str(folder)),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="c")
    slave.instantiate()
    try:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        vr = next(v.valueReference for v in md.modelVariables if v.name == name)
        return slave.getString([vr])[0].decode("utf-8")
    finally:
        slave.terminate()
        slave.freeInstance()
