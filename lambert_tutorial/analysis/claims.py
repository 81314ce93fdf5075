"""The paper's claims against our runs: one row per claim, our numbers, and a verdict computed from them.

Every number is a mean over the seeds found with its 95% t interval over seeds (`intervals.seed_interval`), of the
return averaged over a window of the budget (`windows`) unless the row says otherwise. Each comparison a claim makes
is a difference between two models (or a model and a threshold) whose interval either lies on the claimed side of 0
("yes"), on the other side ("no"), or straddles it ("level"). lamBERT against w/o ML is paired by seed (the two
start from the same network and the same first rollout), every other pair of models is compared by Welch's interval.
A claim holds when every comparison says yes, does not hold when one says no, and is "level" otherwise: a difference
inside the noise of the seeds is no verdict, and a level verdict names the smallest difference its runs could have
detected (80% power, `intervals.detectable_difference`), the largest over its level comparisons. A claim that two
models are the same reads "level" at best: seeds can fail to tell them apart, never show them equal. With a single
seed there is no interval, and the means decide. Where the runs' preset fixed its number of pairs before its runs
(the decisive experiment's eight, `config.PLANNED_SEEDS`), a row over fewer pairs is led by "interim, k of N
pairs:": a look at some of the pairs, not the design's verdict. Attention peak rates get binomial (Clopper-Pearson)
intervals over observations instead. "not tested at this budget" where the runs a claim needs are missing. (A single
run's `evaluate` figures carry their own intervals over its episodes, per_mission.json; a claim compares models over
seeds, whose spread includes the episodes'.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from lambert_tutorial import windows
from lambert_tutorial.agents import MODEL_NAMES, MODELS, make_agent
from lambert_tutorial.analysis.curves import seed_dirs, smoothed_curve
from lambert_tutorial.config import PLANNED_SEEDS
from lambert_tutorial.envs import VERB_PHRASES
from lambert_tutorial.grounding import attention_peaks
from lambert_tutorial.intervals import detectable_difference, rate_interval, seed_interval, with_interval
from lambert_tutorial.runs.directory import RunDir

HOLDS, FAILS, LEVEL, UNTESTED = "holds", "does not hold", "level", "not tested at this budget"
LAMBERTS = tuple(m for m in MODEL_NAMES if MODELS[m].has_attention)  # the two BERT networks
OTHERS = tuple(m for m in MODEL_NAMES if m != "lambert")  # the paper's comparison methods
PAIRED = frozenset(LAMBERTS)  # models whose runs of one seed share their start, compared seed by seed

PerSeed = dict[int, float]  # seed -> a run's figure


@dataclass
class Claim:
    claim: str  # the paper's claim, in short
    ours: str  # our numbers
    rule: str  # how the verdict follows from them
    verdict: str
    detectable: float = math.nan  # a level verdict: the smallest difference its runs could have detected
    key: str = ""  # its name in prose about verdicts: <!-- claim KEY --> (CLAIM_KEYS)
    pairs: tuple[int, int] = (0, 0)  # (in, planned) where the runs' design fixed its pairs (design_progress)

    @property
    def interim(self) -> bool:
        return self.pairs[0] < self.pairs[1]

    @property
    def verdict_text(self) -> str:
        """The verdict, a level one with its detectable difference, led by "interim, k of N pairs:" where the
        runs' design fixed more pairs than are in."""
        said = self.verdict
        if self.verdict == LEVEL and not math.isnan(self.detectable):
            said = f"{LEVEL} (no difference ≥ {self.detectable:.2f} detectable)"
        return as_interim(said, *self.pairs)


def as_interim(said: str, pairs: int, planned: int) -> str:
    """A verdict over `pairs` of the `planned` pairs a design fixed before its runs, led by "interim, k of N
    pairs:" while fewer are in: a look at some of them is not the design's verdict."""
    return f"interim, {pairs} of {planned} pairs: {said}" if pairs < planned else said


@dataclass(frozen=True)
class Direction:
    sign: str  # yes | no | level
    detectable: float = math.nan  # the smallest difference its test finds with 80% power; nan without an interval


