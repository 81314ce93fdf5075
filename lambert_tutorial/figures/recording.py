"""Recording an episode for the explorer: frames, tokens, pi(a|o), V(o) and every layer's attention at each step."""

from __future__ import annotations

import zlib
from collections import defaultdict
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

from lambert_tutorial.agents import MODELS, make_agent
from lambert_tutorial.config import ModelConfig
from lambert_tutorial.envs import make_env
from lambert_tutorial.runs.directory import RunDir
from lambert_tutorial.tokenizer import Tokenizer


@dataclass
class Recording:
    """One episode as the agent saw it; index t is the observation on which action t was taken."""

    env_id: str
    mission: str  # what the agent was told, the same at every step
    seed: int  # the reset seed of the scene
    frames: np.ndarray  # (T, H, W, 3) uint8: MiniGrid's rgb render of the whole grid
    views: np.ndarray  # (T, 7*32, 7*32, 3) uint8: the agent's view as the tokens read it (agent at bottom centre)
    view_boxes: np.ndarray  # (T, 4) int: x0, y0, x1, y1 pixels of the view on the frame, clipped to it
    images: np.ndarray  # (T, 7, 7, 3) uint8: the observations
    input_ids: np.ndarray  # (T, L)
    attentions: np.ndarray  # (T, layers, heads, L, L) float32; 0 layers if recorded without attention
    probs: np.ndarray  # (T, n_actions) float32: pi(a|o)
    values: np.ndarray  # (T,) float32: V(o)
    actions: np.ndarray  # (T,)
    rewards: np.ndarray  # (T,) reward after each action
    scene_mission: str = ""  # the scene's own mission; differs from `mission` in a replay under an instruction
    rewarded: bool = True  # False: the scene holds no target for `mission`, so every reward is 0

    def __len__(self) -> int:
        return len(self.actions)

    @property
    def words(self) -> list[str]:
        return self.mission.split()

    @property
    def cls_rows(self) -> np.ndarray:
        """[CLS] attention rows: (T, layers, heads, L)."""
        return self.attentions[:, :, :, 0, :]


@dataclass
class NamedAgent:
    """An agent to explore, named for the reader, and where its weights came from."""

    label: str  # e.g. "lamBERT (prop.)"
    agent: torch.nn.Module
    tokenizer: Tokenizer
    trained: bool  # False: untrained, or the quick preset's few updates; its figures are stamped "not trained"
    source: str  # the run it was loaded from, or why it is untrained


def load_named_agent(run: str | Path, model: str, seed: int = 0, shown_as: str | None = None) -> NamedAgent:
    """The agent of `run`; where the run has no weights (yet), an untrained `model` (init seed `seed`), saying so.

    `shown_as`: how the messages name the run (default: its path).
    """
    shown_as = shown_as or str(run)
    try:
        cfg, agent, tokenizer = RunDir(run).load_agent()
    except FileNotFoundError:
        tokenizer = Tokenizer()
        with torch.random.fork_rng(devices=[]):  # the caller's random streams stay as they were
            torch.manual_seed(seed)
            agent = make_agent(ModelConfig(name=model), tokenizer).eval()
        label = MODELS[model].label
        return NamedAgent(label, agent, tokenizer, False, f"no trained weights at {shown_as}: an UNTRAINED {label}")
    trained = cfg.preset != "quick"
    return NamedAgent(MODELS[cfg.model.name].label, agent, tokenizer, trained,
                      f"{shown_as} ({cfg.preset} preset{'' if trained else ': a few updates, not trained'})")


def reset_to_mission(env: gym.Env, seed: int, mission: str | None, max_tries: int) -> tuple[dict, int]:
    """Reset with seeds seed, seed + 1, .. until the scene's own mission is `mission` (None: the first one)."""
    for s in range(seed, seed + max_tries):
        obs, _ = env.reset(seed=s)
        if mission is None or env.unwrapped.mission == mission:
            return obs, s
    raise ValueError(f"mission {mission!r} did not come up in {max_tries} resets of {env.spec.id} "
                     f"(seeds {seed}..{seed + max_tries - 1}); check that this task has such a mission")


def view_box(env: gym.Env) -> np.ndarray:
    """Pixel box (x0, y0, x1, y1) of the agent's view on the rgb frame, clipped to the grid."""
    base = env.unwrapped
    box = np.array(base.get_view_exts(), dtype=np.int64) * base.tile_size  # cells -> pixels
    size = np.array([base.width, base.height] * 2) * base.tile_size
    return np.clip(box, 0, size)  # the 7x7 view may reach past a small grid's walls


