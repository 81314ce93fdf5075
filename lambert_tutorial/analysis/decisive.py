"""The decisive experiment's rules and endpoints, as docs/decisive.md fixed them before its first run: the pilot's
pick of tasks, read from the level of its one pair; the primary endpoint, the paired difference of lamBERT and w/o
ML over 600–800k multitask steps with its t interval and its exact sign-flip check; the secondaries (the last 20%,
the step the reading probe first reaches 0.5 on each task, transfer's first and last 20%), each over the pairs
that have it."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lambert_tutorial import intervals, windows
from lambert_tutorial.agents import MODEL_NAMES, MODELS
from lambert_tutorial.analysis.claims import LAMBERTS, as_interim, mean_in, show
from lambert_tutorial.analysis.curves import gap_curve, seed_dirs
from lambert_tutorial.config import DECISIVE_SEEDS
from lambert_tutorial.envs import task_name
from lambert_tutorial.runs.directory import RunDir

TOO_EASY = 0.9  # both models above this over the window: the tasks leave no room, switch to "harder"
TOO_HARD = 0.4  # both below: switch to "easier"
PILOT_SEED = 0
READS_AT = 0.5  # a secondary endpoint: the first step the reading probe's gap on a task reaches it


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
    """One endpoint over the pairs that have it: lamBERT and w/o ML of each seed, their paired difference, its t
    interval, the exact sign-flip p and the difference the pairs could detect."""

    name: str
    seeds: list[int]
    lambert: list[float]
    noml: list[float]
    unit: str = "return"  # or "steps": fewer is better
    left_out: str = ""  # the pairs that do not have it, and why
    planned: int = 0  # the pairs the design fixed: fewer in, and the verdict is an interim look, said so

    @property
    def interim(self) -> bool:
        return len(self.seeds) < self.planned

    @property
    def differences(self) -> list[float]:
        return [a - b for a, b in zip(self.lambert, self.noml)]

    @property
    def mean(self) -> float:
        return float(np.mean(self.differences))

    @property
    def interval(self) -> tuple[float, float]:
        """The paired t's 95%."""
        return intervals.seed_interval(self.lambert, self.noml, paired=True)

    @property
    def sign_flip_p(self) -> float:
        return intervals.sign_flip_p(self.differences)

    @property
    def detectable(self) -> float:
        """The smallest difference a two-sided paired t at 5% finds with 80% power at these pairs' spread."""
        return intervals.detectable_difference(self.lambert, self.noml, paired=True)

    def show(self, value: float, signed: bool = False) -> str:
        if self.unit == "steps":
            return f"{value:+,.0f}" if signed else f"{value:,.0f}"
        return f"{value:+.3f}" if signed else f"{value:.3f}"

    @property
    def verdict_text(self) -> str:
        """'lamBERT ahead by Y [a, b]' / 'behind by' ('earlier' / 'later' for steps) where the interval excludes 0,
        else 'level (no difference ≥ X detectable)'; before the planned pairs are in, 'interim, k of N pairs: '
        first, since a look at a few pairs is not the verdict the design fixed."""
        if len(self.seeds) < 2:
            return f"{len(self.seeds)} pair: no interval yet"
        low, high = self.interval
        if low <= 0 <= high:
            detectable = self.detectable  # nan where the differences have no spread to size it by
            said = "level" if np.isnan(detectable) else f"level (no difference ≥ {self.show(detectable)} detectable)"
        else:
            words = ("ahead", "behind") if self.unit == "return" else ("later", "earlier")
            said = (f"lamBERT {words[0] if low > 0 else words[1]} by {self.show(abs(self.mean))} "
                    f"[{self.show(low, True)}, {self.show(high, True)}]")
        return as_interim(said, len(self.seeds), self.planned)


def _pairs(root: Path, setting: str, ready) -> list[int]:
    """The seeds whose lamBERT and w/o ML runs of `setting` both satisfy `ready(run)`."""
    return sorted(run.seed for run in seed_dirs(root, setting).get("lambert", [])
                  if all(ready(RunDir.of(root, setting, m, run.seed)) for m in LAMBERTS))


def window_endpoint(root: Path, setting: str, window: windows.Window, name: str, ready) -> Endpoint:
    """The mean return over `window` of every pair that is `ready`."""
    seeds = _pairs(root, setting, ready)
    lam, noml = ([mean_in(RunDir.of(root, setting, m, s).path, window) for s in seeds] for m in LAMBERTS)
    return Endpoint(name, seeds, lam, noml, planned=len(DECISIVE_SEEDS))


def paper_window_endpoint(root: Path) -> Endpoint:
    """The mean multitask return over 600–800k steps of every pair whose two runs have logged past the window."""
    return window_endpoint(root, "multitask", windows.PAPER, "multitask: mean return over 600–800k steps (primary)",
                           _past_the_window)


def primary_endpoint(root: Path) -> Endpoint | None:
    """The paired differences over 600–800k steps of every pair whose two runs have logged past the window (the
    others still training); None before two pairs have."""
    found = paper_window_endpoint(root)
    return found if len(found.seeds) >= 2 else None