def per_seed(dirs: list[RunDir], figure) -> PerSeed:
    """{seed: figure(run)} of a model's runs."""
    return {d.seed: figure(d) for d in dirs}


def is_paired(a: str, b: str) -> bool:
    """Whether two models' runs of one seed start alike (the two BERT networks)."""
    return a != b and {a, b} <= PAIRED


def samples(above: PerSeed, below: PerSeed | None, paired: bool):
    """The two samples a comparison reads: seed-matched lists where paired (and 2+ seeds are shared), else all."""
    if below is None:
        return list(above.values()), None, False
    shared = sorted(set(above) & set(below))
    if paired and len(shared) >= 2:
        return [above[s] for s in shared], [below[s] for s in shared], True
    return list(above.values()), list(below.values()), False


def show(values: PerSeed | list, spec: str = ".2f") -> str:
    """The mean over seeds with its 95% t interval ('0.66 [0.59, 0.74]'); the mean alone for one seed."""
    values = np.asarray(list(values.values()) if isinstance(values, dict) else values, dtype=float)
    return with_interval(values.mean(), seed_interval(values), spec) if len(values) > 1 else f"{values.mean():{spec}}"


def show_difference(above: PerSeed, below: PerSeed, paired: bool) -> str:
    """mean(above) - mean(below) with its interval (paired by seed where `paired`), as '+0.03 [-0.01, +0.07]'."""
    a, b, paired = samples(above, below, paired)
    gap, bounds = float(np.mean(a) - np.mean(b)), seed_interval(a, b, paired)
    text = with_interval(gap, bounds, "+.2f") if bounds[0] != bounds[1] else f"{gap:+.2f}"
    return f"{text}{f', paired over {len(a)} seeds' if paired else ''}"


def direction(above: PerSeed, below: PerSeed | None = None, threshold: float = 0.0,
              paired: bool = False) -> Direction:
    """Is mean(above) - mean(below) (or mean(above) - threshold) > 0 beyond the noise: yes, no or level. `paired`:
    seed by seed, over the seeds both have."""
    a, b, paired = samples(above, below, paired)
    low, high = seed_interval(a, b, paired)
    if b is None:
        low, high = low - threshold, high - threshold
    if low == high:  # no interval: the means decide
        return Direction("yes" if low > 0 else "no" if low < 0 else "level")
    sign = "yes" if low > 0 else "no" if high < 0 else "level"
    return Direction(sign, detectable_difference(a, b, paired) if sign == "level" else math.nan)


def between(above: str, below: str, values: dict[str, PerSeed]) -> Direction:
    """`direction` of model `above` against model `below`, paired where their seeds share a start."""
    return direction(values[above], values[below], paired=is_paired(above, below))


def judged(claim: str, ours: str, rule: str, directions) -> Claim:
    """The claim with the verdict its comparisons give: does not hold on one "no", holds on all "yes", else level
    with the largest detectable difference among its level comparisons."""
    directions = list(directions)
    signs = [d.sign for d in directions]
    if "no" in signs:
        return Claim(claim, ours, rule, FAILS)
    if all(s == "yes" for s in signs):
        return Claim(claim, ours, rule, HOLDS)
    level = [d.detectable for d in directions if d.sign == "level" and not math.isnan(d.detectable)]
    return Claim(claim, ours, rule, LEVEL, max(level) if level else math.nan)


def smoothed_at(run: Path, step: float) -> float:
    """The return smoothed over the last 5 updates, at the last logged step <= `step`."""
    steps, smooth = smoothed_curve(run)
    before = np.flatnonzero(steps <= step)
    return float(smooth[before[-1]]) if len(before) else float("nan")


def mean_in(run: Path, window: windows.Window) -> float:
    """Mean logged return over the updates in `window`."""
    steps, returns = smoothed_curve(run, window=1)
    inside = window.holds(steps)
    return float(returns[inside].mean()) if inside.any() else float("nan")


def mean_between(run: Path, low: float, high: float) -> float:
    """Mean logged return over the updates with `low` < step <= `high`."""
    return mean_in(run, windows.Window(low, high, f"{low:,.0f}–{high:,.0f} steps"))


