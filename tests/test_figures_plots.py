"""Tests for lambert_tutorial.figures.plots: band statistics, Fig. 3 panels, per-mission bars, atomic saves; and the frame
strip of a successful episode."""

import numpy as np
import pytest
from helpers import PNG_SIGNATURE
from matplotlib.collections import PolyCollection
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure

from lambert_tutorial.agents import MODELS
from lambert_tutorial.figures.plots import (
    VERB_PHRASES,
    curve_panels,
    mean_band,
    reward_curves,
    reward_per_mission,
    save_figure,
    thousands,
)


def linear(start, stop, slope, offset, n=11):
    """A seed whose return is offset + slope * step on [start, stop]."""
    steps = np.linspace(start, stop, n)
    return steps, offset + slope * steps


def three_seeds(shift=0.0):
    """Three overlapping seeds of a model on [100, 900]."""
    return [linear(0, 1000, 1e-3, 0.0 + shift), linear(100, 900, 1e-3, 0.1 + shift),
            linear(50, 950, 1e-3, 0.2 + shift)]


# --- mean_band ---------------------------------------------------------------------------------

def test_mean_band_two_linear_seeds_matches_hand_computation():
    # Seed A: y = s/1000, seed B: y = s/1000 + 0.2 -> mean s/1000 + 0.1, std 0.1 (ddof=0).
    grid, mean, std = mean_band([linear(0, 1000, 1e-3, 0.0), linear(0, 1000, 1e-3, 0.2)], n_points=5)
    np.testing.assert_allclose(grid, [0, 250, 500, 750, 1000])
    np.testing.assert_allclose(mean, grid / 1000 + 0.1)
    np.testing.assert_allclose(std, np.full(5, 0.1))


def test_mean_band_interpolates_between_logged_steps():
    # Seeds logged at different steps: A = s/100 at 0,100; B = 1 - s/100 at 0,50,100 -> mean 0.5.
    a = (np.array([0.0, 100.0]), np.array([0.0, 1.0]))
    b = (np.array([0.0, 50.0, 100.0]), np.array([1.0, 0.5, 0.0]))
    grid, mean, std = mean_band([a, b], n_points=3)
    np.testing.assert_allclose(grid, [0, 50, 100])
    np.testing.assert_allclose(mean, [0.5, 0.5, 0.5])
    np.testing.assert_allclose(std, [0.5, 0.0, 0.5])


def test_mean_band_grid_is_limited_to_the_overlap():
    grid, _, _ = mean_band([linear(0, 1000, 0, 0), linear(200, 1500, 0, 0), linear(100, 800, 0, 0)])
    assert grid[0] == 200 and grid[-1] == 800
    assert len(grid) == 200


def test_mean_band_single_seed_has_zero_std():
    steps, values = linear(0, 10, 0.1, 0.0)
    grid, mean, std = mean_band([(steps, values)], n_points=11)
    np.testing.assert_allclose(grid, steps)
    np.testing.assert_allclose(mean, values)
    np.testing.assert_array_equal(std, np.zeros(11))


def test_mean_band_rejects_disjoint_and_empty_input():
    with pytest.raises(ValueError, match="do not overlap"):
        mean_band([linear(0, 100, 0, 0), linear(200, 300, 0, 0)])
    with pytest.raises(ValueError, match="empty"):
        mean_band([])


def test_mean_band_rejects_non_increasing_steps():
    with pytest.raises(ValueError, match="increasing"):
        mean_band([(np.array([0.0, 2.0, 1.0]), np.zeros(3))])


# --- reward_curves -----------------------------------------------------------------------------

@pytest.fixture
def curves():
    """All three models in scratch and transfer; multitask only has two models; one 1-seed run."""
    return {
        "scratch": {m: three_seeds(0.1 * k) for k, m in enumerate(MODELS)},
        "multitask": {"lambert": three_seeds(), "cnn-gru": three_seeds()[:1]},
        "transfer": {m: three_seeds() for m in MODELS},
    }


