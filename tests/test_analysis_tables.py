"""The health table of a sweep reads its runs' logs: a seed whose pi and V stop varying is named, with the update;
the wall-time table reads their history.json."""

import csv
import json
import math

from lambert_tutorial.analysis.tables import health_table, result_tables, wall_table
from lambert_tutorial.config import preset_config, to_dict
from lambert_tutorial.health import HEALTH_COLUMNS
from lambert_tutorial.runs.directory import RunDir
from lambert_tutorial.runs.files import save_checkpoint

HEALTHY = {"repr_spread": 0.9, "pi_spread": 0.6, "value_spread": 0.07, "mission_tv": 0.5, "max_sublayer_norm": 9.0,
           "kl_floor": 0.1, "clip_frac_floor": 0.08}
COLLAPSED = HEALTHY | {"repr_spread": 2e-4, "pi_spread": 2e-7, "value_spread": 8e-7, "mission_tv": 2e-7,
                       "max_sublayer_norm": 170.0, "kl_floor": 0.0}


def fake_run(root, setting, model, seed, rows, health=True):
    """A finished, evaluated run directory whose log holds one row of health measures per update."""
    run = RunDir.of(root, setting, model, seed)
    run.path.mkdir(parents=True)
    run.write_config(to_dict(preset_config("small", setting, model, seed)))
    columns = ["update", "step", "return_mean", *(HEALTH_COLUMNS if health else ())]
    with open(run.log_file, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(columns)
        for u, row in enumerate(rows):
            cells = {"update": u + 1, "step": 8064 * (u + 1), "return_mean": 0.5} | row
            writer.writerow(["" if isinstance(v := cells[c], float) and math.isnan(v) else v for c in columns])
    task = {"mean": 0.5, "counterfactual": 0.4, "gap": 0.1}
    run.per_mission_file.write_text(json.dumps({"per_task": {"Fetch-5x5-N2": task, "GoToDoor-5x5": task}}))
    save_checkpoint(run.weights, {"complete": True})


def test_the_health_table_names_each_seed_that_collapsed_and_from_which_update(tmp_path):
    for seed in range(3):
        fake_run(tmp_path, "multitask", "lambert", seed, [HEALTHY] * 4)
        fake_run(tmp_path, "multitask", "cnn-gru", seed, [HEALTHY | {"max_sublayer_norm": math.nan}] * 4)
    fake_run(tmp_path, "multitask", "lambert-noml", 0, [HEALTHY, HEALTHY, COLLAPSED, COLLAPSED])
    fake_run(tmp_path, "multitask", "lambert-noml", 1, [HEALTHY] * 3 + [COLLAPSED | {"value_spread": 0.05}])
    fake_run(tmp_path, "multitask", "lambert-noml", 2, [HEALTHY, COLLAPSED, HEALTHY, HEALTHY])
    header, rule, *rows = health_table(tmp_path)
    assert header.startswith("| setting | model | seeds | collapsed |") and rule == "|" + "---|" * 8
    assert rows == [
        "| multitask | lamBERT (prop.) | 0 / 1 / 2 | no | 0.60 / 0.60 / 0.60 | 0.50 / 0.50 / 0.50 | 9.00 / 9.00 / 9.00 "
        "| 0.10 / 0.10 / 0.10 |",
        # seed 1: pi nearly constant but V still varies, not a collapse; seed 2 collapsed once and came back
        "| multitask | lamBERT (w/o ML) | 0 / 1 / 2 | **yes**: seed 0 from update 3, seed 2 from update 2 | "
        "2.0e-07 / 2.0e-07 / 0.60 | 2.0e-07 / 2.0e-07 / 0.50 | 170 / 170 / 170 | 0 / 0 / 0.10 |",
        "| multitask | CNN+GRU | 0 / 1 / 2 | no | 0.60 / 0.60 / 0.60 | 0.50 / 0.50 / 0.50 | — / — / — "
        "| 0.10 / 0.10 / 0.10 |"]
    assert result_tables(tmp_path)["health"] == [header, rule, *rows]


def test_runs_logged_before_the_health_columns_give_no_health_table(tmp_path):
    for seed in range(3):
        fake_run(tmp_path, "multitask", "lambert", seed, [{}] * 4, health=False)
    assert health_table(tmp_path) == []
    assert list(result_tables(tmp_path)) == ["multitask/lambert"]


def stretch(wall_s: float, processor: str) -> dict:
    return {"wall_s": wall_s, "processor": processor, "machine": "x86_64", "cpu_count": 2, "threads": 1}


def test_the_wall_table_sums_each_seeds_stretches_and_names_the_processors_they_ran_on(tmp_path):
    for seed, stretches in enumerate(([stretch(3600, "AMD EPYC"), stretch(1800, "Intel Xeon")],
                                      [stretch(7200, "AMD EPYC")])):
        fake_run(tmp_path, "multitask", "lambert", seed, [HEALTHY] * 4)
        RunDir.of(tmp_path, "multitask", "lambert", seed).history_file.write_text(json.dumps({"stretches": stretches}))
    fake_run(tmp_path, "scratch", "cnn-gru", 0, [HEALTHY] * 4)
    RunDir.of(tmp_path, "scratch", "cnn-gru", 0).history_file.write_text(json.dumps({"stretches": [stretch(90, "")]}))
    fake_run(tmp_path, "transfer", "lambert", 0, [HEALTHY] * 4)  # no history.json: no wall time to show
    assert wall_table(tmp_path) == [
        "| setting | model | seeds | wall time | stretches | processors | threads |", "|" + "---|" * 7,
        "| multitask (806,400 steps) | lamBERT (prop.) | 0 / 1 | 1.50 h / 2.00 h | 2 / 1 | AMD EPYC (2 cores), "
        "Intel Xeon (2 cores) | 1 |",
        "| scratch (403,200 steps) | CNN+GRU | 0 | 1.5 min | 1 | x86_64 (2 cores) | 1 |"]  # no processor: the machine


def test_tables_prints_json_rows_by_column_and_aligned_text():
    import contextlib
    import io
    import json
    from pathlib import Path

    from lambert_tutorial.cli.parser import main

    shipped = Path(__file__).resolve().parents[1] / "results" / "small"
    for fmt in ("json", "text"):
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            assert main(["tables", "--runs", str(shipped), "--format", fmt]) == 0
        if fmt == "json":
            tables = json.loads(out.getvalue())
            assert tables["scratch"][0]["model"] == "lamBERT (prop.)" and tables["scratch"][0]["seed"] == "0"
        else:
            assert out.getvalue().startswith("multitask/lambert\nseed  Fetch") and "|" not in out.getvalue()
