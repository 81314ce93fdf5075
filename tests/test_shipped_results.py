"""The runs this project ships in results/small: every run of the small sweep, finished, in the layout readers use."""

import functools
import json
import re
import shutil
from pathlib import Path

import pytest
import torch

from lambert_tutorial.agents import MODEL_NAMES
from lambert_tutorial.cli.commands import EVAL_EPISODES
from lambert_tutorial.config import preset_config
from lambert_tutorial.runs.directory import RunDir, flatten_config
from lambert_tutorial.runs.evaluation import evaluate
from lambert_tutorial.runs.sweep import SEEDS, SWEEP_ORDER

REPO = Path(__file__).resolve().parents[1]


def table_after(text: str, marker: str) -> list[str]:
    """The lines of the table that follows `marker`'s line in `text`, up to the first blank line."""
    return text.split(marker + "\n", 1)[1].split("\n\n", 1)[0].splitlines()


SHIPPED = REPO / "results" / "small"
JOBS = [(setting, model, seed) for setting in SWEEP_ORDER for model in MODEL_NAMES for seed in SEEDS]
RUNS = [str(RunDir.of(SHIPPED, *job).path.relative_to(SHIPPED)) for job in JOBS]


def test_the_sweep_ships_all_27_runs_and_indexes_each_with_its_machine_torch_device_time_and_command():
    index = json.loads((SHIPPED / "runs.json").read_text())["runs"]
    assert len(RUNS) == 27 and set(index) == set(RUNS)
    for name, entry in index.items():
        assert entry["wall_h"] > 0 and entry["stretches"], name
        for stretch in entry["stretches"]:
            assert stretch["processor"] and stretch["cpu_count"] >= 1 and stretch["torch"] and stretch["device"]
            assert stretch["command"].startswith("lambert-tutorial "), name


@pytest.mark.parametrize("setting, model, seed", JOBS, ids=RUNS)
def test_each_shipped_run_is_finished_evaluated_and_keeps_only_its_final_weights(setting, model, seed):
    run = RunDir.of(SHIPPED, setting, model, seed)
    cfg = run.config()
    planned = preset_config("small", setting, model, seed)
    assert (cfg.setting, cfg.model.name, cfg.seed, cfg.total_steps) == (setting, model, seed, planned.total_steps)
    assert run.curve()[0][-1] == planned.total_steps  # log.csv: trained to the end of its budget
    evaluation = run.per_mission()
    assert evaluation["episodes"] >= 1000 and "counterfactual_mean" in evaluation
    assert all("counterfactual" in task and "gap" in task for task in evaluation["per_task"].values())
    assert not run.checkpoint.exists()  # optimizer, RNG and env state removed once finished
    weights = torch.load(run.weights, weights_only=True)  # the agent's state dict and where it stopped
    assert set(weights) == {"agent", "update", "step", "complete", "wall_s"}
    assert weights["complete"] and weights["step"] == planned.total_steps
    assert weights["agent"] and all(isinstance(v, torch.Tensor) for v in weights["agent"].values())


def test_the_shipped_results_stay_under_40_mb():
    size = sum(f.stat().st_size for f in SHIPPED.parent.rglob("*") if f.is_file())
    assert size < 40 * 2**20, f"results/ is {size / 2**20:.1f} MB"


@functools.cache
def claims_of(runs: Path) -> list[str]:
    """`claims --runs` of a sweep, once per test session (it plays 1,000 observations for the attention rows)."""
    from lambert_tutorial.analysis.claims import claims_table

    return claims_table(runs)


def test_the_results_pages_claims_table_is_what_claims_prints_for_the_shipped_runs():
    page = (REPO / "docs" / "results.md").read_text()
    shown = table_after(page, "<!-- claims table -->")
    assert shown == claims_of(SHIPPED)


