"""`compare`: a markdown table of every run under a directory, each against a baseline run: what it changes, how
far it got, its returns true and counterfactual, where it trained."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lambert_tutorial.config import to_dict
from lambert_tutorial.runs.directory import RunDir, config_differences, flatten_config, run_dirs

# Fields that say where or how long a run trained, not what it learned with.
NOT_A_SETTING = {"total_steps", "device", "precision", "rollout.env_processes", "seed"}


def run_row(run: RunDir, baseline: dict, last: int = 3, is_baseline: bool = False) -> dict[str, str]:
    """One line of `compare`: what the run changes, how far it got, its returns true and counterfactual."""
    config = to_dict(run.config())
    changes = [f"{k}={flatten_config(config)[k]}" for k in config_differences(baseline, config) if k not in NOT_A_SETTING]
    rows = run.log_rows()
    mean_of = lambda column, rows: np.mean([float(r[column]) for r in rows if r.get(column) not in ("", None)])
    tasks = [c.split("/", 1)[1] for c in rows[0] if c.startswith("return_mean/")] if rows else []
    probes = [r for r in rows if any(r.get(f"eval_return/{t}") for t in tasks)][-2:]
    label = lambda task: f"{task.split('-')[0]} " if len(tasks) > 1 else ""
    probe = ", ".join(f"{label(t)}{mean_of(f'eval_return/{t}', probes):.2f}/{mean_of(f'cf_return/{t}', probes):.2f}"
                      for t in tasks) if probes else "-"
    evaluated = "-"
    if (per_mission := run.per_mission()) is not None:
        evaluated = ", ".join(f"{label(t)}{v['mean']:.2f}/{v['counterfactual']:.2f} ({v['gap']:+.2f})"
                              for t, v in per_mission["per_task"].items())
    history = run.stretches()
    unchanged = "(baseline)" if is_baseline else f"none (seed {config['seed']})"
    return {"run": str(run.path), "changes": ", ".join(changes) or unchanged,
            "steps": f"{int(rows[-1]['step']):,}" if rows else "0",
            "return": f"{mean_of('return_mean', rows[-last:]):.2f}" if rows else "-",
            "probe": probe, "evaluate": evaluated,
            "wall_h": f"{float(rows[-1]['wall_s']) / 3600:.2f}" if rows else "-",
            "cpu": ", ".join(sorted({f"{h['processor']} ({h['threads']} thr)" for h in history})) or "not recorded"}


def compare_table(root: Path, baseline: Path | None = None, last: int = 3) -> list[str]:
    """A markdown table of every run under `root`, each against `baseline` (default: the first run)."""
    runs = run_dirs(root)
    if not runs:
        raise FileNotFoundError(f"no run directories (config.json + log.csv) under {root}")
    reference_run = RunDir(baseline or runs[0])
    reference = to_dict(reference_run.config())
    header = {"run": "run", "changes": "changes", "steps": "env steps", "return": f"return (last {last} updates)",
              "probe": "probe: true/counterfactual", "evaluate": "evaluate: true/counterfactual (gap)",
              "wall_h": "wall h", "cpu": "CPU (torch threads)"}
    lines = ["| " + " | ".join(header.values()) + " |", "|" + "---|" * len(header)]
    for run in runs:
        row = run_row(run, reference, last, is_baseline=run.path.resolve() == reference_run.path.resolve())
        lines.append("| " + " | ".join(row[k] for k in header) + " |")
    return lines
