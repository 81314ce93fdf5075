"""The paper's attention figure (Fig. 6) and the explorer's view: the [CLS] row of a layer, split by the token layout.

Each head gets its own 7x7 type map and color map, every map of a figure on one color scale, the agent's cell
marked; the word weights are grouped bars, one color per head.
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from lambert_tutorial.envs import ACTION_NAMES, VIEW_SIZE
from lambert_tutorial.figures.plots import stamp
from lambert_tutorial.tokenizer import LANGUAGE_START, N_VISION

WORD_START = LANGUAGE_START  # the first word of a sequence
CELL_EXTENT = (-0.5, VIEW_SIZE - 0.5, VIEW_SIZE - 0.5, -0.5)  # imshow extent putting cell (row, col) at (col, row)


class ClsAttention(NamedTuple):
    """[CLS] attention of some heads, split into the two 7x7 vision channels and the mission words."""

    type: np.ndarray  # (heads, 7, 7): row, col of the view as the picture shows it (agent at row 6, col 3)
    color: np.ndarray  # (heads, 7, 7)
    words: np.ndarray  # (heads, n_words)


def split_cls_row(cls_row: np.ndarray, n_words: int) -> ClsAttention:
    """A [CLS] attention row (heads, L) -> type and color maps (heads, 7, 7) and word weights (heads, n_words)."""
    cls_row = np.asarray(cls_row)
    if cls_row.ndim != 2 or cls_row.shape[1] < WORD_START + n_words:
        raise ValueError(f"expected a [CLS] row of shape (heads, L >= {WORD_START + n_words}), got {cls_row.shape}")
    vision = cls_row[:, 1:N_VISION + 1].reshape(len(cls_row), 2, VIEW_SIZE, VIEW_SIZE)  # (heads, channel, row, col)
    return ClsAttention(vision[:, 0], vision[:, 1], cls_row[:, WORD_START:WORD_START + n_words])


MAP_CMAP = "magma_r"  # white for no weight, dark for the most: peaks read at a glance
AGENT_CELL = (VIEW_SIZE - 1, VIEW_SIZE // 2)  # (row, col) of the agent in its own view, facing up


def head_colors(heads: Sequence[int]) -> np.ndarray:
    """One RGBA color per head index (tab10), the same in every attention figure: (len(heads), 4)."""
    return colormaps["tab10"](np.asarray(heads) % 10)


def frame_panel(ax: Axes, frame: np.ndarray, view_box: Sequence[int] | None, title: str) -> None:
    """MiniGrid's rgb frame with the agent's view outlined (pixel box x0, y0, x1, y1)."""
    ax.imshow(frame)
    if view_box is not None:
        x0, y0, x1, y1 = view_box
        ax.add_patch(Rectangle((x0 - 0.5, y0 - 0.5), x1 - x0, y1 - y0, fill=False, edgecolor="gold", linewidth=2))
    ax.set_title(title, fontsize=9)
    ax.set_axis_off()


def map_panel(ax: Axes, weights: np.ndarray, vmax: float, title: str, title_color, view: np.ndarray | None):
    """One head's 7x7 map of one channel on the figure's scale, the agent's cell marked; over its view if given."""
    if view is not None:
        ax.imshow(view, extent=CELL_EXTENT)
    image = ax.imshow(weights, cmap=MAP_CMAP, vmin=0, vmax=vmax, extent=CELL_EXTENT, interpolation="nearest",
                      alpha=0.7 if view is not None else 1.0)
    row, col = AGENT_CELL
    ax.plot(col, row, marker="^", markersize=7, color="tab:cyan", markeredgecolor="black", linestyle="none")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(title, fontsize=8, color=title_color)
    return image


def _word_panel(ax: Axes, weights: np.ndarray, words: Sequence[str], heads: Sequence[int]) -> None:
    """Grouped bars: each mission word's weight from each head, one color per head."""
    width = 0.8 / len(heads)
    x = np.arange(len(words))
    for k, (head, color) in enumerate(zip(heads, head_colors(heads))):
        ax.bar(x + (k - (len(heads) - 1) / 2) * width, weights[k], width, color=color, label=f"head {head + 1}")
    ax.set_xticks(x, words, rotation=45, ha="right", fontsize=8)
    ax.set_title("words", fontsize=9)


def _step_row(axes: Sequence[Axes], frame: np.ndarray, view_box, att: ClsAttention, words: Sequence[str],
              heads: Sequence[int], vmax: float, view: np.ndarray | None, title: str):
    """One step on 2 + 2 x heads axes: frame, each head's type map, each head's color map, word bars."""
    frame_panel(axes[0], frame, view_box, title)
    colors = head_colors(heads)
    n = len(heads)
    for k, head in enumerate(heads):
        image = map_panel(axes[1 + k], att.type[k], vmax, f"head {head + 1}: type", colors[k], view)
        map_panel(axes[1 + n + k], att.color[k], vmax, f"head {head + 1}: color", colors[k], view)
    _word_panel(axes[-1], att.words, words, heads)
    return image


