"""MiniGrid language tasks, the (multitask) vector env, and the verb phrase of a mission."""

from __future__ import annotations

import itertools
import string
from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial
from typing import NamedTuple

import gymnasium as gym
import minigrid  # noqa: F401  (importing registers the MiniGrid-* ids with gymnasium)
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from minigrid.core.actions import Actions
from minigrid.core.constants import COLOR_NAMES
from minigrid.envs import FetchEnv, GoToDoorEnv, GoToObjectEnv

# Every verb phrase the three tasks use (GoToObject, GoToDoor: "go to the"; Fetch: the other five).
VERB_PHRASES = ("go to the", "get a", "go get a", "fetch a", "go fetch a", "you must fetch a")
OBJECT_WORDS = ("key", "ball", "box", "door")
# One mission vocabulary for all tasks, fixed from the start so transfer never meets an unknown word.
MISSION_WORDS = tuple(dict.fromkeys(" ".join(VERB_PHRASES).split())) + tuple(COLOR_NAMES) + OBJECT_WORDS
MAX_MISSION_WORDS = max(len(p.split()) for p in VERB_PHRASES) + 2  # verb phrase + color + object
ACTION_NAMES = tuple(a.name for a in Actions)  # MiniGrid's order: left, right, forward, pickup, drop, toggle, done
N_ACTIONS = len(ACTION_NAMES)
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
    """Keep the 7x7x3 image and the mission (one observation space for every task, as vector envs need).

    `reset(options={"replay": actions})` resets and then takes those actions: how a resumed run rebuilds an
    episode in progress exactly (MiniGrid's steps are deterministic given the reset seed).
    """

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.observation_space = spaces.Dict(
            {
                "image": env.observation_space["image"],
                "mission": spaces.Text(max_length=64, charset=string.ascii_lowercase + " "),
            }
        )

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        options = dict(options or {})
        replay = options.pop("replay", [])
        obs, info = super().reset(seed=seed, options=options)
        for action in replay:
            obs, *_ = self.step(action)
        return obs, info

    def observation(self, observation: dict) -> dict:
        return {"image": observation["image"], "mission": observation["mission"]}