@contextmanager
def _evaluating(agent: torch.nn.Module):
    """Eval mode (no dropout) while recording, restoring the agent's mode afterwards."""
    was_training = agent.training
    agent.eval()
    try:
        yield
    finally:
        agent.train(was_training)


def _act(agent, tokenizer: Tokenizer, obs: dict, greedy: bool, generator: torch.Generator,
         attention: bool = True) -> dict:
    """One forward pass: the action, input_ids (L,), attentions (layers, heads, L, L; 0 layers without
    `attention`), probs, value."""
    tokens = tokenizer.encode(obs["image"][None], [obs["mission"]])
    device = next(agent.parameters(), torch.empty(0)).device  # (a scripted agent has no parameters)
    with torch.inference_mode():
        out = agent(tokens.to(device), need_weights=attention)
    if attention and not out.attentions:
        raise ValueError(f"{type(agent).__name__} returns no attention weights; the explorer needs a lamBERT agent")
    probs = out.logits[0].float().softmax(-1).cpu()
    action = int(probs.argmax()) if greedy else int(torch.multinomial(probs, 1, generator=generator))
    n = tokens.input_ids.shape[1]
    attentions = (torch.stack([a[0] for a in out.attentions]).float().cpu().numpy() if attention
                  else np.zeros((0, 0, n, n), np.float32))  # (layers, heads, L, L)
    return {"actions": action, "input_ids": tokens.input_ids[0].numpy(), "attentions": attentions,
            "probs": probs.numpy(), "values": float(out.value[0])}


def _sampling_seed(seed: int, mission: str) -> int:
    """The seed of the sampled actions: one per scene and told mission."""
    return int(np.random.SeedSequence([seed, zlib.crc32(mission.encode())]).generate_state(1)[0])


def record_episode(agent: torch.nn.Module, tokenizer: Tokenizer, env_id: str, seed: int = 0,
                   mission: str | None = None, instruction: str | None = None, max_steps: int | None = None,
                   greedy: bool = True, max_tries: int = 500, attention: bool = True) -> Recording:
    """Play one episode (greedy or sampled) and keep frames, views, tokens, pi, V and every layer's attention.

    `mission`: reset with seeds seed, seed + 1, .. until the scene's own mission is this one.
    `instruction`: tell the agent this mission instead of the scene's; the reward follows it where the scene holds
    its target, and is 0 where it does not (envs.CounterfactualMission). Sampled actions are seeded by the scene's
    seed and the told mission, so one scene under one mission always gives one episode.
    `attention=False`: any agent (CNN+GRU too) plays, and the attentions have 0 layers.
    """
    if max_steps is not None and max_steps < 1:
        raise ValueError(f"max_steps must be at least 1 (or None for the task's limit), got {max_steps}")
    for words in (mission, instruction):
        if words is not None:
            tokenizer.word_ids(words)  # an unknown word fails here, named
    env = make_env(env_id, render_mode="rgb_array", counterfactual=instruction is not None)
    obs, seed = reset_to_mission(env, seed, mission, max_tries)
    scene_mission = env.unwrapped.mission
    if instruction is not None:
        obs, _ = env.reset(seed=seed, options={"mission": instruction})  # the same scene, the mission replaced
    generator = torch.Generator().manual_seed(_sampling_seed(seed, obs["mission"]))
    base, steps = env.unwrapped, defaultdict(list)
    with _evaluating(agent):
        for _ in range(max_steps or base.max_steps):
            for key, value in [("frames", env.render()), ("views", base.get_pov_render(base.tile_size)),
                               ("view_boxes", view_box(env)), ("images", obs["image"]),
                               *_act(agent, tokenizer, obs, greedy, generator, attention).items()]:
                steps[key].append(value)
            obs, reward, terminated, truncated, _ = env.step(steps["actions"][-1])
            steps["rewards"].append(float(reward))
            if terminated or truncated:
                break
    env.close()
    arrays = {key: np.stack(values) for key, values in steps.items()}
    arrays["values"] = arrays["values"].astype(np.float32)
    return Recording(env_id, obs["mission"], seed, **arrays, scene_mission=scene_mission,
                     rewarded=env.rewarded if instruction is not None else True)
