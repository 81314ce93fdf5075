"""The paper's attention figure (Fig. 6) and the explorer's view: the [CLS] row of a layer, split by the token layout."""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from lambert_tutorial.envs import VIEW_SIZE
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


def head_colors(heads: Sequence[int]) -> np.ndarray:
    """One RGBA color per head index (tab10), the same in every attention figure: (len(heads), 4)."""
    return colormaps["tab10"](np.asarray(heads) % 10)


def head_mosaic(maps: np.ndarray, heads: Sequence[int], scale: np.ndarray) -> np.ndarray:
    """Maps (H, 7, 7) -> RGBA (7s, 7s, 4): each cell cut into s x s sub-cells, head k's color at alpha map/scale[k]."""
    # Blending the heads into one color per cell mixes them into muddy hues and hides which head looks where;
    # a sub-cell per head keeps the paper's "one color per head" readable within a single 7x7 map.
    s = math.ceil(math.sqrt(len(maps)))
    rgba = np.zeros((VIEW_SIZE, s, VIEW_SIZE, s, 4))  # (row, sub-row, col, sub-col, RGBA)
    for k, color in enumerate(head_colors(heads)):
        r, c = divmod(k, s)
        rgba[:, r, :, c, :3] = color[:3]
        rgba[:, r, :, c, 3] = np.clip(maps[k] / scale[k], 0, 1)
    return rgba.reshape(VIEW_SIZE * s, VIEW_SIZE * s, 4)


def _frame_panel(ax: Axes, frame: np.ndarray, view_box: Sequence[int] | None, title: str) -> None:
    """MiniGrid's rgb frame with the agent's view outlined (pixel box x0, y0, x1, y1)."""
    ax.imshow(frame)
    if view_box is not None:
        x0, y0, x1, y1 = view_box
        ax.add_patch(Rectangle((x0 - 0.5, y0 - 0.5), x1 - x0, y1 - y0, fill=False, edgecolor="gold", linewidth=2))
    ax.set_title(title, fontsize=9)
    ax.set_axis_off()


def _map_panel(ax: Axes, maps: np.ndarray, heads: Sequence[int], scale: np.ndarray, title: str,
               view: np.ndarray | None) -> None:
    """One channel's 7x7 map of the heads, over white or over the agent's view (agent at the bottom centre)."""
    if view is not None:
        ax.imshow(view, extent=CELL_EXTENT)
    ax.imshow(head_mosaic(maps, heads, scale), extent=CELL_EXTENT, interpolation="nearest")
    borders = np.arange(VIEW_SIZE + 1) - 0.5  # cell borders keep each cell's group of head sub-cells together
    ax.hlines(borders, -0.5, VIEW_SIZE - 0.5, color="0.3", linewidth=1.2)
    ax.vlines(borders, -0.5, VIEW_SIZE - 0.5, color="0.3", linewidth=1.2)
    ax.set_axis_off()
    ax.set_title(title, fontsize=9)


def _word_panel(ax: Axes, weights: np.ndarray, words: Sequence[str], heads: Sequence[int]) -> None:
    """Grouped bars: each mission word's weight from each head, one color per head."""
    width = 0.8 / len(heads)
    x = np.arange(len(words))
    for k, (head, color) in enumerate(zip(heads, head_colors(heads))):
        ax.bar(x + (k - (len(heads) - 1) / 2) * width, weights[k], width, color=color, label=f"head {head + 1}")
    ax.set_xticks(x, words, rotation=45, ha="right", fontsize=8)
    ax.set_title("words", fontsize=9)


def _attention_panels(axes: Sequence[Axes], frame: np.ndarray, view_box, att: ClsAttention, words: Sequence[str],
                      heads: Sequence[int], view: np.ndarray | None, title: str) -> None:
    """Frame, type map, color map, word bars of one step on four axes."""
    # Each head is scaled by its own peak over both channels: every head shows, and type vs color stays comparable.
    scale = np.maximum(att.type.max(axis=(1, 2)), att.color.max(axis=(1, 2))).clip(min=1e-12)  # (heads,)
    _frame_panel(axes[0], frame, view_box, title)
    _map_panel(axes[1], att.type, heads, scale, "object type", view)
    _map_panel(axes[2], att.color, heads, scale, "color", view)
    _word_panel(axes[3], att.words, words, heads)


def explorer_view(frame: np.ndarray, view_box: Sequence[int] | None, att: ClsAttention, words: Sequence[str],
                  heads: Sequence[int], view: np.ndarray | None = None, title: str = "") -> Figure:
    """One step of the explorer in a row: frame with the view outlined, type map, color map, word bars."""
    fig = Figure(figsize=(12, 3.3))
    axes = fig.subplots(1, 4, width_ratios=(1, 1, 1, 1.2))
    fig.subplots_adjust(left=0.01, right=0.93, bottom=0.18, top=0.9, wspace=0.12)  # fixed: twice as fast as constrained
    _attention_panels(axes, frame, view_box, att, words, heads, view, title)
    axes[3].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1, 1))
    return fig


def attention_figure(frames: np.ndarray, cls_rows: np.ndarray, words: Sequence[str], layer: int = 1,
                     steps: Sequence[int] | None = None, view_boxes: np.ndarray | None = None,
                     title: str | None = None) -> Figure:
    """Paper Fig. 6: [CLS] attention of one layer (default the second) at a few steps of an episode.

    frames (T, H, W, 3), cls_rows (T, layers, heads, L); columns are steps, rows frame / type / color / words.
    """
    cls_rows = np.asarray(cls_rows)
    if cls_rows.ndim != 4 or len(cls_rows) != len(frames):
        raise ValueError(f"cls_rows must be (T={len(frames)}, layers, heads, L), got {cls_rows.shape}")
    if not 0 <= layer < cls_rows.shape[1]:
        raise ValueError(f"layer {layer} out of range: the model has {cls_rows.shape[1]} layers (0-based)")
    steps = list(np.unique(np.linspace(0, len(frames) - 1, min(6, len(frames))).round().astype(int))
                 if steps is None else steps)
    if not steps or not all(0 <= t < len(frames) for t in steps):
        raise ValueError(f"steps {steps} must be non-empty and within 0..{len(frames) - 1}")
    heads = list(range(cls_rows.shape[2]))
    fig = Figure(figsize=(2.4 * len(steps) + 0.6, 9.2), layout="constrained")
    axes = fig.subplots(4, len(steps), squeeze=False, height_ratios=(1, 1, 1, 0.9), sharey="row")
    for col, t in enumerate(steps):
        att = split_cls_row(cls_rows[t, layer], len(words))
        box = None if view_boxes is None else view_boxes[t]
        _attention_panels(axes[:, col], frames[t], box, att, words, heads, None, f"step {t}")
    axes[3, -1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1, 1))
    fig.suptitle(title or f"[CLS] attention of layer {layer + 1}, one color per head")
    return fig
