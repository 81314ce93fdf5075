"""runs/train.py: one run end to end; resume bit for bit after kills, the checks before it starts, what a
resume notes, transfer, and the log's rows."""

import csv
import os
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import torch
from helpers import RUN_FILES, TRAIN, assert_same, copy_of, files_of, read_log, refused, train_args

from lambert_tutorial.cli.parser import main
from lambert_tutorial.config import quick
from lambert_tutorial.envs import FETCH, GOTO_DOOR, Episode
from lambert_tutorial.ppo import PPOUpdate
from lambert_tutorial.runs.files import load_checkpoint, save_checkpoint
from lambert_tutorial.runs.train import episode_stats, train


def test_multitask_return_is_the_mean_of_the_task_means():
    episodes = [Episode(0, 0, "get a red key", 1.0, 3), Episode(1, 1, "go to the red door", 0.0, 1),
                Episode(1, 1, "go to the red door", 0.2, 1), Episode(1, 1, "go to the red door", 0.4, 1)]
    row = episode_stats(episodes, (FETCH, GOTO_DOOR))
    assert row["episodes"] == 4
    assert row["return_mean/Fetch-5x5-N2"] == 1.0
    assert row["return_mean/GoToDoor-5x5"] == pytest.approx(0.2)
    assert row["return_mean"] == pytest.approx(0.6)  # not 0.4, the mean over episodes
    assert row["return_std"] == pytest.approx(0.37417, abs=1e-5)  # population std of all four returns, every task


def test_return_std_is_zero_for_one_episode_and_absent_for_none():
    assert episode_stats([Episode(0, 0, "get a red key", 1.0, 3)], (FETCH,))["return_std"] == 0.0
    assert "return_std" not in episode_stats([], (FETCH,))


def test_no_overall_return_until_every_task_finished_an_episode():
    row = episode_stats([Episode(0, 0, "get a red key", 1.0, 3)], (FETCH, GOTO_DOOR))
    assert "return_mean" not in row and row["return_mean/Fetch-5x5-N2"] == 1.0
    assert episode_stats([], (GOTO_DOOR,)) == {"episodes": 0}


def test_transfer_resets_the_value_head_only_when_asked_and_keeps_everything_else(tmp_path):
    import torch

    from lambert_tutorial.runs.files import load_checkpoint

    source = train(quick("multitask", "cnn-gru"), tmp_path, progress=False)
    carried = load_checkpoint(source / "checkpoint.pt")["agent"]
    # the start of a transfer run, read through a run of one update at lr 0: its weights stay where they began
    for value_head in ("carry", "reset"):
        out = tmp_path / value_head
        (out / "multitask").mkdir(parents=True)
        (out / "multitask" / "cnn-gru").symlink_to(source.parent, target_is_directory=True)
        cfg = quick("transfer", "cnn-gru")
        cfg.transfer_value_head, cfg.total_steps, cfg.ppo.lr = value_head, cfg.steps_per_update, 0.0
        start = load_checkpoint(train(cfg, out, progress=False) / "checkpoint.pt")["agent"]
        for name, value in carried.items():
            same = torch.equal(start[name], value)
            assert same == (value_head == "carry" or not name.startswith("heads.critic")), (value_head, name)


UPDATES = 5  # of the quick preset's 4 envs x 16 steps


QUICK_TRAIN = ["train", "--setting", "scratch", "--model", "lambert", "--preset", "quick",
               "--steps", str(UPDATES * 64)]


# A process that kills itself (SIGKILL: no cleanup runs) at one point of the training loop, then runs the CLI.
DRIVER = textwrap.dedent("""
    import io, os, signal, sys
    import torch
    from lambert_tutorial import cli, ppo
    from lambert_tutorial.runs import train as training

    point, at, argv = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
    die = lambda: os.kill(os.getpid(), signal.SIGKILL)
    if point == "mid-update":  # at the `at`-th minibatch since the process started, after some Adam steps
        calls, real_loss = [0], ppo.PPOUpdate.minibatch_loss
        def minibatch_loss(self, mb):
            calls[0] += 1
            if calls[0] == at:
                die()
            return real_loss(self, mb)
        ppo.PPOUpdate.minibatch_loss = minibatch_loss
    elif point == "before-checkpoint":  # update `at` is logged, its checkpoint not written
        real_save = training.save_checkpoint
        training.save_checkpoint = lambda path, state: die() if state["update"] == at else real_save(path, state)
    elif point == "mid-write":  # half of update `at`'s checkpoint is on disk
        real_torch_save = torch.save
        def save(obj, f, *args, **kwargs):
            if isinstance(obj, dict) and obj.get("update") == at:
                buf = io.BytesIO()
                real_torch_save(obj, buf)
                f.write(buf.getvalue()[: len(buf.getvalue()) // 2])
                f.flush()
                os.fsync(f.fileno())
                die()
            real_torch_save(obj, f, *args, **kwargs)
        torch.save = save
    sys.exit(cli.main(argv))
""")


