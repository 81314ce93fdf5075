"""Training runs (Algorithm 1 end to end) and their directories; resume, transfer, the reading probe."""

from __future__ import annotations

import itertools
import json
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from lambert_tutorial.agents import VARIANTS, make_agent
from lambert_tutorial.config import GRAD_CLIPS, TIME_LIMITS, VALUE_HEADS, ExperimentConfig, from_dict, to_dict
from lambert_tutorial.envs import Episode, make_env, make_vector_env, task_name
from lambert_tutorial.evaluate import reading_probe
from lambert_tutorial.health import HEALTH_COLUMNS, representation_health
from lambert_tutorial.ppo import PPOUpdate
from lambert_tutorial.rng_state import capture_rng, restore_rng
from lambert_tutorial.rollout import RolloutCollector
from lambert_tutorial.runlock import RunError, RunLock
from lambert_tutorial.runlog import (
    CHECKPOINT_NAME, HISTORY_NAME, WEIGHTS_NAME, RunLog, config_differences, load_checkpoint, read_config, save_checkpoint,
    write_config, write_json,
)
from lambert_tutorial.runtime import (machine, resolve_device, resolve_precision, seed_everything,
                                     subnormals_flushed, use_env_processes)
from lambert_tutorial.tensorboard_log import TensorBoardLog, require_tensorboard
from lambert_tutorial.tokenizer import Tokenizer

BASE_COLUMNS = ("update", "step", "return_mean", "return_std", "episodes", "fps", "wall_s", "rollout_s", "update_s",
                "loss_ppo", "loss_mask", "entropy", "value_loss", "approx_kl", "clip_frac", "grad_norm")


def run_dir(out: Path, setting: str, model: str, seed: int) -> Path:
    """DIR/<setting>/<model>/seed<S>, the contract's layout."""
    return Path(out) / setting / model / f"seed{seed}"


def log_columns(cfg: ExperimentConfig) -> list[str]:
    """BASE_COLUMNS, then per task: the training return, and the reading probe's true and counterfactual returns."""
    per_task = ("return_mean", "eval_return", "cf_return")
    return list(BASE_COLUMNS) + list(HEALTH_COLUMNS) + [f"{c}/{task_name(e)}" for c in per_task for e in cfg.env_ids]


def episode_stats(episodes: list[Episode], env_ids: tuple[str, ...]) -> dict[str, float]:
    """Mean return of the update's finished episodes per task, and overall the mean of the task means; the std of
    the returns over every episode."""
    row: dict[str, float] = {"episodes": len(episodes)}
    if episodes:
        row["return_std"] = float(np.std([e.ret for e in episodes]))
    task_means = []
    for task, env_id in enumerate(env_ids):
        returns = [e.ret for e in episodes if e.task == task]
        if returns:
            row[f"return_mean/{task_name(env_id)}"] = float(np.mean(returns))
            task_means.append(row[f"return_mean/{task_name(env_id)}"])
    if len(task_means) == len(env_ids):  # each task weighs the same, as each gives the same number of samples
        row["return_mean"] = float(np.mean(task_means))
    return row


def transfer_source(cfg: ExperimentConfig, out: Path) -> Path:
    """The final multitask checkpoint of the same model and seed; RunError naming the path if it is missing."""
    source_run = run_dir(out, "multitask", cfg.model.name, cfg.seed)
    source = source_run / CHECKPOINT_NAME
    if not source.exists() and (source_run / WEIGHTS_NAME).exists():
        source = source_run / WEIGHTS_NAME  # a shipped run: its final weights
    if not source.exists():
        raise RunError(f"transfer needs the multitask run's checkpoint {source}, which does not exist; train "
                       f"--setting multitask --model {cfg.model.name} --seed {cfg.seed} first")
    state = load_checkpoint(source)
    if not state["complete"]:
        raise RunError(f"the multitask run {source.parent} is not finished (step {state['step']}); resume it first")
    return source


# a resumed run may be lengthened, moved to another device or precision, or step its envs in or out of subprocesses
RESUMABLE_CHANGES = ("total_steps", "device", "precision", "rollout.env_processes")


def check_resumable(run: Path, cfg: ExperimentConfig) -> None:
    """A run directory holding another config is refused, naming the differing fields."""
    saved = to_dict(from_dict(read_config(run)))  # a field newer than the run's config.json takes its default
    differences = [d for d in config_differences(saved, to_dict(cfg)) if d not in RESUMABLE_CHANGES]
    if differences:
        raise RunError(f"{run} holds a run with a different config ({', '.join(differences)}); "
                       "use another --out or delete that directory")


def env_missions(env_id: str) -> list[str]:
    """Every mission an environment can give, from its MiniGrid mission space."""
    env = make_env(env_id)
    space = env.unwrapped.observation_space["mission"]
    env.close()
    return [space.mission_func(*p) for p in itertools.product(*(space.ordered_placeholders or []))]


