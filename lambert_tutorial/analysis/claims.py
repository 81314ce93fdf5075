"""The paper's claims against our runs: one row per claim, our numbers, and a verdict computed from them.

Every number is a mean over the seeds found with its 95% bootstrap interval over seeds (`intervals.interval`,
scipy.stats.bootstrap, percentile method), of the return averaged over a window of the budget unless the row says
otherwise. Each comparison a claim makes is a difference between two models (or a model and a threshold) whose
interval either lies on the claimed side of 0 ("yes"), on the other side ("no"), or straddles it ("level"). A claim
holds when every comparison says yes, does not hold when one says no, and is "level" otherwise: a difference inside
the noise of the seeds is no verdict (so a claim that two models are the same reads "level" at best: seeds can
fail to tell them apart, never show them equal). With a single seed there is no interval, and the means decide.
Attention peak rates get binomial (Clopper-Pearson) intervals over observations instead. "not tested at this
budget" where the runs a claim needs are missing. (A single run's `evaluate` figures carry their own intervals over
its episodes, per_mission.json; a claim compares models over seeds, whose spread includes the episodes'.)

With three seeds a bootstrap interval is crude (a resample has 10 distinct means) and narrower than the true
uncertainty; it is still the honest minimum: a difference it does not separate from 0 is not a finding.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from lambert_tutorial.agents import MODEL_NAMES, MODELS, make_agent
from lambert_tutorial.analysis.curves import load_per_mission, seed_dirs, smoothed_curve
from lambert_tutorial.envs import VERB_PHRASES
from lambert_tutorial.grounding import attention_peaks
from lambert_tutorial.intervals import interval, rate_interval, with_interval
from lambert_tutorial.runs.directory import RunDir

HOLDS, FAILS, LEVEL, UNTESTED = "holds", "does not hold", "level", "not tested at this budget"
WINDOW = 0.2  # the share of the budget a windowed comparison averages over (its first or last 20%)
LAMBERTS = tuple(m for m in MODEL_NAMES if MODELS[m].has_attention)  # the two BERT networks
OTHERS = tuple(m for m in MODEL_NAMES if m != "lambert")  # the paper's comparison methods


@dataclass
class Claim:
    claim: str  # the paper's claim, in short
    ours: str  # our numbers
    rule: str  # how the verdict follows from them
    verdict: str


def show(values) -> str:
    values = np.asarray(values, dtype=float)
    return with_interval(values.mean(), interval(values)) if len(values) > 1 else f"{values.mean():.2f}"


def direction(above, below=None, threshold: float = 0.0) -> str:
    """Is mean(above) - mean(below) (or mean(above) - threshold) > 0 beyond the noise: yes, no or level."""
    low, high = interval(above) if below is None else interval(above, below)
    if below is None:
        low, high = low - threshold, high - threshold
    if low == high:  # no interval: the means decide
        return "yes" if low > 0 else "no" if low < 0 else "level"
    return "yes" if low > 0 else "no" if high < 0 else "level"


def verdict(directions) -> str:
    directions = list(directions)
    return FAILS if "no" in directions else HOLDS if all(d == "yes" for d in directions) else LEVEL


def mean(values) -> float:
    return float(np.mean(values))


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
    return int(RunDir(first).config().total_steps)


def reached(runs: dict[str, list[Path]], models, step: float) -> bool:
    """Every model has runs, and each of them logged up to `step`."""
    return all(runs.get(m) and all(smoothed_curve(d)[0][-1] >= step for d in runs[m]) for m in models)


def seeds_note(runs: dict[str, list[Path]], models) -> str:
    counts = {len(runs.get(m, [])) for m in models}
    return f" ({'/'.join(map(str, sorted(counts)))} seeds)" if counts != {3} else ""


def missing(claim: str, rule: str, what: str) -> Claim:
    return Claim(claim, f"runs missing: {what}", rule, UNTESTED)


def crossover_claim(root: Path, setting: str, claim: str) -> Claim:
    """The lamBERT models below CNN+GRU over the first 20% of a setting's budget and above it over the last 20%."""
    rule = ("holds if both lamBERT models' mean returns are below CNN+GRU's over the first 20% of the budget and "
            "above it over the last 20%, each difference beyond its 95% interval over seeds; level if one is inside")
    runs = seed_dirs(root, setting)
    if not runs or not reached(runs, MODEL_NAMES, budget(runs)):
        return missing(claim, rule, f"{setting} runs of every model, to the end of their budget")
    end = budget(runs)
    windows = {"first": (0, WINDOW * end), "last": ((1 - WINDOW) * end, end)}
    at = {m: {w: [mean_between(d, *span) for d in runs[m]] for w, span in windows.items()} for m in MODEL_NAMES}
    ours = "; ".join(f"{MODELS[m].label} {show(at[m]['first'])} → {show(at[m]['last'])}" for m in MODEL_NAMES)
    ours = f"mean over the first → last 20% of {end:,.0f} steps: {ours}{seeds_note(runs, MODEL_NAMES)}"
    return Claim(claim, ours, rule, verdict(
        [direction(at["cnn-gru"]["first"], at[m]["first"]) for m in LAMBERTS] +
        [direction(at[m]["last"], at["cnn-gru"]["last"]) for m in LAMBERTS]))


