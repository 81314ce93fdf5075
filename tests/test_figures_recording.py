"""figures/recording.py: an episode recorded as the agent saw it, agents named for the reader, and a replay
under a typed instruction."""

import numpy as np
import pytest
import torch
from helpers import MISSION, SCENE, door_position, stand_facing
from minigrid.core.constants import OBJECT_TO_IDX

from lambert_tutorial.agents import make_agent
from lambert_tutorial.config import ModelConfig
from lambert_tutorial.envs import ACTION_NAMES, FETCH, GOTO_DOOR, VIEW_SIZE, make_env, scene_things
from lambert_tutorial.figures.attention import WORD_START, split_cls_row
from lambert_tutorial.figures.recording import load_named_agent, record_episode, view_box
from lambert_tutorial.runs.directory import RunDir


def test_recording_shapes_tokens_and_attention_rows(recording, tokenizer):
    t = len(recording)
    assert recording.mission == recording.scene_mission == MISSION and recording.words == MISSION.split()
    assert recording.frames.shape == (t, 160, 160, 3) and recording.frames.dtype == np.uint8
    assert recording.views.shape == (t, 224, 224, 3) and recording.images.shape == (t, 7, 7, 3)
    assert recording.attentions.shape == (t, 3, 4, tokenizer.seq_len, tokenizer.seq_len)
    assert recording.attentions.dtype == np.float32
    assert recording.cls_rows.shape == (t, 3, 4, tokenizer.seq_len)
    ids = tokenizer.encode(recording.images, [MISSION] * t).input_ids.numpy()
    np.testing.assert_array_equal(recording.input_ids, ids)
    np.testing.assert_allclose(recording.attentions.sum(-1), 1.0, atol=1e-5)
    pad = recording.input_ids == tokenizer.pad_id  # (T, L): no query may look at [PAD]
    assert np.all(recording.attentions.transpose(0, 4, 1, 2, 3)[pad] == 0)
    assert len(set(recording.actions.tolist()) & {0, 1}) > 0, "the fixture episode should turn the agent"


def test_recording_keeps_the_policy_and_the_value_of_every_step(recording, agent, tokenizer):
    out = agent.eval()(tokenizer.encode(recording.images, [MISSION] * len(recording)))
    assert recording.probs.shape == (len(recording), len(ACTION_NAMES)) and recording.values.shape == (5,)
    np.testing.assert_allclose(recording.probs, out.logits.softmax(-1).detach().numpy(), atol=1e-5)
    np.testing.assert_allclose(recording.values, out.value.detach().numpy(), atol=1e-5)
    greedy = record_episode(agent, tokenizer, GOTO_DOOR, seed=SCENE, mission=MISSION, max_steps=3)
    np.testing.assert_array_equal(greedy.actions, greedy.probs.argmax(1))


def test_map_cell_row5_col3_is_the_cell_ahead_of_the_agent(recording, tokenizer):
    # The maps read the view as the picture shows it: agent at row 6, col 3 facing up, so row 5, col 3 is ahead.
    env = make_env(GOTO_DOOR)
    env.reset(seed=recording.seed)
    ahead = env.unwrapped.grid.get(*env.unwrapped.front_pos)
    want = OBJECT_TO_IDX[ahead.type if ahead is not None else "empty"]
    assert recording.input_ids[0, 1 + 5 * VIEW_SIZE + 3] == tokenizer.type_offset + want
    att = split_cls_row(recording.cls_rows[0, 1], 5)
    assert att.type[0, 5, 3] == recording.cls_rows[0, 1, 0, 1 + 5 * VIEW_SIZE + 3]


def test_view_box_inside_the_frame_and_from_minigrid(recording):
    h, w = recording.frames.shape[1:3]
    for x0, y0, x1, y1 in recording.view_boxes:
        assert 0 <= x0 < x1 <= w and 0 <= y0 < y1 <= h
    env = make_env(GOTO_DOOR, render_mode="rgb_array")
    env.reset(seed=recording.seed)
    base = env.unwrapped
    top_x, top_y, _, _ = base.get_view_exts()
    x0, y0, x1, y1 = view_box(env)
    assert (x0, y0) == (max(top_x, 0) * 32, max(top_y, 0) * 32)
    np.testing.assert_array_equal(recording.view_boxes[0], [x0, y0, x1, y1])
    np.testing.assert_array_equal(recording.frames[0], env.render())
    assert len({tuple(b) for b in recording.view_boxes}) > 1, "turning moves the view"


