"""What the notebooks share: the parameters cell's logic, training with a live plot, checks of finished runs."""

from __future__ import annotations

import atexit
import hashlib
import math
import os
import shutil
import tempfile
import time
from collections.abc import Sequence
from concurrent.futures import wait
from dataclasses import dataclass
from pathlib import Path

from lambert_tutorial.agents import MODEL_NAMES, MODELS
from lambert_tutorial.analysis.curves import gap_curve
from lambert_tutorial.config import ExperimentConfig, preset_config, to_dict
from lambert_tutorial.envs import task_name
from lambert_tutorial.figures.plots import below
from lambert_tutorial.runs.directory import RunDir, config_differences
from lambert_tutorial.runs.sweep import Job, job_config
from lambert_tutorial.runs.train import check_config, train
from lambert_tutorial.runs.workers import worker_pool
from lambert_tutorial.tokenizer import Tokenizer

REPO = Path(__file__).resolve().parents[1]  # the repository root of a source checkout
SHIPPED = REPO / "results" / "small"  # the runs this project trained and ships
FIRST_SWEEP = REPO / "results" / "first-sweep"  # its first sweep, at the values tuned on lamBERT alone (docs/first-sweep.md)
OWN_RUNS = REPO / "runs" / "small"  # where TRAIN = True trains (resumes) the small preset
ROBUSTNESS = REPO / "results" / "robustness"  # lamBERT and w/o ML failing as lr rises (docs/robustness.md)


# What a run writes while it trains, and nothing a notebook reads: left out of the fingerprint
NOT_READ = (RunDir.CHECKPOINT, RunDir.LOCK, RunDir.HOLDER)
FIGURES = "figures"  # results/<sweep>/figures: drawn for the docs from the runs, read by no notebook


def _logged_to_its_end(run: RunDir) -> bool:
    """A run whose log reached its budget (read from log.csv and config.json alone, not its checkpoint)."""
    rows = run.log_rows()
    return bool(rows) and int(float(rows[-1]["step"])) >= run.config().total_steps


def results_fingerprint(directories: Sequence[Path]) -> str:
    """A short hash of every file under `directories` that a notebook may read (paths and contents): a notebook
    prints it beside its outputs, and tests/test_notebooks_current.py recomputes it, so that outputs computed from
    other runs than the shipped ones fail the suite. Left out: what a training run writes and no notebook reads
    (its checkpoint, lock, temporary files), and every file of a run still training (its log grows every update;
    a notebook reads a run once it has finished); the figures `lambert-tutorial figures` draws for the docs (no
    notebook reads them: each draws its own)."""
    finished: dict[Path, bool] = {}

    def read(path: Path) -> bool:
        if path.name in NOT_READ or path.name.startswith(".") or FIGURES in path.relative_to(REPO).parts:
            return False
        run = next((d for d in path.parents if (d / RunDir.CONFIG).exists() and (d / RunDir.LOG).exists()), None)
        if run is None:
            return True
        if run not in finished:
            finished[run] = _logged_to_its_end(RunDir(run))
        return finished[run]

    digest = hashlib.sha256()
    for directory in directories:
        for path in sorted(p for p in Path(directory).rglob("*") if p.is_file() and read(p)):
            digest.update(path.relative_to(REPO).as_posix().encode() + b"\0" + hashlib.sha256(path.read_bytes()).digest())
    return digest.hexdigest()[:16]


@dataclass
class Parameters:
    """A notebook's mode: which preset and seeds, where the runs are, and whether the notebook trains them."""

    quick: bool  # LAMBERT_QUICK=1: tiny runs, what the tests execute
    trains: bool  # the notebook trains (or resumes) its runs; otherwise it reads them
    preset: str
    seeds: list[int]
    runs: Path
    also_reads: tuple[Path, ...] = ()  # other directories of results/ the notebook reads in its default mode

    def describe(self) -> str:
        if self.quick:
            return ("quick mode: the quick preset (2 tiny updates per run: the machinery, not learning), "
                    "trained in a fresh temporary directory (P.runs), removed when the kernel exits")
        if self.trains:
            return f"training (or resuming): preset {self.preset!r}, seeds {self.seeds}, runs under {self.where}"
        read = (self.runs, *self.also_reads)
        return (f"reading the shipped runs: preset {self.preset!r}, seeds {self.seeds}, runs under {self.where}\n"
                f"results fingerprint {results_fingerprint(read)} of "
                + ", ".join(d.relative_to(REPO).as_posix() for d in read))

    @property
    def where(self) -> Path:
        """The runs' directory as the docs name it: relative to the repository when inside it."""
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


