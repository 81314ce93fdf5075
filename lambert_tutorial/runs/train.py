"""Training one run (Algorithm 1 end to end): build it, start or resume it, and loop over updates, each update's
row going to the run's sinks (log.csv, checkpoint, history, TensorBoard, progress bar, a callback)."""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from lambert_tutorial.agents import MODELS, make_agent, spec_of
from lambert_tutorial.config import GRAD_CLIPS, TIME_LIMITS, VALUE_HEADS, ExperimentConfig, to_dict
from lambert_tutorial.envs import Episode, env_missions, make_vector_env, task_name
from lambert_tutorial.evaluate import reading_probe
from lambert_tutorial.health import HEALTH_COLUMNS, is_collapsed, representation_health
from lambert_tutorial.masking import MASK_PARTS
from lambert_tutorial.ppo import PPOUpdate
from lambert_tutorial.rollout import RolloutCollector
from lambert_tutorial.runs.directory import RunDir, config_differences
from lambert_tutorial.runs.files import load_checkpoint, save_checkpoint
from lambert_tutorial.runs.history import History
from lambert_tutorial.runs.lock import RunError, RunLock
from lambert_tutorial.runs.log import RunLog
from lambert_tutorial.runs.rng_state import capture_rng, restore_rng
from lambert_tutorial.runs.tensorboard_log import TensorBoardLog, require_tensorboard
from lambert_tutorial.runtime import (resolve_device, resolve_precision, seed_everything, subnormals_flushed,
                                      use_env_processes)
from lambert_tutorial.tokenizer import Tokenizer

BASE_COLUMNS = ("update", "step", "return_mean", "return_std", "episodes", "fps", "wall_s", "rollout_s", "update_s",
                "loss_ppo", "loss_mask", *(f"loss_mask_{part}" for part in MASK_PARTS), "entropy", "value_loss",
                "approx_kl", "clip_frac", "grad_norm")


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
    source_run = RunDir.of(out, "multitask", cfg.model.name, cfg.seed)
    source = source_run.checkpoint
    if not source.exists() and source_run.weights.exists():
        source = source_run.weights  # a shipped run: its final weights
    if not source.exists():
        raise RunError(f"transfer needs the multitask run's checkpoint {source}, which does not exist; train "
                       f"--setting multitask --model {cfg.model.name} --seed {cfg.seed} first")
    state = load_checkpoint(source)
    if not state["complete"]:
        raise RunError(f"the multitask run {source.parent} is not finished (step {state['step']}); resume it first")
    return source


# a resumed run may be lengthened, moved to another device or precision, or step its envs in or out of subprocesses
RESUMABLE_CHANGES = ("total_steps", "device", "precision", "rollout.env_processes")


def check_resumable(run: RunDir, cfg: ExperimentConfig) -> None:
    """A run directory holding another config is refused, naming the differing fields."""
    saved = to_dict(run.config())  # a field newer than the run's config.json takes its default
    differences = [d for d in config_differences(saved, to_dict(cfg)) if d not in RESUMABLE_CHANGES]
    if differences:
        raise RunError(f"{run.path} holds a run with a different config ({', '.join(differences)}); "
                       "use another --out or delete that directory")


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
    for name, value in (("grounding.sensitivity_observations", cfg.grounding.sensitivity_observations),
                        ("grounding.recovery_observations", cfg.grounding.recovery_observations),
                        ("grounding.attention_observations", cfg.grounding.attention_observations)):
        if value < 1:
            raise ValueError(f"{name} must be 1 or more, got {value}")
    if cfg.envs.max_steps is not None and cfg.envs.max_steps < 1:
        raise ValueError(f"envs.max_steps must be 1 or more (or none, each task's own), got {cfg.envs.max_steps}")
    resolve_precision(cfg.precision, torch.device("cpu"), spec_of(cfg.model.name).has_attention)
    for env_id in cfg.env_ids:
        for mission in env_missions(env_id):
            try:
                tokenizer.word_ids(mission)
            except ValueError as e:
                raise ValueError(f"{env_id} cannot be tokenized ({e}); the vocabulary holds the words of "
                                 "GoToObject, GoToDoor and Fetch missions") from None


