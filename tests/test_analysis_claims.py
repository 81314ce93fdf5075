"""The claims table: each verdict follows its rule from the runs' numbers, and missing runs are said so."""

import csv
import json
import re

import pytest
import torch

import lambert_tutorial.analysis.claims as claims
from lambert_tutorial.agents import AgentOutput
from lambert_tutorial.analysis.claims import FAILS, HOLDS, LEVEL, UNTESTED, claims_table
from lambert_tutorial.config import DECISIVE_SEEDS, preset_config, to_dict
from lambert_tutorial.envs import FETCH, GOTO_DOOR, N_ACTIONS
from lambert_tutorial.grounding import SCENERY, attention_peaks
from lambert_tutorial.runs.directory import RunDir
from lambert_tutorial.runs.train import train
from lambert_tutorial.tokenizer import N_CELLS, Tokenizer

STEP = 8064


def fake_run(root, setting, model, seed, returns, per_mission=None, preset="small"):
    """A run directory whose log holds `returns`, one per update of STEP env steps."""
    cfg = preset_config(preset, setting, model, seed)
    cfg.total_steps = STEP * len(returns)
    run = RunDir.of(root, setting, model, seed)
    run.path.mkdir(parents=True)
    run.write_config(to_dict(cfg))
    with open(run.log_file, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["update", "step", "return_mean"])
        writer.writerows((u + 1, STEP * (u + 1), r) for u, r in enumerate(returns))
    if per_mission is not None:
        run.per_mission_file.write_text(json.dumps(per_mission))
    return run


def rising(start, end, n=50):
    return [start + (end - start) * u / (n - 1) for u in range(n)]


def row_of(lines, text):
    (row,) = [line for line in lines if text in line]
    return row


def test_scratch_holds_when_the_lamberts_start_below_and_end_above_cnn_gru(tmp_path):
    for seed in range(3):
        fake_run(tmp_path, "scratch", "lambert", seed, rising(0.01 * seed, 0.9 + 0.01 * seed))
        fake_run(tmp_path, "scratch", "lambert-noml", seed, rising(0.0, 0.85 - 0.01 * seed))
        fake_run(tmp_path, "scratch", "cnn-gru", seed, rising(0.5, 0.6))
    c = claims.scratch_claim(tmp_path)
    assert c.verdict == HOLDS
    # the last 20% of the ramps to 0.90, 0.91, 0.92 (updates 41-50): 0.8173 + 0.01 seed, and their t interval:
    # 0.8273 +- t(0.975, 2) 0.01 / sqrt(3) = 0.8273 +- 0.0248
    assert re.search(r"lamBERT \(prop\.\) 0\.09 \[0\.07, 0\.12\] → 0\.83 \[0\.80, 0\.85\]", c.ours), c.ours


def test_scratch_does_not_hold_when_cnn_gru_ends_above(tmp_path):
    for seed in range(3):
        for model in ("lambert", "lambert-noml"):
            fake_run(tmp_path, "scratch", model, seed, rising(0.0, 0.5 + 0.01 * seed))
        fake_run(tmp_path, "scratch", "cnn-gru", seed, rising(0.3, 0.9))
    assert claims.scratch_claim(tmp_path).verdict == FAILS


def test_scratch_is_level_when_an_end_difference_is_inside_the_noise_of_the_seeds(tmp_path):
    for seed, end in enumerate((0.5, 0.7, 0.9)):  # lamBERT's seeds spread around CNN+GRU's end
        for model in ("lambert", "lambert-noml"):
            fake_run(tmp_path, "scratch", model, seed, rising(0.0, end))
        fake_run(tmp_path, "scratch", "cnn-gru", seed, rising(0.4, 0.62 + 0.01 * seed))
    c = claims.scratch_claim(tmp_path)
    assert c.verdict == LEVEL, c.ours


def test_a_missing_model_or_an_unfinished_run_leaves_the_claim_untested(tmp_path):
    for model in ("lambert", "lambert-noml"):
        fake_run(tmp_path, "scratch", model, 0, rising(0.0, 0.9))
    assert claims.scratch_claim(tmp_path).verdict == UNTESTED  # no CNN+GRU
    fake_run(tmp_path, "scratch", "cnn-gru", 0, rising(0.5, 0.6, n=10))
    run = RunDir.of(tmp_path, "scratch", "cnn-gru", 0)
    cfg = run.read_config()
    cfg["total_steps"] = 50 * STEP  # planned 50 updates, logged 10
    run.write_config(cfg)
    c = claims.scratch_claim(tmp_path)
    assert c.verdict == UNTESTED and c.ours.startswith("runs missing")


