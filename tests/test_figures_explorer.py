"""Tests for the attention figures, recording episodes (also under a typed instruction) and the explorer's widgets."""

import io

import numpy as np
import pytest
from helpers import MISSION, PNG_SIGNATURE, SCENE
from matplotlib.colors import to_rgba
from matplotlib.image import imread

from lambert_tutorial.envs import ACTION_NAMES, FETCH, GOTO_DOOR
from lambert_tutorial.figures.attention import WORD_START
from lambert_tutorial.figures.explorer import ALL_HEADS, Explorer, policy_figure
from lambert_tutorial.figures.recording import load_named_agent, record_episode
from lambert_tutorial.tokenizer import N_CELLS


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


# --- recording ---------------------------------------------------------------------------------


# --- a typed instruction: the same scene, the mission replaced, the reward following it ----------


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
    scales = [d["scales"] for d in explorer.drawn]  # both models on one scale per channel: the larger of the two
    assert scales[0] == scales[1] == tuple(max(float(d[key].max()) for d in explorer.drawn)
                                           for key in ("type", "color", "words"))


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


def test_a_near_constant_value_axis_has_no_offset_label():
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    values = 0.219893 + 1e-7 * np.arange(20)  # a collapsed critic: V the same to ~1e-6 (matplotlib: "1e-6+2.1989e-1")
    fig = policy_figure(np.full((20, 7), 1 / 7), values, 3, 0)
    FigureCanvasAgg(fig).draw()  # offsets are decided when the ticks are drawn
    value_axis = fig.axes[1]
    assert value_axis.yaxis.get_offset_text().get_text() == ""
    assert all(label.get_text() for label in value_axis.get_yticklabels())
