"""The counterfactual reading measure: a scripted agent that follows the mission shows a gap, one that ignores
it shows none."""

import numpy as np
import pytest
import torch
from minigrid.core.constants import COLOR_TO_IDX, OBJECT_TO_IDX
from torch import nn

from lambert_tutorial.agents import AgentOutput, make_agent
from lambert_tutorial.config import quick
from lambert_tutorial.envs import GOTO_DOOR, N_ACTIONS
from lambert_tutorial.evaluate import play_episodes, reading_probe, summarize
from lambert_tutorial.grounding import color_word_sensitivity
from lambert_tutorial.tokenizer import Tokenizer

LEFT, RIGHT, FORWARD, DONE = 0, 1, 2, 6
AGENT = (3, 6)  # (x, y) of the agent in its own view, facing up


class ScriptedDoorAgent(nn.Module):
    """Walks to a door it sees and says done: the mission's door, or (`follow=False`) the nearest door."""

    def __init__(self, tokenizer: Tokenizer, follow: bool):
        super().__init__()
        self.tokenizer, self.follow = tokenizer, follow

    def act(self, view: np.ndarray, mission: str) -> int:
        doors = np.argwhere(view[..., 0] == OBJECT_TO_IDX["door"])  # (n, 2) of (x, y)
        if self.follow:
            doors = doors[view[doors[:, 0], doors[:, 1], 1] == COLOR_TO_IDX[mission.split()[-2]]]
        if not len(doors):
            return LEFT  # look around
        x, y = min(doors.tolist(), key=lambda d: abs(d[0] - AGENT[0]) + abs(d[1] - AGENT[1]))
        dx, ahead = x - AGENT[0], AGENT[1] - y
        if (dx, ahead) in ((0, 1), (-1, 0), (1, 0)):
            return DONE  # next to it
        if ahead == 0:
            return LEFT if dx < 0 else RIGHT
        front_free = view[3, 5, 0] in (OBJECT_TO_IDX["empty"], OBJECT_TO_IDX["floor"])
        return FORWARD if front_free else (LEFT if dx < 0 else RIGHT)

    def forward(self, tokens, need_mlm=False, need_weights=False, read_out=None) -> AgentOutput:
        views = self.tokenizer.decode_vision(tokens.input_ids)  # (B, x, y, 2)
        missions = self.tokenizer.decode_words(tokens.input_ids)
        actions = torch.tensor([self.act(v, m) for v, m in zip(views, missions)])
        logits = torch.full((len(actions), N_ACTIONS), -30.0)
        logits[torch.arange(len(actions)), actions] = 30.0  # sampling picks the scripted action
        return AgentOutput(logits=logits, value=torch.zeros(len(actions)))


@pytest.fixture
def door_cfg():
    cfg = quick("scratch", "lambert", seed=0)
    cfg.envs.scratch = (GOTO_DOOR,)
    return cfg


def paired_summary(cfg, agent, tokenizer, episodes=48):
    with torch.no_grad():
        true = play_episodes(cfg, agent, tokenizer, episodes, torch.device("cpu"))
        false = play_episodes(cfg, agent, tokenizer, episodes, torch.device("cpu"), counterfactual=True)
    return summarize(true, false, cfg.env_ids)


def test_an_agent_that_follows_the_mission_shows_a_clear_gap(door_cfg):
    tokenizer = Tokenizer()
    result = paired_summary(door_cfg, ScriptedDoorAgent(tokenizer, follow=True), tokenizer)
    door = result["per_task"]["GoToDoor-5x5"]
    assert door["mean"] > 0.6 and door["counterfactual"] < 0.1  # it goes to the named door, right or wrong
    assert door["gap"] == pytest.approx(door["mean"] - door["counterfactual"]) and door["gap"] > 0.5
    assert result["per_phrase"]["go to the"]["gap"] == pytest.approx(door["gap"])


def test_an_agent_that_ignores_the_mission_shows_no_gap(door_cfg):
    tokenizer = Tokenizer()
    result = paired_summary(door_cfg, ScriptedDoorAgent(tokenizer, follow=False), tokenizer)
    door = result["per_task"]["GoToDoor-5x5"]
    assert 0.05 < door["mean"] < 0.6  # the nearest door is sometimes the right one ...
    assert door["counterfactual"] == door["mean"]  # ... and the same scenes give it the same episodes
    low, high = door["interval"]
    assert low < door["mean"] < high  # some scenes it wins, some not: the mean has spread over the episodes
    assert door["gap_interval"] == [0.0, 0.0]  # paired by scene: every difference is 0, so is every resample


def test_the_gap_interval_resamples_scenes_and_covers_the_gap(door_cfg):
    tokenizer = Tokenizer()
    result = paired_summary(door_cfg, ScriptedDoorAgent(tokenizer, follow=True), tokenizer)
    door = result["per_task"]["GoToDoor-5x5"]
    (low, high), (gap_low, gap_high) = door["interval"], door["gap_interval"]
    assert low <= door["mean"] <= high and 0 < gap_low <= door["gap"] <= gap_high
    assert result["per_phrase"]["go to the"]["gap_interval"] == door["gap_interval"]  # one phrase, the same episodes


def test_the_reading_probe_leaves_the_training_rng_untouched_and_repeats_itself(door_cfg):
    tokenizer = Tokenizer()
    agent = make_agent(door_cfg.model, tokenizer)
    torch.manual_seed(1)
    expected = torch.rand(3)
    torch.manual_seed(1)
    first = reading_probe(door_cfg, agent, tokenizer, 8, torch.device("cpu"))
    torch.testing.assert_close(torch.rand(3), expected)
    assert first == reading_probe(door_cfg, agent, tokenizer, 8, torch.device("cpu"))
    assert set(first) == {"eval_return/GoToDoor-5x5", "cf_return/GoToDoor-5x5"}


def test_swapping_the_color_word_moves_a_reading_policy_and_not_a_blind_one(door_cfg):
    tokenizer = Tokenizer()
    reads = color_word_sensitivity(ScriptedDoorAgent(tokenizer, follow=True), tokenizer, door_cfg.env_ids, 160)
    blind = color_word_sensitivity(ScriptedDoorAgent(tokenizer, follow=False), tokenizer, door_cfg.env_ids, 160)
    assert reads["policy_tv"] > 0.3 and blind["policy_tv"] == 0.0
    assert reads["observations"] == 160 and reads["cls_attention_by_layer"] == []  # no attention to report
    bert = color_word_sensitivity(make_agent(door_cfg.model, tokenizer), tokenizer, door_cfg.env_ids, 160)
    assert len(bert["cls_attention_by_layer"]) == 3 and all(0 < w < 1 for w in bert["cls_attention_by_layer"])
