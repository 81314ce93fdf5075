"""figures/frame_strip.py: a successful episode found and drawn as a strip of frames."""

import numpy as np
import pytest
import torch
from torch import nn

from lambert_tutorial.agents import AgentOutput
from lambert_tutorial.envs import GOTO_DOOR, N_ACTIONS
from lambert_tutorial.figures.frame_strip import frame_strip, successful_episode
from lambert_tutorial.tokenizer import Tokenizer

LEFT, TOGGLE, DONE = 0, 5, 6


class ScriptedAgent(nn.Module):
    """Plays `actions` in a loop, whatever it sees."""

    def __init__(self, actions):
        super().__init__()
        self.actions, self.calls = actions, 0

    def forward(self, tokens, need_mlm=False, need_weights=False, read_out=None) -> AgentOutput:
        logits = torch.full((len(tokens), N_ACTIONS), -30.0)
        logits[:, self.actions[self.calls % len(self.actions)]] = 30.0
        self.calls += 1
        return AgentOutput(logits=logits, value=torch.zeros(len(tokens)))


def test_a_scripted_success_is_found_by_retrying_seeds_and_drawn_one_panel_per_frame():
    # Turning around in place and saying done is rewarded in GoToDoor only when the agent starts next to the target
    # door: seeds 0-2 fail (done ends the episode unrewarded), seed 3 succeeds.
    tokenizer = Tokenizer()
    rec = successful_episode(ScriptedAgent([LEFT, LEFT, DONE]), tokenizer, GOTO_DOOR, seed=0)
    assert rec.seed == 3 and rec.actions.tolist() == [LEFT, LEFT, DONE]
    assert rec.rewards[:-1].tolist() == [0.0, 0.0] and rec.rewards[-1] > 0.9
    again = successful_episode(ScriptedAgent([LEFT, LEFT, DONE]), tokenizer, GOTO_DOOR, seed=0)
    np.testing.assert_array_equal(again.frames, rec.frames)  # the same seed plays the same episode
    fig = frame_strip(rec.frames, rec.actions, rec.rewards, rec.mission)
    assert len(fig.axes) == len(rec) == 3
    assert fig.get_suptitle() == rec.mission and rec.mission.startswith("go to the")
    for ax, frame in zip(fig.axes, rec.frames):
        np.testing.assert_array_equal(ax.images[0].get_array(), frame)
    assert [ax.get_title() for ax in fig.axes] == ["1: left", "2: left", f"3: done\nreward {rec.rewards[-1]:.2f}"]


def test_frame_strip_wraps_long_episodes_and_no_success_is_an_error():
    frames = np.zeros((10, 8, 8, 3), np.uint8)
    fig = frame_strip(frames, np.zeros(10, int), np.zeros(10), "go to the red door", columns=4)
    assert len(fig.axes) == 10 and fig.axes[0].get_subplotspec().get_gridspec().get_geometry() == (3, 4)
    assert fig.axes[-1].get_title().endswith("reward 0.00")
    with pytest.raises(ValueError, match="got 10 frames, 9 actions"):
        frame_strip(frames, np.zeros(9, int), np.zeros(10), "go to the red door")
    with pytest.raises(ValueError, match=r"no rewarded episode of MiniGrid-GoToDoor-5x5-v0 in 4 tries \(seeds 7..10\)"):
        successful_episode(ScriptedAgent([TOGGLE]), Tokenizer(), GOTO_DOOR, seed=7, max_tries=4)  # toggling ends it
