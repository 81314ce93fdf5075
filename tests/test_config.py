"""The presets take what the tuning protocol and the ablations chose (docs/ablations.md), and the shipped proof run
trained with the first sweep's values reads."""

import csv
import json

import pytest

from lambert_tutorial.agents import MODEL_NAMES
from lambert_tutorial.config import TUNED, apply_override, from_dict, preset_config
from lambert_tutorial.notebook import FIRST_SWEEP
from lambert_tutorial.runs.directory import RunDir

PROOF_RUN = FIRST_SWEEP / "multitask" / "lambert" / "seed0"  # the first run of the first sweep
# docs/ablations.md, "Chosen": B and lr made lamBERT read; the rest kept the paper's method (Algorithm 1, Table 1).
# The first sweep trained every model with these.
CHOSEN = {"minibatch_size": 144, "lr": 1e-3, "epochs": 4, "entropy_coef": 0.01, "grad_clip": "joint",
          "warmup_steps": 0}


def chosen_values(cfg):
    return ({k: getattr(cfg.ppo, k) for k in CHOSEN}, cfg.mask.rate, cfg.model.bert.pre_ln)


@pytest.mark.parametrize("preset", ["small", "paper"])
@pytest.mark.parametrize("model", MODEL_NAMES)
def test_the_presets_take_each_models_tuned_lr_and_minibatch_and_the_chosen_method_otherwise(preset, model):
    lr, minibatch_size = TUNED.get(model, (CHOSEN["lr"], CHOSEN["minibatch_size"]))  # not tuned yet: the first sweep's
    for setting in ("multitask", "scratch", "transfer"):
        expected = {**CHOSEN, "lr": lr, "minibatch_size": minibatch_size}
        assert chosen_values(preset_config(preset, setting, model, 0)) == (expected, None, False)


def test_only_the_quick_preset_cuts_the_tasks_time_limits():
    assert preset_config("quick", "multitask", "lambert", 0).envs.max_steps == 32  # untrained agents play to it
    for preset in ("small", "paper", "decisive", "starter"):
        assert preset_config(preset, "multitask", "lambert", 0).envs.max_steps is None
    assert from_dict({"envs": {"multitask": ["MiniGrid-Fetch-5x5-N2-v0"]}}).envs.max_steps is None  # older runs


def test_set_reads_a_tuple_as_its_elements_type_and_none_for_an_optional_number():
    cfg = preset_config("small", "multitask", "lambert", 0)
    apply_override(cfg, "envs.multitask=MiniGrid-Fetch-8x8-N3-v0,MiniGrid-GoToDoor-8x8-v0")
    apply_override(cfg, "model.cnn_gru.conv_channels=8,16,32")
    apply_override(cfg, "envs.max_steps=50")
    assert cfg.env_ids == ("MiniGrid-Fetch-8x8-N3-v0", "MiniGrid-GoToDoor-8x8-v0") and cfg.envs.max_steps == 50
    assert cfg.model.cnn_gru.conv_channels == (8, 16, 32)
    apply_override(cfg, "envs.max_steps=none")
    assert cfg.envs.max_steps is None
    with pytest.raises(ValueError, match="--set model.cnn_gru.conv_channels=8,wide: not a valid"):
        apply_override(cfg, "model.cnn_gru.conv_channels=8,wide")


def test_the_tuned_values_are_apart_from_the_quick_and_starter_presets():
    assert preset_config("quick", "multitask", "cnn-gru", 0).ppo.minibatch_size == 32  # seconds, for the tests
    assert preset_config("starter", "multitask", "cnn-gru", 0).ppo.minibatch_size == 256  # rl-starter-files' own


def test_the_first_sweeps_proof_run_trained_with_the_chosen_values_and_reads_both_tasks():
    cfg = RunDir(PROOF_RUN).config()
    assert (cfg.preset, cfg.setting, cfg.total_steps) == ("small", "multitask", 806_400)
    assert chosen_values(cfg) == (CHOSEN, None, False)
    per_task = json.loads((PROOF_RUN / "per_mission.json").read_text())["per_task"]
    assert set(per_task) == {"Fetch-5x5-N2", "GoToDoor-5x5"}
    assert all(t["gap"] >= 0.2 and t["episodes"] >= 500 for t in per_task.values())  # clearly reading, on each task
    with open(PROOF_RUN / "log.csv", newline="") as f:
        mask_loss = [float(r["loss_mask"]) for r in csv.DictReader(f)]
    assert len(mask_loss) == 100 and mask_loss[-1] < mask_loss[0] / 2  # the mask loss falls


def test_a_config_json_older_than_the_time_limit_field_reads_as_the_bootstrapped_runs_it_describes():
    from lambert_tutorial.config import quick, to_dict

    data = to_dict(quick())
    assert from_dict(data).ppo.time_limit == "terminal"  # today's default, recorded
    del data["ppo"]["time_limit"]
    assert from_dict(data).ppo.time_limit == "bootstrap"  # how every run before the field was trained
