"""A successful episode of an agent as a strip of frames: what a trained agent does, at a glance."""

from __future__ import annotations

import math

import numpy as np
import torch
from matplotlib.figure import Figure

from lambert_tutorial.envs import ACTION_NAMES
from lambert_tutorial.figures.recording import Recording, record_episode
from lambert_tutorial.tokenizer import Tokenizer


def successful_episode(agent: torch.nn.Module, tokenizer: Tokenizer, env_id: str, seed: int = 0,
                       max_tries: int = 50, **record_options) -> Recording:
    """The first rewarded episode among those reset with seeds seed, seed + 1, .. (greedy unless `greedy=False`:
    the same seed always plays the same episode); `record_options` go to explorer.record_episode."""
    next_seed = seed
    for _ in range(max_tries):
        recording = record_episode(agent, tokenizer, env_id, next_seed, attention=False, **record_options)
        if recording.rewards.sum() > 0:
            return recording
        next_seed = recording.seed + 1  # (a mission search may have moved past the seed asked for)
    raise ValueError(f"no rewarded episode of {env_id} in {max_tries} tries (seeds {seed}..{next_seed - 1}); "
                     "is the agent trained on this task?")


def frame_strip(frames: np.ndarray, actions: np.ndarray, rewards: np.ndarray, mission: str,
                columns: int = 8) -> Figure:
    """One panel per frame (T, H, W, 3), titled with the action taken on it; the mission as the figure's title and
    the episode's reward on the last panel."""
    if len(frames) == 0 or not len(frames) == len(actions) == len(rewards):
        raise ValueError(f"need one action and one reward per frame, got {len(frames)} frames, {len(actions)} "
                         f"actions and {len(rewards)} rewards")
    rows, cols = math.ceil(len(frames) / columns), min(columns, len(frames))
    fig = Figure(figsize=(1.7 * cols, 1.95 * rows + 0.4), layout="constrained")
    for t, (frame, action) in enumerate(zip(frames, actions)):
        ax = fig.add_subplot(rows, cols, t + 1)
        ax.imshow(frame)
        ax.set_axis_off()
        ax.set_title(f"{t + 1}: {ACTION_NAMES[action]}", fontsize=9)
    reward = float(np.sum(rewards))
    ax.set_title(f"{len(frames)}: {ACTION_NAMES[actions[-1]]}\nreward {reward:.2f}", fontsize=9,
                 color="tab:green" if reward > 0 else "tab:red", fontweight="bold")
    fig.suptitle(mission)
    return fig
