"""Paths from data: every family follows a planner's waypoints through its FMU.

The points come as ``--path FILE`` or as the ``path_points`` parameter; the
curve is their spline (:mod:`pathfollow.controllers.waypoints`). Checked
here through the built FMUs under our master: each family converges to and
stays on the spline; on points of a straight line the spline is that line
and the zero-order hold keeps the robot on it to rounding, as on an
expression line; started on a curved spline, the continuous closed loop
(``solve_ivp``) stays on it; 10,000 points pass through the String
parameter; and bad points are refused in one line naming the row.
"""
from __future__ import annotations

import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pathfollow.controllers.paths import Path as CurvePath
from pathfollow.controllers.paths import PathSpec
from pathfollow.controllers.tfl import UnicycleTFL
from pathfollow.controllers.waypoints import MIN_POINTS, format_points, parse_points_csv
from pathfollow.path_files import MAX_FILE_BYTES
from pathfollow.plants import UNICYCLE
from pathfollow.results import path_distance
from pathfollow.scenarios import SCENARIO_DIR
from support import closed_loop_reference, distances, one_line, place, run, scenario_setup  # noqa: F401

pytestmark = pytest.mark.integration

WAYPOINTS = SCENARIO_DIR / "waypoints"
TRACK = WAYPOINTS / "track.csv"
LANE_CHANGE = WAYPOINTS / "lane_change.csv"


def points_of(file: Path) -> np.ndarray:
    return parse_points_csv(file.read_text(), file.name)


GEOMETRIC = ("unicycle_smc_sine", "car_purepursuit_sine", "car_stanley_sine")
"""The comparison laws: they take the curve, not an implicit form."""


def on_points(points: np.ndarray, closed: bool, implicit: bool = True) -> dict:
    """The start values ``--path`` gives a controller (expressions cleared)."""
    values = {("controller", "path_points"): format_points(points),
              ("controller", "path_closed"): "true" if closed else "false",
              ("controller", "path_x"): "", ("controller", "path_y"): ""}
    if implicit:
        values[("controller", "path_implicit")] = ""
    return values


def settings(**values) -> dict:
    return {tuple(name.split(".")): str(value) for name, value in values.items()}


# The start: 0.3 m outside the track's lower straight, heading along it. The comparison
# laws' and the car DTFL's scenarios drive backwards; here every robot drives forwards.
FORWARD = {"plant.x0": -8.0, "plant.y0": -5.3, "plant.theta0": 0.0}
FAMILIES = {  # scenario -> (extra start values, stop time, tail bound [m])
    "unicycle_tfl_circle": ({}, 12.0, 1e-4),
    "unicycle_dtfl_circle": ({}, 12.0, 1e-4),
    "car_tfl_circle": ({"plant.phi0": 0.0}, 12.0, 1e-4),
    "car_dtfl_sine": ({"plant.phi0": 0.0, "controller.speed_ref": "1"}, 12.0, 1e-4),
    "trailer_atfl_circle": ({"plant.phi0": 0.0, "plant.theta_trailer0": 0.0}, 14.0, 1e-3),
    "trailer_adtfl_circle": ({"plant.phi0": 0.0, "plant.theta_trailer0": 0.0,
                              "controller.speed_ref": "0.5"}, 14.0, 1e-3),
    "unicycle_smc_sine": ({}, 12.0, 2e-2),
    "car_purepursuit_sine": ({"plant.phi0": 0.0, "controller.speed_ref": "1"}, 12.0, 1e-3),
    "car_stanley_sine": ({"plant.phi0": 0.0, "controller.speed_ref": "1"}, 12.0, 1e-2),
}


@pytest.mark.parametrize("name", sorted(FAMILIES))
def test_every_family_converges_to_a_closed_track_and_stays(fmu_dir, name):
    """The track's points are unevenly spaced (0.5 to 2.5 m) and its curvature jumps
    from 0 to 0.2 1/m where straights meet arcs: the spline smooths the jump."""
    extra, stop, bound = FAMILIES[name]
    overrides = {**on_points(points_of(TRACK), closed=True, implicit=name not in GEOMETRIC),
                 **settings(**FORWARD, **extra)}
    result, path = run(name, fmu_dir, stop_time=stop, overrides=overrides)
    assert result.error is None, result.error
    assert path.spline is not None and path.closed
    d = distances(result, path)
    assert d[0] > 0.25                                   # started off the path
    tail = d[int(0.75 * (len(d) - 1)):]
    assert tail.max() < bound, (name, tail.max())


