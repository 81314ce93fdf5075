"""The paper's sweep: every setting x model x seed of a preset, as parallel jobs with the threads divided."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, wait
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import NamedTuple

import torch
from tqdm.auto import tqdm

from lambert_tutorial.agents import MODEL_NAMES
from lambert_tutorial.config import ExperimentConfig, apply_override, preset_config
from lambert_tutorial.runs.directory import RunDir
from lambert_tutorial.runs.evaluation import evaluate
from lambert_tutorial.runs.history import index_runs
from lambert_tutorial.runs.lock import RunError
from lambert_tutorial.runs.train import check_config, train
from lambert_tutorial.runs.workers import worker_pool
from lambert_tutorial.tokenizer import Tokenizer

# Multitask first (transfer starts from it), scratch last; within a setting seed by seed, the lamBERT models before
# the baseline, so that a sweep cut short leaves whole pairs (lamBERT and w/o ML of one seed) to compare.
SWEEP_ORDER = ("multitask", "transfer", "scratch")
SEEDS = (0, 1, 2)  # the paper's three seeds per model


class Job(NamedTuple):
    setting: str
    model: str
    seed: int

    def __str__(self) -> str:
        return f"{self.setting}/{self.model}/seed{self.seed}"


def sweep_jobs(models=MODEL_NAMES, seeds=SEEDS, settings=SWEEP_ORDER) -> list[Job]:
    """The runs of a sweep in the order they start."""
    return [Job(s, m, seed) for s in SWEEP_ORDER if s in settings for seed in seeds for m in models]


def sweep_plan(models=MODEL_NAMES, seeds=SEEDS, settings=SWEEP_ORDER) -> dict[Job, Job | None]:
    """The runs of a sweep in the order they start, each with the run of this sweep it must wait for: a transfer
    run's multitask run (None when that is not in the sweep: trained before, or `train` reports it missing)."""
    order = sweep_jobs(models, seeds, settings)
    sources = {job: Job("multitask", job.model, job.seed) if job.setting == "transfer" else None for job in order}
    return {job: source if source in sources else None for job, source in sources.items()}


def default_jobs() -> int:
    """One job per core, one thread each: on 2 cores that trains ~2x the env steps/s of one 2-thread job (docs/performance.md)."""
    return max(1, os.cpu_count() or 1)


@dataclass(frozen=True)
class JobOptions:
    """What the runs of a sweep share besides their preset and directory."""

    overrides: tuple[str, ...] = ()  # --set section.field=value, applied to every run
    episodes: int = 0  # evaluate each finished run on this many episodes (0: not)
    device: str = "auto"
    command: str | None = None  # what started the sweep, for each run's history.json
    weights_only: bool = False  # keep only a finished run's final weights (weights.pt), as results/ ships it
    tensorboard: bool = False  # also write each run's scalars to RUN/tensorboard/


def job_config(preset: str, job: Job, overrides: tuple[str, ...] = (), device: str = "auto") -> ExperimentConfig:
    """The config of one run of the sweep: the preset's, with the sweep's overrides."""
    cfg = preset_config(preset, job.setting, job.model, job.seed)
    cfg.device = device
    for assignment in overrides:
        apply_override(cfg, assignment)
    return cfg


def run_job(job: Job, preset: str, out: Path, options: JobOptions = JobOptions(), threads: int | None = None,
            progress: bool = False, on_update: Callable[[dict], None] | None = None) -> Path:
    """Train one run of the sweep to the end (resuming), then as `options` say evaluate it and keep only its final
    weights. `on_update`: as for train."""
    if threads is not None:
        torch.set_num_threads(threads)
    cfg = job_config(preset, job, options.overrides, options.device)
    run = train(cfg, out, progress=progress, on_update=on_update, tensorboard=options.tensorboard,
                command=options.command and f"{options.command}  (its run {job})")
    kept = RunDir(run)
    if not (kept.checkpoint.exists() or kept.weights.exists()):  # shipped by its log alone: no network to evaluate
        return run
    if options.episodes and not kept.per_mission_file.exists():
        evaluate(run, options.episodes, options.device)
    if options.weights_only:
        kept.keep_final_weights()
    return run


def check_jobs(preset: str, jobs, overrides: tuple[str, ...] = (), device: str = "auto") -> None:
    """Refuse a bad value of any run before the first one starts (ValueError naming it)."""
    tokenizer = Tokenizer()
    for job in jobs:
        check_config(job_config(preset, job, overrides, device), tokenizer)


class Outcomes:
    """What became of each run of a sweep: its directory, or why it failed. Each is announced above the progress
    bar and indexed in runs.json as it comes; the failures are raised together at the end, once the others ran."""

    def __init__(self, plan: dict[Job, Job | None], out: Path, bar: tqdm):
        self.plan, self.out, self.bar = plan, out, bar
        self.finished: dict[Job, Path] = {}
        self.failed: dict[Job, str] = {}

    def blocked(self, job: Job) -> bool:
        """Whether the run this one waits for failed."""
        return self.plan[job] in self.failed

    def record(self, job: Job, result: Callable[[], Path]) -> None:
        """`result()` gives the run's directory or raises its failure."""
        try:
            self.finished[job] = result()
        except Exception as e:  # the others go on
            self.failed[job] = f"{type(e).__name__}: {e}"
            if self.blocked(job):  # Ray fails a task whose dependency failed with the dependency's error
                self.skip(job)
        self.bar.write(f"{time.strftime('%H:%M:%S')} {'FAILED' if job in self.failed else 'finished'} {job}")
        index_runs(self.out)

    def skip(self, job: Job) -> None:
        """A run never started, as the run it waits for failed."""
        self.failed[job] = f"its multitask run {self.plan[job]} failed"

    def runs(self) -> list[Path]:
        """The run directories in the sweep's order; RunError naming every failed run and why."""
        if self.failed:
            raise RunError("; ".join(f"{job} ({why})" for job, why in self.failed.items()))
        return [self.finished[job] for job in self.plan]


def sweep(preset: str, out: Path, seeds=SEEDS, models=MODEL_NAMES, settings=SWEEP_ORDER, jobs: int = 1,
          progress: bool = True, options: JobOptions = JobOptions()) -> list[Path]:
    """Train every run of a preset (finished runs are skipped). `jobs` > 1 runs that many at once in worker
    processes with 1/jobs of the threads each; a transfer run starts once its multitask run has finished."""
    out = Path(out)
    plan = sweep_plan(models, seeds, settings)
    check_jobs(preset, plan, options.overrides, options.device)
    work = partial(run_job, preset=preset, out=out, options=options)
    if jobs == 1:  # in this process, one after another, each with its own progress bar
        runs = []
        for job in plan:
            runs.append(work(job, progress=progress))
            index_runs(out)  # as each run finishes, as the parallel sweep does
        return runs
    threads = max(1, torch.get_num_threads() // jobs)
    bar = tqdm(total=len(plan), unit="run", desc=f"sweep ({jobs} jobs x {threads} threads)", disable=not progress)
    outcomes = Outcomes(plan, out, bar)
    pending, running = list(plan), {}
    with worker_pool(jobs) as pool:  # a fresh worker per run
        while pending or running:
            for job in list(pending):
                if outcomes.blocked(job):
                    pending.remove(job)
                    outcomes.skip(job)
                elif len(running) < jobs and (plan[job] is None or plan[job] in outcomes.finished):
                    pending.remove(job)
                    running[pool.submit(work, job, threads=threads)] = job
            if not running:
                break
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in done:
                outcomes.record(running.pop(future), future.result)
                bar.update()
    bar.close()
    return outcomes.runs()
