import numpy as np
import torch

from lambert_tutorial.agents import make_agent
from lambert_tutorial.config import ModelConfig
from lambert_tutorial.envs import GOTO_DOOR, make_vector_env
from lambert_tutorial.rollout import RolloutCollector
from lambert_tutorial.tokenizer import Tokenizer


def collect(agent_name="cnn-gru", n_envs=4, n_steps=120, seed=0, only_move=False):
    torch.manual_seed(seed)
    tokenizer = Tokenizer()
    agent = make_agent(ModelConfig(name=agent_name), tokenizer)
    if only_move:  # left, right, forward only: episodes run into the time limit
        with torch.no_grad():
            agent.heads.actor[-1].bias[3:] = -1e4
    envs = make_vector_env([GOTO_DOOR], n_envs)
    collector = RolloutCollector(envs, tokenizer, agent, torch.device("cpu"))
    collector.reset(seed)
    rollout, episodes = collector.collect(n_steps)
    return collector, agent, tokenizer, rollout, episodes


def test_shapes_and_stored_log_probs_are_pi_old_on_the_unmasked_tokens():
    _, agent, tokenizer, r, _ = collect("lambert", n_steps=8)
    assert r.input_ids.shape == (8, 4, tokenizer.seq_len)
    for t in (r.actions, r.log_probs, r.values, r.next_values, r.rewards, r.terminated, r.truncated):
        assert t.shape == (8, 4)
    assert (r.input_ids != tokenizer.mask_id).all()  # acting never sees [MASK]
    with torch.no_grad():
        out = agent(tokenizer.from_ids(r.input_ids.flatten(0, 1)))
    logp = torch.distributions.Categorical(logits=out.logits).log_prob(r.actions.flatten())
    torch.testing.assert_close(logp, r.log_probs.flatten())
    torch.testing.assert_close(out.value, r.values.flatten())


def test_next_values_bootstrap_from_the_following_step_and_from_the_last_obs_at_truncation():
    # GoToDoor-5x5 has a 100-step limit: 120 steps of an untrained policy meet both endings
    collector, agent, tokenizer, r, episodes = collect("cnn-gru", n_steps=120, only_move=True)
    assert r.truncated.any()
    following = ~(r.truncated[:-1])
    torch.testing.assert_close(r.next_values[:-1][following], r.values[1:][following])
    with torch.no_grad():
        last = agent(collector.tokens(collector.obs)).value
    torch.testing.assert_close(r.next_values[-1][~r.truncated[-1]], last[~r.truncated[-1]])
    # at a truncation the bootstrap value is V(final obs), not the value of the next episode's first obs
    t, i = map(int, torch.nonzero(r.truncated)[0])
    if t + 1 < r.values.shape[0]:
        assert r.next_values[t, i] != r.values[t + 1, i]
    lengths = {e.length for e in episodes}
    assert 100 in lengths  # truncated episodes are reported with their full length


def test_episodes_report_their_returns():
    _, _, _, r, episodes = collect("cnn-gru", n_steps=120)
    finished = (r.terminated | r.truncated).sum().item()
    assert len(episodes) == finished
    np.testing.assert_allclose(sum(e.ret for e in episodes), r.rewards[(r.terminated | r.truncated)].sum().item(),
                               rtol=1e-5)
