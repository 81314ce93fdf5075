"""The tuning protocol of the comparison (docs/ablations.md, *The fair comparison*): one grid, one budget and one
selection rule for all three models, fixed before any of its runs.

Each grid point is a directory of its own, OUT/lr<lr>_B<B>/multitask/<model>/seed<S>/, trained by the sweep's
run_job (resumable, evaluated, final weights only) with the point's values as --set overrides.
"""

from __future__ import annotations

import math
import statistics
from concurrent.futures import FIRST_COMPLETED, wait
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from lambert_tutorial import windows
from lambert_tutorial.agents import MODEL_NAMES, MODELS
from lambert_tutorial.config import PPOConfig
from lambert_tutorial.health import is_collapsed
from lambert_tutorial.runs.lock import RunError
from lambert_tutorial.runs.directory import RunDir
from lambert_tutorial.runs.sweep import Job, JobOptions, run_job
from lambert_tutorial.runs.workers import worker_pool

PRESET = "small"  # its multitask budget, 806,400 steps, covers the first sweep's collapses (266k-490k steps)
SETTING = "multitask"  # where the paper's headline comparison is
LRS = (3e-4, 1e-3)
MINIBATCHES = (144, 576)
SEEDS = (100, 101)  # apart from the sweep's seeds 0-2, so that the sweep's runs are not the ones that chose
TIE = 0.01  # mean returns closer than this are a tie: the lower lr wins, then the larger B (fewer steps)
EVAL_EPISODES = 1000
FOLLOWUP_SEEDS = {"cnn-gru": (100, 101, 102), "bert": (100,)}  # the time limit and transfer at the chosen point
BOOTSTRAP, RESET = "_bootstrap", "_reset"  # the follow-ups' directories: <point>_bootstrap, <point>_reset
# Whether the time limit made the first sweep's w/o ML collapse (at the values tuned on lamBERT alone, with the
# limit bootstrapped): this model and seed bootstrapped there too, beside the grid's run of it as a termination.
COLLAPSE_CHECK = ("lambert-noml", 100)


@dataclass(frozen=True, order=True)
class Point:
    lr: float
    minibatch_size: int

    @property
    def name(self) -> str:
        return f"lr{self.lr:g}_B{self.minibatch_size}"

    @property
    def overrides(self) -> tuple[str, ...]:
        return (f"ppo.lr={self.lr:g}", f"ppo.minibatch_size={self.minibatch_size}")


GRID = tuple(Point(lr, b) for b in MINIBATCHES for lr in LRS)  # in the order trained
FIRST_SWEEP = Point(PPOConfig.lr, PPOConfig.minibatch_size)  # the first sweep's values, for every model


def tuning_jobs(models=MODEL_NAMES, seeds=SEEDS) -> list[tuple[Point, Job]]:
    """Every run of the protocol: CNN+GRU first (minutes each), then the BERT models point by point, lamBERT and
    w/o ML of one seed side by side."""
    fast = [(p, Job(SETTING, m, s)) for m in models if not MODELS[m].has_attention for p in GRID for s in seeds]
    return fast + [(p, Job(SETTING, m, s)) for p in GRID for s in seeds for m in models if MODELS[m].has_attention]


def followup_seeds(model: str) -> tuple[int, ...]:
    """Three seeds for a fast model (minutes a run), one for a BERT (hours)."""
    return FOLLOWUP_SEEDS["bert" if MODELS[model].has_attention else "cnn-gru"]


def run_dir_of(out: Path, point: Point, job: Job) -> RunDir:
    return RunDir.of(Path(out) / point.name, *job)


@dataclass(frozen=True)
class Task:
    """One run of the protocol: OUT/<directory>/<setting>/<model>/seed<S>, the preset with `overrides`."""

    directory: str
    job: Job
    overrides: tuple[str, ...]

    def __str__(self) -> str:
        return f"{self.directory} {self.job}"