def budget(runs: dict[str, list[Path]]) -> int:
    """The planned total steps of a setting's runs (their config)."""
    first = next(d for dirs in runs.values() for d in dirs)
    return int(RunDir(first).config().total_steps)


def reached(runs: dict[str, list[Path]], models, step: float) -> bool:
    """Every model has runs, and each of them logged up to `step`."""
    return all(runs.get(m) and all(smoothed_curve(d)[0][-1] >= step for d in runs[m]) for m in models)


def seeds_note(runs: dict[str, list], models) -> str:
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
    spans = {"first": windows.first(end), "last": windows.last(end)}
    at = {w: {m: per_seed(runs[m], lambda d: mean_in(d, span)) for m in MODEL_NAMES} for w, span in spans.items()}
    ours = "; ".join(f"{MODELS[m].label} {show(at['first'][m])} → {show(at['last'][m])}" for m in MODEL_NAMES)
    ours = f"mean over the first → last 20% of {end:,.0f} steps: {ours}{seeds_note(runs, MODEL_NAMES)}"
    return judged(claim, ours, rule, [between("cnn-gru", m, at["first"]) for m in LAMBERTS] +
                  [between(m, "cnn-gru", at["last"]) for m in LAMBERTS])


def scratch_claim(root: Path) -> Claim:
    return crossover_claim(root, "scratch", "From scratch (GoToObject): the lamBERT models start below CNN+GRU and "
                                            "end above it")


def multitask_crossover_claim(root: Path) -> Claim:
    return crossover_claim(root, "multitask", "Multitask (Fetch + GoToDoor): the lamBERT models start below CNN+GRU "
                                              "and end above it")


def multitask_claim(root: Path, window: windows.Window = windows.PAPER) -> Claim:
    claim = f"Multitask (Fetch + GoToDoor): lamBERT highest at {window.name}"
    rule = (f"holds if lamBERT's mean return over {window.name} is above both others', beyond the 95% "
            "intervals (against w/o ML paired by seed)")
    runs = seed_dirs(root, "multitask")
    if not runs or not reached(runs, MODEL_NAMES, window.high):
        return missing(claim, rule, f"multitask runs of every model, to {window.high:,.0f} steps")
    means = {m: per_seed(runs[m], lambda d: mean_in(d, window)) for m in MODEL_NAMES}
    ours = "; ".join(f"{MODELS[m].label} {show(means[m])}" for m in MODEL_NAMES) + seeds_note(runs, MODEL_NAMES)
    ours += f"; lamBERT − w/o ML {show_difference(means['lambert'], means['lambert-noml'], paired=True)}"
    return judged(claim, f"mean over {window.name}: {ours}", rule, (between("lambert", m, means) for m in OTHERS))


def per_mission_by_seed(root: Path, setting: str = "multitask") -> dict[str, dict[int, dict]]:
    """model -> {seed: its per_mission.json} for the evaluated runs of a setting."""
    found = {}
    for model, dirs in seed_dirs(root, setting).items():
        evaluated = {d.seed: d.per_mission() for d in dirs if d.per_mission_file.exists()}
        if evaluated:
            found[model] = evaluated
    return found


def phrase_means(per_mission: dict[str, dict[int, dict]]) -> dict[str, dict[str, PerSeed]]:
    """model -> verb phrase -> {seed: mean reward}."""
    return {m: {p: {s: e["per_phrase"][p]["mean"] for s, e in seeds.items()}
                for p in next(iter(seeds.values()))["per_phrase"]} for m, seeds in per_mission.items()}


