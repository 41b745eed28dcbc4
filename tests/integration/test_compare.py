"""``pathfollow compare``: the table against the runs, and bad input refused.

Run in-process through :func:`pathfollow.cli.main` against the session's
built FMUs. The table's figures are checked against figures computed here
from each run's own CSV by the definitions of :mod:`pathfollow.metrics`,
with the path error to the unit circle in closed form, |r - 1|.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from pathfollow.cli import main
from pathfollow.results import read_csv
from pathfollow.scenarios import SCENARIO_DIR

pytestmark = pytest.mark.integration

START = ["--set", "plant.x0=0", "--set", "plant.y0=1.2", "--set", "plant.theta0=0"]
TARGETS = ["unicycle_tracking_circle", "unicycle_tfl_circle"]
COLUMNS = ["target", "controller", "plant", "settle_time", "end_time", "path_error_rms",
           "path_error_max", "time_below_0.01", "time_below_0.001", "speed_error_rms",
           "speed_error_max", "omega_variation", "max_abs_v", "max_abs_omega", "note"]


def compare(*args: str, fmu_dir: Path, capsys) -> tuple[int, str, str]:
    status = main(["compare", *args, "--build-dir", str(fmu_dir)])
    out, err = capsys.readouterr()
    return status, out, err


def table(path: Path) -> tuple[list[str], dict[str, dict[str, str]]]:
    with open(path, newline="") as handle:
        rows = list(csv.reader(handle))
    return rows[0], {row[0]: dict(zip(rows[0], row)) for row in rows[1:]}


def run_columns(path: Path) -> dict[str, np.ndarray]:
    columns, rows = read_csv(path)
    return {name: rows[:, k] for k, name in enumerate(columns)}


def time_rms(t: np.ndarray, x: np.ndarray) -> float:
    return math.sqrt(np.trapezoid(x ** 2, t) / (t[-1] - t[0]))


def stays_below(t: np.ndarray, e: np.ndarray, c: float) -> float:
    """The module docstring's definition, written out once more."""
    above = np.flatnonzero(e >= c)
    if above.size == 0:
        return float(t[0])
    j = int(above[-1])
    if j == len(e) - 1:
        return math.nan
    return float(t[j] + (t[j + 1] - t[j]) * math.log(e[j] / c) / math.log(e[j] / e[j + 1]))


@pytest.fixture(scope="module")
def compared(fmu_dir, tmp_path_factory):
    """The issue's comparison, shortened to 5 s."""
    out = tmp_path_factory.mktemp("compare") / "tmp"
    status = main(["compare", *TARGETS, *START, "--stop-time", "5", "--output-dir", str(out),
                   "--build-dir", str(fmu_dir)])
    return status, out


def test_compare_writes_the_figure_and_the_tables(compared):
    status, out = compared
    assert status == 0
    assert (out / "comparison.png").stat().st_size > 20_000
    header, rows = table(out / "comparison.csv")
    assert header == COLUMNS
    assert list(rows) == TARGETS
    assert rows["unicycle_tracking_circle"]["controller"] == "UnicycleTracking"
    assert rows["unicycle_tfl_circle"]["controller"] == "UnicycleTFL"
    for row in rows.values():
        assert row["plant"] == "Unicycle"
        assert float(row["settle_time"]) == pytest.approx(2.5)   # the middle of the run
        assert float(row["end_time"]) == pytest.approx(5.0)
        assert row["speed_error_rms"] == row["speed_error_max"] == ""   # no speed_ref
    assert "others' path" in rows["unicycle_tracking_circle"]["note"]
    assert rows["unicycle_tfl_circle"]["note"] == ""
    markdown = (out / "comparison.md").read_text().splitlines()
    body = [line for line in markdown if line.startswith("| ")]
    assert len(body) == 4 and body[0].startswith("| target | controller |")
    assert body[1] == "|" + " --- |" * len(COLUMNS[:2] + COLUMNS[5:])
    assert [line.split(" | ")[0][2:] for line in body[2:]] == TARGETS


def test_compare_figures_match_the_runs(compared):
    """Every figure of the table from the run's own CSV: the error to the unit
    circle in closed form, the window t >= 2.5 s."""
    _, out = compared
    _, rows = table(out / "comparison.csv")
    for name in TARGETS:
        run = run_columns(out / "runs" / f"{name}.csv")
        t = run["time"]
        assert len(t) == 501 and t[-1] == pytest.approx(5.0)
        error = np.abs(np.hypot(run["plant.px"], run["plant.py"]) - 1.0)
        window = t >= 2.5 - 1e-9
        row = {k: float(v) for k, v in rows[name].items()
               if k not in ("target", "controller", "plant", "note") and v != ""}
        close = dict(rel=1e-6, abs=1e-15)
        assert row["path_error_rms"] == pytest.approx(time_rms(t[window], error[window]), **close)
        assert row["path_error_max"] == pytest.approx(error[window].max(), **close)
        for c in (1e-2, 1e-3):
            expected = stays_below(t, error, c)
            assert math.isfinite(expected)                   # both settle within 5 s
            assert row[f"time_below_{c:g}"] == pytest.approx(expected, abs=1e-9)
        omega = run["controller.omega"]
        variation = np.abs(np.diff(omega[window])).sum() / (t[window][-1] - t[window][0])
        assert row["omega_variation"] == pytest.approx(variation, rel=1e-12)
        assert row["max_abs_v"] == np.abs(run["controller.v"]).max()
        assert row["max_abs_omega"] == np.abs(omega).max()
    # path following reaches the circle sooner than tracking does from (0, 1.2)
    assert (float(rows["unicycle_tfl_circle"]["time_below_0.001"])
            < float(rows["unicycle_tracking_circle"]["time_below_0.001"]))


