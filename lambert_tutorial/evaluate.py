"""The episode probes: an agent played on fixed scenes under its true and counterfactual missions, the return per
verb phrase (paper Fig. 5) and per task, the chance level, and the health measures on one rollout."""

from __future__ import annotations

import functools
import math
from collections import defaultdict

import numpy as np
import torch
from tqdm.auto import tqdm

from lambert_tutorial.agents import MODELS
from lambert_tutorial.config import ExperimentConfig
from lambert_tutorial.envs import N_ACTIONS, Episode, EpisodeTracker, make_vector_env, task_name, verb_phrase
from lambert_tutorial.health import is_collapsed, ratio_floor, representation_health
from lambert_tutorial.intervals import interval
from lambert_tutorial.ppo import PPOUpdate
from lambert_tutorial.rollout import RolloutCollector
from lambert_tutorial.tokenizer import Tokenizer

EVAL_SEED_OFFSET = 10_000  # evaluation episodes are seeded apart from the training ones


def episode_plan(cfg: ExperimentConfig, episodes: int) -> tuple[int, int]:
    """(envs, episodes per env) that `play_episodes` uses for `episodes` asked: as many envs as the run trained
    with, at most `episodes`, a multiple of its tasks; whole episodes in each."""
    n_tasks = len(cfg.env_ids)
    n_envs = n_tasks * max(1, min(cfg.rollout.n_envs, episodes) // n_tasks)
    return n_envs, math.ceil(episodes / n_envs)


def play_episodes(cfg: ExperimentConfig, agent, tokenizer: Tokenizer, episodes: int, device,
                  counterfactual: bool = False, progress: bool = False) -> list[Episode]:
    """The first `ceil(episodes / n_envs)` episodes of each env, acting with the sampled policy as in training.

    The scenes depend only on the run's seed, so `counterfactual=True` plays the same scenes under missions that
    name another door or object of each (envs.CounterfactualMission).
    """
    n_envs, quota = episode_plan(cfg, episodes)
    envs = make_vector_env(cfg.env_ids, n_envs, counterfactual=counterfactual, max_steps=cfg.envs.max_steps)
    collector = RolloutCollector(envs, tokenizer, agent, device)
    collector.reset(cfg.seed + EVAL_SEED_OFFSET)
    per_env: dict[int, list[Episode]] = defaultdict(list)
    kind = "counterfactual" if counterfactual else "true mission"
    with tqdm(total=n_envs * quota, desc=f"evaluate, {kind}", unit="episode", disable=not progress, leave=False) as bar:
        while min((len(per_env[i]) for i in range(n_envs)), default=0) < quota:
            _, finished = collector.collect(32)
            for e in finished:
                if len(per_env[e.env]) < quota:
                    bar.update()
                per_env[e.env].append(e)
    envs.close()
    return [e for i in range(n_envs) for e in per_env[i][:quota]]  # equal episodes per env: no short-episode bias


@functools.lru_cache(maxsize=None)
def random_policy_return(env_id: str, episodes: int = 300, seed: int = EVAL_SEED_OFFSET) -> float:
    """Mean return of uniformly random actions on a task: the chance level the reward figures draw."""
    envs = make_vector_env([env_id], 16)
    tracker = EpisodeTracker(envs.num_envs)
    rng = np.random.default_rng(seed)
    obs, returns = envs.reset(seed), []
    while len(returns) < episodes:
        step = envs.step(rng.integers(0, N_ACTIONS, envs.num_envs))
        returns += [e.ret for e in tracker.update(step.rewards, step.terminated | step.truncated, obs["mission"],
                                                  envs.task_of)]
        obs = step.obs
    envs.close()
    return float(np.mean(returns[:episodes]))


def group_returns(episodes: list[Episode], env_ids: tuple[str, ...]) -> dict[str, dict[str, list[float]]]:
    """Returns grouped by verb phrase and by task."""
    groups: dict[str, dict[str, list[float]]] = {"per_phrase": defaultdict(list), "per_task": defaultdict(list)}
    for e in episodes:
        groups["per_phrase"][verb_phrase(e.mission)].append(e.ret)
        groups["per_task"][task_name(env_ids[e.task])].append(e.ret)
    return groups


def summarize(episodes: list[Episode], counterfactual: list[Episode], env_ids: tuple[str, ...]) -> dict:
    """Mean return per verb phrase and per task, beside it the counterfactual mean and the gap (the reading), each
    mean and gap with its 95% bootstrap interval over the episodes. The k-th episode of an env is the same scene
    under both missions (play_episodes), so the gap's interval resamples scenes: their paired differences."""
    true, false = group_returns(episodes, env_ids), group_returns(counterfactual, env_ids)
    result = {"episodes": len(episodes), "return_mean": float(np.mean([e.ret for e in episodes])),
              "counterfactual_mean": float(np.mean([e.ret for e in counterfactual]))}
    for level in ("per_phrase", "per_task"):
        result[level] = {}
        for key, returns in sorted(true[level].items()):
            cf_returns = false[level][key]  # the same scenes, in the same order
            mean, cf = float(np.mean(returns)), float(np.mean(cf_returns))
            gap_interval = interval(np.subtract(returns, cf_returns))
            result[level][key] = {"mean": mean, "interval": list(interval(returns)), "episodes": len(returns),
                                  "counterfactual": cf, "gap": mean - cf, "gap_interval": list(gap_interval)}
    return result


def health_on_a_rollout(cfg: ExperimentConfig, agent, tokenizer: Tokenizer, device) -> dict:
    """The training log's health measures (health.py) on one rollout of the run's envs at the evaluation seed, and
    whether they read as a collapse. Its actions are drawn from a fork of torch's RNG seeded apart, so the same
    model always gives the same figures and the caller's streams are untouched."""
    envs = make_vector_env(cfg.env_ids, cfg.rollout.n_envs, max_steps=cfg.envs.max_steps)
    collector = RolloutCollector(envs, tokenizer, agent, device)
    collector.reset(cfg.seed + EVAL_SEED_OFFSET)
    with torch.random.fork_rng():
        torch.manual_seed(cfg.seed + EVAL_SEED_OFFSET)
        rollout, _ = collector.collect(cfg.rollout.n_steps)
    envs.close()
    update = PPOUpdate(agent, tokenizer, MODELS[cfg.model.name].variant, cfg.ppo, cfg.mask,
                       torch.Generator().manual_seed(cfg.seed + EVAL_SEED_OFFSET))
    health = {**representation_health(agent, tokenizer, rollout.input_ids),
              **ratio_floor(agent, tokenizer, update.samples(rollout), cfg.ppo.clip_eps)}
    return {**health, "collapsed": is_collapsed(health)}


def reading_probe(cfg: ExperimentConfig, agent, tokenizer: Tokenizer, episodes: int, device) -> dict[str, float]:
    """Mean return per task under the true and under counterfactual missions, on fixed evaluation scenes.

    For the training log: its sampling RNG is a fork seeded apart, so the training streams (and resume) are
    untouched and every probe of a run plays the same scenes.
    """
    row = {}
    with torch.random.fork_rng(), torch.no_grad():
        torch.manual_seed(cfg.seed + EVAL_SEED_OFFSET)
        for prefix, counterfactual in (("eval_return", False), ("cf_return", True)):
            played = play_episodes(cfg, agent, tokenizer, episodes, device, counterfactual=counterfactual)
            for task, returns in group_returns(played, cfg.env_ids)["per_task"].items():
                row[f"{prefix}/{task}"] = float(np.mean(returns))
    return row
