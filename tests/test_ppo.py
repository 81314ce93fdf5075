import copy
import math
from dataclasses import replace

import pytest
import torch
from torch import nn

from lambert_tutorial.agents import MODELS, AgentOutput, make_agent
from lambert_tutorial.config import quick
from lambert_tutorial.envs import make_vector_env
from lambert_tutorial.ppo import PPOUpdate, clipped_surrogate, compute_gae
from lambert_tutorial.rollout import RolloutCollector
from lambert_tutorial.tokenizer import Tokenizer


def test_gae_by_hand_with_a_termination_and_a_truncation():
    # one env, 4 steps: the task ends at t=1 (termination), the time limit cuts the next episode at t=3
    rewards = torch.tensor([[0.0], [1.0], [0.0], [0.0]])
    values = torch.tensor([[1.0], [2.0], [3.0], [4.0]])
    next_values = torch.tensor([[2.0], [99.0], [4.0], [10.0]])  # t=1: ignored (terminal); t=3: V(last obs) = 10
    terminated = torch.tensor([[False], [True], [False], [False]])
    truncated = torch.tensor([[False], [False], [False], [True]])
    adv, ret = compute_gae(rewards, values, next_values, terminated, truncated, gamma=0.5, gae_lambda=0.5)
    # deltas: 0 + .5*2 - 1 = 0;  1 - 2 = -1 (no bootstrap);  .5*4 - 3 = -1;  .5*10 - 4 = 1 (bootstrap at truncation)
    # A3 = 1;  A2 = -1 + .25*A3 = -.75;  A1 = -1 (episode ended);  A0 = 0 + .25*A1 = -.25
    torch.testing.assert_close(adv, torch.tensor([[-0.25], [-1.0], [-0.75], [1.0]]))
    torch.testing.assert_close(ret, adv + values)


def test_gae_treats_envs_independently():
    rewards = torch.tensor([[0.0, 1.0], [1.0, 0.0]])
    values = torch.zeros(2, 2)
    next_values = torch.zeros(2, 2)
    done = torch.tensor([[False, True], [True, False]])
    adv, _ = compute_gae(rewards, values, next_values, done, torch.zeros_like(done), gamma=1.0, gae_lambda=1.0)
    torch.testing.assert_close(adv, torch.tensor([[1.0, 1.0], [1.0, 0.0]]))


def test_clipped_surrogate_on_toy_numbers():
    old = torch.zeros(3)
    new = torch.log(torch.tensor([1.5, 0.5, 1.1]))
    adv = torch.tensor([1.0, 1.0, -1.0])
    # min(1.5, 1.2) = 1.2;  min(.5, .8) = .5;  min(-1.1, -1.1) = -1.1;  mean .2, negated
    torch.testing.assert_close(clipped_surrogate(new, old, adv, clip_eps=0.2), torch.tensor(-0.2))


def test_the_clip_stops_only_the_push_further_out():
    """Ratios 1.5, 0.5, 1.5, 0.5 with advantages +1, -1, -1, +1 (notebook 04's example): the first two are beyond the
    clip in the direction their advantage pushes and get no gradient; the last two, moved the other way, keep
    the unclipped one, -r A / 4."""
    new = torch.log(torch.tensor([1.5, 0.5, 1.5, 0.5])).requires_grad_()
    clipped_surrogate(new, torch.zeros(4), torch.tensor([1.0, -1.0, -1.0, 1.0]), clip_eps=0.2).backward()
    torch.testing.assert_close(new.grad, torch.tensor([0.0, 0.0, 0.375, -0.125]))


@pytest.fixture(scope="module")
def rollout():
    torch.manual_seed(0)
    tokenizer = Tokenizer()
    cfg = quick("multitask", "lambert")
    agent = make_agent(cfg.model, tokenizer)
    envs = make_vector_env(cfg.env_ids, 4)
    collector = RolloutCollector(envs, tokenizer, agent, torch.device("cpu"))
    collector.reset(0)
    data, _ = collector.collect(16)
    envs.close()
    return data


