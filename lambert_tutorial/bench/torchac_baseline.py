"""The comparison point for `bench`: torch-ac's PPO with an rl-starter-files style CNN+GRU (optional `bench` extra)."""

from __future__ import annotations

import time

import numpy as np
import torch
from torch import nn

from lambert_tutorial.envs import MISSION_WORDS, make_env


def import_torch_ac():
    """torch_ac, imported even when a start method is set (its import calls set_start_method("fork") bare)."""
    import multiprocessing

    original = multiprocessing.set_start_method
    multiprocessing.set_start_method = lambda method, force=False: original(method, force=True)
    try:
        import torch_ac  # optional dependency: pip install -e '.[bench]'
    finally:
        multiprocessing.set_start_method = original
    return torch_ac


class StarterACModel(nn.Module):
    """rl-starter-files' ACModel with --text: CNN over the 7x7x3 image, GRU over the words, tanh actor/critic."""

    recurrent = False  # torch-ac reads this

    def __init__(self, n_actions: int = 7, n_words: int = len(MISSION_WORDS) + 1):
        super().__init__()
        self.image_conv = nn.Sequential(
            nn.Conv2d(3, 16, 2), nn.ReLU(), nn.MaxPool2d(2),
            nn.Conv2d(16, 32, 2), nn.ReLU(),
            nn.Conv2d(32, 64, 2), nn.ReLU(),
        )
        self.word_embedding = nn.Embedding(n_words, 32)
        self.text_rnn = nn.GRU(32, 128, batch_first=True)
        self.actor = nn.Sequential(nn.Linear(192, 64), nn.Tanh(), nn.Linear(64, n_actions))
        self.critic = nn.Sequential(nn.Linear(192, 64), nn.Tanh(), nn.Linear(64, 1))

    def forward(self, obs):
        x = self.image_conv(obs.image.permute(0, 3, 1, 2)).flatten(1)  # (B, 64)
        _, hidden = self.text_rnn(self.word_embedding(obs.text))
        features = torch.cat([x, hidden[-1]], dim=1)  # (B, 192)
        dist = torch.distributions.Categorical(logits=self.actor(features))
        return dist, self.critic(features).squeeze(1)


def preprocess_obss(obss, device=None):
    """rl-starter-files' preprocessing: float image, word ids padded with 0."""
    torch_ac = import_torch_ac()
    index = {w: i + 1 for i, w in enumerate(MISSION_WORDS)}
    words = [[index[w] for w in o["mission"].split()] for o in obss]
    text = np.zeros((len(words), max(map(len, words))), dtype=np.int64)
    for i, ids in enumerate(words):
        text[i, :len(ids)] = ids
    image = torch.tensor(np.array([o["image"] for o in obss]), device=device, dtype=torch.float)
    return torch_ac.DictList({"image": image, "text": torch.tensor(text, device=device)})


class TorchAcRun:
    """torch-ac PPO on one task with rl-starter-files' defaults; `fps(updates)` times whole updates."""

    def __init__(self, env_id: str, seed: int = 1, n_envs: int = 16, n_steps: int = 128):
        torch_ac = import_torch_ac()
        envs = [make_env(env_id) for _ in range(n_envs)]
        for i, env in enumerate(envs):
            env.reset(seed=seed + 10_000 * i)  # as rl-starter-files seeds its envs
        torch.manual_seed(seed)
        self.algo = torch_ac.PPOAlgo(
            envs, StarterACModel(), torch.device("cpu"), num_frames_per_proc=n_steps, discount=0.99, lr=1e-3,
            gae_lambda=0.95, entropy_coef=0.01, value_loss_coef=0.5, max_grad_norm=0.5, recurrence=1,
            adam_eps=1e-8, clip_eps=0.2, epochs=4, batch_size=256, preprocess_obss=preprocess_obss)

    def fps(self, updates: int) -> list[float]:
        """Env steps per second of each of `updates` updates (collection + optimisation)."""
        result = []
        for _ in range(updates):
            start = time.perf_counter()
            exps, logs = self.algo.collect_experiences()
            self.algo.update_parameters(exps)
            result.append(logs["num_frames"] / (time.perf_counter() - start))
        return result
