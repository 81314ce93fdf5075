"""The paper's attention figure (Fig. 6) and the explorer's view: the [CLS] row of a layer, split by the token layout.

Each head gets its own 7x7 type map and color map, the agent's cell marked; the word weights are grouped bars, one
color per head. One scale per channel: the type maps of a figure share one, the color maps another and the word bars
a third (a type head gives a cell up to ~0.9, a color head ~0.05: on one scale every color map is blank), and a
figure that compares two models takes one `Scales` for both.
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


class Scales(NamedTuple):
    """The top of each channel's color scale (type maps, color maps) and of the word bars."""

    type: float
    color: float
    words: float

    @staticmethod
    def of(atts: Sequence[ClsAttention]) -> "Scales":
        """The largest weight of each channel over `atts`: every map and bar drawn whole on its own scale."""
        top = [max(max(float(getattr(a, channel).max()) for a in atts), 1e-12) for channel in Scales._fields]
        return Scales(*top)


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
    """One head's 7x7 map of one channel on its channel's scale, the agent's cell marked; over its view if given."""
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


def _word_panel(ax: Axes, weights: np.ndarray, words: Sequence[str], heads: Sequence[int], top: float) -> None:
    """Grouped bars on the scale `top`: each mission word's weight from each head, one color per head."""
    width = 0.8 / len(heads)
    x = np.arange(len(words))
    for k, (head, color) in enumerate(zip(heads, head_colors(heads))):
        ax.bar(x + (k - (len(heads) - 1) / 2) * width, weights[k], width, color=color, label=f"head {head + 1}")
    ax.set_xticks(x, words, rotation=45, ha="right", fontsize=8)
    ax.set_ylim(0, 1.05 * top)  # every bar whole
    ax.set_title("words", fontsize=9)


def _heads_legend(ax: Axes) -> None:
    """The heads' colors beside the word panel, outside its bars."""
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False, borderaxespad=0)


def _step_row(axes: Sequence[Axes], frame: np.ndarray, view_box, att: ClsAttention, words: Sequence[str],
              heads: Sequence[int], scales: Scales, view: np.ndarray | None, title: str):
    """One step on 2 + 2 x heads axes: frame, each head's type map, each head's color map, word bars; the last
    type map's and color map's images, for the colorbars."""
    frame_panel(axes[0], frame, view_box, title)
    colors = head_colors(heads)
    n = len(heads)
    for k, head in enumerate(heads):
        type_image = map_panel(axes[1 + k], att.type[k], scales.type, f"head {head + 1}: type", colors[k], view)
        color_image = map_panel(axes[1 + n + k], att.color[k], scales.color, f"head {head + 1}: color", colors[k],
                                view)
    _word_panel(axes[-1], att.words, words, heads, scales.words)
    return type_image, color_image


def _colorbars(fig: Figure, images, type_axes: list[Axes], color_axes: list[Axes], shrink: float) -> None:
    """One colorbar per channel, under the maps it scales."""
    for image, axes, name in zip(images, (type_axes, color_axes), ("type", "color")):
        fig.colorbar(image, ax=axes, shrink=shrink, location="bottom", aspect=30, pad=0.02,
                     label=f"attention weight: {name} maps")


def _layout(fig: Figure, rows: int, heads: int):
    """(rows, 2 + 2 x heads) axes: frame, type maps, color maps, words."""
    return fig.subplots(rows, 2 + 2 * heads, squeeze=False, width_ratios=(1.3, *[1] * (2 * heads), 1.8))


def explorer_view(frame: np.ndarray, view_box: Sequence[int] | None, att: ClsAttention, words: Sequence[str],
                  heads: Sequence[int], view: np.ndarray | None = None, title: str = "",
                  stamp_text: str | None = None, scales: Scales | None = None) -> Figure:
    """One step of the explorer in a row: frame with the view outlined, each head's two maps, word bars; on
    `scales` (default: this step's own), which the explorer shares between the models it shows."""
    n = len(heads)
    fig = Figure(figsize=(2.6 + 1.45 * 2 * n + 3.0, 3.5), layout="constrained")
    axes = _layout(fig, 1, n)[0]
    images = _step_row(axes, frame, view_box, att, words, heads, scales or Scales.of([att]), view, title)
    _colorbars(fig, images, axes[1:1 + n].tolist(), axes[1 + n:-1].tolist(), shrink=0.9)
    _heads_legend(axes[-1])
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
                     probs: np.ndarray | None = None, scales: Scales | None = None) -> Figure:
    """Paper Fig. 6: [CLS] attention of one layer (default the second) at a few steps of an episode.

    frames (T, H, W, 3), cls_rows (T, layers, heads, L); one row per step: frame, each head's type map, each
    head's color map, word bars, each channel on its own scale over the steps drawn (or `scales`, to compare two
    models on one). `actions` (T,) and `probs` (T, n_actions): each row is titled with the action taken there and
    pi of it.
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
    scales = scales or Scales.of(atts)  # each channel on one scale from step to step
    n = len(heads)
    fig = Figure(figsize=(2.6 + 1.45 * 2 * n + 3.0, 2.3 * len(steps) + 1.2), layout="constrained")
    axes = _layout(fig, len(steps), n)
    for row, (t, att) in enumerate(zip(steps, atts)):
        box = None if view_boxes is None else view_boxes[t]
        images = _step_row(axes[row], frames[t], box, att, words, heads, scales, None, step_title(t, actions, probs))
    _colorbars(fig, images, axes[:, 1:1 + n].ravel().tolist(), axes[:, 1 + n:-1].ravel().tolist(), shrink=0.6)
    _heads_legend(axes[0][-1])
    fig.suptitle(title or f"[CLS] attention of layer {layer + 1}; the agent's cell is marked")
    return stamp(fig, stamp_text)
