"""Acting: N envs x T steps with pi_old on unmasked tokens (Algorithm 1, lines 2-3)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from lambert_tutorial.agents import AgentOutput, cls_only
from lambert_tutorial.envs import Episode, EpisodeTracker, TaskVectorEnv
from lambert_tutorial.runtime import autocast
from lambert_tutorial.tokenizer import TokenBatch, Tokenizer


@dataclass
class Rollout:
    """What the update needs from T steps of N envs; every tensor (T, N, ...)."""

    input_ids: torch.Tensor  # (T, N, L) the unmasked tokens o_t
    actions: torch.Tensor  # (T, N)
    log_probs: torch.Tensor  # (T, N) log pi_old(a_t | o_t)
    values: torch.Tensor  # (T, N) V(o_t)
    next_values: torch.Tensor  # (T, N) V(o_{t+1}), or V(last obs of the episode) at a time-limit truncation
    rewards: torch.Tensor  # (T, N)
    terminated: torch.Tensor  # (T, N) bool: the task ended (success, failure, done action)
    truncated: torch.Tensor  # (T, N) bool: the time limit ended the episode


class RolloutCollector:
    """Steps a TaskVectorEnv with an agent; keeps the current observations between updates."""

    def __init__(self, envs: TaskVectorEnv, tokenizer: Tokenizer, agent: nn.Module, device: torch.device,
                 precision: str = "fp32"):
        self.envs, self.tokenizer, self.agent, self.device = envs, tokenizer, agent, device
        self.precision = precision  # fp32 | bf16 (autocast of the forward pass)
        self.tracker = EpisodeTracker(envs.num_envs)
        self.obs: dict | None = None

    def reset(self, seed: int) -> None:
        self.obs = self.envs.reset(seed)

    def restore(self, state: dict) -> None:
        """Continue from `state()`: envs replayed to where they were, episode returns so far kept."""
        self.obs = self.envs.restore(state["envs"])
        self.tracker.returns[:] = np.asarray(state["returns"], dtype=np.float64)
        self.tracker.lengths[:] = np.asarray(state["lengths"], dtype=np.int64)

    def state(self) -> dict:
        return {"envs": self.envs.state(), "returns": self.tracker.returns.tolist(),
                "lengths": self.tracker.lengths.tolist()}

    def tokens(self, obs: dict) -> TokenBatch:
        """All envs' observations tokenized in one batch, on the agent's device."""
        return self.tokenizer.encode(obs["image"], obs["mission"]).to(self.device)

    def policy(self, obs: dict) -> tuple[TokenBatch, AgentOutput]:
        """pi_old and V on the observations; acting reads only [CLS], so BERT's last layer computes only it."""
        tokens = self.tokens(obs)
        with autocast(self.device, self.precision):
            out = self.agent(tokens, read_out=cls_only(tokens))
        return tokens, AgentOutput(logits=out.logits.float(), value=out.value.float())

    @torch.no_grad()  # not inference_mode: the stored tensors feed autograd in the update
    def collect(self, n_steps: int) -> tuple[Rollout, list[Episode]]:
        """Act for T = `n_steps` steps in every env; returns the rollout and the episodes that finished."""
        n = self.envs.num_envs
        shape = (n_steps, n)
        buf = {k: torch.zeros(shape) for k in ("log_probs", "values", "next_values", "rewards")}
        buf["input_ids"] = torch.zeros((*shape, self.tokenizer.seq_len), dtype=torch.long)
        buf["actions"] = torch.zeros(shape, dtype=torch.long)
        buf["terminated"] = torch.zeros(shape, dtype=torch.bool)
        buf["truncated"] = torch.zeros(shape, dtype=torch.bool)
        episodes: list[Episode] = []
        for t in range(n_steps):
            tokens, out = self.policy(self.obs)
            dist = torch.distributions.Categorical(logits=out.logits)
            actions = dist.sample()
            step = self.envs.step(actions.cpu().numpy())
            buf["input_ids"][t] = tokens.input_ids.cpu()
            buf["actions"][t] = actions.cpu()
            buf["log_probs"][t] = dist.log_prob(actions).cpu()
            buf["values"][t] = out.value.cpu()
            buf["rewards"][t] = torch.from_numpy(step.rewards).float()
            buf["terminated"][t] = torch.from_numpy(step.terminated)
            buf["truncated"][t] = torch.from_numpy(step.truncated)
            if step.truncated.any():  # bootstrap from where the time limit stopped the episode
                idx = np.flatnonzero(step.truncated)
                final = {"image": step.final_obs["image"][idx], "mission": [step.final_obs["mission"][i] for i in idx]}
                buf["next_values"][t, torch.from_numpy(idx)] = self.policy(final)[1].value.cpu()
            episodes += self.tracker.update(step.rewards, step.terminated | step.truncated,
                                            self.obs["mission"], self.envs.task_of)
            self.obs = step.obs
        last_values = self.policy(self.obs)[1].value.cpu()
        # V(o_{t+1}) is the next step's value, except at a truncation (set above) and after the last step
        following = torch.cat([buf["values"][1:], last_values[None]])  # (T, N)
        buf["next_values"] = torch.where(buf["truncated"], buf["next_values"], following)
        return Rollout(**buf), episodes