def followup_tasks(chosen: dict[str, Point]) -> tuple[list[Task], list[Task]]:
    """What the protocol measures at each model's chosen point, in two rounds (multitask runs, then the transfer
    runs that start from them): the time limit bootstrapped (<point>_bootstrap), and transfer with the multitask
    critic carried over (<point>/transfer) and reset (<point>_reset/transfer). CNN+GRU on three seeds, the
    BERT models on one. And COLLAPSE_CHECK's run bootstrapped at FIRST_SWEEP, where its chosen point is another."""
    multitask, transfer = [], []
    for model, point in chosen.items():
        for seed in followup_seeds(model):
            if seed not in SEEDS:  # the grid trained the others at this point already
                multitask.append(Task(point.name, Job(SETTING, model, seed), point.overrides))
            multitask.append(Task(point.name + BOOTSTRAP, Job(SETTING, model, seed),
                                  (*point.overrides, "ppo.time_limit=bootstrap")))
            transfer.append(Task(point.name, Job("transfer", model, seed), point.overrides))
            transfer.append(Task(point.name + RESET, Job("transfer", model, seed),
                                 (*point.overrides, "transfer_value_head=reset")))
    model, seed = COLLAPSE_CHECK
    if chosen.get(model, FIRST_SWEEP) != FIRST_SWEEP:
        multitask.append(Task(FIRST_SWEEP.name + BOOTSTRAP, Job(SETTING, model, seed),
                              (*FIRST_SWEEP.overrides, "ppo.time_limit=bootstrap")))
    return multitask, transfer


def run_of(out: Path, task: Task) -> RunDir:
    return RunDir.of(Path(out) / task.directory, *task.job)


def starts_others(out: Path, task: Task, chosen: dict[str, Point]) -> bool:
    """Whether a later run of the protocol will start from this run's final weights: a multitask run of the grid, of
    a seed the transfer follow-ups use, at its model's chosen point (at every point while the choice is not made),
    while its two transfer follow-ups (critic carried and reset) have not both been evaluated."""
    point = next((p for p in GRID if p.name == task.directory), None)
    model, seed = task.job.model, task.job.seed
    if point is None or task.job.setting != SETTING or seed not in followup_seeds(model):
        return False
    if model not in chosen:
        return True
    followups = (RunDir.of(Path(out) / name, "transfer", model, seed) for name in (point.name, point.name + RESET))
    return chosen[model] == point and not all(run.per_mission_file.exists() for run in followups)


def drop_unused_weights(out: Path, tasks: list[Task], chosen: dict[str, Point]) -> list[Path]:
    """Delete the final weights of the evaluated runs among `tasks` that no later run will start from: their
    log.csv, per_mission.json and history.json are the protocol's record, and 0.4-0.7 MB a run would not let
    results/ hold two whole sweeps in the 40 MB it may. A symlinked directory (<point>_reset/multitask) is never one
    of `tasks`."""
    dropped = []
    for task in tasks:
        run = run_of(out, task)
        if run.per_mission_file.exists() and run.weights.exists() and not starts_others(out, task, chosen):
            run.weights.unlink()
            dropped.append(run.weights)
    return dropped


def chosen_points(out: Path, models) -> dict[str, Point]:
    return {model: choice for model in models if (choice := choice_of(out, model)) is not None}