def test_multitask_holds_only_when_lambert_is_highest_between_600k_and_800k(tmp_path):
    for model, level in (("lambert", 0.7), ("lambert-noml", 0.6), ("cnn-gru", 0.65)):
        fake_run(tmp_path, "multitask", model, 0, [level] * 100)
    assert claims.multitask_claim(tmp_path).verdict == HOLDS
    assert "(1 seeds)" in claims.multitask_claim(tmp_path).ours
    log = RunDir.of(tmp_path, "multitask", "cnn-gru", 0).log_file
    rows = log.read_text().splitlines()
    log.write_text("\n".join(rows[:75] + [f"{u},{u * STEP},0.9" for u in range(75, 101)]) + "\n")
    assert claims.multitask_claim(tmp_path).verdict == FAILS  # CNN+GRU rises above it late


def test_multitask_crossover_reads_the_first_and_last_20_percent_of_the_multitask_budget(tmp_path):
    for seed in range(3):  # CNN+GRU ahead over the first 20 of 100 updates, both lamBERT models ahead over the last
        for model in ("lambert", "lambert-noml"):
            fake_run(tmp_path, "multitask", model, seed, rising(0.0, 0.9 + 0.01 * seed, n=100))
        fake_run(tmp_path, "multitask", "cnn-gru", seed, rising(0.3 + 0.01 * seed, 0.6, n=100))
    c = claims.multitask_crossover_claim(tmp_path)
    assert c.verdict == HOLDS and c.ours.startswith("mean over the first → last 20% of 806,400 steps"), c.ours
    assert c.claim.startswith("Multitask") and claims.scratch_claim(tmp_path).verdict == UNTESTED  # no scratch runs
    for seed in range(3):  # w/o ML stays low: it never rises above CNN+GRU
        log = RunDir.of(tmp_path, "multitask", "lambert-noml", seed).log_file
        log.write_text("update,step,return_mean\n" + "".join(f"{u},{u * STEP},0.1\n" for u in range(1, 101)))
    assert claims.multitask_crossover_claim(tmp_path).verdict == FAILS


def test_the_transfer_sameness_claim_is_level_inside_the_noise_and_fails_beyond_it(tmp_path):
    for seed, noise in enumerate((-0.1, 0.0, 0.1)):
        fake_run(tmp_path, "transfer", "lambert-noml", seed, [0.5 + noise] * 25)
        fake_run(tmp_path, "transfer", "cnn-gru", seed, [0.52 - noise] * 25)
    c = claims.transfer_others_claim(tmp_path)
    assert c.verdict == LEVEL and "difference -0.02 [" in c.ours, c.ours  # the best a sameness claim can get
    for seed in range(3):
        fake_run(tmp_path / "apart", "transfer", "lambert-noml", seed, [0.2 + 0.01 * seed] * 25)
        fake_run(tmp_path / "apart", "transfer", "cnn-gru", seed, [0.6 + 0.01 * seed] * 25)
    assert claims.transfer_others_claim(tmp_path / "apart").verdict == FAILS
    assert claims.transfer_others_claim(tmp_path / "none").verdict == UNTESTED


def per_mission(phrases, gap=0.3):
    return {"per_phrase": {p: {"mean": v} for p, v in phrases.items()},
            "per_task": {"Fetch-5x5-N2": {"gap": gap}, "GoToDoor-5x5": {"gap": gap}}}


