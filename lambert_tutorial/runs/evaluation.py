"""`evaluate`: a finished run's final agent played on fixed scenes, written to RUN/per_mission.json."""

from __future__ import annotations

from pathlib import Path

import torch

from lambert_tutorial.agents import MODELS
from lambert_tutorial.evaluate import health_on_a_rollout, play_episodes, summarize, EVAL_SEED_OFFSET
from lambert_tutorial.grounding import color_word_recovery, color_word_sensitivity
from lambert_tutorial.runs.directory import RunDir
from lambert_tutorial.runs.files import write_json
from lambert_tutorial.runtime import resolve_device, seed_everything, subnormals_flushed


def evaluate(run: Path, episodes: int, device: str = "auto") -> dict:
    """Play `episodes` episodes with the run's final model, and the same scenes under counterfactual missions; the
    color word's probes (grounding.py: the policy's change when it is swapped, and for a BERT what its mask head
    recovers of it) and the health measures; write and return per_mission.json's content."""
    run = RunDir(run)
    dev = resolve_device(device)
    cfg, agent, tokenizer = run.load_agent(dev)
    seed_everything(cfg.seed + EVAL_SEED_OFFSET)
    with torch.inference_mode(), subnormals_flushed():
        true = play_episodes(cfg, agent, tokenizer, episodes, dev)
        false = play_episodes(cfg, agent, tokenizer, episodes, dev, counterfactual=True)
    result = summarize(true, false, cfg.env_ids)
    result["color_word"] = color_word_sensitivity(agent, tokenizer, cfg.env_ids, cfg.grounding.sensitivity_observations)
    result["health"] = health_on_a_rollout(cfg, agent, tokenizer, dev)
    if MODELS[cfg.model.name].has_attention:  # a BERT has the mask-prediction head (w/o ML's is never trained)
        result["color_word"]["mask_head"] = color_word_recovery(agent, tokenizer, cfg.env_ids,
                                                                cfg.grounding.recovery_observations)
    result["policy"] = "sampled from pi(.|o), as when acting in training"
    result["counterfactual"] = ("the same scenes, the mission naming another door or object present in each; "
                                "the reward still by the true target")
    write_json(run.per_mission_file, result)
    return result
