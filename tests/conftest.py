"""Shared fixtures: real MiniGrid observations from all three tasks, the tokenizer, an untrained lamBERT and an
episode it recorded, quick runs to load, and a finished quick run to spoil copies of."""

from pathlib import Path

import numpy as np
import pytest
import torch
from helpers import MISSION, SCENE

from lambert_tutorial.agents import make_agent
from lambert_tutorial.cli import main
from lambert_tutorial.config import ModelConfig, quick
from lambert_tutorial.envs import FETCH, GOTO_DOOR, GOTO_OBJECT, make_vector_env
from lambert_tutorial.figures.recording import record_episode
from lambert_tutorial.runs.train import train
from lambert_tutorial.tokenizer import Tokenizer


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


@pytest.fixture(scope="session")
def tokenizer():
    return Tokenizer()


@pytest.fixture(scope="session")
def agent(tokenizer):
    """An untrained lamBERT, initialised with seed 0."""
    torch.manual_seed(0)
    return make_agent(ModelConfig(name="lambert"), tokenizer)


@pytest.fixture(scope="session")
def recording(agent, tokenizer):
    """Five sampled steps of an untrained agent in which it turns, so its view changes."""
    rec = record_episode(agent, tokenizer, GOTO_DOOR, seed=SCENE, mission=MISSION, max_steps=5, greedy=False)
    assert len(rec) == 5, f"expected 5 steps, got {len(rec)} (actions {rec.actions})"
    return rec


@pytest.fixture(scope="session")
def quick_runs(tmp_path_factory):
    """The multitask lamBERT and w/o ML of the quick preset, trained in a temporary directory (seconds)."""
    runs = tmp_path_factory.mktemp("runs")
    return {model: train(quick("multitask", model), runs, progress=False) for model in ("lambert", "lambert-noml")}


@pytest.fixture(scope="session")
def finished(tmp_path_factory) -> Path:
    """The --out of a finished quick cnn-gru scratch run (the fastest model); tests spoil copies of it."""
    out = tmp_path_factory.mktemp("finished")
    assert main(["train", "--setting", "scratch", "--model", "cnn-gru", "--preset", "quick", "--out", str(out)]) == 0
    return out
