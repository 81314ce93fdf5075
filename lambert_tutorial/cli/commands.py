"""What each `lambert-tutorial` subcommand does, given its parsed arguments; the parser is in parser.py."""

from __future__ import annotations

import argparse
import json
import math
import shutil
import textwrap
from pathlib import Path

import torch

from lambert_tutorial.agents import MODELS, count_parameters, make_agent
from lambert_tutorial.config import ModelConfig, apply_override, preset_config
from lambert_tutorial.envs import ACTION_NAMES, make_vector_env
from lambert_tutorial.runs.tensorboard_log import require_tensorboard
from lambert_tutorial.runtime import resolve_device, seed_everything
from lambert_tutorial.tokenizer import N_CELLS, Tokenizer

EVAL_EPISODES = 1000  # per run and mission kind: the standard error of a mean return is then about 0.015
QUICK_EVAL_EPISODES = 16  # the quick preset shows the pipeline, not numbers


def cmd_train(args: argparse.Namespace) -> int:
    from lambert_tutorial.runs.train import train

    cfg = preset_config(args.preset, args.setting, args.model, args.seed)
    if args.steps is not None:
        cfg.total_steps = args.steps
    if args.env is not None:
        setattr(cfg.envs, args.setting, (args.env,))
    cfg.device = args.device
    cfg.rollout.env_processes, cfg.precision = args.env_processes, args.precision
    for assignment in args.set:
        apply_override(cfg, assignment)
    if cfg.total_steps % cfg.steps_per_update:  # PPO trains whole updates: say what it will do instead
        updates = -(-cfg.total_steps // cfg.steps_per_update)
        print(f"{cfg.total_steps:,} env steps are not a whole number of updates of {cfg.steps_per_update:,}: "
              f"training {updates * cfg.steps_per_update:,} ({updates} updates)")
    run = train(cfg, args.out, command=args.command_line, tensorboard=args.tensorboard)
    print(f"run directory: {run}\nnext: lambert-tutorial evaluate --run {run} --episodes {EVAL_EPISODES}\n"
          f"      lambert-tutorial figures --runs {args.out} --out {Path(args.out) / 'figures'}")
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    from lambert_tutorial.figures.paper import make_figures
    from lambert_tutorial.runs.sweep import JobOptions, default_jobs, sweep

    episodes = args.episodes if args.episodes is not None else \
        QUICK_EVAL_EPISODES if args.preset == "quick" else EVAL_EPISODES
    options = JobOptions(episodes=episodes, device=args.device, overrides=tuple(args.set), command=args.command_line,
                         weights_only=args.final_weights_only, tensorboard=args.tensorboard)
    if args.tensorboard:  # before any run starts
        require_tensorboard()
    if args.ray is not None:
        from lambert_tutorial.runs.ray_sweep import ray_sweep

        if args.jobs is not None:
            raise ValueError("--jobs is for the sweep on this machine; on Ray, --ray-cpus sets each run's share")
        ray_sweep(args.preset, args.out, address=args.ray, seeds=args.seeds, models=args.models,
                  settings=args.settings, cpus=args.ray_cpus, gpus=args.ray_gpus, options=options)
    else:
        sweep(args.preset, args.out, seeds=args.seeds, models=args.models, settings=args.settings,
              jobs=args.jobs or default_jobs(), options=options)
    for path in make_figures(args.out, args.out / "figures"):
        print(f"wrote {path}")
    return 0


def cmd_health(args: argparse.Namespace) -> int:
    from lambert_tutorial.evaluate import health_on_a_rollout
    from lambert_tutorial.health import HEALTH_COLUMNS
    from lambert_tutorial.runs.directory import RunDir

    device = resolve_device(args.device)
    print("| run | " + " | ".join(HEALTH_COLUMNS) + " | collapsed |")
    print("|---" * (len(HEALTH_COLUMNS) + 2) + "|")
    from tqdm.auto import tqdm

    for run in tqdm(args.run, desc="health", unit="run", leave=False):  # a rollout of each: seconds per run
        cfg, agent, tokenizer = RunDir(run).load_agent(device)
        with torch.no_grad():
            health = health_on_a_rollout(cfg, agent, tokenizer, device)
        cells = [f"{health[k]:.2g}" if k in health else "—" for k in HEALTH_COLUMNS] + ["**yes**" if health["collapsed"] else "no"]
        print(f"| {run} | " + " | ".join(cells) + " |")
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    from lambert_tutorial.runs.directory import RunDir
    from lambert_tutorial.runs.evaluation import evaluate

    result = evaluate(args.run, args.episodes, args.device, out=args.out, force=args.force, progress=True)
    print(f"{'':>20}  return [95% interval]  counterfactual  gap (the reading) [95% interval]")
    for level in ("per_phrase", "per_task"):
        for name, stats in result[level].items():
            (low, high), (gap_low, gap_high) = stats["interval"], stats["gap_interval"]
            print(f"{name!r:>20}: {stats['mean']:6.3f} [{low:.3f}, {high:.3f}]  {stats['counterfactual']:14.3f}  "
                  f"{stats['gap']:+.3f} [{gap_low:+.3f}, {gap_high:+.3f}]   over {stats['episodes']} episodes")
    word = result["color_word"]
    layers = ", ".join(f"{w:.2f}" for w in word["cls_attention_by_layer"]) or "-"
    print(f"the color word: swapped for another, pi(.|o) changes by {word['policy_tv']:.3f} (total variation); "
          f"[CLS] attention on it per layer: {layers}")
    if "mask_head" in word:
        print("masked, the mask head recovers it (accuracy; a reader blind to the named kind):",
              ", ".join(f"{where.replace('_', ' ')} {r['accuracy']:.2f} ({r['kind_blind']:.2f}) of {r['observations']}"
                        for where, r in word["mask_head"].items()))
    print(f"wrote {args.out or RunDir(args.run).per_mission_file} ({result['episodes']:,} episodes)")
    return 0


def cmd_visualize(args: argparse.Namespace) -> int:
    from lambert_tutorial.figures.gif import visualize

    played = visualize(args.run, args.gif, env_id=args.env, episodes=args.episodes, seed=args.seed,
                       deterministic=not args.sample, attention=args.attention, fps=args.fps, max_steps=args.max_steps)
    for episode in played:
        print(f"seed {episode.seed}: {episode.mission!r}, {episode.steps} steps, reward {episode.reward:.2f}")
    print(f"wrote {args.gif} ({'sampled' if args.sample else 'most likely'} actions)")
    return 0


def cmd_figures(args: argparse.Namespace) -> int:
    from lambert_tutorial.analysis.curves import unfinished_runs
    from lambert_tutorial.figures.paper import make_figures

    for path in make_figures(args.runs, args.out, include_unfinished=args.include_unfinished):
        print(f"wrote {path}")
    unfinished = [] if args.include_unfinished else unfinished_runs(args.runs)
    if unfinished:
        names = ", ".join(str(run.path.relative_to(args.runs)) for run in unfinished)
        print(f"left out {len(unfinished)} unfinished run(s) from the curves: {names} (--include-unfinished draws them)")
    return 0


def cmd_summarize(args: argparse.Namespace) -> int:
    import numpy as np

    from lambert_tutorial.analysis.curves import first_step_reaching, smoothed_curve

    steps, smooth = smoothed_curve(args.run, args.window)
    if len(steps) == 0:
        print(f"{args.run}: no update has finished an episode yet")
        return 0
    print(f"{args.run}: mean return over the last {args.window} updates")
    for i in np.unique(np.linspace(0, len(steps) - 1, min(10, len(steps))).astype(int)):
        print(f"  step {steps[i]:>10,.0f}: {smooth[i]:.3f}")
    first = first_step_reaching(args.run, args.level, args.window)
    print(f"  first reaches {args.level}: " + (f"step {first:,.0f}" if first is not None else "not yet"))
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    from lambert_tutorial.analysis.compare import compare_table

    print("\n".join(compare_table(args.runs, args.baseline, args.last)))
    return 0


FORMATS = ("markdown", "text", "json")


def _wrapped(label: str, text: str, width: int) -> str:
    return textwrap.fill(text, width, initial_indent=f"  {label}: ", subsequent_indent=" " * (len(label) + 4))


def cmd_claims(args: argparse.Namespace) -> int:
    from lambert_tutorial.analysis.claims import all_claims, table_of, verdicts_beside

    claims = all_claims(args.runs, progress=True)
    before = all_claims(args.beside, progress=True) if args.beside is not None else None
    if args.format == "json":
        as_dict = lambda c: {"key": c.key, "claim": c.claim, "ours": c.ours, "verdict": c.verdict,
                             "verdict_text": c.verdict_text, "interim": c.interim, "rule": c.rule,
                             "detectable": None if math.isnan(c.detectable) else c.detectable}
        found = {"runs": str(args.runs), "claims": [as_dict(c) for c in claims]}
        if before is not None:
            found |= {"beside": str(args.beside), "beside_claims": [as_dict(c) for c in before]}
        print(json.dumps(found, indent=1, ensure_ascii=False))
        return 0
    if args.format == "text":
        width = shutil.get_terminal_size().columns
        for c in claims:
            was = {b.key: b.verdict_text for b in before or []}.get(c.key)
            print(textwrap.fill(c.claim, width) + "\n" + _wrapped("verdict", c.verdict_text + (
                f" (on {args.beside}: {was})" if was else ""), width) + "\n" + _wrapped("ours", c.ours, width) + "\n"
                  + _wrapped("rule", c.rule, width) + "\n")
        return 0
    print("\n".join(table_of(claims)))
    if before is not None:
        names = (str(args.beside), str(args.runs))
        print("\n" + "\n".join(verdicts_beside(claims, before, names)))
    return 0


def cmd_robustness(args: argparse.Namespace) -> int:
    from lambert_tutorial.analysis.robustness import failure_table, health_table, outcomes

    groups = {str(root): outcomes(root, args.setting) for root in args.runs}
    print("\n".join(failure_table(groups, args.count)))
    print("\nat the end, inside the network (described, not part of the rule):")
    print("\n".join(health_table(groups)))
    return 0


def cmd_decisive(args: argparse.Namespace) -> int:
    from lambert_tutorial.analysis.decisive import endpoints, interim_note, pilot_levels, pilot_pick, reference, report
    from lambert_tutorial.analysis.robustness import failure_table, outcomes

    levels = pilot_levels(args.runs)
    if levels is None:
        print("pilot: pair 0 has not logged past 800k steps yet")
    else:
        shown = ", ".join(f"{MODELS[m].label} {v:.3f}" for m, v in levels.items())
        print(f"pilot (pair 0, mean return over 600–800k steps): {shown} -> tasks {pilot_pick(levels)!r}")
    found = endpoints(args.runs)
    print("\n".join(report(found)))
    if note := interim_note(found):
        print(f"\n{note}")
    if beside := reference(args.runs):
        print("\nbeside the test, each model over its own seeds (CNN+GRU the design's reference):")
        print("\n".join(beside))
    health = outcomes(args.runs, "multitask")
    if any(health.values()):
        print("\nhealth of the finished multitask runs (collapsed, or not reading a task at the end):")
        print("\n".join(failure_table({str(args.runs): health})))
    return 0


def _cells(line: str) -> list[str]:
    return [cell.strip() for cell in line.strip().strip("|").split("|")]


def cmd_tables(args: argparse.Namespace) -> int:
    from lambert_tutorial.analysis.tables import result_tables

    tables = result_tables(args.runs)
    if args.format == "json":  # each table as its header's columns, one dict per row
        print(json.dumps({name: [dict(zip(_cells(lines[0]), _cells(row))) for row in lines[2:]]
                          for name, lines in tables.items()}, indent=1, ensure_ascii=False))
        return 0
    if not tables:
        print(f"{args.runs}: no finished, evaluated run of a sweep's settings yet")
    if args.format == "text":
        for name, lines in tables.items():
            rows = [_cells(line) for i, line in enumerate(lines) if i != 1]  # no |---| line
            widths = [max(len(r[k]) for r in rows if k < len(r)) for k in range(len(rows[0]))]
            print(name + "\n" + "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows)
                  + "\n")
        return 0
    print("\n\n".join(f"<!-- table {name} -->\n" + "\n".join(lines) for name, lines in tables.items()))
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from lambert_tutorial.bench.stages import run_bench

    run_bench(args.out, args.device, args.preset, args.updates, args.repeats, args.rounds, only=tuple(args.only),
              subnormals_run=args.subnormals_run)
    print(f"wrote {args.out}")
    return 0


def cmd_tune(args: argparse.Namespace) -> int:
    from lambert_tutorial.runs.sweep import default_jobs
    from lambert_tutorial.runs.tuning import report, tune

    if not args.report_only:
        tune(args.out, models=tuple(args.models), jobs=args.jobs or default_jobs(), command=args.command_line)
    for line in report(args.out, tuple(args.models)):
        print(line)
    return 0


SHIPPED_SWEEP = Path(__file__).resolve().parents[2] / "results" / "small"
DEMO_RUN = SHIPPED_SWEEP / "multitask" / "lambert" / "seed0"


def _policy_line(agent, tokens) -> str:
    """pi(.|o) by action name, most likely first, and V(o)."""
    out = agent(tokens)
    probs = out.logits.softmax(-1)[0].tolist()
    ranked = sorted(zip(ACTION_NAMES, probs), key=lambda a: -a[1])
    return "pi(.|o): " + ", ".join(f"{name} {p:.2f}" for name, p in ranked) + f"; V(o) = {out.value[0]:.3f}"


def cmd_demo(args: argparse.Namespace) -> int:
    """Tokenize one real observation; run a trained agent on it beside the same network untrained (or, with
    --untrained or no trained run at hand, the three untrained agents)."""
    seed_everything(args.seed)
    envs = make_vector_env([args.env], 1)
    obs = envs.reset(seed=args.seed)
    envs.close()
    tokenizer = Tokenizer()
    tokens = tokenizer.encode(obs["image"], obs["mission"])
    ids = tokens.input_ids[0]
    print(f"env {args.env}, seed {args.seed}, mission: {obs['mission'][0]!r}")
    print(f"{tokenizer.seq_len} tokens, vocabulary of {tokenizer.vocab_size}; the 7x7 view (agent at bottom centre):")
    for channel, start in (("type", 1), ("color", 1 + N_CELLS)):
        cells = [tokenizer.describe(int(i)).split(":")[1] for i in ids[start:start + N_CELLS]]
        print(f"  {channel} tokens:")
        for row in range(7):
            print("   " + " ".join(f"{c:>7}" for c in cells[row * 7:(row + 1) * 7]))
    print("  language part:", " ".join(tokenizer.describe(int(i)) for i in ids[tokenizer.language_start - 1:]))
    from lambert_tutorial.runs.directory import RunDir

    run = RunDir(args.run)
    with torch.no_grad():
        if not args.untrained and run.is_run():
            cfg, trained, _ = run.load_agent()
            torch.manual_seed(cfg.seed)  # the same network as the run started from
            untrained = make_agent(cfg.model, tokenizer).eval()
            where = run.path.relative_to(Path.cwd()) if run.path.is_relative_to(Path.cwd()) else run.path
            print(f"{cfg.model.name}, trained ({where}, {cfg.setting} on {', '.join(cfg.env_ids)}, "
                  f"{cfg.total_steps:,} steps):\n  {_policy_line(trained, tokens)}")
            print(f"the same network untrained:\n  {_policy_line(untrained, tokens)}")
            return 0
        if not args.untrained:
            print(f"(no trained run at {run.path}: the three agents untrained)")
        for name in MODELS:
            agent = make_agent(ModelConfig(name=name), tokenizer).eval()
            print(f"{name:>13}: {count_parameters(agent):,} parameters, untrained; {_policy_line(agent, tokens)}")
    return 0


def cmd_explore(args: argparse.Namespace) -> int:
    """The live explorer alone (no notebook around it), served by Voila on 127.0.0.1 until Ctrl-C."""
    import tempfile

    from lambert_tutorial.figures.explorer_app import require_voila, serve

    require_voila()  # before anything is written
    with tempfile.TemporaryDirectory(prefix="lambert-explore-") as directory:
        return serve(args.runs, args.seed, args.env, args.port, Path(directory))


def cmd_export_explorer(args: argparse.Namespace) -> int:
    """Record the static explorer's scenes with a sweep's multitask lamBERT and w/o ML into its data file."""
    from lambert_tutorial.figures.static_explorer import export

    torch.set_num_threads(1)  # one observation at a time
    path = export(args.runs or SHIPPED_SWEEP, args.out, seed=args.seed)
    print(f"wrote {path} ({path.stat().st_size:,} bytes)")
    return 0
