"""Shared fixtures: real MiniGrid observations from all three tasks."""

import numpy as np
import pytest

from lambert_tutorial.envs import FETCH, GOTO_DOOR, GOTO_OBJECT, make_vector_env


def collect_observations(env_ids, n_envs: int, steps: int, seed: int = 0):
    """Images and missions seen by a uniformly random policy, `n_envs * steps` of them."""
    envs = make_vector_env(env_ids, n_envs)
    obs = envs.reset(seed=seed)
    rng = np.random.default_rng(seed)
    images, missions = [], []
    for _ in range(steps):
        images.append(obs["image"])
        missions.extend(obs["mission"])
        obs = envs.step(rng.integers(0, 7, envs.num_envs)).obs
    envs.close()
    return np.concatenate(images), missions


@pytest.fixture(scope="session")
def real_observations():
    """12,000 real observations, a third from each task."""
    return collect_observations([GOTO_OBJECT, FETCH, GOTO_DOOR], n_envs=12, steps=1000)
