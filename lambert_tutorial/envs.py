"""MiniGrid language tasks, the (multitask) vector env, and the verb phrase of a mission."""

from __future__ import annotations

import string
from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial

import gymnasium as gym
import minigrid  # noqa: F401  (importing registers the MiniGrid-* ids with gymnasium)
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from minigrid.core.constants import COLOR_NAMES

# Every verb phrase the three tasks use (GoToObject, GoToDoor: "go to the"; Fetch: the other five).
VERB_PHRASES = ("go to the", "get a", "go get a", "fetch a", "go fetch a", "you must fetch a")
OBJECT_WORDS = ("key", "ball", "box", "door")
# One mission vocabulary for all tasks, fixed from the start so transfer never meets an unknown word.
MISSION_WORDS = tuple(dict.fromkeys(" ".join(VERB_PHRASES).split())) + tuple(COLOR_NAMES) + OBJECT_WORDS
MAX_MISSION_WORDS = max(len(p.split()) for p in VERB_PHRASES) + 2  # verb phrase + color + object
N_ACTIONS = 7  # MiniGrid: left, right, forward, pickup, drop, toggle, done
VIEW_SIZE = 7

GOTO_OBJECT = "MiniGrid-GoToObject-6x6-N2-v0"
GOTO_DOOR = "MiniGrid-GoToDoor-5x5-v0"
FETCH = "MiniGrid-Fetch-5x5-N2-v0"


def verb_phrase(mission: str) -> str:
    """The verb phrase of a mission: everything before '<color> <object>'."""
    phrase = mission.rsplit(" ", 2)[0]
    if phrase not in VERB_PHRASES or len(mission.split()) != len(phrase.split()) + 2:
        raise ValueError(f"mission {mission!r} does not have the form '<verb phrase> <color> <object>'")
    return phrase


def task_name(env_id: str) -> str:
    """Short task name of a gymnasium id: 'MiniGrid-GoToDoor-5x5-v0' -> 'GoToDoor-5x5'."""
    return env_id.removeprefix("MiniGrid-").removesuffix("-v0")


class ImageAndMission(gym.ObservationWrapper):
    """Keep the 7x7x3 image and the mission; the same observation space for every task, as vector envs need."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.observation_space = spaces.Dict(
            {
                "image": env.observation_space["image"],
                "mission": spaces.Text(max_length=64, charset=string.ascii_lowercase + " "),
            }
        )

    def observation(self, observation: dict) -> dict:
        return {"image": observation["image"], "mission": observation["mission"]}


def make_env(env_id: str, render_mode: str | None = None) -> gym.Env:
    """One MiniGrid task by its gymnasium id, observing image + mission."""
    if not env_id.startswith("MiniGrid-") or env_id not in gym.registry:
        raise ValueError(f"unknown MiniGrid environment id {env_id!r}")
    return ImageAndMission(gym.make(env_id, render_mode=render_mode))


@dataclass
class TaskVectorEnv:
    """A gymnasium vector env whose sub-envs are split equally between tasks (env i runs `env_ids[task_of[i]]`)."""

    envs: gym.vector.VectorEnv
    env_ids: tuple[str, ...]
    task_of: np.ndarray  # (n_envs,) index into env_ids

    @property
    def num_envs(self) -> int:
        return self.envs.num_envs

    def reset(self, seed: int) -> tuple[dict, dict]:
        """Reset every sub-env; env i is seeded with `seed + i`."""
        return self.envs.reset(seed=seed)

    def step(self, actions: np.ndarray):
        return self.envs.step(actions)

    def close(self) -> None:
        self.envs.close()


def make_vector_env(env_ids: Sequence[str], n_envs: int, asynchronous: bool = False) -> TaskVectorEnv:
    """`n_envs` sub-envs, `n_envs / len(env_ids)` per task, so every step gives equal samples of each task.

    Autoreset is SAME_STEP: a finished sub-env returns its next episode's first observation at once and the
    last observation of the finished episode in `info["final_obs"]` (needed to bootstrap at truncation).
    """
    env_ids = tuple(env_ids)
    if not env_ids:
        raise ValueError("need at least one environment id")
    if n_envs <= 0 or n_envs % len(env_ids):
        raise ValueError(f"n_envs={n_envs} must be a positive multiple of the number of tasks ({len(env_ids)})")
    per_task = n_envs // len(env_ids)
    task_of = np.repeat(np.arange(len(env_ids)), per_task)
    fns = [partial(make_env, env_ids[t]) for t in task_of]
    vector_cls = gym.vector.AsyncVectorEnv if asynchronous else gym.vector.SyncVectorEnv
    envs = vector_cls(fns, autoreset_mode=AutoresetMode.SAME_STEP)
    return TaskVectorEnv(envs=envs, env_ids=env_ids, task_of=task_of)


class EpisodeTracker:
    """Accumulates per-env returns; yields (task index, mission, return, length) of each finished episode."""

    def __init__(self, n_envs: int):
        self.returns = np.zeros(n_envs)
        self.lengths = np.zeros(n_envs, dtype=np.int64)

    def update(self, rewards: np.ndarray, dones: np.ndarray, missions: Sequence[str], task_of: np.ndarray):
        """Add one step; `missions` are those the agent acted on (before any autoreset)."""
        self.returns += rewards
        self.lengths += 1
        finished = [(int(task_of[i]), missions[i], float(self.returns[i]), int(self.lengths[i]))
                    for i in np.flatnonzero(dones)]
        self.returns[dones] = 0.0
        self.lengths[dones] = 0
        return finished