def test_recording_is_reproducible(recording, agent, tokenizer):
    again = record_episode(agent, tokenizer, GOTO_DOOR, seed=SCENE, mission=MISSION, max_steps=5, greedy=False)
    np.testing.assert_array_equal(again.actions, recording.actions)
    np.testing.assert_array_equal(again.attentions, recording.attentions)


def test_mission_search_and_its_errors(agent, tokenizer):
    rec = record_episode(agent, tokenizer, FETCH, seed=0, mission="fetch a yellow ball", max_steps=1)
    assert rec.mission == "fetch a yellow ball" and len(rec) == 1
    with pytest.raises(ValueError, match="'go to the purple box' did not come up in 20 resets"):
        record_episode(agent, tokenizer, GOTO_DOOR, mission="go to the purple box", max_tries=20)
    for words in ({"mission": "go to the pink door"}, {"instruction": "go to the pink door"}):
        with pytest.raises(ValueError, match="unknown word 'pink'"):
            record_episode(agent, tokenizer, GOTO_DOOR, **words)
    with pytest.raises(ValueError, match="max_steps"):
        record_episode(agent, tokenizer, GOTO_DOOR, max_steps=0)


def test_cnn_gru_has_no_attention_to_explore(tokenizer):
    with pytest.raises(ValueError, match="needs a lamBERT agent"):
        record_episode(make_agent(ModelConfig(name="cnn-gru"), tokenizer), tokenizer, GOTO_DOOR, max_steps=1)


def test_named_agents_load_a_run_or_fall_back_to_an_untrained_one_saying_so(quick_runs, tmp_path):
    loaded = load_named_agent(quick_runs["lambert-noml"], "lambert-noml")
    torch.testing.assert_close(loaded.agent.state_dict(), RunDir(quick_runs["lambert-noml"]).load_agent()[1].state_dict())
    assert loaded.label == "lamBERT (w/o ML)" and not loaded.trained  # the quick preset learns nothing
    assert "quick preset" in loaded.source and "not trained" in loaded.source
    state = torch.random.get_rng_state()
    missing = load_named_agent(tmp_path / "multitask" / "lambert" / "seed0", "lambert", shown_as="results/x")
    assert torch.equal(torch.random.get_rng_state(), state), "the fallback must not move the global RNG"
    assert not missing.trained and missing.source == "no trained weights at results/x: an UNTRAINED lamBERT (prop.)"
    again = load_named_agent(tmp_path / "nothing", "lambert")
    torch.testing.assert_close(again.agent.state_dict(), missing.agent.state_dict())  # seeded: reproducible
    assert str(tmp_path / "nothing") in again.source


def test_an_instruction_replays_the_same_start_state_with_the_mission_replaced(recording, agent, tokenizer):
    told = record_episode(agent, tokenizer, GOTO_DOOR, seed=recording.seed, instruction="go to the red door",
                          max_steps=5, greedy=False)
    assert (told.seed, told.mission, told.scene_mission) == (recording.seed, "go to the red door", MISSION)
    assert told.rewarded
    np.testing.assert_array_equal(told.images[0], recording.images[0])  # the same first observation ...
    np.testing.assert_array_equal(told.frames[0], recording.frames[0])
    np.testing.assert_array_equal(told.input_ids[0, :WORD_START], recording.input_ids[0, :WORD_START])
    assert tokenizer.decode_words(torch.from_numpy(told.input_ids)) == ["go to the red door"] * len(told)  # ... told
    assert not np.array_equal(told.cls_rows[0], recording.cls_rows[0])  # other words, other attention


@pytest.mark.parametrize("told", ["go to the purple door", "fetch a red door", "get a red ball"])
def test_without_the_typed_target_in_the_scene_the_replay_runs_unrewarded(told, agent, tokenizer):
    env = make_env(GOTO_DOOR, counterfactual=True)
    env.reset(seed=SCENE)
    assert "purple" not in {c for c, _, _ in scene_things(env)}
    obs, _ = env.reset(seed=SCENE, options={"mission": told})
    assert obs["mission"] == told and not env.rewarded
    assert (env.unwrapped.target_color, env.unwrapped.mission) == ("blue", MISSION)  # the env left as it was
    stand_facing(env, door_position(env, "blue"))
    assert env.step(6)[1] == 0  # even its own target pays nothing: the agent was not told of it
    rec = record_episode(agent, tokenizer, GOTO_DOOR, seed=SCENE, instruction=told, max_steps=5, greedy=False)
    assert not rec.rewarded and rec.mission == told and not rec.rewards.any()