def one_step_gradients(model: str, rollout):
    torch.manual_seed(1)
    tokenizer = Tokenizer()
    cfg = quick("multitask", model)
    agent = make_agent(cfg.model, tokenizer)
    update = PPOUpdate(agent, tokenizer, MODELS[model].variant, cfg.ppo, cfg.mask, torch.Generator().manual_seed(0))
    samples = update.samples(rollout)
    loss, terms = update.minibatch_loss(samples)
    loss.backward()
    return agent, samples, loss, terms


def test_an_update_logs_the_mask_loss_of_each_kind_of_candidate_pooled_over_its_minibatches(rollout):
    tokenizer = Tokenizer()
    cfg = quick("multitask", "lambert")
    torch.manual_seed(1)
    agent = make_agent(cfg.model, tokenizer)
    update = PPOUpdate(agent, tokenizer, MODELS["lambert"].variant, cfg.ppo, cfg.mask, torch.Generator().manual_seed(0))
    seen = {"vision": [0.0, 0], "words": [0.0, 0], "color_word": [0.0, 0]}
    real = update.minibatch_loss

    def minibatch_loss(mb):
        loss, terms = real(mb)
        for part, totals in seen.items():
            totals[0] += terms[f"loss_mask_{part}:sum"].item()
            totals[1] += terms[f"loss_mask_{part}:count"].item()
        return loss, terms

    update.minibatch_loss = minibatch_loss
    row = update(rollout, torch.device("cpu"))
    assert not any(":" in k for k in row)  # the sums and counts are folded into one mean per kind
    for part, (total, count) in seen.items():
        assert count > 0
        assert row[f"loss_mask_{part}"] == pytest.approx(total / count)
    assert seen["color_word"][1] < seen["words"][1]  # the color word is one of the mission words
    for model in ("lambert-noml", "cnn-gru"):  # no mask loss, no split
        cfg = quick("multitask", model)
        other = PPOUpdate(make_agent(cfg.model, tokenizer), tokenizer, MODELS[model].variant, cfg.ppo, cfg.mask,
                          torch.Generator().manual_seed(0))
        assert not any(k.startswith("loss_mask") for k in other(rollout, torch.device("cpu")))


def test_lambert_loss_is_mask_loss_plus_ppo_loss_and_trains_the_mlm_head(rollout):
    agent, samples, loss, terms = one_step_gradients("lambert", rollout)
    torch.testing.assert_close(loss, terms["loss_mask"] + terms["loss_ppo"])
    assert terms["loss_mask"] > 0
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in agent.mlm_head.parameters())
    assert (samples["labels"] != -100).any()


def test_noml_sees_masked_inputs_but_its_mlm_head_gets_no_gradient(rollout):
    agent, samples, loss, terms = one_step_gradients("lambert-noml", rollout)
    assert "loss_mask" not in terms
    torch.testing.assert_close(loss, terms["loss_ppo"])
    assert all(p.grad is None for p in agent.mlm_head.parameters())
    assert all(p.grad is not None for p in agent.encoder.parameters())
    assert not torch.equal(samples["input_ids"], rollout.input_ids.flatten(0, 1))  # the inputs were masked


def test_cnn_gru_sees_unmasked_inputs(rollout):
    _, samples, _, terms = one_step_gradients("cnn-gru", rollout)
    assert torch.equal(samples["input_ids"], rollout.input_ids.flatten(0, 1))
    assert "loss_mask" not in terms and "labels" not in samples


def test_d_copies_repeat_every_sample(rollout):
    tokenizer = Tokenizer()
    cfg = quick("multitask", "lambert")
    cfg.mask.copies = 3
    agent = make_agent(cfg.model, tokenizer)
    update = PPOUpdate(agent, tokenizer, MODELS["lambert"].variant, cfg.ppo, cfg.mask, torch.Generator().manual_seed(0))
    samples = update.samples(rollout)
    n = rollout.actions.numel()
    assert samples["input_ids"].shape == (3 * n, tokenizer.seq_len)
    assert torch.equal(samples["actions"][0::3], rollout.actions.flatten())
    assert torch.equal(samples["advantages"][1::3], samples["advantages"][2::3])