def prepare(cfg: ExperimentConfig, out: Path, run: RunDir) -> tuple[bool, Path | None]:
    """Whether the run resumes, and a new transfer run's source; RunError for a run that cannot start."""
    resuming = run.checkpoint.exists()
    if resuming or run.weights.exists():
        check_resumable(run, cfg)
    elif run.per_mission_file.exists():  # never train anew over an evaluated result
        raise RunError(f"{run.path} is a finished, evaluated run that keeps no weights (the tuning protocol drops "
                       "them where no run starts from them); there is nothing to train, and nothing to resume from")
    source = transfer_source(cfg, out) if cfg.setting == "transfer" and not resuming else None
    return resuming, source


def shipped_by_its_log(run: RunDir, cfg: ExperimentConfig) -> bool:
    """A finished run shipped by its files alone (no checkpoint, no weights: results/robustness, results/decisive):
    True, saying so, where its log reaches `cfg`'s budget; RunError where `cfg` asks for more, since nothing is
    left to resume from. Never trained anew over: the log is the result."""
    if run.checkpoint.exists() or run.weights.exists() or not run.is_run() or not run.curve_is_complete():
        return False
    logged = int(float(run.log_rows()[-1]["step"]))
    if logged < cfg.total_steps:
        raise RunError(f"{run.path} is a finished run shipped by its log alone ({logged:,} steps): it keeps no "
                       f"weights, so it cannot be lengthened to {cfg.total_steps:,}; train it anew elsewhere")
    print(f"{run.path}: complete as shipped, by its log ({logged:,} steps); nothing to do")
    return True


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


@dataclass
class Training:
    """A run built and ready to train: its agent, update, envs and log, and how far it has come."""

    cfg: ExperimentConfig
    run: RunDir
    tokenizer: Tokenizer
    device: torch.device
    agent: torch.nn.Module
    update: PPOUpdate
    collector: RolloutCollector
    log: RunLog
    n_updates: int = 0
    wall_s: float = 0.0
    last_update_s: float = 0.0  # the wall time of the latest update, rollout included

    @property
    def total_updates(self) -> int:
        return math.ceil(self.cfg.total_steps / self.cfg.steps_per_update)  # whole updates only

    @property
    def step(self) -> int:
        return self.n_updates * self.cfg.steps_per_update


def build(cfg: ExperimentConfig, run: RunDir, tokenizer: Tokenizer, device: torch.device,
          generator: torch.Generator) -> Training:
    """The agent, its PPO update, the envs and their collector, and the log, as the config says (nothing read
    from the run's checkpoint yet)."""
    agent = make_agent(cfg.model, tokenizer).to(device)
    precision = resolve_precision(cfg.precision, device, spec_of(cfg.model.name).has_attention)
    update = PPOUpdate(agent, tokenizer, MODELS[cfg.model.name].variant, cfg.ppo, cfg.mask, generator, precision)
    envs = make_vector_env(cfg.env_ids, cfg.rollout.n_envs, use_env_processes(cfg.rollout.env_processes),
                           max_steps=cfg.envs.max_steps)
    collector = RolloutCollector(envs, tokenizer, agent, device, precision)
    return Training(cfg, run, tokenizer, device, agent, update, collector, RunLog(run.log_file, log_columns(cfg)))


def start_or_resume(training: Training, state: dict | None, source: Path | None) -> None:
    """Resume from the checkpoint's `state`, or start: from the multitask weights (`source`, transfer; a fresh
    optimizer for the new task) or from the initialisation. Rows logged after the last checkpoint are redone."""
    cfg = training.cfg
    if state is not None:
        restore_run_state(state, training.update, training.collector)
        training.n_updates, training.wall_s = state["update"], state["wall_s"]
    else:
        if source is not None:
            training.agent.load_state_dict(load_checkpoint(source)["agent"])
            if cfg.transfer_value_head == "reset":
                training.agent.heads.reset_critic()
        training.collector.reset(cfg.seed)
    training.log.truncate(training.n_updates)