def scratch_claim(root: Path) -> Claim:
    return crossover_claim(root, "scratch", "From scratch (GoToObject): the lamBERT models start below CNN+GRU and "
                                            "end above it")


def multitask_crossover_claim(root: Path) -> Claim:
    return crossover_claim(root, "multitask", "Multitask (Fetch + GoToDoor): the lamBERT models start below CNN+GRU "
                                              "and end above it")


def multitask_claim(root: Path, low: float = 600_000, high: float = 800_000) -> Claim:
    claim = "Multitask (Fetch + GoToDoor): lamBERT highest at 600–800k steps"
    rule = "holds if lamBERT's mean return over 600–800k steps is above both others', beyond the 95% intervals"
    runs = seed_dirs(root, "multitask")
    if not runs or not reached(runs, MODEL_NAMES, high):
        return missing(claim, rule, f"multitask runs of every model, to {high:,.0f} steps")
    means = {m: [mean_between(d, low, high) for d in runs[m]] for m in MODEL_NAMES}
    ours = "; ".join(f"{MODELS[m].label} {show(means[m])}" for m in MODEL_NAMES) + seeds_note(runs, MODEL_NAMES)
    return Claim(claim, f"mean over 600–800k: {ours}", rule,
                 verdict(direction(means["lambert"], means[m]) for m in OTHERS))


def per_instruction_claim(root: Path) -> Claim:
    claim = "Per instruction (Fig. 5): lamBERT high on every verb phrase, the others weak on some"
    rule = ("does not hold if another model is above lamBERT on some verb phrase beyond the 95% interval over "
            "seeds; holds if not, and each other model is below lamBERT on some phrase beyond it; level otherwise")
    per_mission = load_per_mission(root)
    if any(m not in per_mission for m in MODEL_NAMES):
        return missing(claim, rule, "per_mission.json of every multitask model")
    values = {m: {p: [s[p] for s in seeds] for p in seeds[0]} for m, seeds in per_mission.items()}
    means = {m: {p: mean(v) for p, v in phrases.items()} for m, phrases in values.items()}
    worst = {m: min(means[m], key=means[m].get) for m in MODEL_NAMES}
    ours = "; ".join(f"{MODELS[m].label} lowest on \"{worst[m]}\" {show(values[m][worst[m]])}" for m in MODEL_NAMES)
    against = {m: {p: direction(values["lambert"][p], values[m][p]) for p in values["lambert"]} for m in OTHERS}
    if any(d == "no" for m in OTHERS for d in against[m].values()):
        return Claim(claim, ours, rule, FAILS)
    return Claim(claim, ours, rule, HOLDS if all("yes" in against[m].values() for m in OTHERS) else LEVEL)


def phrase_pattern_claim(root: Path, door_phrase: str = VERB_PHRASES[0]) -> Claim:
    """Fig. 5's pattern of the two other models: each seed's return on GoToDoor's one phrase against its mean over
    Fetch's five, paired by seed."""
    claim = f"Per instruction (Fig. 5): w/o ML lower on \"{door_phrase}\" than on Fetch's phrases, CNN+GRU higher"
    rule = (f"holds if, per seed, w/o ML's return on \"{door_phrase}\" minus its mean over Fetch's five phrases is "
            "below 0 and CNN+GRU's above 0, each beyond its 95% interval over seeds; does not hold if one is on the "
            "other side beyond it; level otherwise")
    per_mission = load_per_mission(root)
    if any(m not in per_mission for m in OTHERS):
        return missing(claim, rule, "per_mission.json of the multitask w/o ML and CNN+GRU")
    gaps = {m: [s[door_phrase] - mean([v for p, v in s.items() if p != door_phrase]) for s in per_mission[m]]
            for m in OTHERS}
    ours = "; ".join(f"{MODELS[m].label} \"{door_phrase}\" minus Fetch's phrases {show(g)}" for m, g in gaps.items())
    negated = [-g for g in gaps["lambert-noml"]]
    return Claim(claim, ours + seeds_note(per_mission, OTHERS), rule,
                 verdict([direction(negated), direction(gaps["cnn-gru"])]))