def test_reward_curves_panels_lines_and_legends(curves):
    fig = reward_curves(curves)
    assert isinstance(fig, Figure)
    axes = fig.axes
    assert len(axes) == 3
    assert [len(ax.get_lines()) for ax in axes] == [3, 2, 3]
    assert [ax.get_title() for ax in axes] == ["(a) From scratch: GoToObject",
                                               "(b) Multitask: Fetch + GoToDoor",
                                               "(c) Transfer: GoToObject"]
    legend = [t.get_text() for t in axes[0].get_legend().get_texts()]
    shade = "shade: mean ± 0.5σ over seeds"  # each figure says what its band is: not an interval
    assert legend == ["lamBERT (prop.) (3 seeds)", "lamBERT (w/o ML) (3 seeds)", "CNN+GRU (3 seeds)", shade]
    assert [t.get_text() for t in axes[1].get_legend().get_texts()] == ["lamBERT (prop.) (3 seeds)",
                                                                         "CNN+GRU (1 seed)", shade]
    for ax in axes:
        assert ax.get_ylim() == (0.0, 1.0)
        assert ax.get_xlabel() == "env steps" and ax.get_ylabel() == "return"
        assert ax.xaxis.get_major_formatter()(400_000, 0) == "400k"  # six-digit ticks would run together
    assert [thousands(x) for x in (0, 0.2, 12_500, 1_200_000)] == ["0", "0.2", "12.5k", "1200k"]


def test_reward_curves_colors_and_shaded_bands(curves):
    ax = reward_curves(curves).axes[0]
    assert [line.get_color() for line in ax.get_lines()] == [MODELS[m].color for m in MODELS]
    bands = [c for c in ax.collections if isinstance(c, PolyCollection) and c.get_paths()]
    assert len(bands) == len(MODELS)  # and the legend's proxy of the shade, empty


def test_reward_curves_line_data_equals_mean_band_and_band_is_half_sigma(curves):
    ax = reward_curves(curves, band=0.5).axes[0]
    grid, mean, std = mean_band(curves["scratch"]["lambert-noml"])
    line = ax.get_lines()[1]
    np.testing.assert_allclose(line.get_xdata(), grid)
    np.testing.assert_allclose(line.get_ydata(), mean)
    verts = ax.collections[1].get_paths()[0].vertices
    assert std.max() > 0
    np.testing.assert_allclose(verts[:, 1].min(), (mean - 0.5 * std).min())
    np.testing.assert_allclose(verts[:, 1].max(), (mean + 0.5 * std).max())


def test_no_panel_without_runs_is_drawn_and_no_runs_at_all_is_one_panel_saying_so(curves):
    del curves["multitask"]
    fig = reward_curves(curves)
    assert [ax.get_title() for ax in fig.axes] == ["(a) From scratch: GoToObject", "(c) Transfer: GoToObject"]
    assert all(ax.get_lines() and not ax.texts for ax in fig.axes)
    assert len(reward_curves({"scratch": curves["scratch"]}).axes) == 1  # one setting's notebook: one panel
    (empty,) = reward_curves({}).axes
    assert [t.get_text() for t in empty.texts] == ["no runs"] and empty.get_lines() == []


def drawn(fig: Figure) -> Figure:
    fig.draw_without_rendering()  # where legends go and whether an axis takes an offset is decided at drawing
    return fig


def test_a_legend_covers_no_curve_it_sits_below_its_panel(curves):
    for fig in (reward_curves(curves, chance={"scratch": 0.1}), curve_panels({"one": curves["scratch"]})):
        for ax in drawn(fig).axes:
            legend, panel = ax.get_legend().get_window_extent(), ax.get_window_extent()
            assert legend.y1 <= panel.y0  # wholly under the axes: no stretch of any curve is hidden