def parameters(train_yourself: bool = False, needs: tuple[str, ...] = (), also_reads: tuple[str, ...] = ()) -> Parameters:
    """Quick mode (LAMBERT_QUICK=1): a fresh temporary directory, never results/ or runs/. Otherwise the shipped
    results/small, read only (its runs of the settings in `needs` finished: Parameters.require), or with
    `train_yourself` the small preset trained under runs/small. `also_reads`: the other directories of results/
    (e.g. "tuning") the notebook reads in its default mode, for the fingerprint its first output prints."""
    if os.environ.get("LAMBERT_QUICK", "0") == "1":
        runs = _temporary_directory("lambert-quick-")
        return Parameters(quick=True, trains=True, preset="quick", seeds=[0], runs=runs)
    if train_yourself:
        return Parameters(quick=False, trains=True, preset="small", seeds=[0, 1, 2], runs=OWN_RUNS)
    if not any(SHIPPED.glob("*/*/seed*/log.csv")):
        raise FileNotFoundError(f"no shipped runs under {SHIPPED}; set TRAIN = True to train them yourself "
                                "(hours on 2 cores), or LAMBERT_QUICK=1 for the quick form")
    shipped = Parameters(quick=False, trains=False, preset="small", seeds=[0, 1, 2], runs=SHIPPED,
                         also_reads=tuple(REPO / "results" / name for name in also_reads))
    shipped.require(*needs)
    return shipped


def always_trains(params: Parameters, preset: str) -> Parameters:
    """For a run small enough to train in every mode: `preset` (the quick preset in quick mode), seed 0, in a fresh
    temporary directory, never results/ or runs/."""
    return Parameters(quick=params.quick, trains=True, preset="quick" if params.quick else preset, seeds=[0],
                      runs=_temporary_directory("lambert-live-"))


def read_only(runs: Path, preset: str = "small") -> Parameters:
    """The seed-0 runs under `runs`, read and drawn (`train_live` trains nothing for them): a notebook's committed
    live runs."""
    return Parameters(quick=False, trains=False, preset=preset, seeds=[0], runs=runs)


def _live_config(params: Parameters, setting: str, model: str, seed: int, env: str | None, steps: int | None,
                 overrides: Sequence[str]) -> ExperimentConfig:
    """The preset's config of one live run: a sweep job's (the `--set` overrides applied), its task and steps
    replaced."""
    cfg = job_config(params.preset, Job(setting, model, seed), tuple(overrides))
    if env is not None:
        setattr(cfg.envs, setting, (env,))
    if steps is not None:
        cfg.total_steps = steps
    return cfg


def _train_in_worker(cfg: ExperimentConfig, out: Path, threads: int) -> Path:
    """One live run in a worker process, with its share of the cores."""
    import torch

    torch.set_num_threads(threads)
    return train(cfg, out, progress=False)


class LivePlot:
    """One return curve per run and, with `gap_task`, the reading probe's gap on that task (the return under the
    true mission minus under another of the scene) and, with `health`, pi's spread over observations on a log scale
    (a collapse is a spread below `health.COLLAPSE_TOLERANCE`, a dip is not), redrawn from the runs' logs."""

    def __init__(self, runs: dict[str, tuple[RunDir, str]], title: str, target: float | None,
                 gap_task: str | None, health: bool = False):
        from IPython.display import display
        from matplotlib.figure import Figure

        from lambert_tutorial.figures.plots import thousands
        from lambert_tutorial.health import COLLAPSE_TOLERANCE

        self.runs, self.gap_task = runs, gap_task
        self.columns = ["return_mean"] + ["gap"] * bool(gap_task) + ["pi_spread"] * health
        self.fig = Figure(figsize=(4.8 * len(self.columns), 3.8), layout="constrained")  # 3 panels: 14.4 in
        self.axes = self.fig.subplots(1, len(self.columns), squeeze=False, sharex=True)[0]  # one x range
        self.axes[0].set(xlabel="env steps", ylabel="mean return", ylim=(0, 1), title=f"{title}: live")
        if target is not None:
            self.axes[0].axhline(target, color="0.4", linestyle="--", linewidth=1, label=f"target {target:g}")
        for ax, column in zip(self.axes[1:], self.columns[1:]):
            if column == "gap":
                ax.set(xlabel="env steps", ylabel="gap: true - other mission", ylim=(-0.3, 1),
                       title="does it read its mission?")
                ax.axhline(0, color="0.4", linewidth=0.8)
            else:
                ax.set(xlabel="env steps", ylabel="pi spread over observations", yscale="log", ylim=(1e-6, 2),
                       title="collapsed? (pi the same everywhere)")
                ax.axhline(COLLAPSE_TOLERANCE, color="0.4", linestyle=":", linewidth=1,
                           label=f"collapse: below {COLLAPSE_TOLERANCE:g}")
        for ax in self.axes:
            ax.xaxis.set_major_formatter(thousands)
        self.lines = {label: [ax.plot([], [], color=color, label=label)[0] for ax in self.axes]
                      for label, (_, color) in runs.items()}
        handle = display(self.fig, display_id=True)  # None outside IPython: a script just trains
        self.show = handle.update if handle is not None else lambda fig: None

    def refresh(self, _row=None) -> None:
        """Redraw every run from what its log holds now."""
        for label, (run, _) in self.runs.items():
            if not run.log_file.exists():
                continue
            curves = [gap_curve(run.path, self.gap_task) if column == "gap" else run.curve(column)
                      for column in self.columns]
            for line, (steps, values) in zip(self.lines[label], curves):
                line.set_data(steps, values)
        for ax in self.axes:
            ax.relim()
            ax.autoscale_view(scalex=True, scaley=False)
        self.show(self.fig)

    def finish(self, title: str) -> None:
        self.axes[0].set_title(title)
        for ax in self.axes:
            below(ax)
        self.refresh()