def pinned_env() -> dict:
    """One thread everywhere: the thread count is part of what makes float results reproducible."""
    return {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def cli_command(args: list[str], driver: Path | None = None) -> list[str]:
    return ([sys.executable, str(driver)] if driver else [sys.executable, "-m", "lambert_tutorial"]) + args


def run_cli(args: list[str], driver: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(cli_command(args, driver), capture_output=True, text=True, env=pinned_env(), timeout=120)


def test_a_run_killed_three_times_ends_bit_identical_to_an_uninterrupted_one(tmp_path):
    with open(tmp_path / "reference.err", "w") as err:  # runs alongside the killed ones; the child keeps the file
        reference = subprocess.Popen(cli_command(QUICK_TRAIN + ["--out", str(tmp_path / "reference")]),
                                     stdout=subprocess.DEVNULL, stderr=err, env=pinned_env())
    driver = tmp_path / "driver.py"
    driver.write_text(DRIVER)
    out = tmp_path / "killed"
    run = out / "scratch" / "lambert" / "seed0"
    args = QUICK_TRAIN + ["--out", str(out)]

    # 1. update 1 logged, no checkpoint yet: the resume starts over and must not log update 1 twice
    assert run_cli(["before-checkpoint", "1"] + args, driver).returncode == -signal.SIGKILL
    assert not (run / "checkpoint.pt").exists() and [r["update"] for r in read_log(run)] == ["1"]
    # 2. mid-update 3 (its 3rd of 4 minibatches): Adam has stepped, the checkpoint is still update 2's
    assert run_cli(["mid-update", "11"] + args, driver).returncode == -signal.SIGKILL
    assert load_checkpoint(run / "checkpoint.pt")["update"] == 2 and len(read_log(run)) == 2
    # 3. half-way through writing update 4's checkpoint: update 3's stays whole, a temp file is left
    assert run_cli(["mid-write", "4"] + args, driver).returncode == -signal.SIGKILL
    assert load_checkpoint(run / "checkpoint.pt")["update"] == 3 and len(read_log(run)) == 4
    assert [p.name for p in run.glob(".checkpoint.pt.tmp-*")] and (run / "train.pid").exists()
    # 4. a plain re-run of the same command finishes it: the OS released the killed train's lock
    resumed = run_cli(args)
    assert resumed.returncode == 0, resumed.stderr
    assert {p.name for p in run.iterdir()} == RUN_FILES  # the killed train's holder file and temp file gone

    assert reference.wait(timeout=120) == 0, (tmp_path / "reference.err").read_text()
    expected = load_checkpoint(tmp_path / "reference" / "scratch" / "lambert" / "seed0" / "checkpoint.pt")
    final = load_checkpoint(run / "checkpoint.pt")
    assert final["update"] == UPDATES and final["complete"]
    for part in ("agent", "optimizer", "rng", "mask_rng", "collector"):
        assert_same(final[part], expected[part], part)
    rows, expected_rows = read_log(run), read_log(tmp_path / "reference" / "scratch" / "lambert" / "seed0")
    assert [r["update"] for r in rows] == [str(u) for u in range(1, UPDATES + 1)]
    timing = ("fps", "wall_s", "rollout_s", "update_s")
    assert [{k: v for k, v in r.items() if k not in timing} for r in rows] == \
           [{k: v for k, v in r.items() if k not in timing} for r in expected_rows]


def poisoned_minibatch_loss(monkeypatch, term: str, value: float) -> dict:
    """From update 2 on (minibatch 5: the quick preset has 4 per update), `term` is `value`; returns what it saw."""
    seen, real = {"calls": 0}, PPOUpdate.minibatch_loss

    def minibatch_loss(self, mb):
        seen["calls"] += 1
        loss, terms = real(self, mb)
        if seen["calls"] == 5:
            seen["checkpoint"] = Path(seen["run"], "checkpoint.pt").read_bytes()  # update 1's, the last good one
            seen["weights"] = [p.detach().clone() for p in self.agent.parameters()]
            seen["agent"] = self.agent
        if seen["calls"] >= 5:
            terms[term] = terms[term] * value
            loss = loss + terms[term]
        return loss, terms

    monkeypatch.setattr(PPOUpdate, "minibatch_loss", minibatch_loss)
    return seen


@pytest.mark.parametrize("model, term, value, message", [
    ("cnn-gru", "value_loss", float("nan"), "value_loss is nan at update 2"),
    ("lambert", "loss_mask", float("inf"), "loss_mask is inf at update 2"),
])
def test_a_non_finite_loss_stops_the_run_naming_update_and_term_and_keeps_the_last_checkpoint(
        model, term, value, message, tmp_path, monkeypatch, capsys):
    run = tmp_path / "scratch" / model / "seed0"
    seen = poisoned_minibatch_loss(monkeypatch, term, value)
    seen["run"] = run
    args = ["train", "--setting", "scratch", "--model", model, "--preset", "quick", "--out", str(tmp_path)]
    assert main(args) == 1
    err = capsys.readouterr().err.strip().splitlines()[-1]  # tqdm's bar shares stderr
    assert err == f"lambert-tutorial train: error: {message}; the last good checkpoint {run / 'checkpoint.pt'} is kept"
    assert (run / "checkpoint.pt").read_bytes() == seen["checkpoint"]
    assert all(torch.equal(p, q) for p, q in zip(seen["agent"].parameters(), seen["weights"]))  # no step taken
    assert {p.name for p in run.iterdir()} == RUN_FILES and [r["update"] for r in read_log(run)] == ["1"]
    monkeypatch.undo()  # the fault was in memory only: the run resumes from update 1's checkpoint
    assert main(args) == 0 and [r["update"] for r in read_log(run)] == ["1", "2"]


def test_checkpoints_hold_only_tensors_and_plain_values_and_config_is_json(finished):
    run = finished / "scratch" / "cnn-gru" / "seed0"
    state = torch.load(run / "checkpoint.pt", weights_only=True)

    def plain(value) -> bool:
        if isinstance(value, dict):
            return all(isinstance(k, (str, int)) and plain(v) for k, v in value.items())
        if isinstance(value, (list, tuple)):
            return all(plain(v) for v in value)
        return value is None or isinstance(value, (torch.Tensor, bool, int, float, str))

    assert plain(state) and {"agent", "optimizer", "rng", "mask_rng", "collector", "threads", "torch"} <= state.keys()
    assert isinstance(state["mask_rng"], torch.Tensor) and isinstance(state["rng"]["torch"], torch.Tensor)


@pytest.mark.parametrize("spoil, message", [
    (lambda path: torch.save({"agent": {}, "payload": shutil.Error()}, path), "refused for safety"),
    (lambda path: path.write_bytes(path.read_bytes()[:1000]), "damaged (truncated or corrupt); delete it"),
])
def test_an_unsafe_or_truncated_checkpoint_is_refused_naming_the_file(spoil, message, finished, tmp_path, capsys):
    out, run = copy_of(finished, tmp_path)
    spoil(run / "checkpoint.pt")
    before = files_of(out)
    err = refused(train_args(out), capsys)
    assert message in err and str(run / "checkpoint.pt") in err
    assert files_of(out) == before


@pytest.mark.parametrize("move_to, option, fields", [
    ("scratch/lambert/seed0", ["--model", "lambert"], ["model.name"]),
    ("transfer/cnn-gru/seed0", ["--setting", "transfer"], ["setting"]),
    ("scratch/cnn-gru/seed1", ["--seed", "1"], ["seed"]),
    (None, ["--preset", "small"], ["preset", "rollout.n_envs"]),
])
def test_a_run_directory_of_another_config_is_refused_naming_the_fields(move_to, option, fields, finished, tmp_path,
                                                                       capsys):
    out, run = copy_of(finished, tmp_path)
    if move_to:  # e.g. a directory renamed by hand: its path and its config.json disagree
        shutil.move(run, out / move_to)
        run = out / move_to
    before = files_of(out)
    err = refused(train_args(out, *option), capsys)
    assert f"{run} holds a run with a different config" in err and "total_steps" not in err
    assert all(field in err for field in fields), err
    assert files_of(out) == before


def test_a_resume_with_another_thread_count_says_it_is_not_bit_identical(finished, tmp_path, capsys):
    out, run = copy_of(finished, tmp_path)
    saved = load_checkpoint(run / "checkpoint.pt")["threads"]
    threads = torch.get_num_threads()
    torch.set_num_threads(saved + 1)
    try:
        assert main(train_args(out)) == 0
    finally:
        torch.set_num_threads(threads)
    err = capsys.readouterr().err
    assert f"trained with {saved} torch threads and resumes with {saved + 1}" in err
    assert f"OMP_NUM_THREADS={saved}" in err


def test_a_log_written_before_return_std_and_grad_norm_resumes_and_gains_them(finished, tmp_path):
    out, run = copy_of(finished, tmp_path)
    old_rows = [{k: v for k, v in r.items() if k not in ("return_std", "grad_norm")} for r in read_log(run)]
    with open(run / "log.csv", "w", newline="") as f:  # as an older version wrote it
        writer = csv.DictWriter(f, list(old_rows[0]))
        writer.writeheader()
        writer.writerows(old_rows)
    assert main(train_args(out)) == 0
    rows = read_log(run)
    assert [{k: v for k, v in r.items() if k not in ("return_std", "grad_norm")} for r in rows[:2]] == old_rows
    assert [(r["return_std"], r["grad_norm"]) for r in rows[:2]] == [("", ""), ("", "")]
    assert float(rows[2]["grad_norm"]) > 0 and float(rows[2]["return_std"]) >= 0


def test_a_resume_under_another_torch_version_says_it_is_not_bit_identical(finished, tmp_path, capsys):
    out, run = copy_of(finished, tmp_path)
    state = load_checkpoint(run / "checkpoint.pt")
    assert state["torch"] == torch.__version__  # recorded by the train that wrote it
    save_checkpoint(run / "checkpoint.pt", {**state, "torch": "2.4.0"})  # as if trained under another release
    assert main(train_args(out)) == 0
    err = capsys.readouterr().err
    assert f"trained with torch 2.4.0 and resumes with torch {torch.__version__}" in err
    assert "not bit-identically (resume with torch 2.4.0 for that)" in err
    assert "torch threads" not in err  # the thread count is the same


@pytest.mark.parametrize("args, message", [
    (TRAIN + ["--seed", "-1"], "seed must be an integer from 0 to 2**32 - 1 (numpy's seed range), got -1"),
    (TRAIN + ["--seed", str(2**32)], f"got {2**32}"),
    (TRAIN + ["--env", "MiniGrid-Empty-5x5-v0"],
     "MiniGrid-Empty-5x5-v0 cannot be tokenized (unknown word 'goal' in mission 'get to the green goal square')"),
    (["reproduce", "--preset", "quick", "--seeds", "-2", "--out", "{out}"], "got -2"),
    (TRAIN + ["--set", "ppo.lr=fast"], "--set ppo.lr=fast: not a valid float"),
    (TRAIN + ["--set", "ppo.speed=1"], "--set ppo.speed: unknown field 'speed'; PPOConfig has clip_eps,"),
    (TRAIN + ["--set", "optimizer.lr=1"], "--set optimizer.lr: 'optimizer' is not a config section"),
    (TRAIN + ["--set", "ppo.lr"], "expected section.field=value"),
    (TRAIN + ["--set", "ppo.grad_clip=both"], "unknown ppo.grad_clip 'both'; choose joint, ppo"),
    (TRAIN + ["--set", "probe.every=-1"], "probe.every must be 0 or more, got -1"),
    (TRAIN + ["--set", "envs.max_steps=0"], "envs.max_steps must be 1 or more (or none, each task's own), got 0"),
    (TRAIN + ["--set", "envs.max_steps=soon"], "--set envs.max_steps=soon: not a valid"),
    (TRAIN + ["--set", "grounding.recovery_observations=0"],
     "grounding.recovery_observations must be 1 or more, got 0"),
    pytest.param(TRAIN + ["--device", "cuda"], "device 'cuda' requested but torch sees no CUDA GPU",
                 marks=pytest.mark.skipif(torch.cuda.is_available(), reason="a GPU is present")),
])
def test_values_only_train_can_check_are_refused_before_anything_is_written(args, message, tmp_path, capsys):
    out = tmp_path / "out"
    err = refused([a.replace("{out}", str(out)) for a in args], capsys)
    assert message in err and not out.exists()


def test_transfer_needs_its_finished_multitask_checkpoint(tmp_path, capsys):
    args = ["train", "--setting", "transfer", "--model", "cnn-gru", "--preset", "quick", "--out", str(tmp_path)]
    source = tmp_path / "multitask" / "cnn-gru" / "seed0" / "checkpoint.pt"
    assert f"transfer needs the multitask run's checkpoint {source}, which does not exist" in refused(args, capsys)
    assert list(tmp_path.iterdir()) == []
    save_checkpoint(source, {"complete": False, "step": 64})
    before = files_of(tmp_path)
    assert f"the multitask run {source.parent} is not finished (step 64); resume it first" in refused(args, capsys)
    assert files_of(tmp_path) == before


def test_one_seed_gives_lambert_and_wo_ml_the_same_network_and_first_rollout(tmp_path):
    """Why claims pair lamBERT with w/o ML by seed: the two start alike and part at their first update."""
    from lambert_tutorial.runs.directory import RunDir
    from lambert_tutorial.runs.train import build
    from lambert_tutorial.runtime import seed_everything
    from lambert_tutorial.tokenizer import Tokenizer

    starts, rows = {}, {}
    for model in ("lambert", "lambert-noml"):
        cfg = quick("scratch", model, seed=3)
        cfg.rollout.n_steps, cfg.total_steps = 64, 4 * 64  # one update, long enough for episodes to end in it
        training = build(cfg, RunDir(tmp_path / "built" / model), Tokenizer(), torch.device("cpu"),
                         seed_everything(cfg.seed))
        starts[model] = training.agent.state_dict()
        rows[model] = read_log(train(cfg, tmp_path / "trained"))[0]
    lambert, noml = starts["lambert"], starts["lambert-noml"]
    assert lambert.keys() == noml.keys() and all(torch.equal(lambert[k], noml[k]) for k in noml)
    rollout = ("return_mean", "return_std", "episodes")
    assert float(rows["lambert"]["episodes"]) > 0
    assert [rows["lambert"][c] for c in rollout] == [rows["lambert-noml"][c] for c in rollout]
    assert rows["lambert"]["loss_ppo"] != rows["lambert-noml"]["loss_ppo"]  # the update is where they part


def test_piped_training_prints_a_plain_line_per_update_with_its_health(tmp_path, capsys):
    assert main(["train", "--setting", "scratch", "--model", "lambert", "--preset", "quick", "--out", str(tmp_path)]) == 0
    lines = [line for line in capsys.readouterr().err.splitlines() if line.startswith("scratch/lambert/seed0 update")]
    assert len(lines) == 2 and "\r" not in "".join(lines)  # no bar frames: stderr is not a terminal here
    assert lines[0].startswith("scratch/lambert/seed0 update 1/2 step 64 fps ") and " ent " in lines[0]
    assert " kl " in lines[0] and lines[0].endswith("gap -") and not lines[1].endswith("gap -")  # probed at update 2


def test_a_collapse_is_announced_once_when_it_happens(capsys):
    from types import SimpleNamespace

    from lambert_tutorial.runs.train import ProgressSink

    cfg = quick()
    sink = ProgressSink(SimpleNamespace(cfg=cfg, total_updates=3, step=0), enabled=False)
    healthy = {"update": 1, "step": 64, "fps": 100.0, "return_mean": 0.1, "pi_spread": 0.3, "value_spread": 0.2}
    flat = {**healthy, "pi_spread": 0.0, "value_spread": 0.0}
    for row in (healthy, {**flat, "update": 2}, {**flat, "update": 3}):
        sink.write(row)
    warnings = [line for line in capsys.readouterr().err.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 1 and "update 2: the network has collapsed" in warnings[0]