def test_panels_a_text_compares_share_their_x_range(curves):
    short = {m: [(steps[: len(steps) // 2], values[: len(values) // 2]) for steps, values in seeds]
             for m, seeds in curves["transfer"].items()}  # a budget half as long, as transfer's against scratch
    apart = drawn(reward_curves({"scratch": curves["scratch"], "transfer": short})).axes
    assert apart[0].get_xlim() != apart[1].get_xlim()
    shared = drawn(reward_curves({"scratch": curves["scratch"], "transfer": short}, sharex=True)).axes
    assert shared[0].get_xlim() == shared[1].get_xlim()


def test_curve_axes_have_no_offset_label():
    """Env steps near a million and returns near 1 are written out, never as '1e6' or '+0.9' beside the axis."""
    steps = np.linspace(1_000_000, 1_000_800, 11)
    fig = drawn(curve_panels({"late": {"lambert": [(steps, 0.9 + 1e-6 * np.arange(11))]}}, ylim=None))
    for axis in (fig.axes[0].xaxis, fig.axes[0].yaxis):
        assert axis.get_offset_text().get_text() == ""


def test_reward_curves_draw_the_random_policy_dashed_and_stamp_untrained_runs(curves):
    fig = reward_curves(curves, chance={"scratch": 0.11, "multitask": 0.19}, stamp_text="not trained")
    dashed = lambda ax: [line.get_ydata()[0] for line in ax.get_lines() if line.get_linestyle() == "--"]
    assert dashed(fig.axes[0]) == [0.11] and dashed(fig.axes[1]) == [0.19] and dashed(fig.axes[2]) == []
    assert "random policy (0.11)" in [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert "not trained" in [t.get_text() for t in fig.texts]
    assert not reward_curves(curves).texts  # a trained run's figure carries no stamp


def test_many_panels_wrap_into_rows_of_three_with_one_legend_and_their_titles_as_y_labels(curves):
    panels = {name: curves["scratch"] for name in ("entropy", "approx_kl", "kl_floor", "clip_frac", "value_loss",
                                                   "pi_spread", "mission_tv")}
    fig = drawn(curve_panels(panels, ylabel=None, ylim=None))
    shown = [ax for ax in fig.axes if ax.get_visible()]
    assert len(shown) == 7 and fig.get_figwidth() <= 15  # three a row: no figure wider than a screen
    assert [ax.get_ylabel() for ax in shown] == list(panels)
    assert all(ax.get_legend() is None for ax in shown) and len(fig.legends) == 1  # one legend, not seven
    legend, lowest = fig.legends[0].get_window_extent(), min(ax.get_window_extent().y0 for ax in shown)
    assert legend.y1 <= lowest  # under every panel


def test_curve_panels_give_each_entry_its_panel_its_chance_line_and_an_open_axis_on_request(curves):
    panels = {"Fetch": curves["scratch"], "GoToDoor": curves["multitask"],
              "loss": {"lambert": curves["scratch"]["lambert"]}}
    fig = curve_panels(panels, chance={"GoToDoor": 0.06}, ylim=None)
    assert [ax.get_title() for ax in fig.axes] == ["Fetch", "GoToDoor", "loss"]
    dashed = [[line.get_ydata()[0] for line in ax.get_lines() if line.get_linestyle() == "--"] for ax in fig.axes]
    assert dashed == [[], [0.06], []]
    assert fig.axes[2].get_ylim() != (0, 1)  # ylim=None: the axis follows the data (a loss is not in [0, 1])
    assert curve_panels(panels).axes[2].get_ylim() == (0, 1)

# --- reward_per_mission ------------------------------------------------------------------------


@pytest.fixture
def results():
    """Per-seed rewards per phrase; 'go get a' never appears, so it gets no bar group."""
    rng = np.random.default_rng(0)
    present = [p for p in VERB_PHRASES if p != "go get a"]
    return {m: [{p: float(rng.uniform()) for p in present} for _ in range(3)] for m in MODELS}


def test_reward_per_mission_heights_and_half_sigma_error_bars(results):
    ax = reward_per_mission(results).axes[0]
    phrases = [p for p in VERB_PHRASES if p != "go get a"]
    bars = [c for c in ax.containers if hasattr(c, "patches")]
    assert len(bars) == len(MODELS)
    for model, container in zip(MODELS, bars):
        values = np.array([[seed[p] for p in phrases] for seed in results[model]])
        heights = [patch.get_height() for patch in container.patches]
        np.testing.assert_allclose(heights, values.mean(axis=0))
        assert container.patches[0].get_facecolor() == pytest.approx(to_rgba(MODELS[model].color))
        segments = container.errorbar.lines[2][0].get_segments()
        half = [(seg[1, 1] - seg[0, 1]) / 2 for seg in segments]
        np.testing.assert_allclose(half, 0.5 * values.std(axis=0, ddof=0))


def test_reward_per_mission_phrase_order_legend_and_limits(results):
    results["cnn-gru"][0]["go get a"] = 0.5  # present in one seed of one model -> its group appears
    ax = reward_per_mission(results).axes[0]
    ticks = [t.get_text() for t in ax.get_xticklabels()]
    assert ticks == [f'"{p}"' for p in VERB_PHRASES]
    assert ax.get_ylim() == (0.0, 1.0)
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert legend == [f"{MODELS[m].label} (3 seeds)" for m in MODELS]


def test_reward_per_mission_draws_each_phrases_random_policy_over_its_group(results):
    chance = {p: 0.06 if p == "go to the" else 0.32 for p in VERB_PHRASES}
    ax = reward_per_mission(results, chance=chance).axes[0]
    dashed = [c for c in ax.collections if c.get_linestyle()[0][1] is not None]  # one hlines per phrase
    levels = [seg[0, 1] for c in dashed for seg in c.get_segments()]
    assert levels == [chance[p] for p in VERB_PHRASES if p != "go get a"]  # only the phrases drawn


def test_reward_per_mission_without_results_says_no_runs():
    assert reward_per_mission({}).axes[0].texts[0].get_text() == "no runs"


# --- save_figure -------------------------------------------------------------------------------

def test_save_figure_writes_png_and_no_temp_files(tmp_path, curves):
    target = tmp_path / "figs" / "nested" / "fig3.png"
    out = save_figure(reward_curves(curves), target)
    assert out == target
    assert target.read_bytes()[:8] == PNG_SIGNATURE
    assert sorted(p.name for p in target.parent.iterdir()) == ["fig3.png"]


def test_save_figure_failure_leaves_no_file(tmp_path, monkeypatch):
    fig = reward_per_mission({})

    def broken_savefig(fname, *args, **kwargs):
        data = b"partial PNG bytes"
        if hasattr(fname, "write"):
            fname.write(data)
        else:
            with open(fname, "wb") as f:
                f.write(data)
        raise RuntimeError("disk full")

    monkeypatch.setattr(fig, "savefig", broken_savefig)
    target = tmp_path / "out.png"
    with pytest.raises(RuntimeError, match="disk full"):
        save_figure(fig, target)
    assert not target.exists()
    assert list(tmp_path.iterdir()) == []
    # An existing figure is kept intact, not replaced by a half-written one.
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        save_figure(fig, target)
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.png"]


def test_reward_curves_show_seeds_without_common_steps_as_separate_lines():
    disjoint = [(np.array([64.0]), np.array([0.1])), (np.array([128.0]), np.array([0.3]))]
    fig = reward_curves({"scratch": {"lambert": disjoint}})
    ax = fig.axes[0]
    assert [tuple(line.get_xdata()) for line in ax.get_lines()] == [(64.0,), (128.0,)]
    assert not ax.collections  # no band is claimed
    assert "no common steps" in ax.get_legend().get_texts()[0].get_text()


# --- frame strip of a successful episode -------------------------------------------------------
