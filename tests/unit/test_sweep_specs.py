"""``--vary`` specs, grids and samples, and the sweep's folder, without FMUs."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from pathfollow import plots
from pathfollow.sweep import output
from pathfollow.sweep.specs import (MAX_RUNS, SpecError, format_value, grid_plan, make_plan,
                                    parse_spec, parse_vary, sample_plan)


# -- one SPEC ----------------------------------------------------------------------

def test_a_list_of_numbers_keeps_its_order():
    d = parse_spec("plant.y0", "1.5, -0.5,2e-3")
    assert (d.kind, d.values, d.numeric, d.continuous) == ("list", (1.5, -0.5, 2e-3), True,
                                                           False)
    assert (d.component, d.variable) == ("plant", "y0")


def test_a_list_of_words_is_text():
    d = parse_spec("controller.switching", "sign,tanh")
    assert d.values == ("sign", "tanh") and not d.numeric


def test_a_linear_range_includes_both_ends():
    d = parse_spec("plant.y0", "lin:-1:1:5")
    assert d.kind == "lin" and d.values == (-1.0, -0.5, 0.0, 0.5, 1.0)
    assert parse_spec("plant.y0", "lin:2:3:1").values == (2.0,)


def test_a_log_range_is_geometric_and_ends_exactly_on_its_bounds():
    d = parse_spec("controller.k1", "log:0.01:1:3")
    assert d.values[0] == 0.01 and d.values[-1] == 1.0
    assert d.values[1] == pytest.approx(0.1, rel=1e-15)
    negative = parse_spec("controller.k1", "log:-1:-100:3").values
    assert negative[0] == -1.0 and negative[-1] == -100.0
    assert negative[1] == pytest.approx(-10.0)


@pytest.mark.parametrize("spec, kind, low, high", [
    ("uniform:-0.5:0.5", "uniform", -0.5, 0.5),
    ("loguniform:1e-3:1", "loguniform", 1e-3, 1.0),
])
def test_continuous_ranges_have_bounds_and_no_values(spec, kind, low, high):
    d = parse_spec("plant.y0", spec)
    assert (d.kind, d.low, d.high, d.values, d.continuous, d.numeric) == (kind, low, high, (),
                                                                          True, True)


@pytest.mark.parametrize("spec", [
    "", ",", "1,,2", "1,", "lin:0:1", "lin:0:1:2:3", "lin:0:1:0", "lin:0:1:-2", "lin:0:1:x",
    "lin:0:1:2.5", "lin:a:1:3", "lin:1:1:3", "lin:0:1e999:3", "log:0:1:3", "log:-1:1:3",
    "log:1:1:2", "uniform:1:0", "uniform:1:1", "uniform:0", "loguniform:0:1",
    "loguniform:-1:1", "gauss:0:1", "1,1", "a,b,a", "lin:0:1:2000000", "lin:١:2:3",
])
def test_malformed_or_empty_specs_are_refused(spec):
    with pytest.raises(SpecError):
        parse_spec("plant.y0", spec)


@pytest.mark.parametrize("items", [
    [], ["plant.y0"], ["y0=1,2"], [".y0=1"], ["plant.=1"], ["plant.y0="],
    ["plant.y0=1,2", "plant.y0=3"], ["master.stop_time=1,2"],
])
def test_bad_vary_items_are_refused(items):
    with pytest.raises(SpecError):
        parse_vary(items)


def test_vary_items_in_order_and_the_step_size_of_the_master():
    dims = parse_vary(["plant.y0=1,2", "master.step_size=log:0.001:0.1:3"])
    assert [d.name for d in dims] == ["plant.y0", "master.step_size"]
    assert dims[1].component == "master" and len(dims[1].values) == 3


# -- grids ---------------------------------------------------------------------------

def test_the_grid_is_the_cartesian_product_first_dimension_slowest():
    dims = parse_vary(["plant.y0=1,2", "plant.theta0=lin:0:1:3"])
    plan = grid_plan(dims, seed=7)
    assert len(plan) == 6 and plan.samples is None and plan.seed == 7
    assert list(plan.points) == [(1.0, 0.0), (1.0, 0.5), (1.0, 1.0),
                                 (2.0, 0.0), (2.0, 0.5), (2.0, 1.0)]
    assert plan.assignment(4) == {"plant.y0": 2.0, "plant.theta0": 0.5}


def test_a_continuous_range_has_no_grid():
    with pytest.raises(SpecError):
        grid_plan(parse_vary(["plant.y0=uniform:0:1"]))


def test_a_grid_beyond_the_limit_is_refused_before_it_is_built():
    per = int(math.isqrt(MAX_RUNS)) + 1
    with pytest.raises(SpecError):
        grid_plan(parse_vary([f"plant.y0=lin:0:1:{per}", f"plant.x0=lin:0:1:{per}"]))


# -- samples ---------------------------------------------------------------------------

def _strata(values, low, high, n):
    return sorted(int((v - low) / (high - low) * n) for v in values)


def test_a_latin_hypercube_puts_one_sample_in_each_stratum_of_every_dimension():
    dims = parse_vary(["plant.y0=uniform:-1:1", "plant.theta0=uniform:0:3"])
    plan = sample_plan(dims, 20, "lhs", seed=3)
    assert len(plan) == 20 and (plan.samples, plan.sampling, plan.seed) == (20, "lhs", 3)
    ys, thetas = zip(*plan.points)
    assert _strata(ys, -1, 1, 20) == list(range(20))
    assert _strata(thetas, 0, 3, 20) == list(range(20))


def test_a_latin_hypercube_over_k_levels_draws_each_level_n_over_k_times():
    dims = parse_vary(["controller.k1=-1,-2,-3,-4", "plant.y0=uniform:0:1"])
    plan = sample_plan(dims, 8, "lhs", seed=0)
    levels = [p[0] for p in plan.points]
    assert sorted(levels) == sorted([-1.0, -2.0, -3.0, -4.0] * 2)


def test_loguniform_samples_are_uniform_in_the_logarithm():
    dims = parse_vary(["controller.k1=loguniform:1e-3:10"])
    values = [p[0] for p in sample_plan(dims, 16, "lhs", seed=1).points]
    assert _strata(np.log10(values), -3, 1, 16) == list(range(16))


def test_random_samples_stay_in_their_bounds_and_levels():
    dims = parse_vary(["plant.y0=uniform:2:3", "controller.switching=sign,tanh"])
    plan = sample_plan(dims, 50, "random", seed=5)
    assert all(2 <= y < 3 and s in ("sign", "tanh") for y, s in plan.points)
    assert {s for _, s in plan.points} == {"sign", "tanh"}


@pytest.mark.parametrize("sampling", ["lhs", "random"])
def test_the_same_seed_draws_the_same_points_another_seed_others(sampling):
    dims = parse_vary(["plant.y0=uniform:0:1", "plant.theta0=lin:0:1:11"])
    first = sample_plan(dims, 10, sampling, seed=42).points
    assert sample_plan(dims, 10, sampling, seed=42).points == first
    assert sample_plan(dims, 10, sampling, seed=43).points != first


@pytest.mark.parametrize("samples, sampling, seed", [
    (0, "lhs", 0), (-3, "lhs", 0), (True, "lhs", 0), (2.5, "lhs", 0), (MAX_RUNS + 1, "lhs", 0),
    (4, "sobol", 0), (4, "lhs", -1), (4, "random", 1.5),
])
def test_bad_sample_counts_samplings_and_seeds_are_refused(samples, sampling, seed):
    with pytest.raises(SpecError):
        sample_plan(parse_vary(["plant.y0=uniform:0:1"]), samples, sampling, seed)


def test_make_plan_grids_without_samples_and_samples_with():
    dims = parse_vary(["plant.y0=1,2,3"])
    assert make_plan(dims).samples is None and len(make_plan(dims)) == 3
    assert len(make_plan(dims, samples=5)) == 5
    with pytest.raises(SpecError):
        make_plan(dims, seed=-2)


@pytest.mark.parametrize("value, type_name, text", [
    (0.1, "Real", "0.1"), (2.0, "Real", "2.0"), (1e-300, "Real", "1e-300"),
    (3.0, "Integer", "3"), (-2.0, "Enumeration", "-2"), ("tanh", "String", "tanh"),
    ("true", "Boolean", "true"),
])
def test_values_become_the_text_set_takes(value, type_name, text):
    assert format_value(value, type_name) == text
    if type_name == "Real":
        assert float(text) == value  # round trip


def test_a_fraction_for_an_integer_variable_is_refused():
    with pytest.raises(SpecError):
        format_value(2.5, "Integer")


# -- the folder ------------------------------------------------------------------------

MANIFEST = {"format": output.FORMAT, "target": "unicycle_tfl_circle", "vary": [
    {"name": "plant.y0", "spec": "1,2"}], "seed": 0, "runs": 2, "created": "now"}


def test_a_new_folder_gets_the_manifest_and_the_same_sweep_is_resumed(tmp_path):
    folder = tmp_path / "sweep"
    assert output.prepare_folder(folder, MANIFEST) is False
    assert json.loads((folder / output.MANIFEST).read_text()) == MANIFEST
    # A field outside the identity (when it was made) does not matter.
    assert output.prepare_folder(folder, dict(MANIFEST, created="later")) is True
    (tmp_path / "empty").mkdir()
    assert output.prepare_folder(tmp_path / "empty", MANIFEST) is False  # an empty one is fine


@pytest.mark.parametrize("field, value", [
    ("target", "unicycle_tfl_line"), ("vary", [{"name": "plant.y0", "spec": "1,3"}]),
    ("seed", 1), ("runs", 3),
])
def test_a_folder_of_another_sweep_is_refused_and_left_as_it_was(tmp_path, field, value):
    output.prepare_folder(tmp_path / "s", MANIFEST)
    before = (tmp_path / "s" / output.MANIFEST).read_bytes()
    with pytest.raises(output.SweepFolderError):
        output.prepare_folder(tmp_path / "s", dict(MANIFEST, **{field: value}))
    assert (tmp_path / "s" / output.MANIFEST).read_bytes() == before
    assert sorted(p.name for p in (tmp_path / "s").iterdir()) == [output.MANIFEST]


def test_a_file_or_a_folder_of_other_files_is_refused(tmp_path):
    (tmp_path / "file").write_text("x")
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / output.MANIFEST).write_text("{not json")
    for name in ("file", "other", "broken"):
        with pytest.raises(output.SweepFolderError):
            output.prepare_folder(tmp_path / name, MANIFEST)
    assert (tmp_path / "other" / "notes.txt").read_text() == "mine"
    assert not (tmp_path / "other" / output.MANIFEST).exists()


def _row(index, value, status="ok"):
    return {"run": index, "plant.y0": value, "seed": 0, "status": status,
            "ended_early": status != "ok", "message": "", "path_error_max": 0.5 * index,
            "settling_time": math.nan, "warnings": 2, "worker": "host:1"}


def test_rows_are_read_back_only_when_they_are_the_plans(tmp_path):
    points = [(1.0,), (2.0,), (3.0,)]
    output.write_row(tmp_path, _row(0, 1.0))
    output.write_row(tmp_path, _row(1, 9.0))            # another value: not this plan's
    output.row_path(tmp_path, 2).write_text("{trunc")   # unreadable: run again
    output.write_row(tmp_path, _row(7, 1.0))            # beyond the plan
    rows = output.read_rows(tmp_path, points, ["plant.y0"])
    assert sorted(rows) == [0]
    assert math.isnan(rows[0]["settling_time"])


def test_the_table_in_parquet_and_csv_has_one_typed_row_per_run_in_run_order(tmp_path):
    rows = [_row(1, 2.0, "discarded"), _row(0, 1.0)]
    files = output.write_table(tmp_path, rows, ["plant.y0"], {"plant.y0": True})
    assert [f.name for f in files] == [output.TABLE_PARQUET, output.TABLE_CSV]
    table = output.read_table(tmp_path)
    assert table.column_names == output.table_columns(["plant.y0"])
    assert table.column("run").to_pylist() == [0, 1]
    assert table.column("plant.y0").to_pylist() == [1.0, 2.0]
    assert table.column("status").to_pylist() == ["ok", "discarded"]
    assert table.column("ended_early").to_pylist() == [False, True]
    assert str(table.schema.field("warnings").type) == "int64"
    assert table.column("speed_error_rms").to_pylist() == [None, None]
    assert math.isnan(table.column("settling_time").to_pylist()[0])
    import csv
    with open(tmp_path / output.TABLE_CSV, newline="") as handle:
        lines = list(csv.DictReader(handle))
    assert [line["run"] for line in lines] == ["0", "1"]
    assert lines[1]["path_error_max"] == "0.5" and lines[0]["speed_error_rms"] == ""
    assert lines[0]["settling_time"] == "nan" and lines[1]["ended_early"] == "true"


def test_text_parameters_are_text_columns(tmp_path):
    rows = [dict(_row(0, None), **{"controller.switching": "tanh"})]
    output.write_table(tmp_path, rows, ["controller.switching"],
                       {"controller.switching": False})
    table = output.read_table(tmp_path)
    assert table.column("controller.switching").to_pylist() == ["tanh"]


def test_plots_of_one_and_two_numeric_parameters(tmp_path):
    rows = [dict(_row(3 * i + j, None), **{"plant.y0": float(i), "plant.theta0": float(j),
                                          "settling_time": 1.0 + i + j})
            for i in range(3) for j in range(3)]
    rows[4]["status"] = "failed"
    files = plots.write_plots(tmp_path, rows, ["plant.y0", "plant.theta0"],
                               {"plant.y0": True, "plant.theta0": True})
    assert [f.name for f in files] == ["metrics_vs_plant_y0.png", "metrics_vs_plant_theta0.png",
                                       "map_plant_y0_plant_theta0_settling_time.png"]
    assert all(f.stat().st_size > 5_000 for f in files)
    assert plots.write_plots(tmp_path, rows, ["plant.y0"], {"plant.y0": False}) == []
