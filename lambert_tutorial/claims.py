"""The paper's claims against our runs: one row per claim, our numbers, and a verdict computed from them.

Every number is a mean ± 0.5σ over the seeds found (the paper's bands), of the return smoothed over the last 5
updates at a named step unless the row says otherwise. A verdict is "holds" or "does not hold" by the rule the row
states; "not tested at this budget" where the runs it needs are missing.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from lambert_tutorial.agents import make_agent
from lambert_tutorial.config import MODELS, from_dict
from lambert_tutorial.evaluate import load_run
from lambert_tutorial.grounding import attention_peaks
from lambert_tutorial.plots import MODEL_LABELS
from lambert_tutorial.results import load_per_mission, seed_dirs, smoothed_curve
from lambert_tutorial.runlog import load_final, read_config

HOLDS, FAILS, UNTESTED = "holds", "does not hold", "not tested at this budget"
LAMBERTS = ("lambert", "lambert-noml")
PEAK_LEVEL = 0.5  # a head "peaks" on a kind of token when its most-attended token is of that kind this often


@dataclass
class Claim:
    claim: str  # the paper's claim, in short
    ours: str  # our numbers
    rule: str  # how the verdict follows from them
    verdict: str


def band(values) -> tuple[float, float]:
    """(mean, 0.5σ) over seeds."""
    values = np.asarray(values, dtype=float)
    return float(values.mean()), float(0.5 * values.std())


def show(values) -> str:
    mean, half = band(values)
    return f"{mean:.2f} ± {half:.2f}"


def smoothed_at(run: Path, step: float) -> float:
    """The return smoothed over the last 5 updates, at the last logged step <= `step`."""
    steps, smooth = smoothed_curve(run)
    before = np.flatnonzero(steps <= step)
    return float(smooth[before[-1]]) if len(before) else float("nan")


def mean_between(run: Path, low: float, high: float) -> float:
    """Mean logged return over the updates with `low` <= step <= `high`."""
    steps, smooth = smoothed_curve(run, window=1)
    inside = (steps >= low) & (steps <= high)
    return float(smooth[inside].mean()) if inside.any() else float("nan")


def budget(runs: dict[str, list[Path]]) -> int:
    """The planned total steps of a setting's runs (their config)."""
    first = next(d for dirs in runs.values() for d in dirs)
    return int(from_dict(read_config(first)).total_steps)


def reached(runs: dict[str, list[Path]], models, step: float) -> bool:
    """Every model has runs, and each of them logged up to `step`."""
    return all(runs.get(m) and all(smoothed_curve(d)[0][-1] >= step for d in runs[m]) for m in models)


def seeds_note(runs: dict[str, list[Path]], models) -> str:
    counts = {len(runs.get(m, [])) for m in models}
    return f" ({'/'.join(map(str, sorted(counts)))} seeds)" if counts != {3} else ""


def missing(claim: str, rule: str, what: str) -> Claim:
    return Claim(claim, f"runs missing: {what}", rule, UNTESTED)


def scratch_claim(root: Path) -> Claim:
    claim = "From scratch (GoToObject): the lamBERT models start below CNN+GRU and end above it"
    rule = "holds if both lamBERT means are below CNN+GRU's at 20% of the budget and above it at the end"
    runs = seed_dirs(root, "scratch")
    if not runs or not reached(runs, MODELS, budget(runs)):
        return missing(claim, rule, "scratch runs of every model, to the end of their budget")
    end = budget(runs)
    early = 0.2 * end
    at = {m: {s: [smoothed_at(d, s) for d in runs[m]] for s in (early, end)} for m in MODELS}
    ours = "; ".join(f"{MODEL_LABELS[m]} {show(at[m][early])} → {show(at[m][end])}" for m in MODELS)
    ours = f"at {early:,.0f} → {end:,.0f} steps: {ours}{seeds_note(runs, MODELS)}"
    cnn = {s: band(at["cnn-gru"][s])[0] for s in (early, end)}
    holds = all(band(at[m][early])[0] < cnn[early] and band(at[m][end])[0] > cnn[end] for m in LAMBERTS)
    return Claim(claim, ours, rule, HOLDS if holds else FAILS)


def multitask_claim(root: Path, low: float = 600_000, high: float = 800_000) -> Claim:
    claim = "Multitask (Fetch + GoToDoor): lamBERT highest at 600–800k steps"
    rule = "holds if lamBERT's mean return over 600–800k steps is above both others'"
    runs = seed_dirs(root, "multitask")
    if not runs or not reached(runs, MODELS, high):
        return missing(claim, rule, f"multitask runs of every model, to {high:,.0f} steps")
    means = {m: [mean_between(d, low, high) for d in runs[m]] for m in MODELS}
    ours = "; ".join(f"{MODEL_LABELS[m]} {show(means[m])}" for m in MODELS) + seeds_note(runs, MODELS)
    top = max(MODELS, key=lambda m: band(means[m])[0])
    return Claim(claim, f"mean over 600–800k: {ours}", rule, HOLDS if top == "lambert" else FAILS)


def per_instruction_claim(root: Path) -> Claim:
    claim = "Per instruction (Fig. 5): lamBERT high on every verb phrase, the others weak on some"
    rule = "holds if lamBERT's reward is at least each other model's on every verb phrase (means over seeds)"
    per_mission = load_per_mission(root)
    if any(m not in per_mission for m in MODELS):
        return missing(claim, rule, "per_mission.json of every multitask model")
    means = {m: {p: float(np.mean([s[p] for s in seeds])) for p in seeds[0]} for m, seeds in per_mission.items()}
    worst = {m: min(means[m], key=means[m].get) for m in MODELS}
    ours = "; ".join(f"{MODEL_LABELS[m]} lowest on \"{worst[m]}\" {means[m][worst[m]]:.2f}" for m in MODELS)
    holds = all(means["lambert"][p] >= means[m][p] for m in MODELS for p in means["lambert"])
    return Claim(claim, ours, rule, HOLDS if holds else FAILS)


