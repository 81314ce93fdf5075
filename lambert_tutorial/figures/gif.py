"""Watch an agent play: an animated GIF of episodes (matplotlib.animation + Pillow), optionally with its attention.

Every picture is the env's rgb render with the agent's view outlined, the mission as the title; each episode ends
on a picture of its reward. With `attention`, beside it: the layer-2 [CLS] attention (mean of the heads) over the
agent's 7x7 view, type map and color map, as in the paper's Fig. 6.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from matplotlib import rc_context
from matplotlib.animation import FuncAnimation, PillowWriter
from matplotlib.figure import Figure

from lambert_tutorial.agents import MODELS
from lambert_tutorial.envs import ACTION_NAMES, make_env
from lambert_tutorial.figures.attention import ClsAttention, Scales, frame_panel, map_panel, split_cls_row
from lambert_tutorial.figures.recording import view_box
from lambert_tutorial.policy import Policy, load_agent
from lambert_tutorial.runs.files import atomic_write

ATTENTION_LAYER = 1  # the second layer, the one the paper's Fig. 6 shows
END_HOLD_S = 1.5  # how long an episode's last picture (its reward) stays; Pillow stores the repeats as one frame
DPI = 80


@dataclass
class Shot:
    """One picture of the animation."""

    frame: np.ndarray  # (H, W, 3) uint8: the env's rgb render
    view_box: np.ndarray  # (4,) x0, y0, x1, y1 pixels of the agent's view on the frame
    mission: str
    caption: str  # the action taken here, or the episode's reward
    view: np.ndarray | None = None  # (7*32, 7*32, 3) uint8: the agent's view, when attention is drawn
    attention: ClsAttention | None = None  # maps (1, 7, 7), the mean of the heads


@dataclass
class Played:
    """What an episode of the animation was."""

    mission: str
    seed: int  # its reset seed
    steps: int
    reward: float


def cls_attention(policy: Policy, obs: dict) -> ClsAttention:
    """The layer-2 [CLS] attention on one observation, averaged over the heads."""
    with torch.no_grad():
        out = policy.model(policy.tokens(obs), need_weights=True)
    row = out.attentions[ATTENTION_LAYER][0, :, 0].float().mean(0, keepdim=True)  # [CLS] row, heads averaged: (1, L)
    return split_cls_row(row.cpu().numpy(), len(obs["mission"].split()))


def snapshot(env: gym.Env, obs: dict, caption: str, attention_of: Policy | None) -> Shot:
    """The picture of the current state; with the attention of `attention_of` on `obs` when given."""
    shot = Shot(env.render(), view_box(env), obs["mission"], caption)
    if attention_of is not None:
        base = env.unwrapped
        shot.view, shot.attention = base.get_pov_render(base.tile_size), cls_attention(attention_of, obs)
    return shot


def play_episode(policy: Policy, env: gym.Env, seed: int, deterministic: bool, attention: bool,
                 max_steps: int | None) -> tuple[list[Shot], Played]:
    """One episode: a picture before each action, and one of the end with the episode's reward."""
    obs, _ = env.reset(seed=seed)
    shots, reward, steps = [], 0.0, 0
    attending = policy if attention else None
    while True:
        action = policy.act(obs, deterministic)
        shots.append(snapshot(env, obs, f"step {steps}: {ACTION_NAMES[action]}", attending))
        obs, r, terminated, truncated, _ = env.step(action)
        reward, steps = reward + float(r), steps + 1
        if terminated or truncated or steps == max_steps:
            break
    ending = "" if terminated else (" (time limit)" if truncated else f" (stopped after {steps} steps)")
    shots.append(snapshot(env, obs, f"reward {reward:.2f}{ending}", attending))
    return shots, Played(obs["mission"], seed, steps, reward)


def draw_shot(fig: Figure, axes, shot: Shot, scales: Scales | None) -> None:
    """Redraw the axes with one picture: frame (+ the type and color attention maps over the agent's view)."""
    for ax in axes:  # remove the last picture's artists (faster than ax.clear(), which rebuilds the ticks)
        for artist in [*ax.images, *ax.patches, *ax.lines]:
            artist.remove()
    with rc_context({"axes.titley": 1.0}):  # a fixed title place: no search for room above each axes per frame
        frame_panel(axes[0], shot.frame, shot.view_box, shot.caption)
        if shot.attention is not None:
            map_panel(axes[1], shot.attention.type[0], scales.type, "layer-2 [CLS] attention: type", "black", shot.view)
            map_panel(axes[2], shot.attention.color[0], scales.color, "color (its own scale)", "black", shot.view)
    fig.suptitle(shot.mission, fontsize=11)


def write_gif(shots: list[Shot], ends: list[int], path: Path, fps: float) -> None:
    """Animate the shots (holding the pictures at `ends`) into a GIF at `path`, written whole or not at all."""
    hold, ends = max(1, round(END_HOLD_S * fps)), set(ends)
    order = [i for i in range(len(shots)) for _ in range(hold if i in ends else 1)]  # shot index of each frame
    with_attention = shots[0].attention is not None
    fig = Figure(figsize=(8.4, 3.4) if with_attention else (3.4, 3.8), dpi=DPI)
    axes = fig.subplots(1, 3 if with_attention else 1, squeeze=False,
                        gridspec_kw={"left": 0.03, "right": 0.97, "bottom": 0.03, "top": 0.82, "wspace": 0.15})[0]
    # one scale per channel for the whole animation
    scales = Scales.of([s.attention for s in shots]) if with_attention else None
    animation = FuncAnimation(fig, lambda k: draw_shot(fig, axes, shots[order[k]], scales), frames=len(order),
                              repeat=False)
    with tempfile.TemporaryDirectory() as tmp:  # the writer wants a file name; the result is then moved in whole
        drawn = Path(tmp) / "animation.gif"
        animation.save(drawn, writer=PillowWriter(fps=fps), dpi=DPI)
        data = drawn.read_bytes()
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda f: f.write(data))


def visualize(run: str | Path, gif: str | Path, *, env_id: str | None = None, episodes: int = 3, seed: int = 0,
              deterministic: bool = True, attention: bool = False, fps: float = 4,
              max_steps: int | None = None) -> list[Played]:
    """Play `episodes` episodes of a run's agent (reset seeds seed, seed + 1, ..) on `env_id` (default: the
    run's first task) and write them to `gif`; returns what each episode was."""
    if episodes < 1:
        raise ValueError(f"episodes must be at least 1, got {episodes}")
    policy = load_agent(run, seed=seed)
    if attention and not MODELS[policy.config.model.name].has_attention:
        raise ValueError(f"attention needs a lamBERT model (lambert, lambert-noml); {run} is a "
                         f"{policy.config.model.name} run, which has no attention")
    env = make_env(env_id or policy.config.env_ids[0], render_mode="rgb_array")
    shots, ends, played = [], [], []
    for k in range(episodes):
        episode_shots, summary = play_episode(policy, env, seed + k, deterministic, attention, max_steps)
        shots += episode_shots
        ends.append(len(shots) - 1)
        played.append(summary)
    env.close()
    write_gif(shots, ends, Path(gif), fps)
    return played
