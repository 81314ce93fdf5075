"""Tests for the attention figures, recording episodes (also under a typed instruction) and the explorer's widgets."""

import io

import numpy as np
import pytest
import torch
from matplotlib.colors import to_rgba
from matplotlib.image import imread
from matplotlib.patches import Rectangle
from minigrid.core.constants import DIR_TO_VEC, OBJECT_TO_IDX

from lambert_tutorial.agents import make_agent
from lambert_tutorial.attention_plots import WORD_START, attention_figure, explorer_view, split_cls_row
from lambert_tutorial.config import ModelConfig, quick, to_dict
from lambert_tutorial.envs import FETCH, GOTO_DOOR, GOTO_OBJECT, VIEW_SIZE, make_env, scene_things
from lambert_tutorial.experiments import train
from lambert_tutorial.envs import ACTION_NAMES
from lambert_tutorial.explorer import ALL_HEADS, Explorer, policy_figure
from lambert_tutorial.plots import NOT_TRAINED
from lambert_tutorial.recording import load_model, load_named_agent, record_episode, view_box
from lambert_tutorial.runlog import save_checkpoint, write_config
from lambert_tutorial.tokenizer import N_CELLS, Tokenizer

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
MISSION = "go to the blue door"
SCENE = 94  # GoToDoor-5x5, reset seed 94: target blue, a red door besides and no purple one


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
    rec = record_episode(agent, tokenizer, GOTO_DOOR, seed=SCENE, mission=MISSION, max_steps=5, greedy=False)
    assert len(rec) == 5, f"expected 5 steps, got {len(rec)} (actions {rec.actions})"
    return rec


@pytest.fixture(scope="module")
def quick_runs(tmp_path_factory):
    """The multitask lamBERT and w/o ML of the quick preset, trained in a temporary directory (seconds)."""
    runs = tmp_path_factory.mktemp("runs")
    return {model: train(quick("multitask", model), runs, progress=False) for model in ("lambert", "lambert-noml")}


@pytest.fixture(scope="module")
def named_agents(quick_runs):
    return [load_named_agent(run, model) for model, run in quick_runs.items()]


@pytest.fixture
def explorer(named_agents):
    return Explorer(named_agents, GOTO_DOOR, seed=SCENE, mission=MISSION, dpi=40, max_steps=4)  # small: quick


def expected_cls(rec, step, layer, heads):
    """The recorded [CLS] row, cut by hand along the token layout: type 1..49, color 50..98, words 100.."""
    row = rec.attentions[step, layer, heads, 0]  # (heads, L)
    n = len(rec.words)
    return (row[:, 1:1 + N_CELLS].reshape(-1, 7, 7), row[:, 1 + N_CELLS:1 + 2 * N_CELLS].reshape(-1, 7, 7),
            row[:, WORD_START:WORD_START + n])


def door_position(env, color):
    (pos,) = [p for c, t, p in scene_things(env) if (c, t) == (color, "door")]
    return pos


def stand_facing(env, pos):
    """Put the agent on a free cell beside `pos`, facing it (a forced state: no policy needed)."""
    base = env.unwrapped
    for direction, (dx, dy) in enumerate(DIR_TO_VEC):
        x, y = pos[0] - dx, pos[1] - dy
        if 0 < x < base.width - 1 and 0 < y < base.height - 1 and base.grid.get(x, y) is None:
            base.agent_pos, base.agent_dir = (x, y), direction
            return
    raise AssertionError(f"no free cell beside {pos}")


# --- recording ---------------------------------------------------------------------------------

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


def test_load_model_from_run_dir_or_checkpoint(tmp_path, agent):
    write_config(tmp_path, to_dict(quick("multitask", "lambert")))
    save_checkpoint(tmp_path / "checkpoint.pt", {"agent": agent.state_dict()})
    for path in (tmp_path, tmp_path / "checkpoint.pt"):
        loaded, tok = load_model(path)
        torch.testing.assert_close(loaded.state_dict(), agent.state_dict())
    with pytest.raises(FileNotFoundError, match="no checkpoint.pt or weights.pt in"):
        load_model(tmp_path / "missing")