def test_per_instruction_and_reading_follow_the_evaluations(tmp_path):
    fake_run(tmp_path, "multitask", "lambert", 0, [0.5], per_mission({"go to the": 0.8, "get a": 0.9}))
    fake_run(tmp_path, "multitask", "lambert-noml", 0, [0.5], per_mission({"go to the": 0.3, "get a": 0.9}))
    fake_run(tmp_path, "multitask", "cnn-gru", 0, [0.5], per_mission({"go to the": 0.7, "get a": 0.8}, gap=0.1))
    c = claims.per_instruction_claim(tmp_path)
    assert c.verdict == HOLDS and 'lowest on "go to the" 0.30' in c.ours
    assert claims.reading_claim(tmp_path).verdict == FAILS  # CNN+GRU's gap 0.1 < 0.2
    RunDir.of(tmp_path, "multitask", "cnn-gru", 0).per_mission_file.write_text(
        json.dumps(per_mission({"go to the": 0.85, "get a": 0.8})))
    assert claims.per_instruction_claim(tmp_path).verdict == FAILS
    assert claims.reading_claim(tmp_path).verdict == HOLDS


def test_fig5s_pattern_compares_go_to_the_with_fetchs_phrases_within_each_seed(tmp_path):
    fetch = {"get a": 0.8, "fetch a": 0.6}  # their mean: 0.7
    for seed, door in enumerate((0.85, 0.9, 0.95)):
        fake_run(tmp_path, "multitask", "lambert-noml", seed, [0.5], per_mission({"go to the": 0.1 * seed, **fetch}))
        fake_run(tmp_path, "multitask", "cnn-gru", seed, [0.5], per_mission({"go to the": door, **fetch}))
    c = claims.phrase_pattern_claim(tmp_path)
    # CNN+GRU's gaps 0.15, 0.20, 0.25: 0.20 +- t(0.975, 2) 0.05 / sqrt(3) = 0.20 +- 0.12
    assert c.verdict == HOLDS and "CNN+GRU \"go to the\" minus Fetch's phrases 0.20 [0.08, 0.32]" in c.ours, c.ours
    for seed, door in enumerate((0.5, 0.9, 0.75)):  # CNN+GRU's seeds on both sides of its Fetch phrases
        for model, said in (("lambert-noml", 0.0), ("cnn-gru", door)):
            fake_run(tmp_path / "spread", "multitask", model, seed, [0.5], per_mission({"go to the": said, **fetch}))
    assert claims.phrase_pattern_claim(tmp_path / "spread").verdict == LEVEL
    for seed in range(3):  # w/o ML best on "go to the"
        RunDir.of(tmp_path, "multitask", "lambert-noml", seed).per_mission_file.write_text(
            json.dumps(per_mission({"go to the": 0.9 + 0.01 * seed, **fetch})))
    assert claims.phrase_pattern_claim(tmp_path).verdict == FAILS


def test_transfer_holds_when_every_model_beats_its_scratch_run_and_lambert_leads(tmp_path):
    for model, (t, s) in {"lambert": (0.8, 0.3), "lambert-noml": (0.7, 0.3), "cnn-gru": (0.6, 0.5)}.items():
        fake_run(tmp_path, "transfer", model, 0, [t] * 25)
        fake_run(tmp_path, "scratch", model, 0, [s] * 50)
    assert claims.transfer_claim(tmp_path).verdict == HOLDS
    fake_run(tmp_path, "transfer", "cnn-gru", 1, [0.2] * 25)  # a second seed drags CNN+GRU under its scratch run
    assert claims.transfer_claim(tmp_path).verdict == FAILS


class ThingAttention(torch.nn.Module):
    """Scripted attention: [CLS] of every head puts all weight on the first object or door cell's type token."""

    def forward(self, tokens, need_mlm=False, need_weights=False, read_out=None) -> AgentOutput:
        ids, tok = tokens.input_ids, Tokenizer()
        b, length = ids.shape
        attention = torch.full((b, 4, length, length), 1e-6)
        for i, row in enumerate(ids):
            things = [k for k in range(N_CELLS) if int(row[1 + k]) - tok.type_offset not in SCENERY]
            if things:
                attention[i, :, 0, 1 + things[0]] = 1.0
        return AgentOutput(torch.zeros(b, N_ACTIONS), torch.zeros(b), attentions=[attention] * 3)


def test_attention_peaks_counts_where_each_head_looks():
    peaks = attention_peaks(ThingAttention(), Tokenizer(), (FETCH, GOTO_DOOR), n_obs=300)
    types = peaks["type_on_object_or_door"]
    assert types["per_head"] == [1.0] * 4 and 0 < types["chance"] < 0.2 and types["observations"] > 50
    assert peaks["layer"] == 2