def test_compare_runs_each_target_as_run_does(compared, fmu_dir, tmp_path, capsys):
    """The overrides reach each target as `pathfollow run` gives them."""
    _, out = compared
    single = tmp_path / "single.csv"
    status = main(["run", "unicycle_tfl_circle", *START, "--stop-time", "5", "--output",
                   str(single), "--build-dir", str(fmu_dir)])
    capsys.readouterr()
    assert status == 0
    ours, theirs = read_csv(single), read_csv(out / "runs" / "unicycle_tfl_circle.csv")
    assert ours[0] == theirs[0]
    np.testing.assert_array_equal(ours[1], theirs[1])


def test_compare_speed_error_from_the_trajectory(fmu_dir, tmp_path, capsys):
    """A dynamic law's speed error, from d(arc length)/dt of the trajectory,
    agrees with its own diagnostic eta2 - speed_ref; the fixed-speed law
    beside it has none."""
    out = tmp_path / "speed"
    status, stdout, _ = compare("unicycle_dtfl_circle", "unicycle_tfl_circle", "--stop-time",
                                "4", "--settle-time", "3", "--output-dir", str(out),
                                fmu_dir=fmu_dir, capsys=capsys)
    assert status == 0
    assert "| unicycle_dtfl_circle | UnicycleDTFL |" in stdout
    assert f"wrote {out / 'comparison.csv'}" in stdout
    _, rows = table(out / "comparison.csv")
    assert rows["unicycle_tfl_circle"]["speed_error_max"] == ""
    run = run_columns(out / "runs" / "unicycle_dtfl_circle.csv")
    window = run["time"] >= 3.0 - 1e-9
    own = np.abs(run["controller.eta2"][window] + 0.5)      # speed_ref = -0.5 before t = 10
    measured = float(rows["unicycle_dtfl_circle"]["speed_error_max"])
    assert own.max() > 1e-4                                  # still converging: not trivial
    assert measured == pytest.approx(own.max(), rel=0.05)


def test_compare_reports_a_run_that_stops_early(fmu_dir, tmp_path, capsys):
    """Driving off the domain of s (log of x <= 0): the table is written with a
    note, the exit status is 1. The target is given as its .ssd file: its
    label is the file's stem."""
    out = tmp_path / "failed"
    sets = ["controller.path_x=l", "controller.path_y=log(l)",
            "controller.path_implicit=y - log(x)", "controller.path_l0=0.1",
            "controller.path_l1=40", "controller.path_closed=false",
            "plant.x0=0.05", "plant.y0=-3.0", "plant.theta0=3.14159"]
    args = [a for item in sets for a in ("--set", item)]
    status, stdout, err = compare(str(SCENARIO_DIR / "unicycle_tfl_circle.ssd"), *args,
                                  "--stop-time", "1", "--output-dir", str(out),
                                  fmu_dir=fmu_dir, capsys=capsys)
    assert status == 1
    assert "run stopped early" in err.strip().splitlines()[-1]
    _, rows = table(out / "comparison.csv")
    row = rows["unicycle_tfl_circle"]
    assert row["note"].startswith("stopped at ") and "path_implicit" in row["note"]
    assert float(row["end_time"]) < 1.0
    assert (out / "comparison.png").is_file() and (out / "comparison.md").is_file()
    assert (out / "runs" / "unicycle_tfl_circle.csv").is_file()


BAD = {
    "different paths": (["unicycle_tfl_circle", "unicycle_tfl_sine"],
                        ["unicycle_tfl_circle", "unicycle_tfl_sine", "different paths"]),
    "different plants": (["unicycle_tfl_sine", "car_tfl_sine"],
                         ["unicycle_tfl_sine", "car_tfl_sine", "Unicycle", "Car"]),
    "a --set no target has": (TARGETS + ["--set", "controller.nope=1"],
                              ["controller.nope", "no target"]),
    "no path at all": (["unicycle_tracking_circle"], ["no target has a path"]),
    "settle time after the stop": (["unicycle_tfl_circle", "--stop-time", "2",
                                    "--settle-time", "3"], ["--settle-time"]),
    "bad value for one target": (TARGETS + ["--set", "controller.k_x=-1"],
                                 ["unicycle_tracking_circle", "k_x"]),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_compare_bad_input_exits_2_with_one_line(fmu_dir, tmp_path, capsys, case):
    args, words = BAD[case]
    out = tmp_path / "out"
    status, stdout, err = compare(*args, "--output-dir", str(out), fmu_dir=fmu_dir,
                                  capsys=capsys)
    assert status == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    for word in words:
        assert word in lines[0], lines[0]
    assert stdout == "" and not out.exists()              # nothing ran, nothing written
