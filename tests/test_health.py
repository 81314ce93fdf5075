"""Run health (health.py): a collapsed network reads as collapsed and a fresh one does not; the ratio floor."""

import pytest
import torch

from lambert_tutorial.agents import MODELS, make_agent
from lambert_tutorial.config import quick
from lambert_tutorial.envs import make_vector_env
from lambert_tutorial.health import HEALTH_COLUMNS, is_collapsed, probe_ids, ratio_floor, representation_health
from lambert_tutorial.ppo import PPOUpdate
from lambert_tutorial.rollout import RolloutCollector


def rollout_of(agent, tokenizer, n_envs=8, steps=24):
    envs = make_vector_env(quick("multitask").env_ids, n_envs)
    collector = RolloutCollector(envs, tokenizer, agent, torch.device("cpu"))
    collector.reset(0)
    rollout, _ = collector.collect(steps)
    envs.close()
    return rollout


def fresh(model, tokenizer):
    torch.manual_seed(0)
    return make_agent(quick("multitask", model).model, tokenizer)


def collapsed(tokenizer):
    """A lamBERT whose last LayerNorm has zero gain and bias: every input ends as the same [CLS] vector."""
    agent = fresh("lambert", tokenizer)
    with torch.no_grad():
        agent.encoder.layers[-1].norm2.weight.zero_()
        agent.encoder.layers[-1].norm2.bias.zero_()
    return agent


def test_a_collapsed_network_reads_as_collapsed_and_a_fresh_one_does_not(tokenizer):
    healthy_agent, dead_agent = fresh("lambert", tokenizer), collapsed(tokenizer)
    ids = rollout_of(healthy_agent, tokenizer).input_ids
    healthy, dead = (representation_health(a, tokenizer, ids) for a in (healthy_agent, dead_agent))
    assert dead["repr_spread"] == 0 and dead["pi_spread"] < 1e-6 and dead["value_spread"] < 1e-6
    assert dead["mission_tv"] < 1e-6 and is_collapsed(dead)
    # a fresh network is near uniform, and its [CLS] vectors still close to each other (trained: ~1), but its
    # critic already tells observations apart
    assert healthy["repr_spread"] > 0.01 and healthy["pi_spread"] > 1e-5 and healthy["mission_tv"] > 1e-6
    assert healthy["value_spread"] > 1e-3 and not is_collapsed(healthy)
    assert 0 < healthy["max_sublayer_norm"] < 50  # the collapsed w/o ML run's sublayers reached 44-194


def test_the_probe_tells_each_observation_a_mission_of_the_same_env_half_a_rollout_later(tokenizer):
    ids = torch.arange(10 * 3 * tokenizer.seq_len).view(10, 3, tokenizer.seq_len)  # (T, N, L), every entry unique
    probe, told = probe_ids(ids, tokenizer.language_start)
    assert probe.shape == told.shape == (8 * 3, tokenizer.seq_len)
    start = tokenizer.language_start
    torch.testing.assert_close(told[:, :start], probe[:, :start])  # the same view
    times = torch.linspace(0, 9, 8).long()
    later = ids[(times + 5) % 10].flatten(0, 1)
    torch.testing.assert_close(told[:, start:], later[:, start:])  # env n's own mission, 5 steps later


@pytest.mark.parametrize("model", ["lambert", "lambert-noml", "cnn-gru"])
def test_the_ratio_floor_comes_from_the_masking_alone(tokenizer, model):
    agent = fresh(model, tokenizer)
    cfg = quick("multitask", model)
    cfg.mask.rate = 0.3  # many corrupted tokens, so that the floor is well above float noise
    update = PPOUpdate(agent, tokenizer, MODELS[model].variant, cfg.ppo, cfg.mask, torch.Generator().manual_seed(0))
    rollout = rollout_of(agent, tokenizer)
    samples = update.samples(rollout)  # D = 1 copy: row i is sample i
    unmasked = dict(samples, input_ids=rollout.input_ids.flatten(0, 1))
    floor, without_masking = (ratio_floor(agent, tokenizer, s, cfg.ppo.clip_eps) for s in (samples, unmasked))
    assert set(floor) == {"kl_floor", "clip_frac_floor"} and set(floor) < set(HEALTH_COLUMNS)
    assert without_masking["kl_floor"] < 1e-10 and without_masking["clip_frac_floor"] == 0  # theta = theta_old
    if model == "cnn-gru":  # never masked: the floor is 0
        assert floor == without_masking
    else:  # a fresh policy is near uniform, so the masked inputs move it only a little, but they do
        assert floor["kl_floor"] > 100 * max(without_masking["kl_floor"], 1e-12)


def test_cnn_gru_has_no_sublayers_and_its_features_are_read(tokenizer):
    agent = fresh("cnn-gru", tokenizer)
    health = representation_health(agent, tokenizer, rollout_of(agent, tokenizer).input_ids)
    assert "max_sublayer_norm" not in health and health["repr_spread"] > 0 and not is_collapsed(health)


def test_a_rollout_in_which_no_env_changed_its_mission_has_no_mission_tv(tokenizer):
    agent = fresh("lambert", tokenizer)
    ids = rollout_of(agent, tokenizer).input_ids[:1].expand(10, -1, -1)  # one step's observations, ten times
    health = representation_health(agent, tokenizer, ids)
    assert "mission_tv" not in health and health["value_spread"] > 0
