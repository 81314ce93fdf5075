import argparse
import contextlib
import csv
import io
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from helpers import TRAIN, files_of, refused

from lambert_tutorial.analysis.curves import load_curves
from lambert_tutorial.cli.parser import build_parser, main
from lambert_tutorial.config import quick
from lambert_tutorial.figures.paper import figure_context
from lambert_tutorial.runs.files import load_checkpoint, save_checkpoint
from lambert_tutorial.runs.train import train


def read_log(run: Path) -> list[dict]:
    with open(run / "log.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_demo_shows_the_shipped_trained_lambert_beside_the_same_network_untrained(capsys):
    assert main(["demo", "--seed", "1"]) == 0
    out = capsys.readouterr().out
    assert "mission: 'go to the" in out and "107 tokens, vocabulary of 40" in out
    trained, untrained = (line for line in out.splitlines() if line.startswith("  pi(.|o): "))
    assert "lambert, trained (" in out and "the same network untrained:" in out
    top = lambda line: float(line.split(", ")[0].split()[-1])  # the most likely action's probability
    assert top(trained) > 0.5 and top(untrained) < 0.2  # training made it decide; untrained it is near-uniform
    assert all(name in trained for name in ("left", "right", "forward", "pickup", "drop", "toggle", "done"))


def test_demo_untrained_runs_every_agent(capsys, tmp_path):
    for args in (["--untrained"], ["--run", str(tmp_path)]):  # asked, or no trained run at hand
        assert main(["demo", "--seed", "1", *args]) == 0
        out = capsys.readouterr().out
        for name in ("lambert", "lambert-noml", "cnn-gru"):
            assert f"{name}: " in out and "untrained" in out


def subcommands() -> list[str]:
    from lambert_tutorial.cli.parser import build_parser

    (choices,) = [a.choices for a in build_parser()._actions if isinstance(a.choices, dict)]
    return list(choices)


@pytest.mark.parametrize("command", subcommands())
def test_every_command_has_help(command, capsys):  # in this process; the console script's own: the test below
    with pytest.raises(SystemExit) as exit_:
        main([command, "--help"])
    assert exit_.value.code == 0 and capsys.readouterr().out.startswith(f"usage: lambert-tutorial {command}")


@pytest.mark.parametrize("model", ["lambert", "lambert-noml", "cnn-gru"])
def test_train_quick_writes_the_run_and_a_second_call_says_complete(model, tmp_path, capsys):
    args = ["train", "--setting", "multitask", "--model", model, "--preset", "quick", "--out", str(tmp_path)]
    assert main(args) == 0
    run = tmp_path / "multitask" / model / "seed0"
    assert {p.name for p in run.iterdir()} == {"config.json", "log.csv", "checkpoint.pt", "history.json", "train.lock"}
    rows = read_log(run)
    assert [r["update"] for r in rows] == ["1", "2"] and rows[-1]["step"] == "128"
    for column in ("return_mean", "episodes", "fps", "wall_s", "loss_ppo", "loss_mask", "entropy", "value_loss",
                   "approx_kl", "return_mean/Fetch-5x5-N2", "return_mean/GoToDoor-5x5"):
        assert column in rows[0]
    assert (rows[0]["loss_mask"] != "") == (model == "lambert")  # only lamBERT has a mask loss
    assert json.loads((run / "config.json").read_text())["model"]["name"] == model
    capsys.readouterr()
    assert main(args) == 0
    assert "complete" in capsys.readouterr().out
    assert len(read_log(run)) == 2


def test_resume_after_an_interruption_continues_from_the_saved_update(tmp_path):
    cfg = quick("scratch", "lambert")
    cfg.total_steps = 4 * cfg.steps_per_update

    def stop_after_two(row):
        if row["update"] == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train(cfg, tmp_path, progress=False, on_update=stop_after_two)
    run = tmp_path / "scratch" / "lambert" / "seed0"
    assert [r["update"] for r in read_log(run)] == ["1", "2"]
    seen = []
    train(cfg, tmp_path, progress=False, on_update=lambda row: seen.append(row["update"]))
    assert seen == [3, 4]
    assert [r["update"] for r in read_log(run)] == ["1", "2", "3", "4"]
    assert torch.load(run / "checkpoint.pt", weights_only=True)["update"] == 4


def test_a_run_resumed_with_env_subprocesses_ends_like_one_without(tmp_path):
    cfg = quick("multitask", "lambert")
    cfg.total_steps = 3 * cfg.steps_per_update
    cfg.rollout.env_processes = "off"
    whole = train(cfg, tmp_path / "whole", progress=False)

    def stop_after_one(row):
        if row["update"] == 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train(cfg, tmp_path / "split", progress=False, on_update=stop_after_one)
    cfg.rollout.env_processes = "on"
    split = train(cfg, tmp_path / "split", progress=False)
    a, b = (torch.load(run / "checkpoint.pt", weights_only=True) for run in (whole, split))
    assert a["agent"].keys() == b["agent"].keys()
    assert all(torch.equal(a["agent"][name], b["agent"][name]) for name in a["agent"])
    assert torch.equal(a["mask_rng"], b["mask_rng"]) and a["collector"] == b["collector"]


def test_a_row_logged_after_the_last_checkpoint_is_not_duplicated(tmp_path):
    cfg = quick("scratch", "cnn-gru")
    run = train(cfg, tmp_path, progress=False)
    with open(run / "log.csv", "a") as f:  # as if killed between writing row 3 and its checkpoint
        f.write("3,192,0.5,1,1,1,0.5,0.5,0,,0,0,0,0,0.5\n")
    cfg.total_steps = 3 * cfg.steps_per_update
    train(cfg, tmp_path, progress=False)
    rows = read_log(run)
    assert [r["update"] for r in rows] == ["1", "2", "3"] and rows[2]["return_mean"] != "0.5"


def test_reproduce_trains_only_the_models_named(tmp_path):
    assert main(["reproduce", "--preset", "quick", "--out", str(tmp_path), "--seeds", "0", "--episodes", "2",
                 "--models", "cnn-gru", "--jobs", "1"]) == 0
    assert sorted(str(p.relative_to(tmp_path)) for p in tmp_path.glob("*/*/seed*")) == [
        "multitask/cnn-gru/seed0", "scratch/cnn-gru/seed0", "transfer/cnn-gru/seed0"]
    assert (tmp_path / "figures" / "reward_curves.png").exists()
    assert not (tmp_path / "figures" / "attention_gotodoor.png").exists()  # no lamBERT run to draw it from


def test_reproduce_evaluate_and_figures_on_the_quick_preset(tmp_path, capsys):
    assert main(["reproduce", "--preset", "quick", "--out", str(tmp_path), "--seeds", "0", "--episodes", "8",
                 "--jobs", "1"]) == 0  # in this process: the suite's workers already use every core
    for setting in ("scratch", "multitask", "transfer"):
        for model in ("lambert", "lambert-noml", "cnn-gru"):
            assert (tmp_path / setting / model / "seed0" / "checkpoint.pt").exists()
    per_mission = json.loads((tmp_path / "multitask" / "cnn-gru" / "seed0" / "per_mission.json").read_text())
    assert per_mission["episodes"] >= 8
    health = per_mission["health"]  # the training log's health measures, on a rollout of the final model
    assert {"repr_spread", "pi_spread", "value_spread", "kl_floor", "collapsed"} <= set(health)
    assert health["collapsed"] is False and "max_sublayer_norm" not in health  # CNN+GRU has no sublayers
    assert "mask_head" not in per_mission["color_word"]  # nor a mask-prediction head
    lambert = json.loads((tmp_path / "multitask" / "lambert" / "seed0" / "per_mission.json").read_text())
    recovered = lambert["color_word"]["mask_head"]  # the kind-blind reader: at most 1/2 where two colors are in view
    assert set(recovered) == {"in_view", "not_in_view", "in_view_beside_another_kind"}
    assert recovered["in_view"]["observations"] + recovered["not_in_view"]["observations"] == 200  # quick's sizes
    assert lambert["color_word"]["observations"] == 64
    assert recovered["in_view_beside_another_kind"]["kind_blind"] <= 0.5 < recovered["in_view"]["kind_blind"]
    assert set(per_mission["per_phrase"]) <= {"go to the", "get a", "go get a", "fetch a", "go fetch a",
                                              "you must fetch a"}
    assert set(per_mission["per_task"]) == {"Fetch-5x5-N2", "GoToDoor-5x5"}
    for name in ("reward_curves.png", "reward_per_mission.png", "attention_gotodoor.png", "attention_fetch.png"):
        assert (tmp_path / "figures" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    run = tmp_path / "scratch" / "cnn-gru" / "seed0"
    assert main(["evaluate", "--run", str(run), "--episodes", "4", "--force"]) == 0  # fewer than reproduce's 8
    assert "'go to the'" in capsys.readouterr().out
    assert json.loads((run / "per_mission.json").read_text())["per_task"].keys() == {"GoToObject-6x6-N2"}
    partial = tmp_path / "partial"  # the scratch runs alone, one of them still training: no attention figures
    shutil.copytree(tmp_path / "scratch", partial / "scratch")
    still_training = partial / "scratch" / "lambert-noml" / "seed0"
    save_checkpoint(still_training / "checkpoint.pt",
                    load_checkpoint(still_training / "checkpoint.pt") | {"complete": False})
    capsys.readouterr()
    assert main(["figures", "--runs", str(partial), "--out", str(tmp_path / "again")]) == 0
    assert (tmp_path / "again" / "reward_curves.png").exists()
    assert "left out 1 unfinished run(s) from the curves: scratch/lambert-noml/seed0" in capsys.readouterr().out
    assert "lambert-noml" not in load_curves(partial, finished_only=True)["scratch"]
    assert "lambert-noml" in load_curves(partial)["scratch"]
    capsys.readouterr()
    assert main(["tables", "--runs", str(tmp_path)]) == 0
    shown = capsys.readouterr().out.split("\n\n")
    assert [t.splitlines()[0] for t in shown] == [f"<!-- table {n} -->" for n in (
        "multitask/lambert", "multitask/lambert-noml", "multitask/cnn-gru", "scratch", "transfer", "health", "wall")]
    health = shown[-2].splitlines()[3:]  # a row per setting and model, from the logs' health columns
    assert [r.split(" | ")[:2] for r in health] == [[f"| {s}", m] for s in ("multitask", "scratch", "transfer")
                                                    for m in ("lamBERT (prop.)", "lamBERT (w/o ML)", "CNN+GRU")]
    wall = shown[-1].splitlines()[3:]  # a row per setting and model, from history.json, in the sweep's order
    assert len(wall) == 9 and wall[0].startswith("| multitask (128 steps) | lamBERT (prop.) | 0 | ")
    assert wall[3].startswith("| transfer (128 steps) | lamBERT (prop.) | 0 | ")
    cnn = per_mission["per_task"]["Fetch-5x5-N2"]  # each figure as per_mission.json has it, with its intervals
    (low, high), (gap_low, gap_high) = cnn["interval"], cnn["gap_interval"]
    assert (f"| 0 | {cnn['mean']:.2f} [{low:.2f}, {high:.2f}] | {cnn['counterfactual']:.2f} | "
            f"{cnn['gap']:+.2f} [{gap_low:+.2f}, {gap_high:+.2f}] |") in shown[2]
    assert main(["tables", "--runs", str(partial)]) == 0  # the run still training is left out
    rows = capsys.readouterr().out.split("\n\n")[0].splitlines()
    assert rows[0] == "<!-- table scratch -->" and [r.split(" | ")[0] for r in rows[3:]] == ["| lamBERT (prop.)",
                                                                                              "| CNN+GRU"]
    context = figure_context(tmp_path)  # the chance levels those figures drew: one per task, measured
    multitask = [context.task_chance[task] for task in ("Fetch-5x5-N2", "GoToDoor-5x5")]
    assert set(context.task_chance) == {"GoToObject-6x6-N2", "Fetch-5x5-N2", "GoToDoor-5x5"}
    assert context.chance["multitask"] == pytest.approx(sum(multitask) / 2) and 0 < min(multitask) < max(multitask) < 1
    assert context.stamp_text == "not trained"


def test_set_changes_any_config_field_and_config_json_records_it(tmp_path):
    args = ["train", "--setting", "scratch", "--model", "lambert", "--preset", "quick", "--out", str(tmp_path),
            "--set", "ppo.lr=1e-3", "--set", "model.bert.pre_ln=true", "--set", "mask.rate=0.05"]
    assert main(args) == 0
    config = json.loads((tmp_path / "scratch" / "lambert" / "seed0" / "config.json").read_text())
    assert config["ppo"]["lr"] == 1e-3 and config["model"]["bert"]["pre_ln"] is True and config["mask"]["rate"] == 0.05
    rows = read_log(tmp_path / "scratch" / "lambert" / "seed0")
    probed = [r["eval_return/GoToObject-6x6-N2"] != "" and r["cf_return/GoToObject-6x6-N2"] != "" for r in rows]
    assert probed == [False, True]  # the quick preset probes every second update


def test_transfer_without_its_multitask_run_names_the_missing_path(tmp_path, capsys):
    code = main(["train", "--setting", "transfer", "--model", "lambert", "--preset", "quick", "--out", str(tmp_path)])
    assert code == 2
    err = capsys.readouterr().err
    assert str(tmp_path / "multitask" / "lambert" / "seed0" / "checkpoint.pt") in err and err.count("\n") == 1
    assert list(tmp_path.iterdir()) == []


def test_a_run_directory_with_another_config_is_refused_naming_the_fields(tmp_path, capsys):
    args = ["train", "--setting", "scratch", "--model", "cnn-gru", "--preset", "quick", "--out", str(tmp_path)]
    assert main(args) == 0
    capsys.readouterr()
    assert main([a if a != "quick" else "starter" for a in args]) == 2
    err = capsys.readouterr().err
    assert "preset" in err and "rollout.n_envs" in err and "total_steps" not in err


def test_a_finished_run_can_be_lengthened(tmp_path):
    args = ["train", "--setting", "scratch", "--model", "cnn-gru", "--preset", "quick", "--out", str(tmp_path)]
    assert main(args) == 0
    assert main(args + ["--steps", "256"]) == 0
    assert len(read_log(tmp_path / "scratch" / "cnn-gru" / "seed0")) == 4


@pytest.mark.parametrize("args, message", [
    (["train", "--setting", "nowhere", "--model", "lambert", "--out", "{out}"], "invalid choice: 'nowhere'"),
    (["train", "--setting", "scratch", "--model", "bert", "--out", "{out}"], "invalid choice: 'bert'"),
    (["train", "--setting", "scratch", "--model", "lambert", "--steps", "-5", "--out", "{out}"],
     "must be a positive integer, got -5"),
    (["train", "--setting", "scratch", "--model", "lambert", "--preset", "huge", "--out", "{out}"],
     "invalid choice: 'huge'"),
    (["train", "--setting", "scratch", "--model", "lambert", "--env", "MiniGrid-Nope-v0", "--out", "{out}"],
     "unknown MiniGrid environment id 'MiniGrid-Nope-v0'"),
    (["evaluate", "--run", "{out}/missing"], "does not exist"),
    (["figures", "--runs", "{out}/missing", "--out", "{out}/figs"], "does not exist"),
    (["demo", "--env", "MiniGrid-Nope-v0"], "invalid choice: 'MiniGrid-Nope-v0'"),
])
def test_bad_values_give_one_line_and_exit_2_with_nothing_written(args, message, tmp_path, capsys):
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exit_info:
        main([a.replace("{out}", str(out)) for a in args])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err
    assert not out.exists()


def test_no_command_prints_the_usage_and_version_prints_the_version(capsys):
    assert main([]) == 2
    out = capsys.readouterr().out
    assert out.startswith("usage: lambert-tutorial") and "train" in out and "reproduce" in out
    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0 and capsys.readouterr().out.strip() == "lambert-tutorial 0.1.0"


def subcommands() -> dict[str, argparse.ArgumentParser]:
    """Every subcommand the parser knows, so that a new one is checked too."""
    (action,) = [a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)]
    return action.choices


def test_the_subcommands_include_the_documented_ones():
    assert {"train", "reproduce", "evaluate", "figures", "summarize", "compare", "claims", "bench",
            "demo"} <= set(subcommands())


@pytest.mark.parametrize("command", subcommands())
def test_each_command_help_has_a_description_an_example_and_the_defaults(command, capsys):
    with pytest.raises(SystemExit):
        main([command, "--help"])
    out = capsys.readouterr().out
    assert f"example:\n  lambert-tutorial {command}" in out
    optional = [a for a in subcommands()[command]._actions if not a.required and a.dest != "help"]
    assert ("(default:" in out or not optional) and "(default: None)" not in out


def test_train_ends_by_naming_the_run_and_the_commands_to_evaluate_and_draw_it(tmp_path, capsys):
    args = ["train", "--setting", "scratch", "--model", "cnn-gru", "--preset", "quick", "--out", str(tmp_path)]
    assert main(args) == 0
    run = tmp_path / "scratch" / "cnn-gru" / "seed0"
    out = capsys.readouterr().out
    assert f"run directory: {run}" in out and f"lambert-tutorial evaluate --run {run}" in out
    assert f"lambert-tutorial figures --runs {tmp_path}" in out


def test_the_console_script_prints_the_same_help_as_the_parser():
    script = shutil.which("lambert-tutorial", path=str(Path(sys.executable).parent))
    assert script is not None, "the console script is not installed beside this python"
    env = {**os.environ, "COLUMNS": "100"}  # argparse wraps help to the terminal width
    result = subprocess.run([script, "train", "--help"], capture_output=True, text=True, check=True, env=env)
    text = io.StringIO()
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("COLUMNS", "100")
        with contextlib.redirect_stdout(text), contextlib.suppress(SystemExit):
            build_parser().parse_args(["train", "--help"])
    assert result.stdout == text.getvalue() and "--setting" in result.stdout


def test_health_prints_a_row_per_run_with_its_measures_and_collapse_verdict(tmp_path, capsys):
    import torch

    from lambert_tutorial.health import HEALTH_COLUMNS
    from lambert_tutorial.runs.files import load_checkpoint, save_checkpoint

    for model in ("lambert", "cnn-gru"):
        assert main(["train", "--setting", "scratch", "--model", model, "--preset", "quick", "--out", str(tmp_path)]) == 0
    dead = tmp_path / "scratch" / "lambert" / "seed0"
    state = load_checkpoint(dead / "checkpoint.pt")
    for name in ("encoder.layers.2.norm2.weight", "encoder.layers.2.norm2.bias"):  # every input: the same [CLS]
        state["agent"][name] = torch.zeros_like(state["agent"][name])
    save_checkpoint(dead / "checkpoint.pt", state)
    capsys.readouterr()
    assert main(["health", "--run", str(dead), str(tmp_path / "scratch" / "cnn-gru" / "seed0")]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0] == "| run | " + " | ".join(HEALTH_COLUMNS) + " | collapsed |" and len(lines) == 4
    assert lines[2].startswith(f"| {dead} |") and lines[2].endswith("| **yes** |") and lines[3].endswith("| no |")


@pytest.mark.parametrize("bad", ["file", "file/sub"])
@pytest.mark.parametrize("command", [
    ["train", "--setting", "scratch", "--model", "cnn-gru", "--preset", "quick", "--out", "{bad}"],
    ["reproduce", "--preset", "quick", "--seeds", "0", "--out", "{bad}"],
    ["figures", "--runs", "{tmp}", "--out", "{bad}"],
])
def test_an_out_that_cannot_be_written_gives_one_line_and_exit_2_with_nothing_created(bad, command, tmp_path,
                                                                                      capsys):
    (tmp_path / "file").write_text("not a directory")
    with pytest.raises(SystemExit) as exit_info:
        main([a.replace("{bad}", str(tmp_path / bad)).replace("{tmp}", str(tmp_path)) for a in command])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--out" in err and f"{tmp_path / 'file'}' is a file, not a directory" in err, err
    assert files_of(tmp_path) == {"file": b"not a directory"}


@pytest.mark.parametrize("args, message", [
    (TRAIN + ["--seed", "abc"], "argument --seed: invalid int value: 'abc'"),
    (TRAIN + ["--seed", "1.5"], "argument --seed: invalid int value: '1.5'"),
    (TRAIN + ["--steps", "0"], "argument --steps: must be a positive integer, got 0"),
    (TRAIN + ["--steps", "many"], "argument --steps: invalid positive_int value: 'many'"),
    (TRAIN + ["--device", "tpu"], "argument --device: invalid choice: 'tpu'"),
    (TRAIN + ["--env", "CartPole-v1"], "unknown MiniGrid environment id 'CartPole-v1'"),
    (TRAIN + ["--bogus", "1"], "unrecognized arguments: --bogus 1"),
    (["train", "--model", "lambert", "--out", "{out}"], "the following arguments are required: --setting"),
    (TRAIN[:-2], "the following arguments are required: --out"),
    (["fly"], "invalid choice: 'fly'"),
    (["reproduce", "--preset", "huge", "--out", "{out}"], "argument --preset: invalid choice: 'huge'"),
    (["reproduce", "--seeds", "x", "--out", "{out}"], "argument --seeds: invalid int value: 'x'"),
    (["reproduce", "--models", "bert", "--out", "{out}"], "argument --models: invalid choice: 'bert'"),
    (["reproduce", "--episodes", "-1", "--out", "{out}"], "argument --episodes: must be 0 or more, got -1"),
    (["reproduce", "--settings", "pretrain", "--out", "{out}"], "argument --settings: invalid choice: 'pretrain'"),
    (["evaluate", "--episodes", "-1", "--run", "{tmp}"], "argument --episodes: must be a positive integer, got -1"),
    (["evaluate", "--device", "gpu", "--run", "{tmp}"], "argument --device: invalid choice: 'gpu'"),
    (["evaluate", "--run", "{tmp}"], "is not a run directory"),
    (["evaluate"], "the following arguments are required: --run"),
    (["figures", "--runs", "{tmp}"], "the following arguments are required: --out"),
    (["demo", "--seed", "x"], "argument --seed: invalid int value: 'x'"),
])
def test_every_other_bad_cli_value_gives_one_line_and_exit_2_with_nothing_written(args, message, tmp_path, capsys):
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exit_info:
        main([a.replace("{out}", str(out)).replace("{tmp}", str(tmp_path)) for a in args])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err
    assert list(tmp_path.iterdir()) == []


def test_evaluate_of_a_run_without_a_checkpoint_names_it(tmp_path, capsys):
    from lambert_tutorial.config import to_dict
    from lambert_tutorial.runs.directory import RunDir

    run = RunDir(tmp_path)  # a config and a log, no network
    run.write_config(to_dict(quick()))
    run.log_file.write_text("update,step,return_mean\n")
    before = sorted(tmp_path.iterdir())
    err = refused(["evaluate", "--run", str(tmp_path)], capsys)
    assert str(tmp_path) in err and sorted(tmp_path.iterdir()) == before


def test_a_run_option_given_a_directory_that_is_not_a_run_names_what_it_expected_and_the_runs_below(tmp_path, capsys):
    assert main(["train", "--setting", "scratch", "--model", "cnn-gru", "--preset", "quick", "--out", str(tmp_path)]) == 0
    capsys.readouterr()

    def refused_argument(args):
        with pytest.raises(SystemExit) as exit_:
            main(args)
        err = capsys.readouterr().err
        assert exit_.value.code == 2 and err.count("\n") == 1, err
        return err

    for command in (["summarize"], ["evaluate"], ["health"], ["visualize", "--gif", str(tmp_path / "a.gif")]):
        err = refused_argument(command + ["--run", str(tmp_path)])
        assert "is not a run directory (one holding config.json and log.csv" in err, err
        assert f"runs below it: {tmp_path / 'scratch' / 'cnn-gru' / 'seed0'}" in err
    (tmp_path / "empty").mkdir()
    assert "no run below it either" in refused_argument(["summarize", "--run", str(tmp_path / "empty")])


def test_train_says_what_it_trains_when_the_steps_are_not_whole_updates(tmp_path, capsys):
    args = ["train", "--setting", "scratch", "--model", "cnn-gru", "--preset", "quick", "--out", str(tmp_path)]
    assert main(args + ["--steps", "100"]) == 0  # the quick preset's updates are 64 steps
    assert "100 env steps are not a whole number of updates of 64: training 128 (2 updates)" in capsys.readouterr().out


def test_a_reader_that_goes_away_stops_a_command_quietly(monkeypatch, capsys, tmp_path):
    import lambert_tutorial.cli.parser as parser_module

    def the_reader_closed(args):
        raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr(parser_module, "cmd_decisive", the_reader_closed)
    assert main(["decisive", "--runs", str(tmp_path)]) == 1
    assert capsys.readouterr().err == ""  # not "error: [Errno 32] Broken pipe"