def train_one_update(training: Training) -> dict:
    """Algorithm 1's inner loop once: a rollout with pi_old, its health, the PPO update; the row it logs."""
    cfg, agent = training.cfg, training.agent
    start = time.perf_counter()
    rollout, episodes = training.collector.collect(cfg.rollout.n_steps)
    rollout_s = time.perf_counter() - start
    health = representation_health(agent, training.tokenizer, rollout.input_ids)  # of pi_old, which acted
    try:
        terms = training.update(rollout, training.device)
    except FloatingPointError as e:  # raised before anything is written: the last checkpoint stays
        raise FloatingPointError(f"{e} at update {training.n_updates + 1}; the last good checkpoint "
                                 f"{training.run.checkpoint} is kept") from None
    elapsed = time.perf_counter() - start
    training.n_updates += 1
    training.wall_s += elapsed
    training.last_update_s = elapsed
    row = {"update": training.n_updates, "step": training.step, "fps": cfg.steps_per_update / elapsed,
           "wall_s": training.wall_s, "rollout_s": rollout_s, "update_s": elapsed - rollout_s,
           **episode_stats(episodes, cfg.env_ids), **terms, **health}
    if cfg.probe.every and cfg.probe.episodes and training.n_updates % cfg.probe.every == 0:
        row.update(reading_probe(cfg, agent, training.tokenizer, cfg.probe.episodes, training.device))
    return row


class CheckpointSink:
    """checkpoint.pt after every update: what a resume needs, and whether the run is complete."""

    def __init__(self, training: Training):
        self.training = training

    def write(self, row: dict) -> None:
        t = self.training
        save_checkpoint(t.run.checkpoint, {**run_state(t.update, t.collector), "update": t.n_updates,
                                           "step": row["step"], "complete": t.n_updates >= t.total_updates,
                                           "wall_s": t.wall_s})


class HistorySink:
    """history.json, this stretch's steps and wall time."""

    def __init__(self, history: History, training: Training):
        self.history, self.training = history, training

    def write(self, row: dict) -> None:
        self.history.update(row["step"], self.training.last_update_s)


class ProgressSink:
    """What a user watches while a run trains: steps, fps, the return and the signs of trouble (entropy, approx_kl,
    the reading probe's latest gap), and a warning line when the network collapses. A tqdm bar on a terminal or in
    a notebook; piped to a file, one plain line per update instead of the bar's redrawn frames."""

    def __init__(self, training: Training, enabled: bool):
        cfg = training.cfg
        self.name = f"{cfg.setting}/{cfg.model.name}/seed{cfg.seed}"
        in_notebook = any(c.__module__ == "tqdm.notebook" for c in tqdm.__mro__)  # tqdm.auto draws a widget there
        self.plain = enabled and not in_notebook and not sys.stderr.isatty()
        self.bar = tqdm(total=training.total_updates * cfg.steps_per_update, initial=training.step, unit="step",
                        disable=not enabled or self.plain, desc=self.name, dynamic_ncols=True)
        self.steps, self.total_updates, self.gap = cfg.steps_per_update, training.total_updates, math.nan
        self.collapsed = False

    def write(self, row: dict) -> None:
        gaps = [row[k] - row[f"cf_return/{k.split('/', 1)[1]}"] for k in row
                if k.startswith("eval_return/") and not math.isnan(row.get(k, math.nan))]
        if gaps:
            self.gap = min(gaps)  # the task it reads least
        shown = {"fps": f"{row['fps']:.0f}", "ret": f"{row.get('return_mean', math.nan):.2f}",
                 "ent": f"{row.get('entropy', math.nan):.2f}", "kl": f"{row.get('approx_kl', math.nan):.3f}",
                 "gap": "-" if math.isnan(self.gap) else f"{self.gap:+.2f}"}
        if self.plain:
            print(f"{self.name} update {row['update']}/{self.total_updates} step {row['step']:,} "
                  + " ".join(f"{k} {v}" for k, v in shown.items()), file=sys.stderr, flush=True)
        else:
            self.bar.update(self.steps)
            self.bar.set_postfix(shown)
        collapsed = "pi_spread" in row and is_collapsed(row)
        if collapsed and not self.collapsed:  # once, when it happens
            self.bar.write(f"warning: {self.name} update {row['update']}: the network has collapsed, the same pi and V "
                           f"for every observation (pi_spread {row['pi_spread']:.1e}, value_spread "
                           f"{row['value_spread']:.1e}; health.py)", file=sys.stderr)
        self.collapsed = collapsed

    def close(self) -> None:
        self.bar.close()