def test_update_runs_k_epochs_and_reports_finite_terms(rollout):
    tokenizer = Tokenizer()
    cfg = quick("multitask", "lambert")
    agent = make_agent(cfg.model, tokenizer)
    before = [p.detach().clone() for p in agent.parameters()]
    update = PPOUpdate(agent, tokenizer, MODELS["lambert"].variant, cfg.ppo, cfg.mask, torch.Generator().manual_seed(0))
    terms = update(rollout, torch.device("cpu"))
    assert set(terms) == {"loss_ppo", "loss_mask", "loss_mask_vision", "loss_mask_words", "loss_mask_color_word",
                          "entropy", "value_loss", "approx_kl", "clip_frac", "grad_norm", "kl_floor", "clip_frac_floor"}
    assert all(math.isfinite(v) for v in terms.values())
    # 64 samples, minibatch 32, 2 epochs: 4 optimiser steps
    assert update.optimizer.state[next(agent.parameters())]["step"].item() == 4
    assert any(not torch.equal(a, b) for a, b in zip(before, agent.parameters()))


class EveryRow(nn.Module):
    """The reference path: every row of every layer computed, then the read-out rows taken from the full output."""

    def __init__(self, agent: nn.Module):
        super().__init__()
        self.agent, self.mlm_head = agent, agent.mlm_head

    def forward(self, tokens, read_out):
        full = self.agent(tokens)
        rows = full.hidden.gather(1, read_out[..., None].expand(-1, -1, full.hidden.shape[-1]))
        return AgentOutput(logits=full.logits, value=full.value, hidden=rows)


@pytest.mark.parametrize("model", ["lambert", "lambert-noml"])
def test_update_on_read_out_rows_equals_the_update_on_every_row(rollout, model):
    fast_agent, samples, fast_loss, fast_terms = one_step_gradients(model, rollout)
    cfg = quick("multitask", model)
    agent = make_agent(cfg.model, Tokenizer())
    agent.load_state_dict(fast_agent.state_dict())
    reference = PPOUpdate(EveryRow(agent), Tokenizer(), MODELS[model].variant, cfg.ppo, cfg.mask, torch.Generator())
    loss, terms = reference.minibatch_loss(samples)
    loss.backward()
    torch.testing.assert_close(fast_loss, loss)
    assert fast_terms.keys() == terms.keys()
    for name, fast, ref in zip(dict(agent.named_parameters()), fast_agent.parameters(), agent.parameters()):
        assert (fast.grad is None) == (ref.grad is None), name
        if ref.grad is not None:
            torch.testing.assert_close(fast.grad, ref.grad, msg=lambda m: f"{name}: {m}")


def test_mask_loss_on_candidates_only_equals_the_loss_over_every_position(rollout):
    from lambert_tutorial.masking import mask_loss

    agent, samples, _, terms = one_step_gradients("lambert", rollout)
    with torch.no_grad():
        full = agent(Tokenizer().from_ids(samples["input_ids"]), need_mlm=True).mlm_logits  # (B, L, vocab)
    torch.testing.assert_close(terms["loss_mask"].detach(), mask_loss(full, samples["labels"]))


@pytest.mark.parametrize("model", ["lambert", "cnn-gru"])
def test_bf16_autocast_gives_fp32_losses_close_to_the_fp32_ones(rollout, model):
    _, samples, fp32_loss, fp32_terms = one_step_gradients(model, rollout)
    torch.manual_seed(1)
    cfg = quick("multitask", model)
    agent = make_agent(cfg.model, Tokenizer())
    update = PPOUpdate(agent, Tokenizer(), MODELS[model].variant, cfg.ppo, cfg.mask, torch.Generator(), precision="bf16")
    loss, terms = update.minibatch_loss(samples)
    assert loss.dtype == torch.float32 and all(t.dtype == torch.float32 for t in terms.values())
    torch.testing.assert_close(loss, fp32_loss, atol=0.05, rtol=0.05)  # bf16 keeps ~3 significant digits
    loss.backward()
    assert all(p.grad is None or torch.isfinite(p.grad).all() for p in agent.parameters())


