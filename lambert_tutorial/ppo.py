"""PPO with the mask loss (paper eq. 2-4, Algorithm 1 lines 4-10): GAE, the clipped loss, the update."""

from __future__ import annotations

import math

import torch
from torch import nn

from lambert_tutorial.agents import Variant, cls_only
from lambert_tutorial.config import MaskConfig, PPOConfig
from lambert_tutorial.health import ratio_floor
from lambert_tutorial.masking import MASK_PARTS, candidate_positions, mask_loss, mask_loss_parts, mask_tokens
from lambert_tutorial.rollout import Rollout
from lambert_tutorial.runtime import autocast
from lambert_tutorial.tokenizer import Tokenizer


def compute_gae(
    rewards: torch.Tensor,
    values: torch.Tensor,
    next_values: torch.Tensor,
    terminated: torch.Tensor,
    truncated: torch.Tensor,
    gamma: float,
    gae_lambda: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Advantages and returns (T, N) by GAE.

    delta_t = r_t + gamma * V(s_{t+1}) * (1 - terminated_t) - V(s_t); A_t = delta_t + gamma * lambda * (1 - done_t) A_{t+1}.
    At a termination nothing follows, so there is no bootstrap. At a truncation that is not also a termination the
    episode was cut, not finished: we bootstrap from V of its last observation (`next_values` holds it there), and
    the sum stops, since the next row belongs to a new episode. PPOUpdate passes MiniGrid's time-outs as
    terminations too unless `ppo.time_limit` is "bootstrap" (config.py says why).
    """
    not_terminal = (~terminated).float()
    continues = (~(terminated | truncated)).float()
    deltas = rewards + gamma * next_values * not_terminal - values
    advantages = torch.zeros_like(rewards)
    running = torch.zeros_like(rewards[0])
    for t in reversed(range(rewards.shape[0])):
        running = deltas[t] + gamma * gae_lambda * continues[t] * running
        advantages[t] = running
    return advantages, advantages + values


def clipped_surrogate(new_log_probs: torch.Tensor, old_log_probs: torch.Tensor, advantages: torch.Tensor,
                      clip_eps: float) -> torch.Tensor:
    """-E[min(r A, clip(r, 1 - eps, 1 + eps) A)], r = pi_theta / pi_old (eq. 2-3)."""
    ratio = (new_log_probs - old_log_probs).exp()
    return -torch.min(ratio * advantages, ratio.clamp(1 - clip_eps, 1 + clip_eps) * advantages).mean()


class PPOUpdate:
    """K epochs of minibatch steps on L = L_ml + L_ppo (lambert), L_ppo (lambert-noml on masked inputs, cnn-gru)."""

    def __init__(self, agent: nn.Module, tokenizer: Tokenizer, variant: Variant, cfg: PPOConfig,
                 mask_cfg: MaskConfig, generator: torch.Generator, precision: str = "fp32"):
        self.agent, self.tokenizer, self.variant, self.cfg, self.mask_cfg = agent, tokenizer, variant, cfg, mask_cfg
        self.precision = precision  # fp32 | bf16 (autocast of the forward pass)
        self.generator = generator  # masking and minibatch order: seeded, checkpointed
        self.optimizer = torch.optim.Adam(agent.parameters(), lr=cfg.lr, eps=cfg.adam_eps)

    def samples(self, rollout: Rollout) -> dict[str, torch.Tensor]:
        """Flatten (T, N) to T*N samples, add advantages, and make D masked copies of each (Algorithm 1, 6-8)."""
        terminated = rollout.terminated | rollout.truncated if self.cfg.time_limit == "terminal" else rollout.terminated
        advantages, returns = compute_gae(rollout.rewards, rollout.values, rollout.next_values, terminated,
                                          rollout.truncated, self.cfg.gamma, self.cfg.gae_lambda)
        flat = {
            "input_ids": rollout.input_ids.flatten(0, 1),  # (T*N, L)
            "actions": rollout.actions.flatten(),
            "old_log_probs": rollout.log_probs.flatten(),
            "advantages": advantages.flatten(),
            "returns": returns.flatten(),
        }
        if not self.variant.masked_inputs:
            return flat
        copies = self.mask_cfg.copies
        tokens = self.tokenizer.from_ids(flat["input_ids"])
        masked, labels = mask_tokens(tokens, self.tokenizer, self.generator, copies, self.mask_cfg.rate)
        samples = {k: v.repeat_interleave(copies, dim=0) for k, v in flat.items()}  # (T*N*D, ...)
        samples["input_ids"], samples["labels"] = masked, labels
        return samples

    def minibatch_loss(self, mb: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """L for one minibatch and its terms."""
        tokens = self.tokenizer.from_ids(mb["input_ids"])
        read_out = cls_only(tokens)  # the last layer computes only the rows a loss reads: [CLS] ...
        if self.variant.mask_loss:  # ... and the candidates, about one per sequence
            positions, valid = candidate_positions(mb["labels"])
            read_out = torch.cat([read_out, positions], dim=1)
        with autocast(tokens.input_ids.device, self.precision):
            out = self.agent(tokens, read_out=read_out)
            mlm_logits = self.agent.mlm_head(out.hidden[:, 1:][valid]) if self.variant.mask_loss else None
        dist = torch.distributions.Categorical(logits=out.logits.float())
        new_log_probs = dist.log_prob(mb["actions"])
        advantages = mb["advantages"]
        if self.cfg.norm_adv:
            advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
        policy_loss = clipped_surrogate(new_log_probs, mb["old_log_probs"], advantages, self.cfg.clip_eps)
        value_loss = (out.value.float() - mb["returns"]).pow(2).mean()  # L^VF, squared error
        entropy = dist.entropy().mean()  # S[pi_theta](o_t\mt)
        loss_ppo = policy_loss + self.cfg.value_coef * value_loss - self.cfg.entropy_coef * entropy
        log_ratio = new_log_probs - mb["old_log_probs"]
        terms = {
            "loss_ppo": loss_ppo, "entropy": entropy, "value_loss": value_loss,
            "approx_kl": ((log_ratio.exp() - 1) - log_ratio).mean(),  # Schulman's low-variance estimator
            "clip_frac": ((log_ratio.exp() - 1).abs() > self.cfg.clip_eps).float().mean(),
        }
        if not self.variant.mask_loss:
            return loss_ppo, terms
        targets = mb["labels"].gather(1, positions)[valid]  # the candidates' original tokens
        terms["loss_mask"] = mask_loss(mlm_logits.float(), targets)
        parts = mask_loss_parts(mlm_logits, targets, tokens.segment_ids.gather(1, positions)[valid],
                                self.tokenizer.color_word_ids.to(targets.device))
        for part, (total, count) in parts.items():
            terms[f"loss_mask_{part}:sum"], terms[f"loss_mask_{part}:count"] = total, count
        return terms["loss_mask"] + loss_ppo, terms  # eq. 4: L = L_ml + L_ppo

    def step(self, loss: torch.Tensor, terms: dict[str, torch.Tensor]) -> float:
        """One Adam step on the minibatch's loss: warmed-up lr, gradient clipped jointly or on L_ppo alone.
        Returns the norm of the clipped gradient before clipping (of L's, or of L_ppo's alone)."""
        step = max((float(s["step"]) for s in self.optimizer.state.values()), default=0.0)  # Adam's, restored on resume
        warmup = self.cfg.warmup_steps
        for group in self.optimizer.param_groups:
            group["lr"] = self.cfg.lr * (min(1.0, (step + 1) / warmup) if warmup > 0 else 1.0)
        self.optimizer.zero_grad(set_to_none=True)
        if self.cfg.grad_clip == "ppo" and "loss_mask" in terms:
            terms["loss_ppo"].backward(retain_graph=True)
            grad_norm = nn.utils.clip_grad_norm_(self.agent.parameters(), self.cfg.max_grad_norm)
            terms["loss_mask"].backward()  # accumulates onto the clipped PPO gradient
        else:
            loss.backward()
            grad_norm = nn.utils.clip_grad_norm_(self.agent.parameters(), self.cfg.max_grad_norm)
        self.optimizer.step()
        return grad_norm.item()

    def __call__(self, rollout: Rollout, device: torch.device) -> dict[str, float]:
        """Optimise L for K epochs over minibatches of B; the mean of each term and of the gradient norm before
        clipping (FloatingPointError if a term is not finite), L_ml per kind of candidate (masking.MASK_PARTS), and
        the ratio floor measured before the first step."""
        samples = {k: v.to(device) for k, v in self.samples(rollout).items()}
        floor = ratio_floor(self.agent, self.tokenizer, samples, self.cfg.clip_eps)
        n = len(samples["actions"])
        totals: dict[str, float] = {}
        n_steps = 0
        for _ in range(self.cfg.epochs):
            order = torch.randperm(n, generator=self.generator).to(device)
            for start in range(0, n, self.cfg.minibatch_size):
                mb = {k: v[order[start:start + self.cfg.minibatch_size]] for k, v in samples.items()}
                loss, terms = self.minibatch_loss(mb)
                values = {k: v.item() for k, v in terms.items()}
                for k, v in values.items():  # before the step, so that a NaN never reaches the weights
                    if not math.isfinite(v):
                        raise FloatingPointError(f"{k} is {v}")
                values["grad_norm"] = self.step(loss, terms)
                for k, v in values.items():
                    totals[k] = totals.get(k, 0.0) + v
                n_steps += 1
        means = {k: v / n_steps for k, v in totals.items()}
        for part in MASK_PARTS:  # L_ml per kind of candidate, pooled over the update's minibatches
            total, count = means.pop(f"loss_mask_{part}:sum", None), means.pop(f"loss_mask_{part}:count", 0)
            if count:
                means[f"loss_mask_{part}"] = total / count
        return {**means, **floor}