def transfer_claim(root: Path) -> Claim:
    claim = "Transfer (GoToObject from the multitask model): every model above its scratch curve, lamBERT fastest " \
            "and highest"
    rule = ("holds if each model's mean return over the transfer budget is above its scratch runs' over the same "
            "steps, and lamBERT's is the highest, over the budget and over its last 20%, each difference beyond its "
            "95% interval over seeds; level if one is inside")
    transfer, scratch = seed_dirs(root, "transfer"), seed_dirs(root, "scratch")
    if not transfer or not reached(transfer, MODEL_NAMES, budget(transfer)):
        return missing(claim, rule, "transfer runs of every model, to the end of their budget")
    end = budget(transfer)
    if not reached(scratch, MODEL_NAMES, end):
        return missing(claim, rule, f"scratch runs of every model, to the transfer budget of {end:,} steps")
    area = {m: [mean_between(d, 0, end) for d in transfer[m]] for m in MODEL_NAMES}
    base = {m: [mean_between(d, 0, end) for d in scratch[m]] for m in MODEL_NAMES}
    final = {m: [mean_between(d, (1 - WINDOW) * end, end) for d in transfer[m]] for m in MODEL_NAMES}
    ours = "; ".join(f"{MODELS[m].label} {show(area[m])} (scratch {show(base[m])}), last 20% {show(final[m])}"
                     for m in MODEL_NAMES)
    directions = ([direction(area[m], base[m]) for m in MODEL_NAMES]
                  + [direction(area["lambert"], area[m]) for m in OTHERS]
                  + [direction(final["lambert"], final[m]) for m in OTHERS])
    return Claim(claim, f"mean over 0–{end:,.0f} steps: {ours}{seeds_note(transfer, MODEL_NAMES)}", rule,
                 verdict(directions))


def transfer_others_claim(root: Path) -> Claim:
    """A claim of sameness: three seeds can fail to tell two models apart, never show them equal, so its best
    verdict is "level"."""
    claim = "Transfer: lamBERT (w/o ML) and CNN+GRU obtain almost the same return"
    rule = ("level (what the paper's \"almost the same\" predicts) if the difference of their mean returns over the "
            "transfer budget is inside its 95% interval over seeds; does not hold if one is above the other beyond it")
    runs = seed_dirs(root, "transfer")
    if not runs or not reached(runs, OTHERS, budget(runs)):
        return missing(claim, rule, "transfer runs of w/o ML and CNN+GRU, to the end of their budget")
    end = budget(runs)
    noml, cnn_gru = ([mean_between(d, 0, end) for d in runs[m]] for m in OTHERS)
    bounds, gap = interval(noml, cnn_gru), mean(noml) - mean(cnn_gru)
    ours = "; ".join(f"{MODELS[m].label} {show(v)}" for m, v in zip(OTHERS, (noml, cnn_gru)))
    ours += f"; difference {with_interval(gap, bounds, '+.2f') if bounds[0] != bounds[1] else f'{gap:+.2f}'}"
    return Claim(claim, f"mean over 0–{end:,.0f} steps: {ours}{seeds_note(runs, OTHERS)}", rule,
                 LEVEL if direction(noml, cnn_gru) == "level" else FAILS)


def reading_claim(root: Path) -> Claim:
    claim = "(Ours, not the paper's) each model reads its instruction: counterfactual gap on both multitask tasks"
    rule = ("holds if every model's gap (return under the true mission minus under another of the scene) is above "
            "0.2 on each task beyond the 95% interval over seeds; does not hold if one is below it beyond it")
    gaps: dict[str, dict[str, list[float]]] = {}
    for model, dirs in seed_dirs(root, "multitask").items():
        for d in dirs:
            for task, v in (d.per_mission() or {"per_task": {}})["per_task"].items():
                gaps.setdefault(model, {}).setdefault(task, []).append(v["gap"])
    if any(m not in gaps for m in MODEL_NAMES):
        return missing(claim, rule, "per_mission.json of every multitask model")
    ours = "; ".join(f"{MODELS[m].label} " + ", ".join(f"{t.split('-')[0]} {show(g)}" for t, g in gaps[m].items())
                     for m in MODEL_NAMES)
    return Claim(claim, ours, rule, verdict(direction(g, threshold=0.2) for m in MODEL_NAMES for g in gaps[m].values()))


