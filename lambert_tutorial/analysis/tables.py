"""The per-seed result tables of docs/results.md, made from a sweep's run files (`lambert-tutorial tables --runs DIR`), so
that no figure in them is copied by hand: `evaluate`'s figures from per_mission.json, curve points and the runs'
health from log.csv, wall times from history.json. Each table is named; docs/results.md holds each under a
`<!-- table NAME -->` line."""

from __future__ import annotations

import math
from pathlib import Path

from lambert_tutorial.agents import MODEL_NAMES, label_of
from lambert_tutorial.analysis.claims import smoothed_at
from lambert_tutorial.analysis.curves import first_step_reaching, seed_dirs
from lambert_tutorial.health import is_collapsed
from lambert_tutorial.intervals import with_interval
from lambert_tutorial.runs.directory import RunDir

LEVEL = 0.8  # "first at": the smoothed return's first step at this level, as `summarize --level 0.8` reads it
EARLY = 0.2  # the scratch table's early point: this share of the budget


def evaluated(root: Path, setting: str) -> dict[str, list[RunDir]]:
    """model -> its finished, evaluated seed directories, in MODEL_NAMES order."""
    found = seed_dirs(root, setting, finished_only=True)
    return {m: runs for m in MODEL_NAMES if (runs := [r for r in found.get(m, []) if r.per_mission_file.exists()])}


def true_false_gap(task: dict) -> str:
    """`evaluate`'s figures on one task: the return under the true mission, under a counterfactual one, the gap;
    the return and the gap with their intervals over the episodes where per_mission.json has them."""
    if "interval" not in task:  # evaluated before evaluate wrote intervals
        return f"{task['mean']:.2f} | {task['counterfactual']:.2f} | {task['gap']:+.2f}"
    return (f"{with_interval(task['mean'], task['interval'])} | {task['counterfactual']:.2f} | "
            f"{with_interval(task['gap'], task['gap_interval'], '+.2f')}")


def number(value: float) -> str:
    return "—" if math.isnan(value) else f"{value:.2f}"  # NaN: no episode had ended by then


def only_task(run: RunDir) -> dict:
    (task,) = run.per_mission()["per_task"].values()
    return task


def wall_time(run: RunDir, stretches: list[dict] | None = None) -> str:
    """The run's wall time over its stretches of training (history.json's, unless given)."""
    seconds = sum(s["wall_s"] for s in (run.stretches() if stretches is None else stretches))
    return f"{seconds / 3600:.2f} h" if seconds >= 1800 else f"{seconds / 60:.1f} min"


def evaluation_table(root: Path, model: str, setting: str = "multitask") -> list[str]:
    """One row per seed of `model`: per task, the return under the true mission, the counterfactual and the gap."""
    runs = evaluated(root, setting).get(model, [])
    if not runs:
        return []
    tasks = [t.split("-")[0] for t in runs[0].per_mission()["per_task"]]
    lines = ["| seed | " + " | ".join(f"{t} | counterfactual | gap" for t in tasks) + " |",
             "|" + "---|" * (1 + 3 * len(tasks))]
    for run in runs:
        per_task = run.per_mission()["per_task"].values()
        lines.append(f"| {run.config().seed} | " + " | ".join(map(true_false_gap, per_task)) + " |")
    return lines


def scratch_table(root: Path) -> list[str]:
    """One row per model and seed from scratch: the smoothed return at EARLY of the budget and at its end, the first
    step at LEVEL, `evaluate`'s figures and the wall time."""
    lines = []
    for model, runs in evaluated(root, "scratch").items():
        for run in runs:
            total = run.config().total_steps
            if not lines:
                lines = [f"| model | seed | at {EARLY * total:,.0f} | at {total:,.0f} | first at {LEVEL} | evaluate | "
                         "counterfactual | gap | wall time |", "|" + "---|" * 9]
            early, end = (number(smoothed_at(run, step)) for step in (EARLY * total, total))
            first = first_step_reaching(run, LEVEL)
            lines.append(f"| {label_of(model)} | {run.config().seed} | {early} | {end} | "
                         f"{'never' if first is None else f'{first:,.0f}'} | {true_false_gap(only_task(run))} | "
                         f"{wall_time(run)} |")
    return lines