def test_ppo_only_clip_clips_the_ppo_gradient_and_adds_the_mask_gradient_whole(rollout):
    torch.manual_seed(1)
    tokenizer = Tokenizer()
    cfg = quick("multitask", "lambert")
    cfg.ppo = replace(cfg.ppo, grad_clip="ppo", max_grad_norm=1e-3)  # tiny: the PPO gradient is surely clipped
    agent = make_agent(cfg.model, tokenizer)
    update = PPOUpdate(agent, tokenizer, MODELS["lambert"].variant, cfg.ppo, cfg.mask, torch.Generator().manual_seed(0))
    samples = update.samples(rollout)
    params = [p for p in agent.parameters()]
    _, terms = update.minibatch_loss(samples)
    g_ppo = torch.autograd.grad(terms["loss_ppo"], params, retain_graph=True, allow_unused=True)
    g_mask = torch.autograd.grad(terms["loss_mask"], params, allow_unused=True)
    zero = lambda g, p: torch.zeros_like(p) if g is None else g
    norm = torch.linalg.vector_norm(torch.stack([torch.linalg.vector_norm(zero(g, p)) for g, p in zip(g_ppo, params)]))
    assert norm > 1e-3
    loss, terms = update.minibatch_loss(samples)
    update.optimizer.step = lambda: None  # keep the gradients for a look
    assert update.step(loss, terms) == pytest.approx(norm.item())  # the norm of what is clipped, before clipping
    for p, gp, gm in zip(params, g_ppo, g_mask):
        torch.testing.assert_close(p.grad, zero(gp, p) * (1e-3 / (norm + 1e-6)) + zero(gm, p))


def test_the_logged_grad_norm_is_the_mean_over_steps_of_the_whole_gradient_norm_before_clipping(rollout):
    torch.manual_seed(1)
    tokenizer = Tokenizer()
    cfg = quick("multitask", "lambert")
    cfg.ppo = replace(cfg.ppo, max_grad_norm=1e-3)  # joint clipping, and surely clipped
    update = PPOUpdate(make_agent(cfg.model, tokenizer), tokenizer, MODELS["lambert"].variant, cfg.ppo, cfg.mask,
                       torch.Generator().manual_seed(0))
    norms, step = [], update.step

    def step_by_hand(loss, terms):
        grads = torch.autograd.grad(loss, list(update.agent.parameters()), retain_graph=True, allow_unused=True)
        norms.append(torch.linalg.vector_norm(torch.cat([g.flatten() for g in grads if g is not None])).item())
        return step(loss, terms)

    update.step = step_by_hand
    terms = update(rollout, torch.device("cpu"))
    assert len(norms) == 4 and all(n > 1e-3 for n in norms)
    assert terms["grad_norm"] == pytest.approx(sum(norms) / len(norms), rel=1e-5)


def test_warmup_raises_the_learning_rate_linearly_then_holds_it(rollout):
    torch.manual_seed(1)
    tokenizer = Tokenizer()
    cfg = quick("multitask", "cnn-gru")
    cfg.ppo = replace(cfg.ppo, warmup_steps=4)
    update = PPOUpdate(make_agent(cfg.model, tokenizer), tokenizer, MODELS["cnn-gru"].variant, cfg.ppo, cfg.mask,
                       torch.Generator().manual_seed(0))
    samples = update.samples(rollout)
    rates = []
    for _ in range(6):
        update.step(*update.minibatch_loss(samples))
        rates.append(update.optimizer.param_groups[0]["lr"])
    assert rates == pytest.approx([cfg.ppo.lr * f for f in (0.25, 0.5, 0.75, 1, 1, 1)])


