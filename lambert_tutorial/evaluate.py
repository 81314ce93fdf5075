"""Reward per verb phrase of a trained run (paper Fig. 5), written to RUN_DIR/per_mission.json."""

from __future__ import annotations

import json
import math
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch

from lambert_tutorial.agents import make_agent
from lambert_tutorial.config import ExperimentConfig, from_dict
from lambert_tutorial.envs import Episode, make_vector_env, task_name, verb_phrase
from lambert_tutorial.rollout import RolloutCollector
from lambert_tutorial.runlog import load_checkpoint, read_config, write_json
from lambert_tutorial.runtime import resolve_device, seed_everything
from lambert_tutorial.tokenizer import Tokenizer

EVAL_SEED_OFFSET = 10_000  # evaluation episodes are seeded apart from the training ones


def load_run(run: Path, device: torch.device) -> tuple[ExperimentConfig, torch.nn.Module, Tokenizer]:
    """A run's config and its agent with the checkpoint's weights."""
    cfg = from_dict(read_config(run))
    tokenizer = Tokenizer()
    agent = make_agent(cfg.model, tokenizer).to(device)
    agent.load_state_dict(load_checkpoint(run / "checkpoint.pt")["agent"])
    return cfg, agent.eval(), tokenizer


def play_episodes(cfg: ExperimentConfig, agent, tokenizer: Tokenizer, episodes: int, device) -> list[Episode]:
    """The first `ceil(episodes / n_envs)` episodes of each env, acting with the sampled policy as in training."""
    n_tasks = len(cfg.env_ids)
    n_envs = n_tasks * max(1, min(cfg.rollout.n_envs, episodes) // n_tasks)
    quota = math.ceil(episodes / n_envs)
    envs = make_vector_env(cfg.env_ids, n_envs)
    collector = RolloutCollector(envs, tokenizer, agent, device)
    collector.reset(cfg.seed + EVAL_SEED_OFFSET)
    per_env: dict[int, list[Episode]] = defaultdict(list)
    while min((len(per_env[i]) for i in range(n_envs)), default=0) < quota:
        _, finished = collector.collect(32)
        for e in finished:
            per_env[e.env].append(e)
    envs.close()
    return [e for i in range(n_envs) for e in per_env[i][:quota]]  # equal episodes per env: no short-episode bias


def summarize(episodes: list[Episode], env_ids: tuple[str, ...]) -> dict:
    """Mean return per verb phrase and per task."""
    by_phrase, by_task = defaultdict(list), defaultdict(list)
    for e in episodes:
        by_phrase[verb_phrase(e.mission)].append(e.ret)
        by_task[task_name(env_ids[e.task])].append(e.ret)
    stats = lambda groups: {k: {"mean": float(np.mean(v)), "episodes": len(v)} for k, v in sorted(groups.items())}
    return {"episodes": len(episodes), "return_mean": float(np.mean([e.ret for e in episodes])),
            "per_phrase": stats(by_phrase), "per_task": stats(by_task)}


def evaluate(run: Path, episodes: int, device: str = "auto") -> dict:
    """Play `episodes` episodes with the run's final model; write and return per_mission.json's content."""
    run = Path(run)
    dev = resolve_device(device)
    cfg, agent, tokenizer = load_run(run, dev)
    seed_everything(cfg.seed + EVAL_SEED_OFFSET)
    with torch.inference_mode():
        result = summarize(play_episodes(cfg, agent, tokenizer, episodes, dev), cfg.env_ids)
    result["policy"] = "sampled from pi(.|o), as when acting in training"
    write_json(run / "per_mission.json", result)
    return result