def test_the_first_sweeps_tables_in_docs_are_what_tables_and_claims_print_for_the_runs_the_doc_names():
    from lambert_tutorial.analysis.tables import result_tables

    doc = (REPO / "docs" / "first-sweep.md").read_text()
    runs = {re.search(rf"lambert-tutorial {command} --runs (\S+)`", doc)[1] for command in ("tables", "claims")}
    assert len(runs) == 1, runs  # both read the same directory
    root = REPO / runs.pop()
    assert json.loads((root / "multitask/lambert-noml/seed0/config.json").read_text())["ppo"].get(
        "time_limit", "bootstrap") == "bootstrap"  # the first sweep's runs, not a later sweep's
    tables = doc.split("<!-- first sweep: tables -->\n", 1)[1].split("\n\n## ", 1)[0]
    assert tables == "\n\n".join(f"<!-- table {name} -->\n" + "\n".join(lines)
                                 for name, lines in result_tables(root).items())
    claims = table_after(doc, "<!-- first sweep: claims -->")
    assert claims == claims_of(root)


def test_a_shipped_run_evaluated_again_gives_back_its_per_mission_figures(tmp_path):
    """The code that reads and plays runs gives the shipped numbers back: the CNN+GRU scratch run of seed 0 (the
    fastest to play), evaluated anew on a copy at the sweep's episode count and the same seed."""
    shipped = RunDir.of(SHIPPED, "scratch", "cnn-gru", 0)
    copy = RunDir(shutil.copytree(shipped.path, tmp_path / "seed0", ignore=shutil.ignore_patterns(RunDir.PER_MISSION)))
    again, before = evaluate(copy.path, EVAL_EPISODES, "cpu"), shipped.per_mission()

    def played(result):  # the figures of the episodes played, their intervals over the episodes included
        kept = ("episodes", "return_mean", "counterfactual_mean", "per_task", "per_phrase")
        flat = flatten_config({k: result[k] for k in kept})  # an interval is a [low, high] list: one key each
        return {**{k: v for k, v in flat.items() if not isinstance(v, list)},
                **{f"{k}[{i}]": x for k, v in flat.items() if isinstance(v, list) for i, x in enumerate(v)}}

    assert played(again) == pytest.approx(played(before), abs=1e-9)  # the same episodes, action for action
    word, shipped_word = again["color_word"], before["color_word"]  # floats another CPU may round apart in the end
    assert word["observations"] == shipped_word["observations"]
    for key in ("policy_tv", "cls_attention_by_layer"):
        assert word[key] == pytest.approx(shipped_word[key], rel=1e-4), key


def test_the_tuning_table_in_docs_is_what_tune_report_only_prints_for_the_shipped_tuning_runs():
    from lambert_tutorial.runs.tuning import report

    doc = (REPO / "docs" / "ablations.md").read_text()
    shown = doc.split("<!-- tuning table -->\n", 1)[1].split("\n<!-- end of the tuning table -->", 1)[0].splitlines()
    assert shown == report(REPO / "results" / "tuning")


def test_the_presets_tuned_values_are_what_the_protocol_chose_on_the_shipped_tuning_runs():
    from lambert_tutorial.config import TUNED
    from lambert_tutorial.runs.tuning import choice_of

    tuning = REPO / "results" / "tuning"
    for model in MODEL_NAMES:
        choice = choice_of(tuning, model)
        if choice is None:  # its grid has not finished: the presets keep the first sweep's values
            assert model not in TUNED, model
        else:
            assert TUNED.get(model) == (choice.lr, choice.minibatch_size), model


@pytest.mark.parametrize("setting, model, seed", JOBS, ids=RUNS)
def test_every_shipped_run_trained_with_todays_preset_logged_its_health_and_did_not_collapse(setting, model, seed):
    """The sweep at each model's tuned values (docs/ablations.md): no run of it from other values or from code
    without the health columns, none collapsed, and each evaluation gives its figures' intervals over the episodes."""
    from lambert_tutorial.config import to_dict
    from lambert_tutorial.health import HEALTH_COLUMNS
    from lambert_tutorial.runs.directory import config_differences

    run = RunDir.of(SHIPPED, setting, model, seed)
    assert config_differences(to_dict(run.config()), to_dict(preset_config("small", setting, model, seed))) == []
    assert set(HEALTH_COLUMNS) <= set(run.log_file.read_text().split("\n", 1)[0].split(","))
    per_mission = run.per_mission()
    assert not per_mission["health"]["collapsed"]
    for figures in (*per_mission["per_task"].values(), *per_mission["per_phrase"].values()):
        (low, high), (gap_low, gap_high) = figures["interval"], figures["gap_interval"]
        assert low <= figures["mean"] <= high and gap_low <= figures["gap"] <= gap_high