def run_tasks(out: Path, tasks: list[Task], jobs: int, progress: bool, desc: str, options: JobOptions) -> list[Path]:
    """Train and evaluate `tasks`, `jobs` at a time with 1/jobs of the threads each (evaluated runs are skipped,
    unfinished ones resume), keeping final weights only where a later run starts from them (drop_unused_weights).
    A run that fails does not stop the others; RunError names them all at the end."""
    threads = max(1, torch.get_num_threads() // jobs)
    work = partial(run_job, preset=PRESET, threads=threads)
    models = sorted({task.job.model for task in tasks})
    evaluated = {t: run_of(out, t).per_mission_file.exists() for t in tasks}
    runs = [run_of(out, t).path for t in tasks if evaluated[t]]
    drop_unused_weights(out, tasks, chosen_points(out, models))
    pending, running, failed = [t for t in tasks if not evaluated[t]], {}, {}
    bar = tqdm(total=len(tasks), initial=len(runs), unit="run", desc=f"{desc} ({jobs} jobs x {threads} threads)",
               disable=not progress)
    with worker_pool(jobs) as pool:
        while pending or running:
            while pending and len(running) < jobs:
                task = pending.pop(0)
                options_of_task = replace(options, overrides=task.overrides, weights_only=True)
                running[pool.submit(work, task.job, out=Path(out) / task.directory, options=options_of_task)] = task
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in done:
                task = running.pop(future)
                try:
                    runs.append(future.result())
                    drop_unused_weights(out, tasks, chosen_points(out, models))
                    bar.write(f"finished {task}")
                except Exception as e:  # noqa: BLE001 (any failure of one run: reported with the others at the end)
                    failed[str(task)] = f"{type(e).__name__}: {e}"
                    bar.write(f"failed {task}: {failed[str(task)]}")
                bar.update()
    bar.close()
    if failed:
        raise RunError("; ".join(f"{name} ({why})" for name, why in failed.items()))
    return runs


def tune(out: Path, models=MODEL_NAMES, seeds=SEEDS, jobs: int = 1, progress: bool = True, command: str | None = None,
         episodes: int = EVAL_EPISODES) -> list[Path]:
    """The whole protocol: the grid; then, for each model whose grid has finished, its choice and the runs that
    measure the time limit and the transfer critic there (followup_tasks)."""
    options = JobOptions(episodes=episodes, command=command)
    grid = [Task(point.name, job, point.overrides) for point, job in tuning_jobs(models, seeds)]
    runs = run_tasks(out, grid, jobs, progress, "tuning grid", options)
    chosen = chosen_points(out, models)
    multitask, transfer = followup_tasks(chosen)
    runs += run_tasks(out, multitask, jobs, progress, "at the chosen points, multitask", options)
    link_reset_sources(out, transfer)
    runs += run_tasks(out, transfer, jobs, progress, "at the chosen points, transfer", options)
    drop_unused_weights(out, grid + multitask, chosen)  # the transfer runs that started from them are evaluated
    return runs


def link_reset_sources(out: Path, transfer: list[Task]) -> None:
    """A reset transfer starts from the chosen point's own multitask runs: <point>_reset/multitask is a relative
    link to <point>/multitask, where transfer looks for them."""
    for task in transfer:
        source = Path(out) / task.directory / "multitask"
        if task.directory.endswith(RESET) and not source.is_symlink():
            source.parent.mkdir(parents=True, exist_ok=True)
            source.symlink_to(Path("..") / task.directory.removesuffix(RESET) / "multitask")


def run_summary(run: RunDir | Path) -> dict:
    """What the selection and docs/ablations.md read from one finished run: the mean training return over the
    last 20% of its budget (`windows.last`; of the steps logged so far, before it finishes), whether it collapsed there, the health at its end, and its wall time."""
    rows = RunDir(run).log_numbers()
    window = windows.last(rows[-1]["step"])  # the budget, once the run has finished; before, what it logged so far
    tail = [r for r in rows if window.holds(r["step"])]
    health_rows = [r for r in tail if not math.isnan(r.get("pi_spread", math.nan))]
    returns = [r["return_mean"] for r in tail if not math.isnan(r["return_mean"])]  # none yet: early in a run
    return {"last_return": statistics.fmean(returns) if returns else math.nan,
            "collapsed": any(is_collapsed(r) for r in health_rows[-5:]),
            "end": {k: rows[-1].get(k) for k in ("repr_spread", "pi_spread", "value_spread", "mission_tv",
                                                  "max_sublayer_norm", "kl_floor", "approx_kl", "entropy")},
            "updates": len(rows), "wall_s": rows[-1]["wall_s"]}


def select(summaries: dict[Point, list[dict]]) -> Point:
    """The rule: the highest mean over seeds of `last_return`, among points where no seed collapsed (all points
    where every one did); returns within TIE of the best are a tie, won by the lower lr, then the larger B."""
    healthy = {p: s for p, s in summaries.items() if not any(r["collapsed"] for r in s)} or summaries
    means = {p: float(np.mean([r["last_return"] for r in s])) for p, s in healthy.items()}
    best = max(means.values())
    return min((p for p, m in means.items() if m >= best - TIE), key=lambda p: (p.lr, -p.minibatch_size))


def finished_summaries(out: Path, model: str) -> dict[Point, list[dict]]:
    """run_summary of every evaluated grid run of `model`, by point."""
    found: dict[Point, list[dict]] = {}
    for point in GRID:
        for seed in SEEDS:
            run = run_dir_of(out, point, Job(SETTING, model, seed))
            if run.per_mission_file.exists():
                found.setdefault(point, []).append(run_summary(run))
    return found


def choice_of(out: Path, model: str) -> Point | None:
    """The rule's choice for `model`, once every point of its grid has both seeds evaluated; else None."""
    return choice_from(finished_summaries(out, model))


def choice_from(found: dict[Point, list[dict]]) -> Point | None:
    """select() on finished_summaries, once every point has all its seeds; else None."""
    complete = len(found) == len(GRID) and all(len(v) == len(SEEDS) for v in found.values())
    return select(found) if complete else None


def report(out: Path, models=MODEL_NAMES) -> list[str]:
    """The protocol's table, markdown: one row per run that has a log (finished or not), then each model's choice
    by the rule where all its points have finished both seeds."""
    lines = ["| model | lr | B | seed | updates | return, last 20% | gap (evaluate) | collapsed | repr spread | "
             "pi spread | mission TV | max sublayer norm | kl floor | approx_kl | wall h |", "|" + "---|" * 15]
    number = lambda v: "—" if v is None or math.isnan(v) else f"{v:.2g}"
    found = {model: finished_summaries(out, model) for model in models}
    for model in models:
        for point in GRID:
            for seed in SEEDS:
                run = run_dir_of(out, point, Job(SETTING, model, seed))
                if not run.log_file.exists() or not run.log_rows():  # not started, or no update logged yet
                    continue
                s = run_summary(run)
                e = s["end"]
                gaps = (run.per_mission() or {"per_task": {}})["per_task"]
                gap = " / ".join(f"{t.split('-')[0]} {v['gap']:+.2f}" for t, v in gaps.items()) or "—"
                cells = [model, f"{point.lr:g}", point.minibatch_size, seed, s["updates"], f"{s['last_return']:.3f}",
                         gap, "yes" if s["collapsed"] else "no", *(number(e[k]) for k in (
                             "repr_spread", "pi_spread", "mission_tv", "max_sublayer_norm", "kl_floor", "approx_kl")),
                         f"{s['wall_s'] / 3600:.2f}"]
                lines.append("| " + " | ".join(map(str, cells)) + " |")
        chosen = choice_from(found[model])
        if chosen is not None:
            lines.append(f"| **{model}: chosen** | **{chosen.lr:g}** | **{chosen.minibatch_size}** |" + " |" * 12)
    return lines + point_report(found) + followup_report(out, models)


def point_report(found: dict[str, dict[Point, list[dict]]]) -> list[str]:
    """What the rule reads: per model and point whose seeds have all been evaluated (`found`: finished_summaries by
    model), the mean over the seeds of the return over the last 20%, and whether any seed collapsed; no point
    complete yet: no table."""
    lines = ["", "| model | point | seeds | mean return, last 20% | a seed collapsed |", "|" + "---|" * 5]
    for model, points in found.items():
        for point, summaries in points.items():
            if len(summaries) == len(SEEDS):
                mean = np.mean([s["last_return"] for s in summaries])
                collapsed = "yes" if any(s["collapsed"] for s in summaries) else "no"
                lines.append(f"| {model} | {point.name} | {len(summaries)} | {mean:.3f} | {collapsed} |")
    return lines if len(lines) > 3 else []


def followup_report(out: Path, models=MODEL_NAMES) -> list[str]:
    """The follow-up runs (followup_tasks), a row per model, point and seed: the time limit as a termination against
    bootstrapped (multitask, the return over the last 20%), and transfer with the critic carried against reset (the
    mean return over the budget and over its last 20%); "—" for a run not evaluated yet, or not part of the row."""
    lines = ["", "| model | point | seed | multitask: terminal | bootstrap | transfer, whole budget: carry | reset | "
             "transfer, last 20%: carry | reset |", "|" + "---|" * 9]
    multitask, _ = followup_tasks(chosen_points(out, models))
    for task in (t for t in multitask if t.directory.endswith(BOOTSTRAP)):
        point, (_, model, seed) = task.directory.removesuffix(BOOTSTRAP), task.job
        cells = []
        for directory in (point, point + BOOTSTRAP):
            run = RunDir.of(Path(out) / directory, SETTING, model, seed)
            cells.append(f"{run_summary(run)['last_return']:.3f}" if run.per_mission_file.exists() else "—")
        for directory in (point, point + RESET):
            run = RunDir.of(Path(out) / directory, "transfer", model, seed)
            rows = run.log_numbers() if run.per_mission_file.exists() else []
            returns = [r["return_mean"] for r in rows if not math.isnan(r["return_mean"])]
            last = [r["return_mean"] for r in rows if windows.last(rows[-1]["step"]).holds(r["step"])
                    and not math.isnan(r["return_mean"])]
            cells += [f"{np.mean(returns):.3f}", f"{np.mean(last):.3f}"] if returns else ["—", "—"]
        terminal, bootstrap, carry, carry_last, reset, reset_last = cells
        lines.append(f"| {model} | {point} | {seed} | {terminal} | {bootstrap} | {carry} | {reset} | {carry_last} | "
                     f"{reset_last} |")
    return lines if len(lines) > 3 else []  # no model has a choice yet: no table
