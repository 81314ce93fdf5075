"""The tuning protocol of the comparison (docs/ablations.md, *The fair comparison*): one grid, one budget and one
selection rule for all three models, fixed before any of its runs.

Each grid point is a directory of its own, OUT/lr<lr>_B<B>/multitask/<model>/seed<S>/, trained by the sweep's
run_job (resumable, evaluated, final weights only) with the point's values as --set overrides.
"""

from __future__ import annotations

import csv
import json
import math
import multiprocessing
import statistics
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from lambert_tutorial.config import MODELS
from lambert_tutorial.health import is_collapsed
from lambert_tutorial.runlock import RunError
from lambert_tutorial.sweep import Job, run_job

PRESET = "small"  # its multitask budget, 806,400 steps, covers the first sweep's collapses (266k-490k steps)
SETTING = "multitask"  # where the paper's headline comparison is
LRS = (3e-4, 1e-3)
MINIBATCHES = (144, 576)
SEEDS = (100, 101)  # apart from the sweep's seeds 0-2, so that the sweep's runs are not the ones that chose
LAST_SHARE = 0.2  # the selection reads the last 20% of the budget
TIE = 0.01  # mean returns closer than this are a tie: the lower lr wins, then the larger B (fewer steps)
EVAL_EPISODES = 1000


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


def tuning_jobs(models=MODELS, seeds=SEEDS) -> list[tuple[Point, Job]]:
    """Every run of the protocol: CNN+GRU first (minutes each), then the BERT models point by point, lamBERT and
    w/o ML of one seed side by side."""
    fast = [(p, Job(SETTING, "cnn-gru", s)) for p in GRID for s in seeds if "cnn-gru" in models]
    return fast + [(p, Job(SETTING, m, s)) for p in GRID for s in seeds for m in models if m != "cnn-gru"]


def run_dir_of(out: Path, point: Point, job: Job) -> Path:
    return Path(out) / point.name / job.setting / job.model / f"seed{job.seed}"


def tune(out: Path, models=MODELS, seeds=SEEDS, jobs: int = 1, progress: bool = True, command: str | None = None,
         episodes: int = EVAL_EPISODES) -> list[Path]:
    """Train and evaluate every run of the grid, `jobs` at a time with 1/jobs of the threads each (finished runs
    are skipped, unfinished ones resume). A run that fails does not stop the others; RunError names them all at
    the end."""
    plan = tuning_jobs(models, seeds)
    failed: dict[str, str] = {}
    threads = max(1, torch.get_num_threads() // jobs)
    work = partial(run_job, preset=PRESET, episodes=episodes, command=command, weights_only=True, threads=threads)
    runs, pending, running = [], list(plan), {}
    bar = tqdm(total=len(plan), unit="run", desc=f"tuning ({jobs} jobs x {threads} threads)", disable=not progress)
    with ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn"),
                             max_tasks_per_child=1) as pool:
        while pending or running:
            while pending and len(running) < jobs:
                point, job = pending.pop(0)
                running[pool.submit(work, job, out=Path(out) / point.name, overrides=point.overrides)] = (point, job)
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in done:
                point, job = running.pop(future)
                try:
                    runs.append(future.result())
                    bar.write(f"finished {point.name} {job}")
                except Exception as e:  # noqa: BLE001 (any failure of one run: reported with the others at the end)
                    failed[f"{point.name} {job}"] = f"{type(e).__name__}: {e}"
                    bar.write(f"failed {point.name} {job}: {failed[f'{point.name} {job}']}")
                bar.update()
    bar.close()
    if failed:
        raise RunError("; ".join(f"{name} ({why})" for name, why in failed.items()))
    return runs


def log_rows(run: Path) -> list[dict[str, float]]:
    """log.csv as numbers, empty cells NaN."""
    with open(run / "log.csv", newline="") as f:
        return [{k: float(v) if v else math.nan for k, v in row.items()} for row in csv.DictReader(f)]


def run_summary(run: Path) -> dict:
    """What the selection and docs/ablations.md read from one finished run: the mean training return over the
    last LAST_SHARE of its updates, whether it collapsed there, the health at its end, and its wall time."""
    rows = log_rows(run)
    tail = rows[-max(1, round(LAST_SHARE * len(rows))):]
    health_rows = [r for r in tail if not math.isnan(r.get("pi_spread", math.nan))]
    return {"last_return": statistics.fmean(r["return_mean"] for r in tail if not math.isnan(r["return_mean"])),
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


def report(out: Path, models=MODELS) -> list[str]:
    """The protocol's table, markdown: one row per run that has a log (finished or not), then each model's choice
    by the rule where all its points have finished both seeds."""
    lines = ["| model | lr | B | seed | updates | return, last 20% | gap (evaluate) | collapsed | repr spread | "
             "pi spread | mission TV | max sublayer norm | kl floor | approx_kl | wall h |", "|" + "---|" * 15]
    number = lambda v: "—" if v is None or math.isnan(v) else f"{v:.2g}"
    for model in models:
        finished: dict[Point, list[dict]] = {}
        for point in GRID:
            for seed in SEEDS:
                run = run_dir_of(out, point, Job(SETTING, model, seed))
                if not (run / "log.csv").exists():
                    continue
                s = run_summary(run)
                e = s["end"]
                evaluated = (run / "per_mission.json").exists()
                gaps = json.loads((run / "per_mission.json").read_text())["per_task"] if evaluated else {}
                gap = " / ".join(f"{t.split('-')[0]} {v['gap']:+.2f}" for t, v in gaps.items()) or "—"
                cells = [model, f"{point.lr:g}", point.minibatch_size, seed, s["updates"], f"{s['last_return']:.3f}",
                         gap, "yes" if s["collapsed"] else "no", *(number(e[k]) for k in (
                             "repr_spread", "pi_spread", "mission_tv", "max_sublayer_norm", "kl_floor", "approx_kl")),
                         f"{s['wall_s'] / 3600:.2f}"]
                lines.append("| " + " | ".join(map(str, cells)) + " |")
                if evaluated:
                    finished.setdefault(point, []).append(s)
        if len(finished) == len(GRID) and all(len(v) == len(SEEDS) for v in finished.values()):
            chosen = select(finished)
            lines.append(f"| **{model}: chosen** | **{chosen.lr:g}** | **{chosen.minibatch_size}** |" + " |" * 12)
    return lines