def test_named_agents_load_a_run_or_fall_back_to_an_untrained_one_saying_so(quick_runs, tmp_path):
    loaded = load_named_agent(quick_runs["lambert-noml"], "lambert-noml")
    torch.testing.assert_close(loaded.agent.state_dict(), load_model(quick_runs["lambert-noml"])[0].state_dict())
    assert loaded.label == "lamBERT (w/o ML)" and not loaded.trained  # the quick preset learns nothing
    assert "quick preset" in loaded.source and "not trained" in loaded.source
    state = torch.random.get_rng_state()
    missing = load_named_agent(tmp_path / "multitask" / "lambert" / "seed0", "lambert", shown_as="results/x")
    assert torch.equal(torch.random.get_rng_state(), state), "the fallback must not move the global RNG"
    assert not missing.trained and missing.source == "no trained weights at results/x: an UNTRAINED lamBERT (prop.)"
    again = load_named_agent(tmp_path / "nothing", "lambert")
    torch.testing.assert_close(again.agent.state_dict(), missing.agent.state_dict())  # seeded: reproducible
    assert str(tmp_path / "nothing") in again.source


# --- a typed instruction: the same scene, the mission replaced, the reward following it ----------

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


def test_under_a_typed_door_the_reward_follows_it_in_gotodoor():
    env = make_env(GOTO_DOOR, counterfactual=True)
    obs, _ = env.reset(seed=SCENE, options={"mission": "go to the red door"})
    red = door_position(env, "red")
    assert obs["mission"] == env.unwrapped.mission == "go to the red door" and env.rewarded
    assert (env.unwrapped.target_pos, env.unwrapped.target_color) == (red, "red")  # the env's target is the typed door
    stand_facing(env, red)
    assert env.step(6)[1] > 0  # "done" beside the red door is paid ...
    env.reset(seed=SCENE, options={"mission": "go to the red door"})
    stand_facing(env, door_position(env, "blue"))
    assert env.step(6)[1] == 0  # ... beside the scene's own target, the blue door, it is not
    plain = make_env(GOTO_DOOR)
    plain.reset(seed=SCENE)
    stand_facing(plain, door_position(plain, "blue"))
    assert plain.step(6)[1] > 0  # (where the untold env pays)


def test_under_a_typed_object_the_reward_follows_it_in_fetch_and_gotoobject():
    env = make_env(FETCH, counterfactual=True)
    for seed in range(50):  # a scene with two different objects
        env.reset(seed=seed)
        (target, other), own = scene_things(env), env.unwrapped.mission
        if target[:2] != other[:2]:
            break
    if (target[0], target[1]) == tuple(own.split()[-2:]):
        target, other = other, target  # `target`: the object the scene does not ask for
    obs, _ = env.reset(seed=seed, options={"mission": f"fetch a {target[0]} {target[1]}"})
    assert env.rewarded and (env.unwrapped.targetColor, env.unwrapped.targetType) == target[:2]
    stand_facing(env, target[2])
    assert env.step(3)[1] > 0  # picking up the typed object is paid
    env.reset(seed=seed, options={"mission": f"fetch a {target[0]} {target[1]}"})
    stand_facing(env, other[2])
    assert env.step(3)[1] == 0
    goto = make_env(GOTO_OBJECT, counterfactual=True)
    goto.reset(seed=0)
    for color, kind, pos in scene_things(goto):
        goto.reset(seed=0, options={"mission": f"go to the {color} {kind}"})
        base = goto.unwrapped
        assert goto.rewarded and (base.target_pos, base.target_color, base.targetType) == (pos, color, kind)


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


# --- explorer widgets --------------------------------------------------------------------------

