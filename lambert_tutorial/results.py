"""Reading finished runs back (log.csv, per_mission.json, checkpoints) into the figures."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import NamedTuple

import numpy as np

from lambert_tutorial.attention_plots import attention_figure
from lambert_tutorial.config import SETTINGS, from_dict, to_dict
from lambert_tutorial.envs import FETCH, GOTO_DOOR, task_name, verb_phrase
from lambert_tutorial.evaluate import random_policy_return
from lambert_tutorial.experiments import env_missions
from lambert_tutorial.plots import NOT_TRAINED, reward_curves, reward_per_mission, save_figure
from lambert_tutorial.recording import load_model, record_episode
from lambert_tutorial.runlog import (CHECKPOINT_NAME, WEIGHTS_NAME, config_differences, flatten_config, is_finished,
                                     read_config)

RunCurves = dict[str, dict[str, list[tuple[np.ndarray, np.ndarray]]]]


def seed_dirs(runs: Path, setting: str, finished_only: bool = False) -> dict[str, list[Path]]:
    """model -> its seed directories under RUNS/<setting>/ (with `finished_only`, those trained to their end)."""
    found: dict[str, list[Path]] = {}
    for model_dir in sorted((Path(runs) / setting).glob("*")):
        seeds = sorted(d for d in model_dir.glob("seed*")
                       if (d / "log.csv").exists() and (not finished_only or is_finished(d)))
        if seeds:
            found[model_dir.name] = seeds
    return found


def read_curve(run: Path, column: str = "return_mean") -> tuple[np.ndarray, np.ndarray]:
    """(env steps, `column`) of one run's log.csv: by default the mean return; updates where the column is empty
    (no finished episode, or a loss the model does not have) left out."""
    with open(run / "log.csv", newline="") as f:
        rows = [r for r in csv.DictReader(f) if r.get(column) not in ("", None)]
    return np.array([float(r["step"]) for r in rows]), np.array([float(r[column]) for r in rows])


def load_curves(runs: Path, settings=SETTINGS, column: str = "return_mean",
                finished_only: bool = False) -> RunCurves:
    """curves[setting][model] = one (steps, `column`) per seed; models that never log the column left out."""
    curves = {s: {m: [read_curve(d, column) for d in dirs] for m, dirs in seed_dirs(runs, s, finished_only).items()}
              for s in settings}
    return {s: {m: seeds for m, seeds in models.items() if any(len(steps) for steps, _ in seeds)}
            for s, models in curves.items()}


def load_per_mission(runs: Path, setting: str = "multitask") -> dict[str, list[dict[str, float]]]:
    """results[model] = one {verb phrase: mean reward} per seed that has been evaluated."""
    results = {}
    for model, dirs in seed_dirs(runs, setting).items():
        files = [d / "per_mission.json" for d in dirs if (d / "per_mission.json").exists()]
        per_seed = [{p: v["mean"] for p, v in json.loads(f.read_text())["per_phrase"].items()} for f in files]
        if per_seed:
            results[model] = per_seed
    return results


# The paper's Fig. 6 cases: one episode of each multitask task with a fixed mission (its first steps at most).
ATTENTION_STEPS = 40  # a trained agent finishes in ~10 steps; an untrained one would wander to the time limit
ATTENTION_CASES = {"attention_gotodoor.png": (GOTO_DOOR, "go to the green door"),
                   "attention_fetch.png": (FETCH, "fetch a yellow ball")}


def attention_figures(run: Path, out: Path, stamp_text: str | None = None) -> list[Path]:
    """Layer-2 [CLS] attention along one episode of each multitask task, with the run's final lamBERT."""
    agent, tokenizer = load_model(run)
    written = []
    for name, (env_id, mission) in ATTENTION_CASES.items():
        rec = record_episode(agent, tokenizer, env_id, seed=0, mission=mission, max_steps=ATTENTION_STEPS)
        fig = attention_figure(rec.frames, rec.cls_rows, rec.words, layer=1, view_boxes=rec.view_boxes,
                               title=f"{mission!r}: [CLS] attention of layer 2", stamp_text=stamp_text)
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
        cfg = from_dict(read_config(run))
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