def per_instruction_claim(root: Path) -> Claim:
    claim = "Per instruction (Fig. 5): lamBERT high on every verb phrase, the others weak on some"
    rule = ("does not hold if another model is above lamBERT on some verb phrase beyond the 95% interval over "
            "seeds; holds if not, and each other model is below lamBERT on some phrase beyond it; level otherwise")
    per_mission = per_mission_by_seed(root)
    if any(m not in per_mission for m in MODEL_NAMES):
        return missing(claim, rule, "per_mission.json of every multitask model")
    values = phrase_means(per_mission)
    worst = {m: min(values[m], key=lambda p: np.mean(list(values[m][p].values()))) for m in MODEL_NAMES}
    ours = "; ".join(f"{MODELS[m].label} lowest on \"{worst[m]}\" {show(values[m][worst[m]])}" for m in MODEL_NAMES)
    against = {m: {p: direction(values["lambert"][p], values[m][p], paired=is_paired("lambert", m))
                   for p in values["lambert"]} for m in OTHERS}
    if any(d.sign == "no" for m in OTHERS for d in against[m].values()):
        return Claim(claim, ours, rule, FAILS)
    if all(any(d.sign == "yes" for d in against[m].values()) for m in OTHERS):
        return Claim(claim, ours, rule, HOLDS)
    # level: some other model is nowhere below lamBERT beyond the noise; what its phrases could have shown
    level = [min(d.detectable for d in against[m].values()) for m in OTHERS
             if not any(d.sign == "yes" for d in against[m].values())]
    return Claim(claim, ours, rule, LEVEL, max(level))


def phrase_pattern_claim(root: Path, door_phrase: str = VERB_PHRASES[0]) -> Claim:
    """Fig. 5's pattern of the two other models: each seed's return on GoToDoor's one phrase against its mean over
    Fetch's five, paired by seed."""
    claim = f"Per instruction (Fig. 5): w/o ML lower on \"{door_phrase}\" than on Fetch's phrases, CNN+GRU higher"
    rule = (f"holds if, per seed, w/o ML's return on \"{door_phrase}\" minus its mean over Fetch's five phrases is "
            "below 0 and CNN+GRU's above 0, each beyond its 95% interval over seeds; does not hold if one is on the "
            "other side beyond it; level otherwise")
    per_mission = per_mission_by_seed(root)
    if any(m not in per_mission for m in OTHERS):
        return missing(claim, rule, "per_mission.json of the multitask w/o ML and CNN+GRU")
    values = phrase_means(per_mission)
    gaps = {m: {s: values[m][door_phrase][s] - np.mean([v[s] for p, v in values[m].items() if p != door_phrase])
                for s in values[m][door_phrase]} for m in OTHERS}
    ours = "; ".join(f"{MODELS[m].label} \"{door_phrase}\" minus Fetch's phrases {show(g)}" for m, g in gaps.items())
    negated = {s: -g for s, g in gaps["lambert-noml"].items()}
    return judged(claim, ours + seeds_note(per_mission, OTHERS), rule, [direction(negated), direction(gaps["cnn-gru"])])


def transfer_claim(root: Path) -> Claim:
    claim = "Transfer (GoToObject from the multitask model): every model above its scratch curve, lamBERT fastest " \
            "and highest"
    rule = ("holds if each model's mean return over the transfer budget is above its scratch runs' over the same "
            "steps, and lamBERT's is the highest, over the budget and over its last 20%, each difference beyond its "
            "95% interval over seeds (against w/o ML paired by seed); level if one is inside")
    transfer, scratch = seed_dirs(root, "transfer"), seed_dirs(root, "scratch")
    if not transfer or not reached(transfer, MODEL_NAMES, budget(transfer)):
        return missing(claim, rule, "transfer runs of every model, to the end of their budget")
    end = budget(transfer)
    if not reached(scratch, MODEL_NAMES, end):
        return missing(claim, rule, f"scratch runs of every model, to the transfer budget of {end:,} steps")
    area = {m: per_seed(transfer[m], lambda d: mean_in(d, windows.whole(end))) for m in MODEL_NAMES}
    base = {m: per_seed(scratch[m], lambda d: mean_in(d, windows.whole(end))) for m in MODEL_NAMES}
    final = {m: per_seed(transfer[m], lambda d: mean_in(d, windows.last(end))) for m in MODEL_NAMES}
    ours = "; ".join(f"{MODELS[m].label} {show(area[m])} (scratch {show(base[m])}), last 20% {show(final[m])}"
                     for m in MODEL_NAMES)
    # a transfer run and a scratch run of one seed start from different networks: Welch, not paired
    directions = ([direction(area[m], base[m]) for m in MODEL_NAMES]
                  + [between("lambert", m, area) for m in OTHERS] + [between("lambert", m, final) for m in OTHERS])
    return judged(claim, f"mean over 0–{end:,.0f} steps: {ours}{seeds_note(transfer, MODEL_NAMES)}", rule,
                  directions)