class ColorAttention(torch.nn.Module):
    """Scripted attention: [CLS] of every head peaks on the color token of one object or door cell in view, the
    named object's (`named`), or one drawn at random."""

    def __init__(self, named: bool):
        super().__init__()
        self.named, self.generator = named, torch.Generator().manual_seed(0)

    def forward(self, tokens, need_mlm=False, need_weights=False, read_out=None) -> AgentOutput:
        ids, tok = tokens.input_ids, Tokenizer()
        b, length = ids.shape
        attention = torch.full((b, 4, length, length), 1e-6)
        for i, row in enumerate(ids):
            types, colors = row[1:1 + N_CELLS] - tok.type_offset, row[1 + N_CELLS:1 + 2 * N_CELLS]
            things = [k for k in range(N_CELLS) if int(types[k]) not in SCENERY]
            words = [tok.vocab[int(t)] for t in row[tok.language_start:] if int(t) >= tok.first_regular_id]
            if self.named:  # the cells of the mission's kind and color ('fetch a yellow ball')
                things = [k for k in things if tok.vocab[int(row[1 + k])] == f"type:{words[-1]}"
                          and tok.vocab[int(colors[k])] == f"color:{words[-2]}"]
            if things:
                k = things[int(torch.randint(len(things), (1,), generator=self.generator))]
                attention[i, :, 0, 1 + N_CELLS + k] = 1.0
        return AgentOutput(torch.zeros(b, N_ACTIONS), torch.zeros(b), attentions=[attention] * 3)


def test_a_color_head_on_a_random_object_hits_the_named_one_at_the_random_object_rate_and_only_a_named_head_beats_it():
    random_head = attention_peaks(ColorAttention(named=False), Tokenizer(), (FETCH, GOTO_DOOR), n_obs=600)
    color = random_head["color_on_named_object"]
    n, rate = color["observations"], color["random_object"]
    assert n > 100 and color["chance"] < 0.1 < rate < 0.9
    for hit in color["per_head"]:  # within 4 binomial standard deviations of the expected rate
        assert abs(hit - rate) < 4 * (rate * (1 - rate) / n) ** 0.5
    named_head = attention_peaks(ColorAttention(named=True), Tokenizer(), (FETCH, GOTO_DOOR), n_obs=600)
    assert named_head["color_on_named_object"]["per_head"] == [1.0] * 4


def test_the_attention_rows_need_a_finished_run_and_compare_with_the_untrained_network(tmp_path, monkeypatch):
    cfg = preset_config("quick", "multitask", "lambert", 0)
    assert all(c.verdict == UNTESTED for c in claims.attention_claims(tmp_path))
    train(cfg, tmp_path, progress=False)
    calls, observations = [], [1000]

    def fake_peaks(agent, tokenizer, env_ids, layer, n_obs):
        calls.append(agent)
        assert n_obs == cfg.grounding.attention_observations == 200  # the run's own probe size
        level = 0.9 if len(calls) % 2 else 0.6  # the trained model first, then the untrained one
        return {k: {"per_head": [0.1, level], "chance": 0.05, "observations": observations[0]}
                for k in claims.ATTENTION_KINDS}

    monkeypatch.setattr(claims, "attention_peaks", fake_peaks)
    rows = claims.attention_claims(tmp_path)
    assert [c.verdict for c in rows] == [HOLDS] * 3 and "best head 2: 0.90 [0.88, 0.92]" in rows[0].ours
    observations[0] = 10  # 9 of 10 against 6 of 10: inside the binomial intervals
    assert [c.verdict for c in claims.attention_claims(tmp_path)] == [LEVEL] * 3
    observations[0], random_object = 1000, {"color_on_named_object": 0.95}  # a head on a random object does better

    def peaks_with_a_random_object(agent, tokenizer, env_ids, layer, n_obs):
        return {k: {**v, **({"random_object": random_object[k]} if k in random_object else {})}
                for k, v in fake_peaks(agent, tokenizer, env_ids, layer, n_obs).items()}

    monkeypatch.setattr(claims, "attention_peaks", peaks_with_a_random_object)
    rows = claims.attention_claims(tmp_path)
    assert [c.verdict for c in rows] == [HOLDS, FAILS, HOLDS] and "a random object or door 0.95" in rows[1].ours
    assert not all(torch.equal(a, b) for a, b in zip(calls[0].state_dict().values(), calls[1].state_dict().values()))