def first_gap_step(run: RunDir, task: str, level: float = READS_AT) -> float | None:
    """The first logged step at which the reading probe's gap on `task` reaches `level`; None if it never does."""
    steps, gap = gap_curve(run.path, task)
    reached = np.flatnonzero(gap >= level)
    return float(steps[reached[0]]) if len(reached) else None


def reading_endpoint(root: Path, task: str) -> Endpoint:
    """The step the probe's gap on `task` first reaches 0.5, over the finished pairs where both runs reached it;
    the pairs where one did not are left out, and counted."""
    seeds, lam, noml, never = [], [], [], {m: 0 for m in LAMBERTS}
    for seed in _pairs(root, "multitask", RunDir.curve_is_complete):
        steps = {m: first_gap_step(RunDir.of(root, "multitask", m, seed), task) for m in LAMBERTS}
        for m, step in steps.items():
            never[m] += step is None
        if None not in steps.values():
            seeds.append(seed)
            lam.append(steps["lambert"])
            noml.append(steps["lambert-noml"])
    left_out = f"never reached: lamBERT {never['lambert']}, w/o ML {never['lambert-noml']}" if any(never.values()) else ""
    return Endpoint(f"multitask: first step the probe's gap on {task} reaches {READS_AT}", seeds, lam, noml,
                    "steps", left_out, len(DECISIVE_SEEDS))


def endpoints(root: Path) -> list[Endpoint]:
    """Every endpoint docs/decisive.md names, over the pairs that have it: the primary, then the secondaries."""
    multitask = seed_dirs(root, "multitask").get("lambert", [])
    if not multitask:
        return []
    budget = multitask[0].config().total_steps
    found = [paper_window_endpoint(root),
             window_endpoint(root, "multitask", windows.last(budget), "multitask: mean return over the last 20%",
                             RunDir.curve_is_complete)]
    found += [reading_endpoint(root, task_name(env_id)) for env_id in multitask[0].config().env_ids]
    transfer = seed_dirs(root, "transfer").get("lambert", [])
    if transfer:
        budget = transfer[0].config().total_steps
        found += [window_endpoint(root, "transfer", window(budget), f"transfer: mean return over {window(budget).name}",
                                  RunDir.curve_is_complete) for window in (windows.first, windows.last)]
    return found


def report(found: list[Endpoint]) -> list[str]:
    """Markdown: one row per endpoint (`endpoints`), each model's mean over its pairs, the paired difference with its
    95% t interval, the exact sign-flip p and the verdict."""
    lines = ["| endpoint | pairs | lamBERT | w/o ML | lamBERT − w/o ML, paired 95% | sign-flip p | verdict |",
             "|---|---|---|---|---|---|---|"]
    for e in found:
        if not e.seeds:
            lines.append(f"| {e.name} | 0 |  |  |  |  | no pair yet{f'; {e.left_out}' if e.left_out else ''} |")
            continue
        difference = e.show(e.mean, True)
        if len(e.seeds) >= 2:
            low, high = e.interval
            difference += f" [{e.show(low, True)}, {e.show(high, True)}]"
        p = f"{e.sign_flip_p:.2g}" if len(e.seeds) >= 2 else ""
        verdict = e.verdict_text + (f"; {e.left_out}" if e.left_out else "")
        lines.append(f"| {e.name} | {len(e.seeds)} | {e.show(float(np.mean(e.lambert)))} | "
                     f"{e.show(float(np.mean(e.noml)))} | {difference} | {p} | {verdict} |")
    return lines


def reference(root: Path) -> list[str]:
    """Markdown: every model's mean multitask return over 600–800k steps with its 95% t interval over the seeds
    that have logged past the window: CNN+GRU beside the two BERT models, as the design shows it, outside the test
    (its seeds start from networks of their own). [] before any run has."""
    rows, runs = [], seed_dirs(root, "multitask")
    for model in (m for m in MODEL_NAMES if m in runs):
        values = [mean_in(run.path, windows.PAPER) for run in runs[model] if _past_the_window(run)]
        if values:
            rows.append(f"| {MODELS[model].label} | {len(values)} | {show(values, '.3f')} |")
    return ["| model | seeds | mean return over 600–800k steps, 95% t over seeds |", "|---|---|---|", *rows] if rows else []


def interim_note(found: list[Endpoint]) -> str | None:
    """While fewer than the design's pairs are in: how many, and the smallest sign-flip p so few pairs can give."""
    pairs = max((len(e.seeds) for e in found), default=0)
    if pairs >= len(DECISIVE_SEEDS):
        return None
    return (f"interim: {pairs} of the design's {len(DECISIVE_SEEDS)} pairs; its verdict reads all of them. "
            f"The exact sign-flip p of n pairs is at least 2/2^n ({2 / 2 ** max(pairs, 1):.2g} at {pairs}, "
            f"{2 / 2 ** len(DECISIVE_SEEDS):.2g} at {len(DECISIVE_SEEDS)}).")
