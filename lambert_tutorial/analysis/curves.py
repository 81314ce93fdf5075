"""Finished runs read back: their curves from log.csv and their evaluations from per_mission.json, by setting
and model."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lambert_tutorial.config import SETTINGS
from lambert_tutorial.runs.directory import RunDir

RunCurves = dict[str, dict[str, list[tuple[np.ndarray, np.ndarray]]]]


def seed_dirs(runs: Path, setting: str, finished_only: bool = False) -> dict[str, list[RunDir]]:
    """model -> its seed directories under RUNS/<setting>/ (with `finished_only`, those whose curve covers their
    budget)."""
    found: dict[str, list[RunDir]] = {}
    for model_dir in sorted((Path(runs) / setting).glob("*")):
        seeds = sorted((RunDir(d) for d in model_dir.glob("seed*")), key=lambda d: d.seed)
        seeds = [d for d in seeds if d.log_file.exists() and (not finished_only or d.curve_is_complete())]
        if seeds:
            found[model_dir.name] = seeds
    return found


def load_curves(runs: Path, settings=SETTINGS, column: str = "return_mean",
                finished_only: bool = False) -> RunCurves:
    """curves[setting][model] = one (steps, `column`) per seed; models that never log the column left out."""
    curves = {s: {m: [d.curve(column) for d in dirs] for m, dirs in seed_dirs(runs, s, finished_only).items()}
              for s in settings}
    return {s: {m: seeds for m, seeds in models.items() if any(len(steps) for steps, _ in seeds)}
            for s, models in curves.items()}


def load_per_mission(runs: Path, setting: str = "multitask") -> dict[str, list[dict[str, float]]]:
    """results[model] = one {verb phrase: mean reward} per seed that has been evaluated."""
    results = {}
    for model, dirs in seed_dirs(runs, setting).items():
        evaluated = [d.per_mission() for d in dirs if d.per_mission_file.exists()]
        per_seed = [{p: v["mean"] for p, v in e["per_phrase"].items()} for e in evaluated]
        if per_seed:
            results[model] = per_seed
    return results


def unfinished_runs(runs: Path) -> list[RunDir]:
    """The run directories under RUNS whose curve does not cover their budget yet."""
    return [d for s in SETTINGS for dirs in seed_dirs(runs, s).values() for d in dirs if not d.curve_is_complete()]


def smoothed_curve(run: Path, window: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """(steps, mean return over the last `window` updates) of one run."""
    steps, returns = RunDir(run).curve()
    kernel = np.ones(min(window, max(len(returns), 1)))
    counts = np.convolve(np.ones_like(returns), kernel)[:len(returns)]
    return steps, np.convolve(returns, kernel)[:len(returns)] / counts


def first_step_reaching(run: Path, level: float, window: int = 5) -> float | None:
    """The first env step at which the smoothed return reaches `level`, or None."""
    steps, smooth = smoothed_curve(run, window)
    reached = np.flatnonzero(smooth >= level)
    return float(steps[reached[0]]) if len(reached) else None


def gap_curve(run: Path, task: str) -> tuple[np.ndarray, np.ndarray]:
    """(steps, the reading probe's gap) of one run on `task` (a task name, e.g. 'GoToDoor-5x5'): the return under
    the true mission minus under a counterfactual one, at each update that probed."""
    steps, true = RunDir(run).curve(f"eval_return/{task}")
    cf_steps, false = RunDir(run).curve(f"cf_return/{task}")
    if not np.array_equal(steps, cf_steps):
        raise ValueError(f"{run}: the true and counterfactual probes of {task} were logged at different steps")
    return steps, true - false