def test_an_open_lane_change_is_followed_to_its_end(fmu_dir):
    """The car DTFL on an open 85 m lane change at 2 m/s: it converges before the
    shift and follows it."""
    overrides = {**on_points(points_of(LANE_CHANGE), closed=False),
                 **settings(**{"plant.x0": 0.0, "plant.y0": 0.3, "plant.theta0": 0.0,
                               "plant.phi0": 0.0, "controller.speed_ref": "2"})}
    result, path = run("car_dtfl_sine", fmu_dir, stop_time=30.0, overrides=overrides)
    assert result.error is None, result.error
    assert not path.closed and path.l1 == pytest.approx(85.0, rel=1e-2)
    d = distances(result, path)
    x = result.column("plant.px")
    changing = (x > 30.0) & (x < 55.0)                  # through the lane change itself
    assert changing.sum() > 100 and d[changing].max() < 1e-4
    assert d[-500:].max() < 1e-4


def test_points_on_a_line_give_the_line_and_the_hold_keeps_the_robot_on_it(fmu_dir):
    """A spline reproduces a straight line exactly (chord length makes x(l), y(l)
    linear), so the sampled loop is invariant to rounding, as on an expression line."""
    rng = np.random.default_rng(7)
    s = np.concatenate(([0.0], np.cumsum(rng.uniform(0.3, 3.0, 20))))
    heading = 0.4
    points = np.c_[1.0 + s * math.cos(heading), -2.0 + s * math.sin(heading)]
    overrides = {**on_points(points, closed=False),
                 **settings(**{"plant.x0": points[2, 0], "plant.y0": points[2, 1],
                               "plant.theta0": heading, "controller.hold": "zoh"})}
    result, path = run("unicycle_tfl_line", fmu_dir, stop_time=10.0, overrides=overrides)
    assert result.error is None, result.error
    x, y = result.column("plant.px"), result.column("plant.py")
    normal = np.array([-math.sin(heading), math.cos(heading)])
    off_line = np.abs((x - 1.0) * normal[0] + (y + 2.0) * normal[1])
    assert off_line.max() < 1e-12
    assert distances(result, path).max() < 1e-12


def test_started_on_a_curved_spline_the_continuous_loop_stays_on_it(fmu_dir):
    """Path invariance of the law itself (no sampling), against ``solve_ivp``."""
    plant_params, law_params = scenario_setup("unicycle_tfl_circle", fmu_dir)
    law_params.update(path_points=format_points(points_of(TRACK)), path_closed=True,
                      path_x="", path_y="", path_implicit="")
    path = UnicycleTFL(law_params).path
    l = 0.3 * path.l1                                    # on an arc of the track
    (x, y), (dx, dy) = path.point(l), path.derivatives(l)[1]
    plant_params.update(x0=float(x), y0=float(y), theta0=math.atan2(dy, dx))
    times = np.linspace(0.0, 15.0, 301)
    states = closed_loop_reference(UNICYCLE, UnicycleTFL, plant_params, law_params, times)
    assert path_distance(path, states[:, 0], states[:, 1]).max() < 1e-7


def test_ten_thousand_points_pass_through_the_fmu(fmu_dir):
    """An ellipse of 10,000 points as the String parameter (390 kB), followed."""
    theta = np.linspace(0.0, 2.0 * math.pi, 10_001)[:-1]
    points = np.c_[5.0 * np.cos(theta), 3.0 * np.sin(theta)]
    overrides = {**on_points(points, closed=True),
                 **settings(**{"plant.x0": 5.3, "plant.y0": 0.0, "plant.theta0": math.pi / 2})}
    result, path = run("unicycle_tfl_circle", fmu_dir, stop_time=8.0, overrides=overrides)
    assert result.error is None, result.error
    assert path.spline.pieces >= 9_990
    d = distances(result, path)
    assert d[0] > 0.25 and d[-200:].max() < 1e-4
    exact = np.hypot(result.column("plant.px") / 5.0, result.column("plant.py") / 3.0)
    assert np.abs(exact[-200:] - 1.0).max() < 1e-4   # and the spline is the ellipse


