"""The paper's figures drawn from a directory of runs: reward curves (Fig. 4), reward per instruction (Fig. 5) and
the attention along an episode (Fig. 6), with the chance levels and a stamp for runs that are not trained."""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

from lambert_tutorial.analysis.curves import load_curves, load_per_mission, seed_dirs
from lambert_tutorial.config import SETTINGS
from lambert_tutorial.envs import FETCH, GOTO_DOOR, env_missions, task_name, verb_phrase
from lambert_tutorial.evaluate import random_policy_return
from lambert_tutorial.figures.attention import attention_figure
from lambert_tutorial.figures.plots import NOT_TRAINED, reward_curves, reward_per_mission, save_figure
from lambert_tutorial.figures.recording import record_episode
from lambert_tutorial.runs.directory import RunDir, run_dirs


# The paper's Fig. 6 cases: one episode of each multitask task with a fixed mission (its first steps at most).
ATTENTION_STEPS = 40  # a trained agent finishes in ~10 steps; an untrained one would wander to the time limit
ATTENTION_CASES = {"attention_gotodoor.png": (GOTO_DOOR, "go to the green door"),
                   "attention_fetch.png": (FETCH, "fetch a yellow ball")}


def attention_figures(run: Path, out: Path, stamp_text: str | None = None) -> list[Path]:
    """Layer-2 [CLS] attention along one episode of each multitask task, with the run's final lamBERT."""
    _, agent, tokenizer = RunDir(run).load_agent()
    written = []
    for name, (env_id, mission) in ATTENTION_CASES.items():
        rec = record_episode(agent, tokenizer, env_id, seed=0, mission=mission, max_steps=ATTENTION_STEPS)
        fig = attention_figure(rec.frames, rec.cls_rows, rec.words, layer=1, view_boxes=rec.view_boxes,
                               title=f"{mission!r}: [CLS] attention of layer 2", stamp_text=stamp_text,
                               actions=rec.actions, probs=rec.probs)
        written.append(save_figure(fig, out / name))
    return written


class FigureContext(NamedTuple):
    """What the reward figures draw besides the runs: chance levels, and a stamp for untrained runs."""

    chance: dict[str, float]  # setting -> the random policy's return (the mean over its tasks)
    task_chance: dict[str, float]  # task name (e.g. "Fetch-5x5-N2") -> the random policy's return
    phrase_chance: dict[str, float]  # verb phrase of the multitask tasks -> its task's random-policy return
    stamp_text: str | None  # NOT_TRAINED when any run is of the quick preset


def figure_context(runs: Path) -> FigureContext:
    """The FigureContext of the runs under `runs` (the random returns are measured, 300 episodes a task)."""
    found = run_dirs(runs)
    if not found:
        raise FileNotFoundError(f"no runs under {runs} (run directories hold config.json and log.csv)")
    configs, quick = {}, False
    for run in found:
        cfg = run.config()
        configs.setdefault(cfg.setting, cfg)  # one config per setting gives its tasks
        quick |= cfg.preset == "quick"
    chance, task_chance, phrase_chance = {}, {}, {}
    for setting in SETTINGS:
        if setting in configs:
            returns = {env_id: random_policy_return(env_id) for env_id in configs[setting].env_ids}
            chance[setting] = float(np.mean(list(returns.values())))
            task_chance |= {task_name(env_id): level for env_id, level in returns.items()}
            if setting == "multitask":
                phrase_chance = {verb_phrase(m): level for env_id, level in returns.items()
                                 for m in env_missions(env_id)}
    return FigureContext(chance, task_chance, phrase_chance, NOT_TRAINED if quick else None)


def make_figures(runs: Path, out: Path, include_unfinished: bool = False) -> list[Path]:
    """reward_curves.png, reward_per_mission.png and, given a multitask lamBERT run, the attention figures;
    runs of the quick preset are stamped 'not trained'. The curves are of finished runs unless
    `include_unfinished`: a mean over seeds cut at a run still training would read as the model's result."""
    runs, out = Path(runs), Path(out)
    if not runs.is_dir():
        raise FileNotFoundError(f"runs directory {runs} does not exist")
    context = figure_context(runs)
    curves = {s: c for s, c in load_curves(runs, finished_only=not include_unfinished).items() if c}
    written = [save_figure(reward_curves(curves, chance=context.chance, stamp_text=context.stamp_text),
                           out / "reward_curves.png")]
    written.append(save_figure(reward_per_mission(load_per_mission(runs), chance=context.phrase_chance,
                                                  stamp_text=context.stamp_text), out / "reward_per_mission.png"))
    lambert_runs = seed_dirs(runs, "multitask").get("lambert", [])
    if lambert_runs and (lambert_runs[0].checkpoint.exists() or lambert_runs[0].weights.exists()):
        written += attention_figures(lambert_runs[0], out, context.stamp_text)
    return written