def test_the_table_has_a_row_per_claim_and_refuses_a_missing_directory(tmp_path):
    lines = claims_table(tmp_path)
    assert len(lines) == 2 + 14 and all(UNTESTED in line for line in lines[2:])
    assert "Multitask" in row_of(lines, "highest at 600–800k")
    with pytest.raises(FileNotFoundError, match="nowhere"):
        claims_table(tmp_path / "nowhere")


def test_transfer_untested_names_what_is_missing_first_the_transfer_runs_then_the_scratch_runs(tmp_path):
    for model in ("lambert", "lambert-noml"):
        fake_run(tmp_path, "transfer", model, 0, [0.5] * 25)
    assert "transfer runs of every model" in claims.transfer_claim(tmp_path).ours  # no CNN+GRU transfer
    fake_run(tmp_path, "transfer", "cnn-gru", 0, [0.5] * 25)
    for model in ("lambert", "lambert-noml", "cnn-gru"):
        fake_run(tmp_path, "scratch", model, 0, [0.3] * 10)  # 10 of the 25 updates the comparison needs
    c = claims.transfer_claim(tmp_path)
    assert c.verdict == UNTESTED and c.ours == "runs missing: scratch runs of every model, to the transfer budget " \
                                               "of 201,600 steps"


def test_claims_beside_another_sweep_prints_each_verdict_on_both_and_whether_it_changed(tmp_path, capsys):
    from lambert_tutorial.cli.parser import main

    before, after = tmp_path / "before", tmp_path / "after"
    for root, cnn_gru in ((before, 0.8), (after, 0.65)):  # CNN+GRU above lamBERT before, below it after
        for model, level in (("lambert", 0.7), ("lambert-noml", 0.6), ("cnn-gru", cnn_gru)):
            fake_run(root, "multitask", model, 0, [level] * 100)
    assert main(["claims", "--runs", str(after), "--beside", str(before)]) == 0
    printed = capsys.readouterr().out.split("\n\n")
    assert printed[0].splitlines() == claims_table(after)  # the table of --runs comes first, as without --beside
    beside = printed[1].splitlines()
    assert beside[0] == f"| claim (paper) | {before} | {after} | changed |" and len(beside) == 2 + 14
    assert row_of(beside, "highest at 600–800k").endswith(f"| **{FAILS}** | **{HOLDS}** | yes |")
    assert row_of(beside, "From scratch").endswith(f"| **{UNTESTED}** | **{UNTESTED}** | no |")
    with pytest.raises(ValueError, match="different claims"):
        claims.verdicts_beside(claims.all_claims(after)[:-1], claims.all_claims(before), ("a", "b"))


def test_the_mask_loss_rows_pair_lambert_with_wo_ml_by_seed(tmp_path):
    for seed, level in enumerate((0.5, 0.7, 0.9)):  # the seeds spread widely; lamBERT is 0.02-0.04 above in each
        fake_run(tmp_path, "multitask", "lambert", seed, [level + 0.02 + 0.01 * seed] * 100)
        fake_run(tmp_path, "multitask", "lambert-noml", seed, [level] * 100)
    scratch, multitask, transfer = claims.mask_loss_claims(tmp_path)
    assert multitask.verdict == HOLDS and "+0.03 [+0.01, +0.05], paired over 3 seeds" in multitask.ours, multitask.ours
    assert scratch.verdict == transfer.verdict == UNTESTED
    # unpaired, the same numbers are inside the noise of the seeds' spread
    assert claims.direction({0: 0.52, 1: 0.73, 2: 0.94}, {0: 0.5, 1: 0.7, 2: 0.9}).sign == "level"
    for seed in (1, 2):  # w/o ML ahead in each of two seeds: a paired "does not hold"
        fake_run(tmp_path / "ahead", "multitask", "lambert", seed, [0.6 + 0.1 * seed] * 100)
        fake_run(tmp_path / "ahead", "multitask", "lambert-noml", seed, [0.65 + 0.1 * seed + 0.001 * seed] * 100)
    assert claims.mask_loss_claims(tmp_path / "ahead")[1].verdict == FAILS


