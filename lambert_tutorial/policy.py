"""Load a run and act on raw gymnasium MiniGrid observations: `load_agent(run).act(obs)`.

Acting is stateless: every action depends on the current observation alone (no model keeps a memory across steps;
the GRU of cnn-gru reads the mission's words, not the episode's past), so one Policy serves any number of envs and
episodes with nothing to reset. Like the agents in training, it reads the unmasked tokens of `image` and `mission`;
MiniGrid's `direction` is not an input of these models and is ignored.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import torch

from lambert_tutorial.agents import cls_only
from lambert_tutorial.config import ExperimentConfig
from lambert_tutorial.runs.directory import RunDir
from lambert_tutorial.runtime import resolve_device
from lambert_tutorial.tokenizer import TokenBatch, Tokenizer


def is_single(obs) -> bool:
    """Whether `obs` is one observation dict (its mission one string) rather than a batch."""
    return isinstance(obs, Mapping) and isinstance(obs.get("mission"), str)


def as_batch(obs) -> tuple[np.ndarray, list[str]]:
    """Images (B, 7, 7, 3) and B missions of one observation dict (B = 1), a list of them, or the dict of arrays
    a gymnasium vector env returns."""
    if isinstance(obs, Mapping):
        missing = [key for key in ("image", "mission") if key not in obs]
        if missing:
            raise ValueError(f"observation has no {missing[0]!r} (it has {', '.join(map(repr, obs))}); "
                             "expected a MiniGrid observation with 'image' and 'mission'")
        if is_single(obs):
            return np.asarray(obs["image"])[None], [obs["mission"]]
        return np.asarray(obs["image"]), list(obs["mission"])
    if isinstance(obs, Sequence) and not isinstance(obs, str) and len(obs) > 0:
        if not all(is_single(o) for o in obs):
            raise ValueError("a list of observations must hold single observations (one mission string each)")
        images = np.stack([np.asarray(o["image"]) for o in obs])  # (B, 7, 7, 3)
        return images, [o["mission"] for o in obs]
    raise TypeError(f"expected a MiniGrid observation dict, a non-empty list of them or a vector env's dict of "
                    f"arrays, got {type(obs).__name__}")


class Policy:
    """A trained agent acting on raw observations; `model` is its nn.Module, `config` the run's config."""

    def __init__(self, model: torch.nn.Module, tokenizer: Tokenizer, config: ExperimentConfig,
                 device: torch.device, seed: int | None = None):
        self.model, self.tokenizer, self.config, self.device = model.eval(), tokenizer, config, device
        # sampling: its own RNG when seeded, else torch's global one (torch.manual_seed then controls it)
        self.generator = None if seed is None else torch.Generator().manual_seed(seed)

    def tokens(self, obs) -> TokenBatch:
        """The tokens of one observation (a batch of one) or of a batch, on the model's device."""
        images, missions = as_batch(obs)
        return self.tokenizer.encode(images, missions).to(self.device)

    @torch.no_grad()
    def logits(self, obs) -> torch.Tensor:
        """Action logits on the CPU: (n_actions,) for one observation, (B, n_actions) for a batch.

        Only [CLS] is read out, as when acting in training (rollout.RolloutCollector.policy).
        """
        tokens = self.tokens(obs)
        logits = self.model(tokens, read_out=cls_only(tokens)).logits.float().cpu()  # (B, n_actions)
        return logits[0] if is_single(obs) else logits

    def act(self, obs, deterministic: bool = False) -> int | np.ndarray:
        """An action for one observation (int) or a batch (int64 array (B,)): sampled from pi(.|o) as in
        training, or its most likely action if `deterministic`."""
        logits = self.logits(obs)
        batch = logits.view(-1, logits.shape[-1])  # (B, n_actions); B = 1 for one observation
        if deterministic:
            actions = batch.argmax(-1)
        else:
            actions = torch.multinomial(batch.softmax(-1), 1, generator=self.generator)[:, 0]
        return int(actions[0]) if logits.ndim == 1 else actions.numpy()

    def __repr__(self) -> str:
        cfg = self.config
        return f"Policy({cfg.model.name}, {cfg.setting}, seed {cfg.seed}, on {self.device})"


def load_agent(run: str | Path, device: str = "cpu", seed: int | None = None) -> Policy:
    """The agent of a run directory OUT/<setting>/<model>/seed<S>/ (finished or not), ready to act.

    `device`: cpu, cuda or auto; `seed`: the RNG of sampled actions (None: torch's global RNG).
    """
    run = RunDir(run)
    if not run.path.is_dir():
        raise FileNotFoundError(f"run directory {str(run.path)!r} does not exist (expected "
                                "OUT/<setting>/<model>/seed<S>)")
    dev = resolve_device(device)
    config, model, tokenizer = run.load_agent(dev)
    return Policy(model, tokenizer, config, dev, seed)