class CallbackSink:
    """`on_update(row)`, a caller's own view of each update (e.g. a notebook's live plot)."""

    def __init__(self, on_update: Callable[[dict], None]):
        self.write = on_update


def train(cfg: ExperimentConfig, out: Path, progress: bool = True,
          on_update: Callable[[dict], None] | None = None, command: str | None = None,
          tensorboard: bool = False) -> Path:
    """Train one run to `cfg.total_steps`, resuming from its checkpoint; returns the run directory.

    `command`: what started it, for history.json (default: this function with the run's setting, model, seed).
    `tensorboard`: also write log.csv's scalars to RUN/tensorboard/ (needs the tensorboard package).
    """
    run = RunDir.of(out, cfg.setting, cfg.model.name, cfg.seed)
    tokenizer = Tokenizer()
    check_config(cfg, tokenizer)  # bad values are refused before anything is written
    if tensorboard:
        require_tensorboard()
    device = resolve_device(cfg.device)
    generator = seed_everything(cfg.seed)
    if shipped_by_its_log(run, cfg):  # before prepare: a shipped transfer needs no multitask weights any more
        return run.path
    resuming, _ = prepare(cfg, out, run)
    total_updates = math.ceil(cfg.total_steps / cfg.steps_per_update)
    shipped = None if resuming or not run.weights.exists() else load_checkpoint(run.weights)
    if shipped is not None and shipped["update"] >= total_updates:  # finished as shipped: not even a lock written
        print(f"{run.path}: complete ({shipped['update']} updates, {shipped['step']:,} steps); nothing to do")
        return run.path
    with RunLock(run), subnormals_flushed() as flushed:  # flushed: faster, same learning (runtime.py)
        resuming, source = prepare(cfg, out, run)  # again: another train may have written here before we locked
        state = load_checkpoint(run.checkpoint) if resuming else None
        shipped = None if resuming or not run.weights.exists() else load_checkpoint(run.weights)
        if (state or shipped) is not None and (state or shipped)["update"] >= total_updates:
            done = state or shipped
            print(f"{run.path}: complete ({done['update']} updates, {done['step']:,} steps); nothing to do")
            return run.path
        if shipped is not None:
            raise RunError(f"{run.path} holds the final weights of a finished run ({shipped['step']:,} steps) but "
                           "not its optimizer and RNG state, so it cannot be lengthened; train it anew elsewhere")
        training = build(cfg, run, tokenizer, device, generator)
        start_or_resume(training, state, source)
        run.write_config(to_dict(cfg))  # a resumed run records its new total_steps or device
        command = command or (f"lambert_tutorial.runs.train.train({cfg.setting}, {cfg.model.name}, seed {cfg.seed}, "
                              f"preset {cfg.preset}, out {out})")
        # the order of the sinks is the order of the files: a row is in log.csv before its checkpoint says so
        sinks = [training.log]
        if tensorboard:
            sinks.append(TensorBoardLog(run.path, resumed_at=training.step))
        sinks += [CheckpointSink(training), HistorySink(History(run, training.step, str(device), command, flushed), training),
                  ProgressSink(training, progress)]
        if on_update is not None:
            sinks.append(CallbackSink(on_update))
        try:
            while training.n_updates < training.total_updates:
                row = train_one_update(training)
                for sink in sinks:
                    sink.write(row)
        finally:
            for sink in sinks:
                if hasattr(sink, "close"):
                    sink.close()
            training.collector.envs.close()
    return run.path
