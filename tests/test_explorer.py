"""Tests for the attention figures (plots) and the explorer: recording, widgets, and what they draw."""

import numpy as np
import pytest
import torch
from matplotlib.patches import Rectangle
from minigrid.core.constants import OBJECT_TO_IDX

from lambert_tutorial.agents import make_agent
from lambert_tutorial.config import ModelConfig, quick, to_dict
from lambert_tutorial.envs import FETCH, GOTO_DOOR, VIEW_SIZE, make_env
from lambert_tutorial.explorer import ALL_HEADS, Explorer, load_agent, record_episode, view_box
from lambert_tutorial.plots import NOT_TRAINED
from lambert_tutorial.attention_plots import WORD_START, attention_figure, explorer_view, split_cls_row
from lambert_tutorial.runlog import save_checkpoint, write_config
from lambert_tutorial.tokenizer import N_CELLS, Tokenizer

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
MISSION = "go to the blue door"


@pytest.fixture(scope="module")
def tokenizer():
    return Tokenizer()


@pytest.fixture(scope="module")
def agent(tokenizer):
    torch.manual_seed(0)
    return make_agent(ModelConfig(name="lambert"), tokenizer)


@pytest.fixture(scope="module")
def recording(agent, tokenizer):
    """Five sampled steps of an untrained agent in which it turns, so its view changes."""
    rec = record_episode(agent, tokenizer, GOTO_DOOR, seed=3, mission=MISSION, max_steps=5, greedy=False)
    assert len(rec) == 5, f"expected 5 steps, got {len(rec)} (actions {rec.actions})"
    return rec


@pytest.fixture
def explorer(recording, agent, tokenizer):
    return Explorer(recording, agent, tokenizer, max_steps=4)


def expected_cls(rec, step, layer, heads):
    """The recorded [CLS] row, cut by hand along the token layout: type 1..49, color 50..98, words 100.."""
    row = rec.attentions[step, layer, heads, 0]  # (heads, L)
    n = len(rec.words)
    return (row[:, 1:1 + N_CELLS].reshape(-1, 7, 7), row[:, 1 + N_CELLS:1 + 2 * N_CELLS].reshape(-1, 7, 7),
            row[:, WORD_START:WORD_START + n])


# --- recording ---------------------------------------------------------------------------------

def test_recording_shapes_tokens_and_attention_rows(recording, tokenizer):
    t = len(recording)
    assert recording.mission == MISSION and recording.words == MISSION.split()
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
    again = record_episode(agent, tokenizer, GOTO_DOOR, seed=3, mission=MISSION, max_steps=5, greedy=False)
    np.testing.assert_array_equal(again.actions, recording.actions)
    np.testing.assert_array_equal(again.attentions, recording.attentions)


def test_mission_search_and_its_errors(agent, tokenizer):
    rec = record_episode(agent, tokenizer, FETCH, seed=0, mission="fetch a yellow ball", max_steps=1)
    assert rec.mission == "fetch a yellow ball" and len(rec) == 1
    with pytest.raises(ValueError, match="'go to the purple box' did not come up in 20 resets"):
        record_episode(agent, tokenizer, GOTO_DOOR, mission="go to the purple box", max_tries=20)
    with pytest.raises(ValueError, match="unknown word 'pink'"):
        record_episode(agent, tokenizer, GOTO_DOOR, mission="go to the pink door")
    with pytest.raises(ValueError, match="max_steps"):
        record_episode(agent, tokenizer, GOTO_DOOR, max_steps=0)


def test_cnn_gru_has_no_attention_to_explore(tokenizer):
    with pytest.raises(ValueError, match="needs a lamBERT agent"):
        record_episode(make_agent(ModelConfig(name="cnn-gru"), tokenizer), tokenizer, GOTO_DOOR, max_steps=1)


def test_load_agent_from_run_dir_or_checkpoint(tmp_path, agent):
    write_config(tmp_path, to_dict(quick("multitask", "lambert")))
    save_checkpoint(tmp_path / "checkpoint.pt", {"agent": agent.state_dict()})
    for path in (tmp_path, tmp_path / "checkpoint.pt"):
        loaded, tok = load_agent(path)
        torch.testing.assert_close(loaded.state_dict(), agent.state_dict())
    with pytest.raises(FileNotFoundError, match="no checkpoint.pt or weights.pt in"):
        load_agent(tmp_path / "missing")


# --- explorer widgets --------------------------------------------------------------------------

@pytest.mark.parametrize("step, layer, head", [(0, 1, ALL_HEADS), (3, 0, 2), (4, 2, 0), (2, 1, 3)])
def test_explorer_draws_the_recorded_attention(explorer, recording, step, layer, head):
    explorer.step.value, explorer.layer.value, explorer.head.value = step, layer, head
    heads = [0, 1, 2, 3] if head == ALL_HEADS else [head]
    drawn = explorer.drawn
    assert (drawn["step"], drawn["layer"], drawn["heads"]) == (step, layer, heads)
    for key, want in zip(("type", "color", "words"), expected_cls(recording, step, layer, heads)):
        np.testing.assert_array_equal(drawn[key], want)


def test_explorer_defaults_and_linked_play(explorer, recording):
    assert explorer.drawn["layer"] == 1 and explorer.drawn["heads"] == [0, 1, 2, 3]  # the paper's layer 2
    assert explorer.step.max == explorer.play.max == len(recording) - 1
    assert MISSION in explorer.info.value and "step 1/5" in explorer.info.value