def test_the_results_pages_tables_are_what_tables_prints_for_the_shipped_runs():
    from lambert_tutorial.analysis.tables import result_tables

    page = (REPO / "docs" / "results.md").read_text()
    tables = result_tables(SHIPPED)
    assert list(tables) == ["multitask/lambert", "multitask/lambert-noml", "multitask/cnn-gru", "scratch", "transfer",
                            "health", "wall"]
    assert page.count("<!-- table ") == len(tables)
    for name, lines in tables.items():
        assert table_after(page, f"<!-- table {name} -->") == lines, name


def test_the_decisive_tasks_are_what_the_pilot_rule_picked_on_the_shipped_pilot():
    from lambert_tutorial.analysis.decisive import pilot_levels, pilot_pick
    from lambert_tutorial.config import DECISIVE_CANDIDATES, DECISIVE_TASKS, decisive

    levels = pilot_levels(REPO / "results" / "decisive")
    assert levels is not None, "the pilot pair has not passed 800k steps"
    assert DECISIVE_TASKS == pilot_pick(levels)
    pilot = RunDir.of(REPO / "results" / "decisive", "multitask", "lambert", 0).config()
    assert pilot.env_ids == DECISIVE_CANDIDATES[DECISIVE_TASKS] == decisive().env_ids


def test_the_robustness_pages_tables_are_what_robustness_prints_for_the_runs_they_name():
    from lambert_tutorial.analysis.robustness import failure_table, health_table, outcomes

    page = (REPO / "docs" / "robustness.md").read_text()
    shown = table_after(page, "<!-- robustness: scratch -->")
    names = dict.fromkeys(line.split(" | ")[0].lstrip("| ") for line in shown[2:])  # the first column, in order
    roots = [name for name in names if name != "all of them"]
    assert roots == [f"results/robustness/lr{lr}" for lr in ("0.0003", "0.001", "0.002")]
    groups = {root: outcomes(REPO / root, "scratch") for root in roots}
    assert [len(found[m]) for found in groups.values() for m in ("lambert", "lambert-noml")] == [10] * 6  # seeds 0-9
    assert shown == failure_table(groups)
    assert table_after(page, "<!-- robustness: inside -->") == health_table(groups)


def test_the_robustness_follow_ups_table_is_what_robustness_count_collapsed_prints():
    from lambert_tutorial.analysis.robustness import failure_table, outcomes

    root = "results/robustness-followup/lr0.002"
    page = (REPO / "docs" / "robustness.md").read_text()
    shown = table_after(page, "<!-- robustness: follow-up -->")
    found = outcomes(REPO / root, "scratch")
    assert [len(found[m]) for m in ("lambert", "lambert-noml")] == [10, 10]  # seeds 10-19, as fixed before the runs
    assert shown == failure_table({root: found}, "collapsed")


def test_the_decisive_pages_status_shows_what_the_decisive_command_prints_on_the_shipped_runs(monkeypatch, capsys):
    from lambert_tutorial.cli import main

    page = (REPO / "docs" / "decisive.md").read_text()
    shown = page.split("<!-- decisive command -->\n```\n", 1)[1].split("\n```", 1)[0]
    monkeypatch.chdir(REPO)
    assert main(["decisive", "--runs", "results/decisive"]) == 0
    assert shown == capsys.readouterr().out.rstrip("\n"), "docs/decisive.md, Status: run the command again"