def check_config(cfg: ExperimentConfig, tokenizer: Tokenizer) -> None:
    """Refuse, before anything is written, values that would otherwise fail mid-run: ValueError naming them."""
    if not 0 <= cfg.seed < 2**32:
        raise ValueError(f"seed must be an integer from 0 to 2**32 - 1 (numpy's seed range), got {cfg.seed}")
    use_env_processes(cfg.rollout.env_processes)  # these two name a bad choice
    if cfg.ppo.grad_clip not in GRAD_CLIPS:
        raise ValueError(f"unknown ppo.grad_clip {cfg.ppo.grad_clip!r}; choose {', '.join(GRAD_CLIPS)}")
    if cfg.transfer_value_head not in VALUE_HEADS:
        raise ValueError(f"unknown transfer_value_head {cfg.transfer_value_head!r}; choose {', '.join(VALUE_HEADS)}")
    if cfg.ppo.time_limit not in TIME_LIMITS:
        raise ValueError(f"unknown ppo.time_limit {cfg.ppo.time_limit!r}; choose {', '.join(TIME_LIMITS)}")
    for name, value in (("ppo.warmup_steps", cfg.ppo.warmup_steps), ("probe.every", cfg.probe.every),
                        ("probe.episodes", cfg.probe.episodes)):
        if value < 0:
            raise ValueError(f"{name} must be 0 or more, got {value}")
    resolve_precision(cfg.precision, torch.device("cpu"), cfg.model.name)
    for env_id in cfg.env_ids:
        for mission in env_missions(env_id):
            try:
                tokenizer.word_ids(mission)
            except ValueError as e:
                raise ValueError(f"{env_id} cannot be tokenized ({e}); the vocabulary holds the words of "
                                 "GoToObject, GoToDoor and Fetch missions") from None


def prepare(cfg: ExperimentConfig, out: Path, run: Path) -> tuple[bool, Path | None]:
    """Whether the run resumes, and a new transfer run's source; RunError for a run that cannot start."""
    resuming = (run / CHECKPOINT_NAME).exists()
    if resuming or (run / WEIGHTS_NAME).exists():
        check_resumable(run, cfg)
    source = transfer_source(cfg, out) if cfg.setting == "transfer" and not resuming else None
    return resuming, source


class History:
    """RUN/history.json: one entry per stretch of training (a run may resume on another machine), kept current."""

    def __init__(self, run: Path, step: int, device: str, command: str, subnormals_flushed: bool):
        self.path = run / HISTORY_NAME
        self.stretches = json.loads(self.path.read_text())["stretches"] if self.path.exists() else []
        self.entry = {**machine(), "device": device, "command": command, "subnormals_flushed": subnormals_flushed,
                      "started": time.strftime("%Y-%m-%d %H:%M:%S %Z"), "from_step": step, "to_step": step,
                      "wall_s": 0.0}

    def update(self, step: int, seconds: float) -> None:
        if not self.stretches or self.stretches[-1] is not self.entry:
            self.stretches.append(self.entry)
        self.entry["to_step"], self.entry["wall_s"] = step, self.entry["wall_s"] + seconds
        write_json(self.path, {"stretches": self.stretches})


def run_state(update: PPOUpdate, collector: RolloutCollector) -> dict:
    """What a resumed run needs to continue bit for bit: weights, Adam, every RNG, the envs mid-episode."""
    return {"agent": update.agent.state_dict(), "optimizer": update.optimizer.state_dict(),
            "rng": capture_rng(), "mask_rng": update.generator.get_state(), "collector": collector.state(),
            "threads": torch.get_num_threads(), "torch": str(torch.__version__)}  # str: loads under weights_only


def restore_run_state(state: dict, update: PPOUpdate, collector: RolloutCollector) -> None:
    """Inverse of run_state."""
    update.agent.load_state_dict(state["agent"])
    update.optimizer.load_state_dict(state["optimizer"])
    restore_rng(state["rng"])
    update.generator.set_state(state["mask_rng"])
    collector.restore(state["collector"])
    note_what_differs(state)


def note_what_differs(state: dict) -> None:
    """Say so when a resume cannot be bit-identical: another thread count or torch version than the checkpoint's."""
    checks = (("threads", torch.get_num_threads(), "{} torch threads", "set OMP_NUM_THREADS={}"),  # sums split
              ("torch", str(torch.__version__), "torch {}", "resume with torch {}"))  # kernels, RNG streams
    for key, now, what, remedy in checks:
        saved = state.get(key)  # absent in checkpoints of older versions
        if saved is not None and saved != now:
            print(f"note: this run was trained with {what.format(saved)} and resumes with {what.format(now)}; it "
                  f"continues correctly but not bit-identically ({remedy.format(saved)} for that)", file=sys.stderr)