def test_explorer_png_changes_with_step_and_overlay(explorer):
    first = explorer.image.value
    assert first[:8] == PNG_SIGNATURE
    explorer.step.value = 1
    assert explorer.image.value != first and explorer.drawn["step"] == 1
    plain = explorer.image.value
    explorer.overlay.value = True
    assert explorer.image.value != plain


def test_explorer_record_button(explorer):
    explorer.step.value = 3
    explorer.env_id.value, explorer.mission.value, explorer.seed.value = GOTO_DOOR, "go to the red door", 0
    explorer.record.click()
    assert explorer.recording.mission == "go to the red door" and len(explorer.recording) <= 4
    assert explorer.step.value == 0 and explorer.step.max == len(explorer.recording) - 1
    assert explorer.drawn["words"].shape == (4, 5) and "go to the red door" in explorer.info.value
    explorer.mission.value = "go to the purple box"
    explorer.record.click()  # reported in the widget, the recording kept
    assert "did not come up" in explorer.info.value and explorer.recording.mission == "go to the red door"


# --- the pure attention figures ---------------------------------------------------------------

def test_split_cls_row_follows_the_token_layout():
    row = np.arange(3 * 107, dtype=float).reshape(3, 107)
    att = split_cls_row(row, 4)
    assert att.type.shape == att.color.shape == (3, 7, 7) and att.words.shape == (3, 4)
    assert att.type[1, 0, 0] == row[1, 1] and att.type[1, 6, 3] == row[1, 1 + 45]
    assert att.color[2, 0, 1] == row[2, 51] and att.words[0, 0] == row[0, WORD_START] == row[0, 100]
    with pytest.raises(ValueError, match="expected a \\[CLS\\] row"):
        split_cls_row(row[:, :101], 4)


def map_images(ax):
    return [im for im in ax.get_images() if im.get_cmap().name == "magma_r"]


def test_explorer_view_gives_each_head_its_own_maps_on_one_scale_and_marks_the_agent(recording):
    att = split_cls_row(recording.cls_rows[0, 1], 5)
    fig = explorer_view(recording.frames[0], recording.view_boxes[0], att, recording.words, [0, 1, 2, 3])
    axes = fig.axes[:10]  # frame, 4 type maps, 4 color maps, words (then the colorbar)
    (outline,) = [p for p in axes[0].patches if isinstance(p, Rectangle)]
    x0, y0, x1, y1 = recording.view_boxes[0]
    assert (outline.get_width(), outline.get_height()) == (x1 - x0, y1 - y0)
    vmax = max(att.type.max(), att.color.max())
    for k in range(4):
        (type_map,), (color_map,) = map_images(axes[1 + k]), map_images(axes[5 + k])
        np.testing.assert_array_equal(type_map.get_array(), att.type[k])
        np.testing.assert_array_equal(color_map.get_array(), att.color[k])
        assert type_map.get_clim() == color_map.get_clim() == (0, vmax)  # one scale for every map
        (marker,) = axes[1 + k].lines
        assert (marker.get_xdata()[0], marker.get_ydata()[0]) == (3, 6)  # the agent: row 6, column 3
    assert [t.get_text() for t in axes[9].get_xticklabels()] == recording.words
    assert len(axes[9].patches) == 4 * 5
    one = explorer_view(recording.frames[0], recording.view_boxes[0], split_cls_row(recording.cls_rows[0, 1, [2]], 5),
                        recording.words, [2], stamp_text="not trained")
    assert len(map_images(one.axes[1])) == len(map_images(one.axes[2])) == 1 and "head 3" in one.axes[1].get_title()
    assert "not trained" in [t.get_text() for t in one.texts]


def test_attention_figure_rows_are_steps_on_one_scale_layer_and_errors(recording):
    fig = attention_figure(recording.frames, recording.cls_rows, recording.words, steps=[0, 2, 4],
                           view_boxes=recording.view_boxes)
    per_step = 2 + 2 * 4
    assert len(fig.axes) == 3 * per_step + 1  # and one colorbar
    assert "layer 2" in fig.get_suptitle() and NOT_TRAINED not in [t.get_text() for t in fig.texts]
    vision = recording.cls_rows[[0, 2, 4], 1, :, 1:99]
    clims = {im.get_clim() for ax in fig.axes for im in map_images(ax)}
    assert clims == {(0, vision.max())}
    bars = [p.get_height() for p in fig.axes[1 * per_step + per_step - 1].patches]  # step 2's words: head-major
    np.testing.assert_allclose(bars, recording.cls_rows[2, 1, :, WORD_START:WORD_START + 5].ravel())
    np.testing.assert_array_equal(map_images(fig.axes[2 * per_step + 5])[0].get_array(),
                                  recording.cls_rows[4, 1, 0, 50:99].reshape(7, 7))  # step 4, head 1, color
    assert len(attention_figure(recording.frames, recording.cls_rows, recording.words).axes) == 5 * per_step + 1
    with pytest.raises(ValueError, match="layer 3 out of range"):
        attention_figure(recording.frames, recording.cls_rows, recording.words, layer=3)
    with pytest.raises(ValueError, match="steps"):
        attention_figure(recording.frames, recording.cls_rows, recording.words, steps=[5])
