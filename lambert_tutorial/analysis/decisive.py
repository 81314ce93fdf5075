"""The decisive experiment's two rules, as docs/decisive.md fixed them before its first run: the pilot's pick of
tasks, read from the level of its one pair, and the primary endpoint, the paired difference of lamBERT and w/o ML
over 600–800k multitask steps with its t interval and its exact sign-flip check."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lambert_tutorial import intervals, windows
from lambert_tutorial.analysis.claims import LAMBERTS, mean_in
from lambert_tutorial.analysis.curves import seed_dirs
from lambert_tutorial.runs.directory import RunDir

TOO_EASY = 0.9  # both models above this over the window: the tasks leave no room, switch to "harder"
TOO_HARD = 0.4  # both below: switch to "easier"
PILOT_SEED = 0


def _past_the_window(run: RunDir) -> bool:
    return run.log_file.is_file() and run.curve()[0].max(initial=0) >= windows.PAPER.high


def pilot_levels(root: Path) -> dict[str, float] | None:
    """Each model's mean return over 600–800k steps in the pilot pair (seed 0, multitask); None until both runs
    have logged past the window."""
    runs = {model: RunDir.of(root, "multitask", model, PILOT_SEED) for model in LAMBERTS}
    if not all(_past_the_window(run) for run in runs.values()):
        return None
    return {model: mean_in(run.path, windows.PAPER) for model, run in runs.items()}


def pilot_pick(levels: dict[str, float]) -> str:
    """The rule: both above 0.9 -> "harder", both below 0.4 -> "easier", anything else -> keep "paper". It reads
    the pair's level only, never the difference between its two runs."""
    if all(level > TOO_EASY for level in levels.values()):
        return "harder"
    if all(level < TOO_HARD for level in levels.values()):
        return "easier"
    return "paper"


@dataclass(frozen=True)
class Endpoint:
    seeds: list[int]
    differences: list[float]  # lamBERT minus w/o ML, per seed
    interval: tuple[float, float]  # the paired t's 95%
    sign_flip_p: float  # the exact two-sided sign-flip test
    detectable: float  # the smallest difference the pairs find with 80% power

    @property
    def mean(self) -> float:
        return float(np.mean(self.differences))


def primary_endpoint(root: Path) -> Endpoint | None:
    """The paired differences over 600–800k steps of every pair whose two runs have logged past the window (the
    others still training); None before two pairs have."""
    seeds = sorted(run.seed for run in seed_dirs(root, "multitask").get("lambert", [])
                   if all(_past_the_window(RunDir.of(root, "multitask", m, run.seed)) for m in LAMBERTS))
    if len(seeds) < 2:
        return None
    lam, noml = ([mean_in(RunDir.of(root, "multitask", m, s).path, windows.PAPER) for s in seeds] for m in LAMBERTS)
    differences = [a - b for a, b in zip(lam, noml)]
    return Endpoint(seeds, differences, intervals.seed_interval(lam, noml, paired=True),
                    intervals.sign_flip_p(differences), intervals.detectable_difference(lam, noml, paired=True))