@pytest.mark.parametrize("step, layer, head", [(3, 0, 2), (2, 2, 0), (1, 1, 3)])
def test_explorer_draws_each_agents_recorded_attention_policy_and_value(explorer, step, layer, head):
    with explorer._quiet():  # one drawing for the three changes
        explorer.step.value, explorer.layer.value, explorer.head.value = step, layer, head
    explorer.draw()
    heads = [0, 1, 2, 3] if head == ALL_HEADS else [head]
    assert [d["label"] for d in explorer.drawn] == ["lamBERT (prop.)", "lamBERT (w/o ML)"]
    for drawn, rec in zip(explorer.drawn, explorer.recordings):
        t = min(step, len(rec) - 1)
        assert (drawn["step"], drawn["layer"], drawn["heads"]) == (t, layer, heads)
        for key, want in zip(("type", "color", "words"), expected_cls(rec, t, layer, heads)):
            np.testing.assert_array_equal(drawn[key], want)
        np.testing.assert_array_equal(drawn["probs"], rec.probs[t])
        assert drawn["value"] == rec.values[t] and drawn["action"] == ACTION_NAMES[rec.actions[t]]
    assert explorer.panels[0][2].value != explorer.panels[1][2].value  # two models, two pictures


def test_explorer_defaults_and_linked_play(explorer):
    assert explorer.drawn[0]["layer"] == 1 and explorer.drawn[0]["heads"] == [0, 1, 2, 3]  # the paper's layer 2
    assert explorer.step.max == explorer.play.max == max(len(r) for r in explorer.recordings) - 1
    assert explorer.instruction.value == MISSION
    header = explorer.panels[0][0].value
    assert MISSION in header and "step 1/" in header and "quick preset" in header
    assert " ".join(ACTION_NAMES[a] for a in explorer.recordings[0].actions) in header


def test_explorer_png_changes_with_step_and_overlay(explorer):
    first = explorer.panels[0][2].value
    assert first[:8] == PNG_SIGNATURE and explorer.panels[0][1].value[:8] == PNG_SIGNATURE
    explorer.step.value = 1
    assert explorer.panels[0][2].value != first and explorer.drawn[0]["step"] == 1
    plain = explorer.panels[0][2].value
    explorer.overlay.value = True
    assert explorer.panels[0][2].value != plain


def test_a_typed_bad_word_gives_a_one_line_message_and_replays_nothing(explorer):
    before, image = explorer.recordings, explorer.panels[0][2].value
    explorer.instruction.value = "go to the pink door"
    explorer.replay_button.click()
    assert "unknown word &#x27;pink&#x27;" in explorer.message.value and "nothing replayed" in explorer.message.value
    assert "\n" not in explorer.message.value
    assert explorer.recordings is before and explorer.panels[0][2].value == image


def test_a_typed_mission_replays_every_agent_from_the_same_start_state(explorer):
    before = explorer.recordings
    explorer.step.value = 1
    explorer.instruction.value = "  go to the   red door "
    explorer.replay_button.click()
    for old, new, drawn in zip(before, explorer.recordings, explorer.drawn):
        assert (new.seed, new.env_id, new.mission, new.scene_mission) == (SCENE, GOTO_DOOR, "go to the red door",
                                                                          MISSION)
        np.testing.assert_array_equal(new.images[0], old.images[0])
        assert new.rewarded and drawn["step"] == min(1, len(new) - 1)  # the replay stays at its step
    assert "the reward follows it" in explorer.message.value and "go to the red door" in explorer.panels[1][0].value
    assert not np.array_equal(explorer.drawn[0]["words"], expected_cls(before[0], 1, 1, [0, 1, 2, 3])[2])


def test_a_typed_mission_without_its_target_in_the_scene_is_replayed_unrewarded_and_says_so(explorer):
    explorer.instruction.value = "go to the purple door"
    explorer.replay()
    assert "unrewarded" in explorer.message.value and "no target" in explorer.message.value
    assert all(not r.rewarded and not r.rewards.any() for r in explorer.recordings)
    assert "(unrewarded)" in explorer.panels[0][0].value


def test_a_new_scene_records_its_own_mission(explorer):
    explorer.env_id.value, explorer.seed.value = FETCH, 1
    explorer.new_scene_button.click()
    rec = explorer.recordings[0]
    assert (rec.env_id, rec.seed, rec.mission) == (FETCH, 1, rec.scene_mission) and rec.rewarded
    assert explorer.instruction.value == rec.mission and "its own mission" in explorer.message.value
    assert explorer.drawn[0]["words"].shape == (4, len(rec.words))


