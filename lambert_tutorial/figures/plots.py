"""The paper's result figures (Fig. 4 reward curves, Fig. 5 reward per instruction): pure arrays -> Figure."""

from __future__ import annotations

import io
import os
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter
from matplotlib.transforms import ScaledTranslation

from lambert_tutorial.agents import MODEL_NAMES, color_of, label_of
from lambert_tutorial.config import SETTINGS
from lambert_tutorial.envs import VERB_PHRASES
from lambert_tutorial.runs.files import atomic_write

SETTING_TITLES = {
    "scratch": "(a) From scratch: GoToObject",
    "multitask": "(b) Multitask: Fetch + GoToDoor",
    "transfer": "(c) Transfer: GoToObject",
}

Curve = tuple[np.ndarray, np.ndarray]
NOT_TRAINED = "not trained"  # the stamp on figures of quick-preset or untrained runs


def stamp(fig: Figure, text: str | None) -> Figure:
    """Write `text` (e.g. 'not trained') across the figure, so that an untrained picture is never taken for a result."""
    if text:
        fig.text(0.5, 0.5, text, ha="center", va="center", rotation=20, fontsize=48, color="tab:red", alpha=0.35,
                 fontweight="bold", zorder=10)
    return fig


def _check_curve(steps: np.ndarray, values: np.ndarray, i: int) -> None:
    """Reject curves np.interp would silently misread."""
    if steps.ndim != 1 or steps.shape != values.shape or steps.size == 0:
        raise ValueError(f"curve {i}: steps and returns must be non-empty 1-D arrays of equal length")
    if np.any(np.diff(steps) <= 0):
        raise ValueError(f"curve {i}: steps must be strictly increasing")


def mean_band(curves: list[Curve], n_points: int = 200) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Resample seeds onto their common step range; return (grid, mean, std with ddof=0)."""
    if not curves:
        raise ValueError("mean_band needs at least one curve, got an empty list")
    if n_points < 1:
        raise ValueError(f"n_points must be positive, got {n_points}")
    arrays = [(np.asarray(s, dtype=float), np.asarray(v, dtype=float)) for s, v in curves]
    for i, (steps, values) in enumerate(arrays):
        _check_curve(steps, values, i)
    lo = max(steps[0] for steps, _ in arrays)
    hi = min(steps[-1] for steps, _ in arrays)
    if lo > hi:
        raise ValueError(f"curves do not overlap: the latest start ({lo:g}) is after the earliest end ({hi:g})")
    # Only the overlap: extrapolating a seed that stopped early would invent data.
    grid = np.linspace(lo, hi, n_points) if lo < hi else np.array([lo])
    resampled = np.stack([np.interp(grid, steps, values) for steps, values in arrays])
    return grid, resampled.mean(axis=0), resampled.std(axis=0, ddof=0)


def _ordered_models(keys: Sequence[str]) -> list[str]:
    """Paper models first in their fixed order, then any others as given."""
    return [m for m in MODEL_NAMES if m in keys] + [m for m in keys if m not in MODEL_NAMES]


def _seeds_label(model: str, n: int) -> str:
    """Legend entry with the seed count, e.g. 'lamBERT (prop.) (3 seeds)'."""
    return f"{label_of(model)} ({n} seed{'s' if n != 1 else ''})"


def _no_runs(ax: Axes) -> None:
    """Mark an empty panel so missing runs are not mistaken for zero reward."""
    ax.text(0.5, 0.5, "no runs", ha="center", va="center", transform=ax.transAxes)


def _curve_panel(ax: Axes, runs: Mapping[str, list[Curve]] | None, band: float) -> None:
    """One panel: a mean line and a ± band·σ shade per model."""
    runs = {m: seeds for m, seeds in (runs or {}).items() if seeds}
    if not runs:
        _no_runs(ax)
        return
    banded = False
    for model in _ordered_models(list(runs)):
        color = color_of(model)
        try:
            grid, mean, std = mean_band(runs[model])
        except ValueError:  # seeds logged at disjoint steps (e.g. tiny runs): show each, claim no band
            for i, (steps, values) in enumerate(runs[model]):
                label = f"{_seeds_label(model, len(runs[model]))}, no common steps" if i == 0 else None
                ax.plot(steps, values, color=color, marker=".", linewidth=0.8, label=label)
            continue
        (line,) = ax.plot(grid, mean, color=color, label=_seeds_label(model, len(runs[model])))
        ax.fill_between(grid, mean - band * std, mean + band * std, color=line.get_color(), alpha=0.25,
                        linewidth=0)
        banded = True
    if banded:  # what the shade is, in the legend: the seeds' spread, not an interval (the verdicts' are wider)
        ax.fill_between([], [], [], color="0.5", alpha=0.25, linewidth=0, label=f"shade: mean ± {band:g}σ over seeds")


LEGEND_DROP_IN = 0.55  # how far under its axes a legend starts: below the tick labels and the x label


def below(ax: Axes, **options) -> None:
    """The legend under the panel, outside it and under its x label: inside, "best" still sits on some stretch of
    some curve (a start is what a reader of these curves looks at first). The drop is in inches, so that it clears
    the x label whatever the panel's height."""
    drop = ScaledTranslation(0, -LEGEND_DROP_IN, ax.figure.dpi_scale_trans)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, 0), bbox_transform=ax.transAxes + drop, fontsize=8,
              frameon=False, **options)