def test_the_rows_of_a_design_with_fixed_pairs_are_an_interim_look_until_all_of_them_are_in(tmp_path):
    def pair(root, seed, preset):
        fake_run(root, "multitask", "lambert", seed, [0.5 + 0.01 * seed] * 100, preset=preset)
        fake_run(root, "multitask", "lambert-noml", seed, [0.6 + 0.012 * seed] * 100, preset=preset)

    for seed in (0, 1):
        pair(tmp_path / "decisive", seed, "decisive")
        pair(tmp_path / "small", seed, "small")
    for seed in range(3):  # the reference: CNN+GRU's seeds are no pairs, and do not count
        fake_run(tmp_path / "decisive", "multitask", "cnn-gru", seed, [0.4] * 100, preset="decisive")
    found = {c.key: c for c in claims.all_claims(tmp_path / "decisive")}
    planned = len(DECISIVE_SEEDS)
    assert found["mask-loss-multitask"].verdict == FAILS and found["mask-loss-multitask"].pairs == (2, planned)
    assert found["mask-loss-multitask"].verdict_text == f"interim, 2 of {planned} pairs: {FAILS}"
    assert found["multitask-highest"].verdict_text == f"interim, 2 of {planned} pairs: {FAILS}"  # w/o ML above
    assert found["transfer"].verdict == UNTESTED and not found["transfer"].interim  # nothing judged, nothing to call
    assert f"| **interim, 2 of {planned} pairs: {FAILS}** |" in row_of(
        claims_table(tmp_path / "decisive"), "The mask loss helps (multitask)")
    assert {c.key: c.verdict_text for c in claims.all_claims(tmp_path / "small")}["mask-loss-multitask"] == FAILS
    for seed in DECISIVE_SEEDS[2:]:  # all eight in: the verdict
        pair(tmp_path / "decisive", seed, "decisive")
    assert all(not c.interim for c in claims.all_claims(tmp_path / "decisive"))
    assert set(claims.ROW_SETTINGS) == set(claims.CLAIM_KEYS) - {k for k in claims.CLAIM_KEYS if k.startswith("attention")}


def test_a_level_verdict_names_the_smallest_difference_its_runs_could_have_detected(tmp_path):
    for seed, (a, b) in enumerate(((0.5, 0.52), (0.7, 0.66), (0.9, 0.91))):
        fake_run(tmp_path, "multitask", "lambert", seed, [a] * 100)
        fake_run(tmp_path, "multitask", "lambert-noml", seed, [b] * 100)
    row = claims.mask_loss_claims(tmp_path)[1]
    differences = [-0.02, 0.04, -0.01]  # paired: SD 0.032 over 3 pairs
    assert row.verdict == LEVEL and row.detectable == pytest.approx(
        claims.detectable_difference(differences), rel=1e-9)
    assert row.verdict_text == f"level (no difference ≥ {row.detectable:.2f} detectable)" and 0.1 < row.detectable < 0.2


def test_claims_prints_markdown_text_or_json_and_shows_its_progress(tmp_path, capsys):
    from lambert_tutorial.cli.parser import main

    for seed in range(3):
        for model, level in (("lambert", 0.7), ("lambert-noml", 0.6 + 0.01 * seed), ("cnn-gru", 0.65)):
            fake_run(tmp_path, "multitask", model, seed, [level] * 100)
    assert main(["claims", "--runs", str(tmp_path), "--format", "json"]) == 0
    out, err = capsys.readouterr()
    rows = json.loads(out)["claims"]
    assert [r["key"] for r in rows] == list(claims.CLAIM_KEYS) and "claims on" in err  # tqdm's bar on stderr
    multitask = rows[1]
    assert multitask["verdict"] == HOLDS and multitask["detectable"] is None and multitask["ours"].startswith("mean")
    assert multitask["interim"] is False  # the small preset fixes no number of pairs
    assert main(["claims", "--runs", str(tmp_path), "--format", "text"]) == 0
    text = capsys.readouterr().out
    assert "The mask loss helps (multitask): lamBERT above w/o ML\n  verdict: holds\n  ours: " in text
    assert max(len(line) for line in text.splitlines()) <= 80  # wrapped to the (test's default 80-column) terminal