# -- the command line -------------------------------------------------------------------
def pathfollow(*args: str, cwd: Path, fmu_dir: Path, tmp: Path) -> subprocess.CompletedProcess:
    command = [sys.executable, "-m", "pathfollow.cli", *args, "--build-dir", str(fmu_dir)]
    return subprocess.run(command, cwd=cwd, capture_output=True, text=True, timeout=300,
                          env=dict(os.environ, TMPDIR=str(tmp)))


def test_run_with_path_equals_run_with_the_parameter(place, fmu_dir):
    """``--path FILE`` is ``--set controller.path_points=...`` with the expressions cleared."""
    work, scratch = place
    common = ["--stop-time", "2", "--set", "plant.x0=-8", "--set", "plant.y0=-5.3",
              "--set", "plant.theta0=0"]
    done = pathfollow("run", "unicycle_tfl_circle", "--path", str(TRACK), "--path-closed",
                      *common, "--output", "a.csv", cwd=work, fmu_dir=fmu_dir, tmp=scratch)
    assert done.returncode == 0, done.stderr
    sets = [f"controller.{name}={value}" for (_, name), value
            in on_points(points_of(TRACK), closed=True).items()]
    done = pathfollow("run", "unicycle_tfl_circle", *common,
                      *[a for s in sets for a in ("--set", s)], "--output", "b.csv",
                      cwd=work, fmu_dir=fmu_dir, tmp=scratch)
    assert done.returncode == 0, done.stderr
    assert (work / "a.csv").read_text() == (work / "b.csv").read_text()


def test_compare_follows_the_same_waypoints_with_two_laws(place, fmu_dir):
    work, scratch = place
    done = pathfollow("compare", "unicycle_tfl_circle", "unicycle_dtfl_circle", "--path",
                      str(TRACK), "--path-closed", "--set", "plant.x0=-8", "--set",
                      "plant.y0=-5.3", "--set", "plant.theta0=0", "--stop-time", "4",
                      "--output-dir", "cmp", cwd=work, fmu_dir=fmu_dir, tmp=scratch)
    assert done.returncode == 0, done.stderr
    rows = (work / "cmp" / "comparison.csv").read_text().splitlines()
    assert len(rows) == 3                                 # a header and one row per law


def _write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.write_text(text)
    return path


def _points_text(points) -> str:
    return "x,y\n" + "".join(f"{float(x)!r},{float(y)!r}\n" for x, y in points)


def _circle(n: int, radius: float = 3.0) -> np.ndarray:
    theta = np.linspace(0.0, 2.0 * math.pi, n + 1)[:-1]
    return np.c_[radius * np.cos(theta), radius * np.sin(theta)]