def thousands(x: float, _pos: object = None) -> str:
    """An env-step tick as '400k': six-digit labels run into each other on a 5-inch panel."""
    return f"{x / 1000:g}k" if abs(x) >= 1000 else f"{x:g}"  # an empty panel keeps its 0..1 axis plain


def _chance_line(ax: Axes, level: float | None) -> None:
    """The random policy's return as a dashed line: learning reads against chance."""
    if level is not None:
        ax.axhline(level, color="0.4", linestyle="--", linewidth=1, label=f"random policy ({level:.2f})")


def curve_panels(panels: Mapping[str, Mapping[str, list[Curve]] | None], band: float = 0.5,
                 chance: Mapping[str, float] | None = None, ylabel: str | None = "return",
                 ylim: tuple[float, float] | None = (0, 1), stamp_text: str | None = None,
                 sharex: bool = False, columns: int = 3) -> Figure:
    """One panel per entry of `panels` (title -> model -> one curve per seed) against env steps: a mean line and
    a shaded mean ± band·σ over seeds per model, the legend saying so; `chance[title]`, the random policy's level,
    dashed. `sharex`: one x range for all, for panels a text compares. At most `columns` panels a row (a figure
    stays the width of a screen); more than one row shares one legend under the figure, when the panels hold the
    same entries. `ylabel=None`: each panel's title is its y label (panels of different measures)."""
    rows = -(-len(panels) // columns)
    across = min(len(panels), columns)
    fig = Figure(figsize=(5 * across, 4.8 if rows == 1 else 3.3 * rows + 0.9), layout="constrained")
    grid = np.atleast_2d(fig.subplots(rows, across, sharex=sharex, squeeze=False))
    axes = grid.ravel()
    for ax in axes[len(panels):]:
        ax.set_visible(False)
    for ax, (title, runs) in zip(axes, panels.items()):
        _chance_line(ax, (chance or {}).get(title))
        _curve_panel(ax, runs, band)
        ax.set_title(title)
        ax.set_xlabel("env steps")
        ax.xaxis.set_major_formatter(FuncFormatter(thousands))
        ax.ticklabel_format(axis="y", useOffset=False)  # a loss near 0.69 reads as 0.69, not "+6.9e-1"
        ax.set_ylabel(title if ylabel is None else ylabel)
        if ylim is not None:
            ax.set_ylim(*ylim)  # MiniGrid rewards lie in [0, 1]; a fixed axis keeps panels comparable
    shown = axes[:len(panels)]
    entries = [tuple(ax.get_legend_handles_labels()[1]) for ax in shown]
    if rows > 1 and len(set(entries)) == 1:  # one legend for the figure, under it
        handles, labels = shown[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncol=len(labels), fontsize=9, frameon=False)
    else:
        for ax in shown:
            if ax.get_legend_handles_labels()[1]:
                below(ax)
    return stamp(fig, stamp_text)


def reward_curves(curves: Mapping[str, Mapping[str, list[Curve]]], band: float = 0.5,
                  chance: Mapping[str, float] | None = None, stamp_text: str | None = None,
                  settings: Sequence[str] | None = None, sharex: bool = False) -> Figure:
    """Fig. 4: one panel per setting (a)-(c) that has runs (`settings`: these, in this order), mean return vs env
    steps, shaded mean ± band·σ over seeds; `chance[setting]`, the random policy's return, dashed; `stamp_text`
    (e.g. 'not trained') across the figure. With no runs at all, one panel says so."""
    shown = [s for s in (settings or SETTINGS) if any(curves.get(s, {}).values())] or list(settings or SETTINGS)[:1]
    return curve_panels({SETTING_TITLES[s]: curves.get(s) for s in shown}, band,
                        chance={SETTING_TITLES[s]: level for s, level in (chance or {}).items() if s in shown},
                        stamp_text=stamp_text, sharex=sharex)


def _phrase_stats(seeds: list[Mapping[str, float]], phrases: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """Mean and std (ddof=0) over the seeds that report each phrase; NaN where none does."""
    means, stds = [], []
    for phrase in phrases:
        vals = np.array([s[phrase] for s in seeds if phrase in s], dtype=float)
        means.append(vals.mean() if vals.size else np.nan)
        stds.append(vals.std(ddof=0) if vals.size else np.nan)
    return np.array(means), np.array(stds)


def reward_per_mission(results: Mapping[str, list[Mapping[str, float]]], band: float = 0.5,
                       chance: Mapping[str, float] | None = None, stamp_text: str | None = None) -> Figure:
    """Grouped bars of mean reward per verb phrase and model, error bars ± band·σ over seeds; `chance[phrase]`,
    the random policy's return on that phrase's task, as a dashed segment over its group."""
    fig = Figure(figsize=(10, 4.2), layout="constrained")
    ax = fig.subplots()
    results = {m: seeds for m, seeds in results.items() if seeds}
    phrases = [p for p in VERB_PHRASES if any(p in s for seeds in results.values() for s in seeds)]
    ax.set_ylim(0, 1)
    ax.set_ylabel(f"reward: mean ± {band:g}σ over seeds")  # what the error bars are, not an interval
    if not phrases:
        _no_runs(ax)
        return stamp(fig, stamp_text)
    models = _ordered_models(list(results))
    width = 0.8 / len(models)
    x = np.arange(len(phrases))
    for k, model in enumerate(models):
        mean, std = _phrase_stats(results[model], phrases)
        ax.bar(x + (k - (len(models) - 1) / 2) * width, mean, width, yerr=band * std, capsize=3,
               color=color_of(model), label=_seeds_label(model, len(results[model])))
    for i, phrase in enumerate(phrases):
        if phrase in (chance or {}):
            ax.hlines(chance[phrase], i - 0.45, i + 0.45, color="0.2", linestyle="--", linewidth=1.2, zorder=3,
                      label="random policy" if i == 0 else None)
    ax.set_xticks(x, [f'"{p}"' for p in phrases])
    # below the axes: bars near 1.0 leave no free corner inside
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=len(models) + 1, frameon=False)
    return stamp(fig, stamp_text)


def save_figure(fig: Figure, path: str | os.PathLike[str]) -> Path:
    """Write fig atomically (never a half-written image); format from the extension."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fmt = path.suffix.lstrip(".").lower() or "png"
    atomic_write(path, lambda f: fig.savefig(f, format=fmt, dpi=120, bbox_inches="tight"))
    return path


def figure_png(fig: Figure, dpi: int = 72) -> bytes:
    """The figure as PNG bytes (for an ipywidgets.Image)."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    return buffer.getvalue()
