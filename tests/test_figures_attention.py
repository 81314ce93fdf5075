"""figures/attention.py: the [CLS] attention row cut along the token layout, and the figures drawn from it."""

import numpy as np
import pytest
from matplotlib.patches import Rectangle

from lambert_tutorial.envs import ACTION_NAMES
from lambert_tutorial.figures.attention import WORD_START, Scales, attention_figure, explorer_view, split_cls_row
from lambert_tutorial.figures.plots import NOT_TRAINED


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


def test_explorer_view_gives_each_head_its_own_maps_one_scale_per_channel_and_marks_the_agent(recording):
    att = split_cls_row(recording.cls_rows[0, 1], 5)
    fig = explorer_view(recording.frames[0], recording.view_boxes[0], att, recording.words, [0, 1, 2, 3])
    axes = fig.axes[:10]  # frame, 4 type maps, 4 color maps, words (then the two colorbars)
    (outline,) = [p for p in axes[0].patches if isinstance(p, Rectangle)]
    x0, y0, x1, y1 = recording.view_boxes[0]
    assert (outline.get_width(), outline.get_height()) == (x1 - x0, y1 - y0)
    for k in range(4):
        (type_map,), (color_map,) = map_images(axes[1 + k]), map_images(axes[5 + k])
        np.testing.assert_array_equal(type_map.get_array(), att.type[k])
        np.testing.assert_array_equal(color_map.get_array(), att.color[k])
        assert type_map.get_clim() == (0, att.type.max()) and color_map.get_clim() == (0, att.color.max())
        (marker,) = axes[1 + k].lines
        assert (marker.get_xdata()[0], marker.get_ydata()[0]) == (3, 6)  # the agent: row 6, column 3
    assert [t.get_text() for t in axes[9].get_xticklabels()] == recording.words
    assert len(axes[9].patches) == 4 * 5
    one = explorer_view(recording.frames[0], recording.view_boxes[0], split_cls_row(recording.cls_rows[0, 1, [2]], 5),
                        recording.words, [2], stamp_text="not trained")
    assert len(map_images(one.axes[1])) == len(map_images(one.axes[2])) == 1 and "head 3" in one.axes[1].get_title()
    assert "not trained" in [t.get_text() for t in one.texts]


def test_attention_figure_rows_are_steps_one_scale_per_channel_layer_and_errors(recording):
    fig = attention_figure(recording.frames, recording.cls_rows, recording.words, steps=[0, 2, 4],
                           view_boxes=recording.view_boxes)
    per_step = 2 + 2 * 4
    assert len(fig.axes) == 3 * per_step + 2  # and a colorbar per channel
    assert "layer 2" in fig.get_suptitle() and NOT_TRAINED not in [t.get_text() for t in fig.texts]
    types, colors = recording.cls_rows[[0, 2, 4], 1, :, 1:50], recording.cls_rows[[0, 2, 4], 1, :, 50:99]
    for channel, maps in (("type", types), ("color", colors)):  # one scale per channel, over every step drawn
        clims = {im.get_clim() for ax in fig.axes if ax.get_title().endswith(channel) for im in map_images(ax)}
        assert clims == {(0, maps.max())}, channel
    assert colors.max() != types.max()  # so that one scale shared by both channels would fail the check above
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
    assert len(attention_figure(recording.frames, recording.cls_rows, recording.words).axes) == 5 * per_step + 2
    with pytest.raises(ValueError, match="layer 3 out of range"):
        attention_figure(recording.frames, recording.cls_rows, recording.words, layer=3)
    with pytest.raises(ValueError, match="steps"):
        attention_figure(recording.frames, recording.cls_rows, recording.words, steps=[5])


def test_each_row_of_fig_6_names_the_action_taken_there_and_pi_of_it(recording):
    fig = attention_figure(recording.frames, recording.cls_rows, recording.words, steps=[0, 3],
                           actions=recording.actions, probs=recording.probs)
    per_step = 2 + 2 * 4
    for row, t in enumerate((0, 3)):
        action = int(recording.actions[t])
        assert fig.axes[row * per_step].get_title() == (
            f"step {t}: {ACTION_NAMES[action]} (pi {recording.probs[t, action]:.2f})")
    plain = attention_figure(recording.frames, recording.cls_rows, recording.words, steps=[1])
    assert plain.axes[0].get_title() == "step 1"  # without the actions, the step alone


def test_the_heads_legend_stands_outside_the_word_bars_and_scales_can_be_shared(recording):
    """The legend beside the word panel covers none of its bars; a `Scales` given is the scale drawn (two models
    compared on one)."""
    shared = Scales(type=0.9, color=0.5, words=0.7)
    for fig in (attention_figure(recording.frames, recording.cls_rows, recording.words, steps=[0], scales=shared),
                explorer_view(recording.frames[0], recording.view_boxes[0], split_cls_row(recording.cls_rows[0, 1], 5),
                              recording.words, [0, 1, 2, 3], scales=shared)):
        fig.canvas.draw()
        words = fig.axes[9]
        legend, panel = words.get_legend().get_window_extent(), words.get_window_extent()
        assert legend.x0 >= panel.x1  # right of the panel: no bar under it
        assert words.get_ylim() == pytest.approx((0, 1.05 * 0.7))
        assert map_images(fig.axes[1])[0].get_clim() == (0, 0.9) and map_images(fig.axes[5])[0].get_clim() == (0, 0.5)
