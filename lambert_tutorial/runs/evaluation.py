"""`evaluate`: a finished run's final agent played on fixed scenes, written to RUN/per_mission.json."""

from __future__ import annotations

import json
import math
from pathlib import Path

import torch

from lambert_tutorial.agents import MODELS
from lambert_tutorial.evaluate import EVAL_SEED_OFFSET, episode_plan, health_on_a_rollout, play_episodes, summarize
from lambert_tutorial.grounding import color_word_recovery, color_word_sensitivity
from lambert_tutorial.runs.directory import RunDir
from lambert_tutorial.runs.files import write_json
from lambert_tutorial.runs.lock import RunError
from lambert_tutorial.runtime import resolve_device, seed_everything, subnormals_flushed


SHIPPED_ROOT = Path(__file__).resolve().parents[2] / "results"  # a source checkout's shipped runs


def check_replace(target: Path, cfg, episodes: int, force: bool) -> None:
    """Refuse (RunError naming the file and the way out) to replace an evaluation of more episodes, or any
    evaluation this project ships under results/, unless `force`."""
    if force or not target.exists():
        return
    n_envs, quota = episode_plan(cfg, episodes)
    try:
        played_before = json.loads(target.read_text(encoding="utf-8")).get("episodes", 0)
    except (ValueError, AttributeError):  # not an evaluation: replace it only with --force
        played_before = math.inf
    shipped = target.resolve().is_relative_to(SHIPPED_ROOT)
    if shipped or played_before > n_envs * quota:
        why = "a shipped result" if shipped else f"an evaluation of {played_before:,} episodes" \
            if played_before < math.inf else "something that is not an evaluation"
        raise RunError(f"{target} holds {why}; this one would play {n_envs * quota:,}: pass --force to replace it, "
                       "or --out FILE to write it elsewhere")


def evaluate(run: Path, episodes: int, device: str = "auto", out: Path | None = None, force: bool = False,
             progress: bool = False) -> dict:
    """Play `episodes` episodes with the run's final model, and the same scenes under counterfactual missions; the
    color word's probes (grounding.py: the policy's change when it is swapped, and for a BERT what its mask head
    recovers of it) and the health measures; write to `out` (default RUN/per_mission.json) and return it.
    `progress`: a tqdm bar over the episodes played.

    An existing RUN/per_mission.json of more episodes, or one shipped under results/, is replaced only with
    `force` (RunError before anything is played)."""
    run = RunDir(run)
    target = Path(out) if out is not None else run.per_mission_file
    dev = resolve_device(device)
    cfg, agent, tokenizer = run.load_agent(dev)
    check_replace(target, cfg, episodes, force)
    seed_everything(cfg.seed + EVAL_SEED_OFFSET)
    with torch.inference_mode(), subnormals_flushed():
        true = play_episodes(cfg, agent, tokenizer, episodes, dev, progress=progress)
        false = play_episodes(cfg, agent, tokenizer, episodes, dev, counterfactual=True, progress=progress)
    result = summarize(true, false, cfg.env_ids)
    result["color_word"] = color_word_sensitivity(agent, tokenizer, cfg.env_ids, cfg.grounding.sensitivity_observations)
    result["health"] = health_on_a_rollout(cfg, agent, tokenizer, dev)
    if MODELS[cfg.model.name].has_attention:  # a BERT has the mask-prediction head (w/o ML's is never trained)
        result["color_word"]["mask_head"] = color_word_recovery(agent, tokenizer, cfg.env_ids,
                                                                cfg.grounding.recovery_observations)
    result["policy"] = "sampled from pi(.|o), as when acting in training"
    result["counterfactual"] = ("the same scenes, the mission naming another door or object present in each; "
                                "the reward still by the true target")
    target.parent.mkdir(parents=True, exist_ok=True)
    write_json(target, result)
    return result