def transfer_others_claim(root: Path) -> Claim:
    """A claim of sameness: seeds can fail to tell two models apart, never show them equal, so its best verdict is
    "level"."""
    claim = "Transfer: lamBERT (w/o ML) and CNN+GRU obtain almost the same return"
    rule = ("level (what the paper's \"almost the same\" predicts) if the difference of their mean returns over the "
            "transfer budget is inside its 95% interval over seeds; does not hold if one is above the other beyond it")
    runs = seed_dirs(root, "transfer")
    if not runs or not reached(runs, OTHERS, budget(runs)):
        return missing(claim, rule, "transfer runs of w/o ML and CNN+GRU, to the end of their budget")
    end = budget(runs)
    values = {m: per_seed(runs[m], lambda d: mean_in(d, windows.whole(end))) for m in OTHERS}
    ours = "; ".join(f"{MODELS[m].label} {show(v)}" for m, v in values.items())
    ours += f"; difference {show_difference(values['lambert-noml'], values['cnn-gru'], paired=False)}"
    found = between("lambert-noml", "cnn-gru", values)
    return Claim(claim, f"mean over 0–{end:,.0f} steps: {ours}{seeds_note(runs, OTHERS)}", rule,
                 LEVEL if found.sign == "level" else FAILS, found.detectable)


def reading_claim(root: Path) -> Claim:
    claim = "(Ours, not the paper's) each model reads its instruction: counterfactual gap on both multitask tasks"
    rule = ("holds if every model's gap (return under the true mission minus under another of the scene) is above "
            "0.2 on each task beyond the 95% interval over seeds; does not hold if one is below it beyond it")
    gaps: dict[str, dict[str, PerSeed]] = {}
    for model, seeds in per_mission_by_seed(root).items():
        for seed, evaluation in seeds.items():
            for task, v in evaluation["per_task"].items():
                gaps.setdefault(model, {}).setdefault(task, {})[seed] = v["gap"]
    if any(m not in gaps for m in MODEL_NAMES):
        return missing(claim, rule, "per_mission.json of every multitask model")
    ours = "; ".join(f"{MODELS[m].label} " + ", ".join(f"{t.split('-')[0]} {show(g)}" for t, g in gaps[m].items())
                     for m in MODEL_NAMES)
    return judged(claim, ours, rule, (direction(g, threshold=0.2) for m in MODEL_NAMES for g in gaps[m].values()))


# The paper's question, setting by setting: what the mask loss does, lamBERT against w/o ML paired by seed, over the
# window each setting's figure is read at (the paper: multitask at 600-800k, transfer over its whole budget).
MASK_LOSS_WINDOWS = {"scratch": windows.last, "multitask": lambda budget: windows.PAPER, "transfer": windows.whole}


def mask_loss_pairs(root: Path, setting: str) -> tuple[windows.Window, dict[str, PerSeed]] | None:
    """(the window, {model: {seed: mean return over it}}) of lamBERT and w/o ML in a setting, the window each
    setting's figure is read at; None where either model's runs are missing or have not reached its end."""
    runs = seed_dirs(root, setting)
    if not runs or not all(runs.get(m) for m in LAMBERTS):
        return None
    window = MASK_LOSS_WINDOWS[setting](budget(runs))
    if not reached(runs, LAMBERTS, window.high):
        return None
    return window, {m: per_seed(runs[m], lambda d: mean_in(d, window)) for m in LAMBERTS}


def mask_loss_claims(root: Path) -> list[Claim]:
    """One row per setting: lamBERT minus w/o ML, paired by seed."""
    rows = []
    for setting in MASK_LOSS_WINDOWS:
        claim = f"The mask loss helps ({setting}): lamBERT above w/o ML"
        rule = ("holds if lamBERT minus w/o ML, paired by seed, is above 0 beyond its 95% paired t interval; does "
                "not hold if below it; level otherwise")
        found = mask_loss_pairs(root, setting)
        if found is None:
            rows.append(missing(claim, rule, f"{setting} runs of lamBERT and w/o ML, to the end of their window"))
            continue
        window, values = found
        ours = (f"mean over {window.name}: lamBERT − w/o ML "
                f"{show_difference(values['lambert'], values['lambert-noml'], paired=True)}")
        rows.append(judged(claim, ours, rule, [between("lambert", "lambert-noml", values)]))
    return rows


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