def train(cfg: ExperimentConfig, out: Path, progress: bool = True,
          on_update: Callable[[dict], None] | None = None, command: str | None = None,
          tensorboard: bool = False) -> Path:
    """Train one run to `cfg.total_steps`, resuming from its checkpoint; returns the run directory.

    `command`: what started it, for history.json (default: this function with the run's setting, model, seed).
    `tensorboard`: also write log.csv's scalars to RUN/tensorboard/ (needs the tensorboard package).
    """
    run = run_dir(out, cfg.setting, cfg.model.name, cfg.seed)
    ckpt_path = run / CHECKPOINT_NAME
    tokenizer = Tokenizer()
    check_config(cfg, tokenizer)  # bad values are refused before anything is written
    if tensorboard:
        require_tensorboard()
    device = resolve_device(cfg.device)
    generator = seed_everything(cfg.seed)
    prepare(cfg, out, run)
    with RunLock(run), subnormals_flushed() as flushed:  # flushed: faster, same learning (runtime.py)
        resuming, source = prepare(cfg, out, run)  # again: another train may have written here before we locked
        state = load_checkpoint(ckpt_path) if resuming else None
        total_updates = math.ceil(cfg.total_steps / cfg.steps_per_update)  # whole updates only
        shipped = None if resuming or not (run / WEIGHTS_NAME).exists() else load_checkpoint(run / WEIGHTS_NAME)
        if (state or shipped) is not None and (state or shipped)["update"] >= total_updates:
            done = state or shipped
            print(f"{run}: complete ({done['update']} updates, {done['step']:,} steps); nothing to do")
            return run
        if shipped is not None:
            raise RunError(f"{run} holds the final weights of a finished run ({shipped['step']:,} steps) but not "
                           "its optimizer and RNG state, so it cannot be lengthened; train it anew elsewhere")

        # --- build ---
        agent = make_agent(cfg.model, tokenizer).to(device)
        precision = resolve_precision(cfg.precision, device, cfg.model.name)
        update = PPOUpdate(agent, tokenizer, VARIANTS[cfg.model.name], cfg.ppo, cfg.mask, generator, precision)
        envs = make_vector_env(cfg.env_ids, cfg.rollout.n_envs, use_env_processes(cfg.rollout.env_processes))
        collector = RolloutCollector(envs, tokenizer, agent, device, precision)
        log = RunLog(run / "log.csv", log_columns(cfg))

        # --- start or resume ---
        if state is not None:
            restore_run_state(state, update, collector)
            n_updates, wall_s = state["update"], state["wall_s"]
        else:
            if source is not None:  # transfer: the multitask weights, a fresh optimizer for the new task
                agent.load_state_dict(load_checkpoint(source)["agent"])
                if cfg.transfer_value_head == "reset":
                    agent.heads.reset_critic()
            collector.reset(cfg.seed)
            n_updates, wall_s = 0, 0.0
        log.truncate(n_updates)  # rows logged after the last checkpoint (or before the first) are redone
        board = TensorBoardLog(run, resumed_at=n_updates * cfg.steps_per_update) if tensorboard else None
        write_config(run, to_dict(cfg))  # a resumed run records its new total_steps or device
        command = command or (f"lambert_tutorial.experiments.train({cfg.setting}, {cfg.model.name}, seed {cfg.seed}, "
                              f"preset {cfg.preset}, out {out})")
        # --- train ---
        history = History(run, n_updates * cfg.steps_per_update, str(device), command, flushed)
        bar = tqdm(total=total_updates * cfg.steps_per_update, initial=n_updates * cfg.steps_per_update,
                   unit="step", disable=not progress, desc=f"{cfg.setting}/{cfg.model.name}/seed{cfg.seed}",
                   dynamic_ncols=True)
        try:
            while n_updates < total_updates:
                start = time.perf_counter()
                rollout, episodes = collector.collect(cfg.rollout.n_steps)
                rollout_s = time.perf_counter() - start
                health = representation_health(agent, tokenizer, rollout.input_ids)  # of pi_old, which acted
                try:
                    terms = update(rollout, device)
                except FloatingPointError as e:  # raised before anything is written: the last checkpoint stays
                    raise FloatingPointError(f"{e} at update {n_updates + 1}; the last good checkpoint "
                                             f"{ckpt_path} is kept") from None
                elapsed = time.perf_counter() - start
                n_updates += 1
                wall_s += elapsed
                row = {"update": n_updates, "step": n_updates * cfg.steps_per_update,
                       "fps": cfg.steps_per_update / elapsed, "wall_s": wall_s,
                       "rollout_s": rollout_s, "update_s": elapsed - rollout_s,
                       **episode_stats(episodes, cfg.env_ids), **terms, **health}
                if cfg.probe.every and cfg.probe.episodes and n_updates % cfg.probe.every == 0:
                    row.update(reading_probe(cfg, agent, tokenizer, cfg.probe.episodes, device))
                log.append(row)
                if board is not None:
                    board.write(row)
                save_checkpoint(ckpt_path, {**run_state(update, collector), "update": n_updates, "step": row["step"],
                                            "complete": n_updates >= total_updates, "wall_s": wall_s})
                history.update(row["step"], elapsed)
                bar.update(cfg.steps_per_update)
                bar.set_postfix(fps=f"{row['fps']:.0f}", ret=f"{row.get('return_mean', float('nan')):.2f}")
                if on_update is not None:
                    on_update(row)
        finally:
            bar.close()
            envs.close()
            if board is not None:
                board.close()
    return run

