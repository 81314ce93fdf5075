"""load_agent(run).act(obs): a run's agent acting on raw gymnasium MiniGrid observations, for every model."""

import shutil

import gymnasium as gym
import numpy as np
import pytest
import torch

from lambert_tutorial import load_agent
from lambert_tutorial.agents import MODEL_NAMES
from lambert_tutorial.config import quick
from lambert_tutorial.envs import GOTO_DOOR
from lambert_tutorial.runs.directory import RunDir
from lambert_tutorial.runs.train import train
from lambert_tutorial.tokenizer import Tokenizer


@pytest.fixture(scope="module", params=MODEL_NAMES)
def run(request, tmp_path_factory):
    """A quick run (2 updates, seconds) of each model: its checkpoint.pt as training leaves it."""
    return train(quick("scratch", request.param), tmp_path_factory.mktemp(request.param), progress=False)


@pytest.fixture(scope="module")
def vector_obs():
    """A gymnasium vector env's observations (a dict of arrays) after a few random steps: 8 different views."""
    envs = gym.make_vec(GOTO_DOOR, num_envs=8, vectorization_mode="sync")
    obs, _ = envs.reset(seed=0)
    for _ in range(3):
        obs, *_ = envs.step(np.random.default_rng(0).integers(0, 3, 8))
    envs.close()
    return obs


def singles(vector_obs) -> list[dict]:
    """The vector observations as the single observation dicts `gym.make(...)` gives."""
    return [{key: vector_obs[key][i] for key in ("image", "direction", "mission")} for i in range(8)]


def test_the_three_lines_load_the_run_and_drive_a_gym_env_for_one_episode(run):
    agent = load_agent(run)
    saved = RunDir(run).final_state()["agent"]
    assert all(torch.equal(value, saved[key]) for key, value in agent.model.state_dict().items())
    assert agent.device == torch.device("cpu") and agent.config.model.name == run.parent.name
    env = gym.make(GOTO_DOOR)
    obs, _ = env.reset(seed=0)
    for step in range(env.unwrapped.max_steps):
        action = agent.act(obs)
        assert isinstance(action, int) and 0 <= action < env.action_space.n
        obs, reward, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    assert terminated or truncated, f"the episode did not end in {step + 1} steps"
    env.close()


def test_a_batch_gives_the_same_deterministic_actions_as_its_observations_one_by_one(run, vector_obs):
    agent = load_agent(run)
    one_by_one = [agent.act(obs, deterministic=True) for obs in singles(vector_obs)]
    for batch in (vector_obs, singles(vector_obs)):  # a vector env's dict of arrays, a list of dicts
        actions = agent.act(batch, deterministic=True)
        assert isinstance(actions, np.ndarray) and actions.dtype == np.int64 and actions.shape == (8,)
        assert actions.tolist() == one_by_one


def test_deterministic_act_is_the_argmax_of_the_models_logits_on_the_unmasked_tokens(run, vector_obs):
    agent = load_agent(run)
    tokens = Tokenizer().encode(vector_obs["image"], list(vector_obs["mission"]))
    with torch.no_grad():
        logits = agent.model(tokens).logits  # every position read out, not only [CLS]
    torch.testing.assert_close(agent.logits(vector_obs), logits)
    assert agent.act(vector_obs, deterministic=True).tolist() == logits.argmax(-1).tolist()


def test_sampled_actions_follow_pi_and_a_seed_repeats_them(run, vector_obs):
    obs = singles(vector_obs)[0]
    agent = load_agent(run, seed=1)
    counts = np.bincount(agent.act([obs] * 500), minlength=7) / 500
    np.testing.assert_allclose(counts, agent.logits(obs).softmax(-1).numpy(), atol=0.1)  # 4.5 standard errors
    assert load_agent(run, seed=1).act(vector_obs).tolist() == load_agent(run, seed=1).act(vector_obs).tolist()


def test_a_finished_run_kept_as_weights_only_acts_the_same(run, vector_obs, tmp_path):
    shipped = shutil.copytree(run, tmp_path / "seed0")
    RunDir(shipped).keep_final_weights()
    assert not (shipped / "checkpoint.pt").exists()
    want = load_agent(run).act(vector_obs, deterministic=True)
    assert load_agent(shipped).act(vector_obs, deterministic=True).tolist() == want.tolist()


def test_a_missing_run_directory_is_one_line_naming_it(tmp_path):
    with pytest.raises(FileNotFoundError) as error:
        load_agent(tmp_path / "runs" / "seed9")
    message = str(error.value)
    assert str(tmp_path / "runs" / "seed9") in message and "\n" not in message


def test_an_observation_without_a_mission_is_named(run):
    agent = load_agent(run)
    with pytest.raises(ValueError, match="observation has no 'mission'"):
        agent.act({"image": np.zeros((7, 7, 3), np.uint8), "direction": 0})
    with pytest.raises(TypeError, match="got str"):
        agent.act("go to the red door")