CLAIMS = (mask_loss_claims, scratch_claim, multitask_crossover_claim, multitask_claim, per_instruction_claim,
          phrase_pattern_claim, transfer_claim, transfer_others_claim, attention_claims, reading_claim)


# Each row's name, in the table's order: what a sentence about a verdict tags itself with, <!-- claim KEY -->, so
# that tests/test_verdict_prose.py can hold the sentence to the row.
CLAIM_KEYS = ("mask-loss-scratch", "mask-loss-multitask", "mask-loss-transfer", "scratch-crossover",
              "multitask-crossover", "multitask-highest", "per-instruction", "fig5-pattern", "transfer",
              "transfer-sameness", "attention-type", "attention-color", "attention-word", "reading")


# The setting whose seeds each row's verdict stands on (the attention rows read one network on observations).
ROW_SETTINGS = {"mask-loss-scratch": "scratch", "mask-loss-multitask": "multitask", "mask-loss-transfer": "transfer",
                "scratch-crossover": "scratch", "multitask-crossover": "multitask", "multitask-highest": "multitask",
                "per-instruction": "multitask", "fig5-pattern": "multitask", "transfer": "transfer",
                "transfer-sameness": "transfer", "reading": "multitask"}


def design_progress(root: Path, setting: str) -> tuple[int, int]:
    """(lamBERT / w/o ML pairs of `setting` in, pairs planned) where the runs' preset fixed its seeds before its
    runs (`config.PLANNED_SEEDS`: the decisive experiment's eight); (0, 0) where it fixed none."""
    runs = seed_dirs(root, setting)
    if not runs:
        return 0, 0
    planned = PLANNED_SEEDS.get(next(iter(runs.values()))[0].read_config().get("preset"), ())
    return len(set(planned).intersection(*({d.seed for d in runs.get(m, [])} for m in LAMBERTS))), len(planned)


def all_claims(root: Path, progress: bool = False) -> list[Claim]:
    """Every claim judged against the runs under `root`, in the table's order, each with its key; `progress`: a
    tqdm bar over the rows (the attention rows play 1,000 observations)."""
    if not Path(root).is_dir():
        raise FileNotFoundError(f"runs directory {root} does not exist")
    found = []
    for make in tqdm(CLAIMS, desc=f"claims on {root}", unit="row", disable=not progress, leave=False):
        made = make(Path(root))
        found += made if isinstance(made, list) else [made]
    for key, claim in zip(CLAIM_KEYS, found, strict=True):
        claim.key = key
        if claim.verdict != UNTESTED and key in ROW_SETTINGS:
            claim.pairs = design_progress(Path(root), ROW_SETTINGS[key])
    return found


def table_of(claims: list[Claim]) -> list[str]:
    """The markdown table of judged claims: the paper's claim, our numbers, the verdict, its rule."""
    lines = ["| claim (paper) | ours | verdict | rule |", "|---|---|---|---|"]
    return lines + [f"| {c.claim} | {c.ours} | **{c.verdict_text}** | {c.rule} |" for c in claims]


def claims_table(root: Path) -> list[str]:
    """The markdown table of every claim against the runs under `root`."""
    return table_of(all_claims(root))


def verdicts_beside(claims: list[Claim], before: list[Claim], names: tuple[str, str]) -> list[str]:
    """A markdown table of each claim's verdict on two sweeps, `before` first (names: theirs, in that order), and
    whether it changed: what re-running the sweep under other values did to the paper's claims."""
    if [c.claim for c in before] != [c.claim for c in claims]:
        raise ValueError("the two sweeps were judged on different claims")
    lines = [f"| claim (paper) | {names[0]} | {names[1]} | changed |", "|---|---|---|---|"]
    return lines + [f"| {c.claim} | **{b.verdict_text}** | **{c.verdict_text}** | "
                    f"{'yes' if b.verdict != c.verdict else 'no'} |"
                    for b, c in zip(before, claims)]