def unfinished_runs(runs: Path) -> list[Path]:
    """The run directories under RUNS that have not trained to their end yet."""
    return [d for s in SETTINGS for dirs in seed_dirs(runs, s).values() for d in dirs if not is_finished(d)]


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
    if lambert_runs and any((lambert_runs[0] / name).exists() for name in (CHECKPOINT_NAME, WEIGHTS_NAME)):
        written += attention_figures(lambert_runs[0], out, context.stamp_text)
    return written


def smoothed_curve(run: Path, window: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """(steps, mean return over the last `window` updates) of one run."""
    steps, returns = read_curve(run)
    kernel = np.ones(min(window, max(len(returns), 1)))
    counts = np.convolve(np.ones_like(returns), kernel)[:len(returns)]
    return steps, np.convolve(returns, kernel)[:len(returns)] / counts


def first_step_reaching(run: Path, level: float, window: int = 5) -> float | None:
    """The first env step at which the smoothed return reaches `level`, or None."""
    steps, smooth = smoothed_curve(run, window)
    reached = np.flatnonzero(smooth >= level)
    return float(steps[reached[0]]) if len(reached) else None


# Fields that say where or how long a run trained, not what it learned with.
NOT_A_SETTING = {"total_steps", "device", "precision", "rollout.env_processes", "seed"}


def run_dirs(root: Path) -> list[Path]:
    """Every run directory (config.json and log.csv) under `root`, sorted."""
    return sorted(p.parent for p in Path(root).rglob("log.csv") if (p.parent / "config.json").exists())


def run_row(run: Path, baseline: dict, last: int = 3) -> dict[str, str]:
    """One line of `compare`: what the run changes, how far it got, its returns true and counterfactual."""
    config = to_dict(from_dict(read_config(run)))
    changes = [f"{k}={flatten_config(config)[k]}" for k in config_differences(baseline, config) if k not in NOT_A_SETTING]
    with open(run / "log.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    mean_of = lambda column, rows: np.mean([float(r[column]) for r in rows if r.get(column) not in ("", None)])
    tasks = [c.split("/", 1)[1] for c in rows[0] if c.startswith("return_mean/")] if rows else []
    probes = [r for r in rows if any(r.get(f"eval_return/{t}") for t in tasks)][-2:]
    label = lambda task: f"{task.split('-')[0]} " if len(tasks) > 1 else ""
    probe = ", ".join(f"{label(t)}{mean_of(f'eval_return/{t}', probes):.2f}/{mean_of(f'cf_return/{t}', probes):.2f}"
                      for t in tasks) if probes else "-"
    evaluated = "-"
    if (run / "per_mission.json").exists():
        per_task = json.loads((run / "per_mission.json").read_text())["per_task"]
        evaluated = ", ".join(f"{label(t)}{v['mean']:.2f}/{v['counterfactual']:.2f} ({v['gap']:+.2f})"
                              for t, v in per_task.items())
    history = json.loads((run / "history.json").read_text())["stretches"] if (run / "history.json").exists() else []
    return {"run": str(run), "changes": ", ".join(changes) or "(baseline)",
            "steps": f"{int(rows[-1]['step']):,}" if rows else "0",
            "return": f"{mean_of('return_mean', rows[-last:]):.2f}" if rows else "-",
            "probe": probe, "evaluate": evaluated,
            "wall_h": f"{float(rows[-1]['wall_s']) / 3600:.2f}" if rows else "-",
            "cpu": ", ".join(sorted({f"{h['processor']} ({h['threads']} thr)" for h in history})) or "not recorded"}


def compare_table(root: Path, baseline: Path | None = None, last: int = 3) -> list[str]:
    """A markdown table of every run under `root`, each against `baseline` (default: the first run)."""
    runs = run_dirs(root)
    if not runs:
        raise FileNotFoundError(f"no run directories (config.json + log.csv) under {root}")
    reference = to_dict(from_dict(read_config(baseline or runs[0])))
    header = {"run": "run", "changes": "changes", "steps": "env steps", "return": f"return (last {last} updates)",
              "probe": "probe: true/counterfactual", "evaluate": "evaluate: true/counterfactual (gap)",
              "wall_h": "wall h", "cpu": "CPU (torch threads)"}
    lines = ["| " + " | ".join(header.values()) + " |", "|" + "---|" * len(header)]
    for run in runs:
        row = run_row(run, reference, last)
        lines.append("| " + " | ".join(row[k] for k in header) + " |")
    return lines