ATTENTION_KINDS = {"type_on_object_or_door": "a type head peaks on objects and doors",
                   "color_on_named_object": "a color head peaks on the named object's color",
                   "word_on_color_word": "a word head peaks on the color word"}


def attention_claims(root: Path, layer: int = 1) -> list[Claim]:
    """Three rows, one per kind of head of Fig. 6."""
    claims = [f"Attention (Fig. 6, layer {layer + 1}): {text}" for text in ATTENTION_KINDS.values()]
    rule = ("holds if the best head of the finished multitask lamBERT (seed 0) peaks there more often than the best "
            "head of the same network untrained and than chance (for the color head also than a head that peaks on "
            "a random object or door in view), its 95% Clopper-Pearson interval over the observations of a random "
            "walk above them; does not hold if below the untrained one's (or the random object's); level otherwise")
    runs = seed_dirs(root, "multitask").get("lambert")
    if not runs or not runs[0].is_finished():
        return [missing(c, rule, "the finished multitask lamBERT") for c in claims]
    cfg, agent, tokenizer = runs[0].load_agent()
    torch.manual_seed(cfg.seed)
    untrained = make_agent(cfg.model, tokenizer).eval()
    trained, before = (attention_peaks(a, tokenizer, cfg.env_ids, layer=layer,
                                       n_obs=cfg.grounding.attention_observations) for a in (agent, untrained))
    rows = []
    for claim, kind in zip(claims, ATTENTION_KINDS):
        heads, n, chance = trained[kind]["per_head"], trained[kind]["observations"], trained[kind]["chance"]
        best, ref = max(heads), max(before[kind]["per_head"])
        (low, high), (ref_low, ref_high) = rate_interval(best, n), rate_interval(ref, before[kind]["observations"])
        blind = trained[kind].get("random_object", 0.0)  # a head blind to which object is named
        ours = (f"best head {heads.index(best) + 1}: {with_interval(best, (low, high))} of {n} observations "
                f"(untrained best {with_interval(ref, (ref_low, ref_high))}, chance {chance:.2f}"
                + (f", a random object or door {blind:.2f})" if blind else ")"))
        above = low > max(ref_high, chance, blind)
        rows.append(Claim(claim, ours, rule, HOLDS if above else FAILS if high < max(ref_low, blind) else LEVEL))
    return rows


CLAIMS = (scratch_claim, multitask_crossover_claim, multitask_claim, per_instruction_claim, phrase_pattern_claim,
          transfer_claim, transfer_others_claim, attention_claims, reading_claim)


def all_claims(root: Path) -> list[Claim]:
    """Every claim judged against the runs under `root`, in the table's order."""
    if not Path(root).is_dir():
        raise FileNotFoundError(f"runs directory {root} does not exist")
    found = []
    for make in CLAIMS:
        made = make(Path(root))
        found += made if isinstance(made, list) else [made]
    return found


def table_of(claims: list[Claim]) -> list[str]:
    """The markdown table of judged claims: the paper's claim, our numbers, the verdict, its rule."""
    lines = ["| claim (paper) | ours | verdict | rule |", "|---|---|---|---|"]
    return lines + [f"| {c.claim} | {c.ours} | **{c.verdict}** | {c.rule} |" for c in claims]


def claims_table(root: Path) -> list[str]:
    """The markdown table of every claim against the runs under `root`."""
    return table_of(all_claims(root))


def verdicts_beside(claims: list[Claim], before: list[Claim], names: tuple[str, str]) -> list[str]:
    """A markdown table of each claim's verdict on two sweeps, `before` first (names: theirs, in that order), and
    whether it changed: what re-running the sweep under other values did to the paper's claims."""
    if [c.claim for c in before] != [c.claim for c in claims]:
        raise ValueError("the two sweeps were judged on different claims")
    lines = [f"| claim (paper) | {names[0]} | {names[1]} | changed |", "|---|---|---|---|"]
    return lines + [f"| {c.claim} | **{b.verdict}** | **{c.verdict}** | {'yes' if b.verdict != c.verdict else 'no'} |"
                    for b, c in zip(before, claims)]