BAD = {  # name -> (file text, extra args, regex the one line must match)
    "too few points": (_points_text(_circle(MIN_POINTS - 1)), [], rf"\b{MIN_POINTS - 1}\b.*"
                       rf"\b{MIN_POINTS}\b"),
    "a repeated point": (_points_text(np.insert(_circle(12), 5, _circle(12)[4], axis=0)), [],
                         r"points 5 and 6"),
    "not a number": ("x,y\n0,0\n1,1\nwest,2\n", [], r"bad\.csv:4\b"),
    "not finite": ("x,y\n0,0\n1,nan\n", [], r"bad\.csv:3\b"),
    "three columns": ("x,y\n0,0,1\n", [], r"bad\.csv:2\b"),
    "no points": ("# nothing\n", [], r"bad\.csv"),
    "a figure eight": (_points_text(np.c_[3 * np.sin(np.linspace(0, 2 * np.pi, 41)[:-1]),
                                          np.sin(2 * np.linspace(0, 2 * np.pi, 41)[:-1])]),
                       [], r"points \d+ and \d+"),
    "--path-closed without --path": (None, ["--path-closed"], r"--path-closed"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_points_are_refused_naming_the_row(place, fmu_dir, case):
    work, scratch = place
    text, extra, names = BAD[case]
    args = ["run", "unicycle_tfl_circle", *extra, "--output", "r.csv"]
    if text is not None:
        args += ["--path", str(_write(work.parent, "bad.csv", text)), "--path-closed"]
    one_line(pathfollow(*args, cwd=work, fmu_dir=fmu_dir, tmp=scratch), 2, names)
    assert list(work.iterdir()) == []


def test_a_turn_tighter_than_the_car_can_is_refused_naming_point_and_radius(place, fmu_dir):
    """The car turns on wheelbase / tan(phi_max) = 1 / tan(1.2) = 0.39 m; a circle of
    0.3 m through 16 points is tighter."""
    work, scratch = place
    file = _write(work.parent, "tight.csv", _points_text(_circle(16, radius=0.3)))
    line = one_line(pathfollow("run", "car_tfl_circle", "--path", str(file), "--path-closed",
                               "--output", "r.csv", cwd=work, fmu_dir=fmu_dir, tmp=scratch),
                    2, r"point \d+")
    radii = [float(v) for v in re.findall(r"(\d+\.\d+) m", line)]
    assert radii and radii[0] == pytest.approx(0.3, rel=0.02)
    assert radii[1] == pytest.approx(1.0 / math.tan(1.2), rel=1e-3)


@pytest.mark.parametrize("kind", ["folder", "fifo", "too long", "missing"])
def test_a_path_file_that_is_not_a_bounded_regular_file_is_refused(place, fmu_dir, kind):
    work, scratch = place
    file = work.parent / "points.csv"
    if kind == "folder":
        file.mkdir()
    elif kind == "fifo":
        os.mkfifo(file)
    elif kind == "too long":
        with open(file, "wb") as handle:  # sparse: no disk used
            handle.truncate(MAX_FILE_BYTES + 1)
    one_line(pathfollow("run", "unicycle_tfl_circle", "--path", str(file), "--output",
                        "r.csv", cwd=work, fmu_dir=fmu_dir, tmp=scratch), 2, r"points\.csv")
    assert list(work.iterdir()) == []


def test_points_and_expressions_together_are_refused(place, fmu_dir):
    work, scratch = place
    done = pathfollow("run", "unicycle_tfl_circle", "--set",
                      f"controller.path_points={format_points(_circle(12))}", "--output",
                      "r.csv", cwd=work, fmu_dir=fmu_dir, tmp=scratch)
    one_line(done, 2, r"path_points.*path_x")


def test_the_curve_of_a_smoothed_path_keeps_within_its_bound(fmu_dir):
    """path_smoothing bounds the curve's distance from every point; the log says it."""
    text = (WAYPOINTS / "recorded_loop.csv").read_text()
    points = parse_points_csv(text, "recorded_loop.csv")
    path = CurvePath(PathSpec("", "", points=format_points(points), closed=True,
                              smoothing=0.1))
    gaps = np.array([path.project(p).distance for p in points])
    assert gaps.max() <= path.spline.deviation <= 0.1
    assert path.spline.pieces < 0.75 * len(points)     # the noise is smoothed, not followed


def test_a_sweep_follows_the_waypoints_in_every_run(tmp_path, fmu_dir):
    # TMPDIR in the system's temporary directory: a local sweep's fork server puts its
    # socket there, whose path may have at most 107 bytes (pytest's tmp_path can be longer).
    import shutil
    import tempfile
    scratch = Path(tempfile.mkdtemp(prefix="wp-"))
    try:
        done = subprocess.run(
            [sys.executable, "-m", "pathfollow.cli", "sweep", "unicycle_tfl_circle", "--path",
             str(TRACK), "--path-closed", "--vary", "plant.y0=-5.5,-5.2", "--set",
             "plant.x0=-8", "--set", "plant.theta0=0", "--stop-time", "6", "--workers", "1",
             "--no-progress", "--output", "sweep", "--build-dir", str(fmu_dir)],
            cwd=tmp_path, capture_output=True, text=True, timeout=300,
            env=dict(os.environ, TMPDIR=str(scratch)))
        assert done.returncode == 0, done.stderr
        assert list(scratch.iterdir()) == []                  # nothing left behind
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    rows = (tmp_path / "sweep" / "sweep.csv").read_text().splitlines()
    header = rows[0].split(",")
    errors = [float(r.split(",")[header.index("path_error_max")]) for r in rows[1:]]
    assert len(errors) == 2 and max(errors) < 1e-3         # converged onto the track