def transfer_claim(root: Path) -> Claim:
    claim = "Transfer (GoToObject from the multitask model): every model above its scratch curve, lamBERT fastest " \
            "and highest"
    rule = ("holds if each model's mean return over the transfer budget is above its scratch run's over the same "
            "steps, and lamBERT's is the highest, both over the budget and at its end")
    transfer, scratch = seed_dirs(root, "transfer"), seed_dirs(root, "scratch")
    if not transfer or not reached(transfer, MODELS, budget(transfer)):
        return missing(claim, rule, "transfer runs of every model, to the end of their budget")
    end = budget(transfer)
    if not reached(scratch, MODELS, end):
        return missing(claim, rule, f"scratch runs of every model, to the transfer budget of {end:,} steps")
    area = {m: [mean_between(d, 0, end) for d in transfer[m]] for m in MODELS}
    base = {m: [mean_between(d, 0, end) for d in scratch[m]] for m in MODELS}
    final = {m: [smoothed_at(d, end) for d in transfer[m]] for m in MODELS}
    ours = "; ".join(f"{MODEL_LABELS[m]} {show(area[m])} (scratch {show(base[m])}), at the end {show(final[m])}"
                     for m in MODELS)
    mean = lambda x: band(x)[0]
    holds = (all(mean(area[m]) > mean(base[m]) for m in MODELS)
             and max(MODELS, key=lambda m: mean(area[m])) == "lambert"
             and max(MODELS, key=lambda m: mean(final[m])) == "lambert")
    return Claim(claim, f"mean over 0–{end:,.0f} steps: {ours}{seeds_note(transfer, MODELS)}", rule,
                 HOLDS if holds else FAILS)


def reading_claim(root: Path) -> Claim:
    claim = "(Ours, not the paper's) each model reads its instruction: counterfactual gap on both multitask tasks"
    rule = "holds if every model's gap (return under the true mission minus under another of the scene) is >= 0.2 " \
           "on each task"
    gaps: dict[str, dict[str, list[float]]] = {}
    for model, dirs in seed_dirs(root, "multitask").items():
        for d in dirs:
            if (d / "per_mission.json").exists():
                for task, v in json.loads((d / "per_mission.json").read_text())["per_task"].items():
                    gaps.setdefault(model, {}).setdefault(task, []).append(v["gap"])
    if any(m not in gaps for m in MODELS):
        return missing(claim, rule, "per_mission.json of every multitask model")
    ours = "; ".join(f"{MODEL_LABELS[m]} " + ", ".join(f"{t.split('-')[0]} {show(g)}" for t, g in gaps[m].items())
                     for m in MODELS)
    holds = all(band(g)[0] >= 0.2 for m in MODELS for g in gaps[m].values())
    return Claim(claim, ours, rule, HOLDS if holds else FAILS)


ATTENTION_KINDS = {"type_on_object_or_door": "a type head peaks on objects and doors",
                   "color_on_named_object": "a color head peaks on the named object's color",
                   "word_on_color_word": "a word head peaks on the color word"}


def attention_claims(root: Path, layer: int = 1) -> list[Claim]:
    """Three rows, one per kind of head of Fig. 6."""
    claims = [f"Attention (Fig. 6, layer {layer + 1}): {text}" for text in ATTENTION_KINDS.values()]
    rule = (f"holds if some head of the finished multitask lamBERT (seed 0) peaks there in >= {PEAK_LEVEL:.0%} of "
            f"the observations of a random walk and more often than any head of the same network untrained")
    runs = seed_dirs(root, "multitask").get("lambert")
    if not runs or not load_final(runs[0])["complete"]:
        return [missing(c, rule, "the finished multitask lamBERT") for c in claims]
    cfg, agent, tokenizer = load_run(runs[0], torch.device("cpu"))
    torch.manual_seed(cfg.seed)
    untrained = make_agent(cfg.model, tokenizer).eval()
    trained, before = (attention_peaks(a, tokenizer, cfg.env_ids, layer=layer) for a in (agent, untrained))
    rows = []
    for claim, kind in zip(claims, ATTENTION_KINDS):
        heads = trained[kind]["per_head"]
        best, ref = max(heads), max(before[kind]["per_head"])
        ours = (f"best head {heads.index(best) + 1}: {best:.2f} of {trained[kind]['observations']} observations "
                f"(untrained best {ref:.2f}, chance {trained[kind]['chance']:.2f})")
        rows.append(Claim(claim, ours, rule, HOLDS if best >= PEAK_LEVEL and best > ref else FAILS))
    return rows


CLAIMS = (scratch_claim, multitask_claim, per_instruction_claim, transfer_claim, attention_claims, reading_claim)


def claims_table(root: Path) -> list[str]:
    """The markdown table of every claim against the runs under `root`."""
    if not Path(root).is_dir():
        raise FileNotFoundError(f"runs directory {root} does not exist")
    lines = ["| claim (paper) | ours | verdict | rule |", "|---|---|---|---|"]
    for make in CLAIMS:
        made = make(Path(root))
        for c in made if isinstance(made, list) else [made]:
            lines.append(f"| {c.claim} | {c.ours} | **{c.verdict}** | {c.rule} |")
    return lines