def train_live(params: Parameters, setting: str, models=MODEL_NAMES, env: str | None = None, steps: int | None = None,
               target: float | None = None, overrides: Sequence[str] = (), jobs: int = 1, gap: bool = False,
               health: bool = False):
    """Train (or resume, or skip if finished) each run, redrawing one return curve per run after every update; when
    `params` reads runs rather than trains them, draw what their logs hold (each run must be there).

    `env`, `steps` and `overrides` (`section.field=value`) change the preset's tasks, env steps and other values,
    as `train --env`, `--steps` and `--set` do; `target` draws a return level to reach, dashed; `gap` adds a panel
    with the reading probe's gap on the task, `health` one with pi's spread (`LivePlot`). `jobs` > 1 trains that
    many runs at once in worker processes, with 1/jobs of the cores each. The final title gives the wall time of
    the whole call, or the training time the runs' logs record.
    """
    configs = {(model, seed): _live_config(params, setting, model, seed, env, steps, overrides)
               for model in models for seed in params.seeds}
    tokenizer = Tokenizer()
    for cfg in configs.values():
        check_config(cfg, tokenizer)  # a bad value is refused before any run starts
    title = f"{setting}, {task_name(env)}" if env else setting
    gap_task = task_name(next(iter(configs.values())).env_ids[0]) if gap else None
    runs = {(model, seed): RunDir.of(params.runs, setting, model, seed) for model, seed in configs}
    if not params.trains:  # the committed runs must be what training with these values would give
        missing = [str(run.path) for run in runs.values() if not run.log_file.is_file()]
        if missing:
            raise FileNotFoundError(f"no run to draw at {', '.join(missing)}; train it with the live switch on")
        for key, cfg in configs.items():
            if differ := config_differences(runs[key].read_config(), to_dict(cfg)):
                raise ValueError(f"{runs[key].path} was trained with other values: {', '.join(differ)}")
    plot = LivePlot({f"{MODELS[model].label}, seed {seed}": (runs[model, seed], MODELS[model].color)
                     for model, seed in configs}, title, target, gap_task, health)
    if not params.trains:
        seconds = max(float(run.log_rows()[-1]["wall_s"]) for run in runs.values())
        plot.finish(f"{title}: the committed runs (at most {seconds:.0f} s of training each)")
        return plot.fig
    start = time.perf_counter()
    if jobs == 1:
        for cfg in configs.values():
            train(cfg, params.runs, progress=False, on_update=plot.refresh)
    else:
        threads = max(1, (os.cpu_count() or 1) // jobs)
        with worker_pool(jobs, fresh_per_task=False) as pool:
            futures = [pool.submit(_train_in_worker, cfg, params.runs, threads) for cfg in configs.values()]
            while not all(f.done() for f in futures):
                wait(futures, timeout=2.0)
                plot.refresh()
            for future in futures:
                future.result()  # a failed run raises here, once the others have finished
    plot.finish(f"{title}: done in {time.perf_counter() - start:.0f} s")
    return plot.fig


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