@pytest.mark.parametrize("time_limit", ["terminal", "bootstrap"])
def test_the_time_limit_by_hand_as_a_termination_or_bootstrapped(time_limit):
    from lambert_tutorial.rollout import Rollout

    # one env, 4 steps, gamma = lambda = 0.5; the time limit cuts the episode at t=1, the next one runs on
    rewards, values = torch.tensor([[0.0], [0.0], [0.0], [1.0]]), torch.tensor([[1.0], [2.0], [3.0], [4.0]])
    next_values = torch.tensor([[2.0], [10.0], [4.0], [6.0]])  # t=1: V(last obs of the cut episode) = 10
    truncated = torch.tensor([[False], [True], [False], [False]])
    steps = dict(input_ids=torch.zeros(4, 1, 3, dtype=torch.long), actions=torch.zeros(4, 1, dtype=torch.long),
                 log_probs=torch.zeros(4, 1), values=values, next_values=next_values, rewards=rewards,
                 terminated=torch.zeros_like(truncated), truncated=truncated)
    cfg = quick("scratch", "cnn-gru")
    cfg.ppo = replace(cfg.ppo, gamma=0.5, gae_lambda=0.5, time_limit=time_limit)
    update = PPOUpdate(make_agent(cfg.model, Tokenizer()), Tokenizer(), MODELS["cnn-gru"].variant, cfg.ppo, cfg.mask,
                       torch.Generator())
    advantages = update.samples(Rollout(**steps))["advantages"]
    # deltas: t=0: .5*2 - 1 = 0;  t=2: .5*4 - 3 = -1;  t=3: 1 + .5*6 - 4 = 0
    # t=1 terminal: 0 - 2 = -2 (a time-out is worth 0);  bootstrap: .5*10 - 2 = 3
    # A3 = 0;  A2 = -1 + .25*0 = -1;  A1 = delta_1 (the episode ended);  A0 = 0 + .25*A1
    a1 = -2.0 if time_limit == "terminal" else 3.0
    torch.testing.assert_close(advantages, torch.tensor([0.25 * a1, a1, -1.0, 0.0]))


def test_the_presets_treat_the_time_limit_as_the_task_does_and_a_bad_value_is_refused(tmp_path):
    from lambert_tutorial.config import PRESETS
    from lambert_tutorial.runs.train import train

    assert all(PRESETS[p]("multitask", "lambert", 0).ppo.time_limit == "terminal" for p in PRESETS)
    cfg = quick()
    cfg.ppo = replace(cfg.ppo, time_limit="ignore")
    with pytest.raises(ValueError, match="unknown ppo.time_limit 'ignore'; choose terminal, bootstrap"):
        train(cfg, tmp_path, progress=False)
    assert not any(tmp_path.iterdir())


def test_an_update_draws_the_masks_then_one_shuffle_per_epoch_from_its_generator(rollout):
    """PPOUpdate's order of random draws, which resume relies on: the masks (in `samples`), then one permutation
    per epoch cut into minibatches of B. The same steps taken one by one give the same weights, bit for bit."""
    tokenizer, cfg = Tokenizer(), quick("multitask", "lambert")
    torch.manual_seed(1)
    whole_agent = make_agent(cfg.model, tokenizer)
    stepped_agent = copy.deepcopy(whole_agent)
    variant = MODELS["lambert"].variant
    PPOUpdate(whole_agent, tokenizer, variant, cfg.ppo, cfg.mask, torch.Generator().manual_seed(0))(
        rollout, torch.device("cpu"))
    generator = torch.Generator().manual_seed(0)
    stepped = PPOUpdate(stepped_agent, tokenizer, variant, cfg.ppo, cfg.mask, generator)
    samples = stepped.samples(rollout)
    n = len(samples["actions"])
    for _ in range(cfg.ppo.epochs):
        for idx in torch.randperm(n, generator=generator).split(cfg.ppo.minibatch_size):
            stepped.step(*stepped.minibatch_loss({k: v[idx] for k, v in samples.items()}))
    for p, q in zip(whole_agent.parameters(), stepped_agent.parameters(), strict=True):
        torch.testing.assert_close(p, q, rtol=0, atol=0)