def transfer_table(root: Path) -> list[str]:
    """One row per model and seed of transfer: the return of its first update (the multitask model before any
    gradient step on the new task) and of its last, and `evaluate`'s figures."""
    lines = ["| model | seed | first update | last update | evaluate | counterfactual | gap |", "|" + "---|" * 7]
    for model, runs in evaluated(root, "transfer").items():
        for run in runs:
            _, returns = run.curve()  # the updates that finished an episode
            first, last = (number(returns[i] if len(returns) else math.nan) for i in (0, -1))
            lines.append(f"| {label_of(model)} | {run.config().seed} | {first} | {last} | "
                         f"{true_false_gap(only_task(run))} |")
    return lines if len(lines) > 2 else []


def measure(value: float) -> str:
    """A health measure, from a collapse's 1e-7 to a norm of 200; NaN is one the model has not (CNN+GRU's sublayers)."""
    if math.isnan(value):
        return "—"
    if value == 0:
        return "0"
    if abs(value) >= 10:
        return f"{value:.0f}"
    return f"{value:.2f}" if abs(value) >= 0.01 else f"{value:.1e}"


def collapsed_cell(runs: list[RunDir], logs: list[list[dict]]) -> str:
    """"no", or each seed whose log reads as collapsed (health.is_collapsed) at some update, from the first such."""
    first = {run.config().seed: next((i + 1 for i, row in enumerate(rows) if is_collapsed(row)), None)
             for run, rows in zip(runs, logs)}
    hit = [f"seed {seed} from update {update}" for seed, update in first.items() if update is not None]
    return "**yes**: " + ", ".join(hit) if hit else "no"


def health_cells(rows: list[dict]) -> tuple[float, float, float, float]:
    """pi's spread, the mission TV and the kl floor at a log's last update, and its largest sublayer norm."""
    norms = [r["max_sublayer_norm"] for r in rows if not math.isnan(r["max_sublayer_norm"])]
    return rows[-1]["pi_spread"], rows[-1]["mission_tv"], max(norms, default=math.nan), rows[-1]["kl_floor"]


def health_table(root: Path) -> list[str]:
    """One row per setting and model, from the health columns of its seeds' logs: whether a seed collapsed at any
    update, and health_cells per seed ("a / b / c"). Runs logged before the health columns are left out."""
    lines = []
    for setting in ("multitask", "scratch", "transfer"):
        for model, runs in evaluated(root, setting).items():
            logs = [run.log_numbers() for run in runs]
            if not all("pi_spread" in rows[-1] for rows in logs):
                continue
            per_seed = zip(*(health_cells(rows) for rows in logs))
            lines.append(f"| {setting} | {label_of(model)} | {' / '.join(str(r.config().seed) for r in runs)} | "
                         f"{collapsed_cell(runs, logs)} | "
                         + " | ".join(" / ".join(map(measure, values)) for values in per_seed) + " |")
    header = ["| setting | model | seeds | collapsed | pi spread, end | mission TV, end | largest sublayer norm | "
              "kl floor, end |", "|" + "---|" * 8]
    return header + lines if lines else []


def wall_table(root: Path) -> list[str]:
    """One row per setting and model, from its seeds' history.json: each seed's wall time over its stretches of
    training, how many stretches, the processors (and cores) and the torch threads they ran on. Runs without a
    history.json are left out."""
    lines = []
    for setting in ("multitask", "transfer", "scratch"):  # the order the sweep trains them
        for model, runs in evaluated(root, setting).items():
            per_seed = [run.stretches() for run in runs]
            if not all(per_seed):
                continue
            stretches = [s for seed in per_seed for s in seed]
            processors = sorted({f"{s.get('processor') or s['machine']} ({s['cpu_count']} cores)" for s in stretches})
            threads = sorted({s["threads"] for s in stretches})
            cells = (" / ".join(str(r.config().seed) for r in runs), " / ".join(map(wall_time, runs, per_seed)),
                     " / ".join(str(len(seed)) for seed in per_seed), ", ".join(processors),
                     ", ".join(map(str, threads)))
            lines.append(f"| {setting} ({runs[0].config().total_steps:,} steps) | {label_of(model)} | "
                         + " | ".join(cells) + " |")
    header = ["| setting | model | seeds | wall time | stretches | processors | threads |", "|" + "---|" * 7]
    return header + lines if lines else []


def result_tables(root: Path) -> dict[str, list[str]]:
    """Every table, by name; a table whose runs are not finished and evaluated yet is left out."""
    tables = {f"multitask/{m}": evaluation_table(root, m) for m in MODEL_NAMES}
    tables |= {"scratch": scratch_table(root), "transfer": transfer_table(root), "health": health_table(root),
               "wall": wall_table(root)}
    return {name: lines for name, lines in tables.items() if lines}