def test_a_shorter_episode_shows_its_last_step(explorer, recording):
    explorer.recordings = [explorer.recordings[0], record_episode(
        explorer.agents[1].agent, explorer.agents[1].tokenizer, GOTO_DOOR, SCENE, max_steps=1, greedy=False)]
    explorer._set_options(1)
    explorer.step.value = explorer.step.max
    assert explorer.drawn[1]["step"] == 0 and "its episode is over" in explorer.panels[1][0].value


def test_snapshot_is_one_png_of_every_image_shown(explorer):
    png = explorer.snapshot()
    assert png[:8] == PNG_SIGNATURE
    shown = [[imread(io.BytesIO(image.value), format="png") for image in panel[1:]] for panel in explorer.panels]
    height = sum(max(im.shape[0] for im in row) for row in shown)
    width = max(sum(im.shape[1] for im in row) for row in shown)
    snap = imread(io.BytesIO(png), format="png")
    assert snap.shape[:2] == (height, width)
    policy = shown[0][0][..., :3]
    np.testing.assert_allclose(snap[:policy.shape[0], :policy.shape[1], :3], policy, atol=1 / 255)


def test_policy_figure_bars_are_pi_by_action_name_and_the_line_is_v(recording):
    fig = policy_figure(recording.probs, recording.values, 2, int(recording.actions[2]), "lamBERT")
    bars, value = fig.axes
    assert [t.get_text() for t in bars.get_yticklabels()] == list(ACTION_NAMES)
    np.testing.assert_allclose([p.get_width() for p in bars.patches], recording.probs[2])
    orange = [i for i, p in enumerate(bars.patches) if p.get_facecolor() == to_rgba("tab:orange")]
    assert orange == [int(recording.actions[2])]  # the action taken is the orange bar
    line, marker = value.lines
    np.testing.assert_allclose(line.get_ydata(), recording.values)
    assert marker.get_xdata()[0] == 2 and f"{recording.values[2]:.3f}" in value.get_title()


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
    low_first = np.full((2, 3, 4, 107), 1e-3)  # step 1's words get six times the attention of step 0's
    low_first[0, 1, :, WORD_START:WORD_START + 5], low_first[1, 1, :, WORD_START:WORD_START + 5] = 0.1, 0.6
    two = attention_figure(recording.frames[:2], low_first, recording.words)
    word_axes = [two.axes[per_step - 1], two.axes[2 * per_step - 1]]
    assert word_axes[0].get_ylim() == word_axes[1].get_ylim()  # one scale for every step's words ...
    assert word_axes[0].get_ylim()[1] >= 0.6  # ... on which the tallest bar of any step is whole
    np.testing.assert_array_equal(map_images(fig.axes[2 * per_step + 5])[0].get_array(),
                                  recording.cls_rows[4, 1, 0, 50:99].reshape(7, 7))  # step 4, head 1, color
    assert len(attention_figure(recording.frames, recording.cls_rows, recording.words).axes) == 5 * per_step + 1
    with pytest.raises(ValueError, match="layer 3 out of range"):
        attention_figure(recording.frames, recording.cls_rows, recording.words, layer=3)
    with pytest.raises(ValueError, match="steps"):
        attention_figure(recording.frames, recording.cls_rows, recording.words, steps=[5])


def test_a_near_constant_value_axis_has_no_offset_label():
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    values = 0.219893 + 1e-7 * np.arange(20)  # a collapsed critic: V the same to ~1e-6 (matplotlib: "1e-6+2.1989e-1")
    fig = policy_figure(np.full((20, 7), 1 / 7), values, 3, 0)
    FigureCanvasAgg(fig).draw()  # offsets are decided when the ticks are drawn
    value_axis = fig.axes[1]
    assert value_axis.yaxis.get_offset_text().get_text() == ""
    assert all(label.get_text() for label in value_axis.get_yticklabels())