def scene_things(env: gym.Env) -> list[tuple[str, str, tuple[int, int]]]:
    """(color, type, (x, y)) of every door and object on the grid, in grid order."""
    grid = env.unwrapped.grid
    return [(o.color, o.type, (i % grid.width, i // grid.width)) for i, o in enumerate(grid.grid)
            if o is not None and o.type in OBJECT_WORDS]


def set_target(env: gym.Env, mission: str) -> bool:
    """Make the env reward `mission` ('<verb phrase> <color> <object>'): its target becomes the scene's thing of
    that color and type. False, the env unchanged, where the scene holds no such thing or its task has no such
    mission (GoToDoor and GoToObject say "go to the", Fetch the other phrases)."""
    base = env.unwrapped
    try:
        phrase = verb_phrase(mission)
    except ValueError:
        return False
    color, kind = mission.split()[-2:]
    where = [pos for c, t, pos in scene_things(env) if (c, t) == (color, kind)]
    fetch = isinstance(base, FetchEnv)
    task_says_it = (phrase == "go to the") != fetch  # Fetch's missions never say "go to the", the others' always
    if not where or not task_says_it or not isinstance(base, (FetchEnv, GoToDoorEnv, GoToObjectEnv)):
        return False
    if fetch:  # Fetch rewards picking up any object of the target's color and type
        base.targetColor, base.targetType = color, kind
    else:  # GoToDoor and GoToObject reward "done" beside target_pos; their doors and objects are all distinct
        base.target_pos, base.target_color = where[0], color
        if isinstance(base, GoToObjectEnv):
            base.targetType = kind
    base.mission = mission
    return True


class CounterfactualMission(gym.Wrapper):
    """The agent is told another mission than its scene's; by default the reward still follows the true one.

    Every mission ends in '<color> <object>'. At each reset the wrapper picks, with its own RNG seeded by the reset
    seed, an object or door of the scene whose (color, type) differs from the target's, and rewrites the mission's
    last two words to name it. An agent that ignores the instruction earns the same as under the true mission; one
    that reads it goes to the wrong place. A scene whose every object looks like the target keeps its mission.

    `reset(options={"mission": m})` tells `m` instead, as a reader would type it: the reward then follows `m` where
    the scene holds its target (set_target), and is 0 where it does not (`rewarded` False), since the env would
    pay for a target the agent was not told of.
    """

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.rng = np.random.default_rng(0)
        self.mission = ""
        self.rewarded = True  # False: a told mission the scene cannot reward; every reward is 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        options = dict(options or {})
        told = options.pop("mission", None)
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        obs, info = self.env.reset(seed=seed, options=options)
        if told is not None:
            self.mission, self.rewarded = told, set_target(self.env, told)
            return {**obs, "mission": self.mission}, info
        phrase, color, kind = obs["mission"].rsplit(" ", 2)
        others = sorted({(c, t) for c, t, _ in scene_things(self.env)} - {(color, kind)})
        if others:
            color, kind = others[self.rng.integers(len(others))]
        self.mission, self.rewarded = f"{phrase} {color} {kind}", True
        return {**obs, "mission": self.mission}, info

    def step(self, action):
        obs, reward, *rest = self.env.step(action)
        return {**obs, "mission": self.mission}, reward if self.rewarded else 0.0, *rest


def make_env(env_id: str, render_mode: str | None = None, counterfactual: bool = False,
             max_steps: int | None = None) -> gym.Env:
    """One MiniGrid task by its gymnasium id, observing image + mission (a counterfactual one if asked);
    `max_steps`: its episodes' time limit, None for the task's own."""
    if not env_id.startswith("MiniGrid-") or env_id not in gym.registry:
        raise ValueError(f"unknown MiniGrid environment id {env_id!r}")
    limit = {} if max_steps is None else {"max_steps": max_steps}
    # the passive env checker only warns about API misuse, and costs time on every step
    env = ImageAndMission(gym.make(env_id, render_mode=render_mode, disable_env_checker=True, **limit))
    return CounterfactualMission(env) if counterfactual else env


def env_missions(env_id: str) -> list[str]:
    """Every mission an environment can give, from its MiniGrid mission space."""
    env = make_env(env_id)
    space = env.unwrapped.observation_space["mission"]
    env.close()
    return [space.mission_func(*p) for p in itertools.product(*(space.ordered_placeholders or []))]


def episode_seed(seed: int, env_index: int, episode: int) -> int:
    """Reset seed of an env's k-th episode: `seed + i` for the first, then a hash of (seed, i, k)."""
    if episode == 0:
        return seed + env_index
    return int(np.random.SeedSequence([seed, env_index, episode]).generate_state(1)[0])


@dataclass
class Step:
    """One vector step; `final_obs` is the observation each env reached, before a finished env is reset."""

    obs: dict
    rewards: np.ndarray  # (n_envs,)
    terminated: np.ndarray  # (n_envs,) bool
    truncated: np.ndarray  # (n_envs,) bool: time limit
    final_obs: dict


class TaskVectorEnv:
    """A gymnasium vector env split equally between tasks; env i runs `env_ids[task_of[i]]`.

    Resets are done here, not by gymnasium's autoreset, so that every episode has a known seed and the state of
    all envs is (episode counter, actions since reset) per env: small, exact, and restorable on resume.
    """

    def __init__(self, env_ids: Sequence[str], n_envs: int, asynchronous: bool = False, counterfactual: bool = False,
                 max_steps: int | None = None):
        self.env_ids = tuple(env_ids)
        if not self.env_ids:
            raise ValueError("need at least one environment id")
        if n_envs <= 0 or n_envs % len(self.env_ids):
            raise ValueError(
                f"n_envs={n_envs} must be a positive multiple of the number of tasks ({len(self.env_ids)})")
        self.task_of = np.repeat(np.arange(len(self.env_ids)), n_envs // len(self.env_ids))  # (n_envs,)
        fns = [partial(make_env, self.env_ids[t], counterfactual=counterfactual, max_steps=max_steps)
               for t in self.task_of]
        if asynchronous:  # without shared memory: gymnasium's shared Text buffer gave back placeholder missions
            self.envs = gym.vector.AsyncVectorEnv(fns, autoreset_mode=AutoresetMode.DISABLED, shared_memory=False)
        else:
            self.envs = gym.vector.SyncVectorEnv(fns, autoreset_mode=AutoresetMode.DISABLED)
        self.num_envs = n_envs
        self.seed = 0
        self.episodes = [0] * n_envs
        self.actions: list[list[int]] = [[] for _ in range(n_envs)]

    def reset(self, seed: int) -> dict:
        """Start every env's first episode; env i is seeded with `seed + i`."""
        return self.restore({"seed": seed, "episodes": [0] * self.num_envs, "actions": [[]] * self.num_envs})

    def step(self, actions: np.ndarray) -> Step:
        obs, rewards, terminated, truncated, _ = self.envs.step(actions)
        for i, action in enumerate(actions.tolist()):
            self.actions[i].append(action)
        done = terminated | truncated
        final_obs = obs
        if done.any():
            seeds: list[int | None] = [None] * self.num_envs  # only the finished envs are reset
            for i in np.flatnonzero(done):
                self.episodes[i] += 1
                self.actions[i] = []
                seeds[i] = episode_seed(self.seed, i, self.episodes[i])
            obs, _ = self.envs.reset(seed=seeds, options={"reset_mask": done})
        return Step(obs, rewards, terminated, truncated, final_obs)

    def state(self) -> dict:
        """Everything needed to rebuild the envs exactly: plain ints and lists."""
        return {"seed": self.seed, "episodes": list(self.episodes), "actions": [list(a) for a in self.actions]}

    def restore(self, state: dict) -> dict:
        """Rebuild every env's episode in progress from `state()`; returns the current observations."""
        self.seed = int(state["seed"])
        self.episodes = [int(k) for k in state["episodes"]]
        self.actions = [[int(a) for a in actions] for actions in state["actions"]]
        seeds = [episode_seed(self.seed, i, k) for i, k in enumerate(self.episodes)]
        obs, _ = self.envs.reset(seed=seeds)
        for i in np.flatnonzero([len(a) > 0 for a in self.actions]):  # each env replays its own actions
            mask = np.arange(self.num_envs) == i
            obs, _ = self.envs.reset(seed=seeds, options={"reset_mask": mask, "replay": self.actions[i]})
        return obs

    def close(self) -> None:
        self.envs.close()


def make_vector_env(env_ids: Sequence[str], n_envs: int, asynchronous: bool = False,
                    counterfactual: bool = False, max_steps: int | None = None) -> TaskVectorEnv:
    """`n_envs` sub-envs, `n_envs / len(env_ids)` per task, so every step gives equal samples of each task.

    `counterfactual=True`: every env tells the agent of another door or object of its scene (CounterfactualMission).
    `max_steps`: the episodes' time limit (a run's `cfg.envs.max_steps`), None for each task's own.
    """
    return TaskVectorEnv(env_ids, n_envs, asynchronous, counterfactual, max_steps)


class Episode(NamedTuple):
    """A finished episode: which env and task, its mission, its return and its length."""

    env: int
    task: int
    mission: str
    ret: float
    length: int


class EpisodeTracker:
    """Accumulates per-env returns and reports each finished episode."""

    def __init__(self, n_envs: int):
        self.returns = np.zeros(n_envs)
        self.lengths = np.zeros(n_envs, dtype=np.int64)

    def update(self, rewards: np.ndarray, dones: np.ndarray, missions: Sequence[str],
               task_of: np.ndarray) -> list[Episode]:
        """Add one step; `missions` are those the agent acted on (before any reset)."""
        self.returns += rewards
        self.lengths += 1
        finished = [Episode(int(i), int(task_of[i]), missions[i], float(self.returns[i]), int(self.lengths[i]))
                    for i in np.flatnonzero(dones)]
        self.returns[dones] = 0.0
        self.lengths[dones] = 0
        return finished
