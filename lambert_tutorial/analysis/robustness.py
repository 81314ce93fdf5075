"""How often a run fails, by the rules docs/robustness.md fixed before its runs: collapsed (the same pi and V for
every observation on any of its last 5 logged updates) or not reading (the reading probe's gap below 0.2 on a task,
on average over its last two probes). Failure rates get Clopper-Pearson intervals; lamBERT against w/o ML is
compared by the exact McNemar test where runs share a seed and by Fisher's exact test where they do not."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from scipy import optimize, stats

from lambert_tutorial.agents import MODELS
from lambert_tutorial.analysis.curves import gap_curve, seed_dirs
from lambert_tutorial.health import is_collapsed
from lambert_tutorial.intervals import POWER, rate_interval
from lambert_tutorial.runs.directory import RunDir

READING_GAP = 0.2  # below it on a task, at the end, a run does not read that task
LAST_HEALTH_ROWS = 5  # the rule `tune` uses: a collapse on any of the last 5 logged updates
LAST_PROBES = 2
# what the runs' health says of how a run fails (described, not part of the rule): the spread of the features the
# heads read, and the largest sublayer output, at the last update
END_HEALTH = ("repr_spread", "max_sublayer_norm")
PAIR = ("lambert", "lambert-noml")
COUNTED = ("failed", "collapsed")  # what a count counts: the design's failure, or collapse alone (the follow-up)
ALPHA = 0.05


@dataclass(frozen=True)
class Outcome:
    run: Path
    seed: int
    collapsed: bool
    gaps: dict[str, float]  # task -> the mean gap of its last probes
    collapse_from: str  # "log": its last logged updates; "final network": a rollout of it (a log without health)
    end: dict[str, float]  # END_HEALTH at its last logged update (nan in a log without health columns)

    @property
    def reads(self) -> bool:
        return bool(self.gaps) and all(g >= READING_GAP for g in self.gaps.values())

    @property
    def failed(self) -> bool:
        return self.collapsed or not self.reads


def final_network_collapsed(run: RunDir) -> bool:
    """For a run logged before the health columns: the health measures on one rollout of its final network."""
    from lambert_tutorial.evaluate import health_on_a_rollout

    cfg, agent, tokenizer = run.load_agent()
    with torch.no_grad():
        return bool(health_on_a_rollout(cfg, agent, tokenizer, torch.device("cpu"))["collapsed"])


def outcome(run: RunDir) -> Outcome:
    """Whether one finished run collapsed, and its gap on each task at the end."""
    rows = [r for r in run.log_numbers() if not math.isnan(r.get("pi_spread", math.nan))]
    if rows:
        collapsed, source = any(is_collapsed(r) for r in rows[-LAST_HEALTH_ROWS:]), "log"
    else:
        collapsed, source = final_network_collapsed(run), "final network"
    tasks = [c.split("/", 1)[1] for c in run.log_rows()[0] if c.startswith("eval_return/")]
    gaps = {}
    for task in tasks:
        _, gap = gap_curve(run.path, task)
        if len(gap):
            gaps[task] = float(np.mean(gap[-LAST_PROBES:]))
    last = run.log_numbers()[-1]
    return Outcome(run.path, run.seed, collapsed, gaps, source, {k: last.get(k, math.nan) for k in END_HEALTH})


def outcomes(root: Path, setting: str) -> dict[str, list[Outcome]]:
    """model -> the outcome of each finished run of lamBERT and w/o ML in `root`/`setting`."""
    return {model: [outcome(d) for d in dirs if d.curve_is_complete()]
            for model, dirs in seed_dirs(root, setting).items() if model in PAIR}


def mcnemar(first: list[Outcome], second: list[Outcome], counted: str = "failed") -> tuple[int, int, float]:
    """(pairs where only the first failed, where only the second did, the exact two-sided McNemar p) over the
    seeds both have; `counted`: "failed" (the design's outcome) or "collapsed" (the follow-up's)."""
    a, b = ({o.seed: getattr(o, counted) for o in runs} for runs in (first, second))
    shared = sorted(set(a) & set(b))
    only_first = sum(a[s] and not b[s] for s in shared)
    only_second = sum(b[s] and not a[s] for s in shared)
    return only_first, only_second, mcnemar_p(only_first, only_second)


def paired_test(groups: dict[str, dict[str, list[Outcome]]], counted: str = "failed") -> str:
    """lamBERT against w/o ML over the seed pairs of every group together: the discordant pairs and the exact
    McNemar p, as the table and the prose about it say them."""
    tests = [mcnemar(found[PAIR[0]], found[PAIR[1]], counted) for found in groups.values()]
    only_lambert, only_noml = sum(t[0] for t in tests), sum(t[1] for t in tests)
    return (f"only lamBERT {counted} {only_lambert}, only w/o ML {only_noml}; "
            f"McNemar p = {mcnemar_p(only_lambert, only_noml):.2g}")


def mcnemar_p(only_first: int, only_second: int) -> float:
    """The exact two-sided McNemar p: a binomial test of the discordant pairs against one half."""
    discordant = only_first + only_second
    return float(stats.binomtest(only_first, discordant, 0.5).pvalue) if discordant else 1.0


def detectable_failure_rate(pairs: int, power: float = POWER) -> float:
    """The smallest failure rate q that the exact McNemar test at 5% tells, with `power`, from a model that never
    fails, over `pairs` seed pairs whose runs fail independently: what a "level" count could have seen. Every
    failure of the weaker model is then a discordant pair, so the test rejects when they number at least the
    fewest that all-one-way discordant pairs need."""
    needed = next((k for k in range(1, pairs + 1) if mcnemar_p(0, k) < ALPHA), None)
    if needed is None:
        return math.nan  # too few pairs for any count to be significant
    found = lambda q: float(stats.binom.sf(needed - 1, pairs, q)) - power
    return float(optimize.brentq(found, 1e-9, 1.0)) if found(1.0) > 0 else math.nan


def fisher(first: list[Outcome], second: list[Outcome], counted: str = "failed") -> float:
    """Fisher's exact two-sided p of the two failure counts, for runs that are not all paired."""
    k1, k2 = (sum(getattr(o, counted) for o in runs) for runs in (first, second))
    return float(stats.fisher_exact([[k1, len(first) - k1], [k2, len(second) - k2]])[1])