def _layout(fig: Figure, rows: int, heads: int):
    """(rows, 2 + 2 x heads) axes: frame, type maps, color maps, words."""
    return fig.subplots(rows, 2 + 2 * heads, squeeze=False, width_ratios=(1.3, *[1] * (2 * heads), 1.8))


def explorer_view(frame: np.ndarray, view_box: Sequence[int] | None, att: ClsAttention, words: Sequence[str],
                  heads: Sequence[int], view: np.ndarray | None = None, title: str = "",
                  stamp_text: str | None = None) -> Figure:
    """One step of the explorer in a row: frame with the view outlined, each head's two maps, word bars."""
    fig = Figure(figsize=(2.6 + 1.45 * 2 * len(heads) + 2.4, 2.9), layout="constrained")
    axes = _layout(fig, 1, len(heads))[0]
    vmax = max(float(att.type.max()), float(att.color.max()), 1e-12)
    image = _step_row(axes, frame, view_box, att, words, heads, vmax, view, title)
    fig.colorbar(image, ax=axes[1:-1].tolist(), shrink=0.8, label="attention weight", pad=0.01)
    axes[-1].legend(fontsize=7, loc="upper right")
    return stamp(fig, stamp_text)


def step_title(t: int, actions: Sequence[int] | None, probs: np.ndarray | None) -> str:
    """'step 3: forward (pi 0.91)': what the agent did at the step drawn, and how sure it was."""
    if actions is None:
        return f"step {t}"
    action = int(actions[t])
    sure = "" if probs is None else f" (pi {float(probs[t, action]):.2f})"
    return f"step {t}: {ACTION_NAMES[action]}{sure}"


def attention_figure(frames: np.ndarray, cls_rows: np.ndarray, words: Sequence[str], layer: int = 1,
                     steps: Sequence[int] | None = None, view_boxes: np.ndarray | None = None,
                     title: str | None = None, stamp_text: str | None = None, actions: Sequence[int] | None = None,
                     probs: np.ndarray | None = None) -> Figure:
    """Paper Fig. 6: [CLS] attention of one layer (default the second) at a few steps of an episode.

    frames (T, H, W, 3), cls_rows (T, layers, heads, L); one row per step: frame, each head's type map, each
    head's color map (all maps on one scale), word bars. `actions` (T,) and `probs` (T, n_actions): each row is
    titled with the action taken there and pi of it.
    """
    cls_rows = np.asarray(cls_rows)
    if cls_rows.ndim != 4 or len(cls_rows) != len(frames):
        raise ValueError(f"cls_rows must be (T={len(frames)}, layers, heads, L), got {cls_rows.shape}")
    if not 0 <= layer < cls_rows.shape[1]:
        raise ValueError(f"layer {layer} out of range: the model has {cls_rows.shape[1]} layers (0-based)")
    steps = list(np.unique(np.linspace(0, len(frames) - 1, min(5, len(frames))).round().astype(int))
                 if steps is None else steps)
    if not steps or not all(0 <= t < len(frames) for t in steps):
        raise ValueError(f"steps {steps} must be non-empty and within 0..{len(frames) - 1}")
    heads = list(range(cls_rows.shape[2]))
    atts = [split_cls_row(cls_rows[t, layer], len(words)) for t in steps]
    vmax = max(max(float(a.type.max()), float(a.color.max())) for a in atts)
    word_max = max(float(a.words.max()) for a in atts)
    fig = Figure(figsize=(2.6 + 1.45 * 2 * len(heads) + 2.4, 2.3 * len(steps) + 0.6), layout="constrained")
    axes = _layout(fig, len(steps), len(heads))
    for row, (t, att) in enumerate(zip(steps, atts)):
        box = None if view_boxes is None else view_boxes[t]
        image = _step_row(axes[row], frames[t], box, att, words, heads, max(vmax, 1e-12), None,
                          step_title(t, actions, probs))
    for row in axes:  # word weights on one scale from step to step, every bar whole
        row[-1].set_ylim(0, 1.05 * max(word_max, 1e-12))
    fig.colorbar(image, ax=axes[:, 1:-1].ravel().tolist(), shrink=0.6, label="attention weight (all maps)", pad=0.01)
    axes[0][-1].legend(fontsize=7, loc="upper right")
    fig.suptitle(title or f"[CLS] attention of layer {layer + 1}; the agent's cell is marked")
    return stamp(fig, stamp_text)
