"""What the notebooks share: the parameters cell's logic, training with a live plot, checks of finished runs."""

from __future__ import annotations

import atexit
import math
import os
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from lambert_tutorial.agents import MODEL_NAMES, MODELS
from lambert_tutorial.config import preset_config
from lambert_tutorial.envs import task_name
from lambert_tutorial.runs.directory import RunDir
from lambert_tutorial.runs.train import train

REPO = Path(__file__).resolve().parents[1]  # the repository root of a source checkout
SHIPPED = REPO / "results" / "small"  # the runs this project trained and ships
OWN_RUNS = REPO / "runs" / "small"  # where TRAIN = True trains (resumes) the small preset


@dataclass
class Parameters:
    """A notebook's mode: which preset and seeds, where the runs are, and whether the notebook trains them."""

    quick: bool  # LAMBERT_QUICK=1: tiny runs, what the tests execute
    trains: bool  # the notebook trains (or resumes) its runs; otherwise it reads them
    preset: str
    seeds: list[int]
    runs: Path

    def describe(self) -> str:
        if self.quick:
            return ("quick mode: the quick preset (2 tiny updates per run: the machinery, not learning), "
                    "trained in a fresh temporary directory (P.runs), removed when the kernel exits")
        verb = "training (or resuming)" if self.trains else "reading the shipped runs"
        return f"{verb}: preset {self.preset!r}, seeds {self.seeds}, runs under {self.where}"

    @property
    def where(self) -> Path:
        """The runs' directory as the README names it: relative to the repository when inside it."""
        return self.runs.relative_to(REPO) if self.runs.is_relative_to(REPO) else self.runs

    def require(self, *settings: str, models=MODEL_NAMES) -> None:
        """When reading the shipped runs: every run of `settings` must be there and finished, or FileNotFoundError
        says which are missing and what to do (the sweep ships its runs one by one)."""
        if self.trains:
            return
        for setting in settings:
            missing = [f"{model}/seed{seed}" for model in models for seed in self.seeds
                       if finished_run(self.runs, setting, model, seed) is None]
            if missing:
                done = len(models) * len(self.seeds) - len(missing)
                raise FileNotFoundError(
                    f"{done} of {len(models) * len(self.seeds)} shipped {setting} runs are finished under "
                    f"{self.where / setting} (not yet: {', '.join(missing)}); set TRAIN = True to train them "
                    "yourself (hours on 2 cores), or LAMBERT_QUICK=1 for the quick form")


def _temporary_directory(prefix: str) -> Path:
    """A fresh directory, removed when the kernel exits."""
    runs = Path(tempfile.mkdtemp(prefix=prefix))
    atexit.register(shutil.rmtree, runs, ignore_errors=True)
    return runs


def parameters(train_yourself: bool = False, needs: tuple[str, ...] = ()) -> Parameters:
    """Quick mode (LAMBERT_QUICK=1): a fresh temporary directory, never results/ or runs/. Otherwise the shipped
    results/small, read only (its runs of the settings in `needs` finished: Parameters.require), or with
    `train_yourself` the small preset trained under runs/small."""
    if os.environ.get("LAMBERT_QUICK", "0") == "1":
        runs = _temporary_directory("lambert-quick-")
        return Parameters(quick=True, trains=True, preset="quick", seeds=[0], runs=runs)
    if train_yourself:
        return Parameters(quick=False, trains=True, preset="small", seeds=[0, 1, 2], runs=OWN_RUNS)
    if not any(SHIPPED.glob("*/*/seed*/log.csv")):
        raise FileNotFoundError(f"no shipped runs under {SHIPPED}; set TRAIN = True to train them yourself "
                                "(hours on 2 cores), or LAMBERT_QUICK=1 for the quick form")
    shipped = Parameters(quick=False, trains=False, preset="small", seeds=[0, 1, 2], runs=SHIPPED)
    shipped.require(*needs)
    return shipped


def always_trains(params: Parameters, preset: str) -> Parameters:
    """For a run small enough to train in every mode: `preset` (the quick preset in quick mode), seed 0, in a fresh
    temporary directory, never results/ or runs/."""
    return Parameters(quick=params.quick, trains=True, preset="quick" if params.quick else preset, seeds=[0],
                      runs=_temporary_directory("lambert-live-"))


def train_live(params: Parameters, setting: str, models=MODEL_NAMES, env: str | None = None, steps: int | None = None,
               target: float | None = None):
    """Train (or resume, or skip if finished) each run, redrawing one return curve per run after every update.

    `env` and `steps` replace the setting's tasks and the preset's env steps (as `train --env` and `--steps` do);
    `target` draws a return level to reach, dashed. The final title gives the wall time of the whole call.
    """
    from IPython.display import display
    from matplotlib.figure import Figure
    from matplotlib.ticker import FuncFormatter

    from lambert_tutorial.figures.plots import below, thousands

    fig = Figure(figsize=(7, 3.8), layout="constrained")
    ax = fig.add_subplot()
    title = f"{setting}, {task_name(env)}" if env else setting
    ax.set(xlabel="env steps", ylabel="mean return", ylim=(0, 1), title=f"{title}: live")
    ax.xaxis.set_major_formatter(FuncFormatter(thousands))
    if target is not None:
        ax.axhline(target, color="0.4", linestyle="--", linewidth=1, label=f"target {target:g}")
    handle = display(fig, display_id=True)  # None outside IPython: a script just trains
    show = handle.update if handle is not None else lambda fig: None
    start = time.perf_counter()
    for model in models:
        for seed in params.seeds:
            line, = ax.plot([], [], color=MODELS[model].color, label=f"{MODELS[model].label}, seed {seed}")
            xs, ys = [], []

            def redraw(row, line=line, xs=xs, ys=ys):
                if "return_mean" in row:
                    xs.append(row["step"])
                    ys.append(row["return_mean"])
                    line.set_data(xs, ys)
                    ax.relim()
                    ax.autoscale_view(scalex=True, scaley=False)
                    show(fig)

            cfg = preset_config(params.preset, setting, model, seed)
            if env is not None:
                setattr(cfg.envs, setting, (env,))
            if steps is not None:
                cfg.total_steps = steps
            train(cfg, params.runs, progress=False, on_update=redraw)
    ax.set_title(f"{title}: done in {time.perf_counter() - start:.0f} s")
    below(ax)
    show(fig)
    return fig


def runs_are_complete(params: Parameters, setting: str, models=MODEL_NAMES) -> bool:
    """Every run is finished, logged each update exactly once, and its returns are MiniGrid rewards."""
    for model in models:
        for seed in params.seeds:
            cfg = preset_config(params.preset, setting, model, seed)
            rows = RunDir.of(params.runs, setting, model, seed).log_rows()
            updates = math.ceil(cfg.total_steps / cfg.steps_per_update)
            assert [int(r["update"]) for r in rows] == list(range(1, updates + 1)), (model, seed)
            assert all(0.0 <= float(r["return_mean"]) <= 1.0 for r in rows if r["return_mean"])
    return True


def finished_run(runs: Path, setting: str, model: str, seed: int = 0) -> RunDir | None:
    """The run's directory if it has trained to its end (as its checkpoint or shipped weights record), else None."""
    run = RunDir.of(runs, setting, model, seed)
    return run if run.is_finished() else None