def rate(runs: list[Outcome], counted: str = "failed") -> str:
    """'k of n [low, high]': the runs that failed (or collapsed) with the 95% Clopper-Pearson interval."""
    k, n = sum(getattr(o, counted) for o in runs), len(runs)
    low, high = rate_interval(k / n, n) if n else (math.nan, math.nan)
    return f"{k} of {n} [{low:.2f}, {high:.2f}]"


def _row(name: str, model: str, runs: list[Outcome], test: str, counted: str) -> str:
    return (f"| {name} | {MODELS[model].label} | {len(runs)} | {sum(o.collapsed for o in runs)} | "
            f"{sum(not o.reads for o in runs)} | {rate(runs, counted) if runs else '—'} | {test} |")


def failure_table(groups: dict[str, dict[str, list[Outcome]]], counted: str = "failed") -> list[str]:
    """Markdown: per group (a sweep directory) and model, the runs that collapsed, that do not read, and the
    failure rate with its 95% Clopper-Pearson interval; per group the paired McNemar test; then all groups pooled,
    by McNemar over every pair where every run has its pair, else by Fisher's exact test. `counted`: the outcome
    the rate and the tests count, "failed" (collapsed or not reading, the design's) or "collapsed" alone."""
    if counted not in COUNTED:
        raise ValueError(f"counted must be one of {COUNTED}, not {counted!r}")
    lines = [f"| runs | model | runs | collapsed | not reading | {counted}, 95% interval | lamBERT against w/o ML |",
             "|---|---|---|---|---|---|---|"]
    pooled: dict[str, list[Outcome]] = {m: [] for m in PAIR}
    for name, found in groups.items():
        for model in PAIR:
            runs = found.get(model, [])
            pooled[model] += runs
            test = ""
            if model == PAIR[1] and all(found.get(m) for m in PAIR):
                test = f"paired by seed: {paired_test({name: found}, counted)}"
            lines.append(_row(name, model, runs, test, counted))
    if len(groups) > 1 and all(pooled.values()):
        paired = all({o.seed for o in found.get(PAIR[0], [])} == {o.seed for o in found.get(PAIR[1], [])}
                     for found in groups.values())
        if paired:  # every run has its pair: the discordant pairs of every group together
            pooled_test = f"paired: {paired_test(groups, counted)}"
        else:
            pooled_test = f"not all paired: Fisher p = {fisher(*(pooled[m] for m in PAIR), counted):.2g}"
        for model in PAIR:
            lines.append(_row("all of them", model, pooled[model], pooled_test if model == PAIR[1] else "", counted))
    return lines


def health_table(groups: dict[str, dict[str, list[Outcome]]]) -> list[str]:
    """Markdown: per group and model, the median [min, max] over its runs of the heads' feature spread and of the
    largest sublayer output at the last update: how the failures look inside the network (described, not tested)."""
    lines = ["| runs | model | runs | feature spread (`repr_spread`) at the end, median [min, max] | largest "
             "sublayer norm at the end, median [min, max] |", "|---|---|---|---|---|"]
    for name, found in groups.items():
        for model in PAIR:
            runs = found.get(model, [])
            cells = []
            for key, spec in zip(END_HEALTH, (".1e", ".1f")):
                values = np.array([o.end[key] for o in runs], dtype=float)
                values = values[~np.isnan(values)]
                cells.append(f"{np.median(values):{spec}} [{values.min():{spec}}, {values.max():{spec}}]"
                             if len(values) else "—")
            lines.append(f"| {name} | {MODELS[model].label} | {len(runs)} | {cells[0]} | {cells[1]} |")
    return lines
