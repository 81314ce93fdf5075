"""The `lambert-tutorial` command line: train, reproduce, evaluate, figures, demo."""

from __future__ import annotations

import argparse
import os
import shlex
import sys
from pathlib import Path

import torch

from lambert_tutorial.agents import VARIANTS, count_parameters, make_agent
from lambert_tutorial.bench import STAGES
from lambert_tutorial.config import MODELS, PRESETS, SETTINGS, ModelConfig, apply_override, preset_config
from lambert_tutorial.envs import FETCH, GOTO_DOOR, GOTO_OBJECT, make_env, make_vector_env
from lambert_tutorial.runtime import ENV_PROCESS_CHOICES, PRECISIONS, seed_everything
from lambert_tutorial.tokenizer import N_CELLS, Tokenizer


EVAL_EPISODES = 1000  # per run and mission kind: the standard error of a mean return is then about 0.015
QUICK_EVAL_EPISODES = 16  # the quick preset shows the pipeline, not numbers


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit code 2), as a user expects of a bad value."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n")


def positive_int(text: str) -> int:
    value = int(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {value}")
    return value


def existing_dir(text: str) -> Path:
    path = Path(text)
    if not path.is_dir():
        raise argparse.ArgumentTypeError(f"directory {text!r} does not exist")
    return path


def writable_dir(text: str) -> Path:
    """An output directory that exists or can be created: its nearest existing ancestor must be a directory."""
    path = Path(text)
    existing = next(p for p in (path, *path.parents) if p.exists())
    if not existing.is_dir():
        raise argparse.ArgumentTypeError(f"cannot write to {text!r}: {str(existing)!r} is a file, not a directory")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"cannot write to {text!r}: directory {str(existing)!r} is not writable")
    return path


def env_id(text: str) -> str:
    try:
        make_env(text).close()
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None
    return text


def cmd_train(args: argparse.Namespace) -> int:
    from lambert_tutorial.experiments import train

    cfg = preset_config(args.preset, args.setting, args.model, args.seed)
    if args.steps is not None:
        cfg.total_steps = args.steps
    if args.env is not None:
        setattr(cfg.envs, args.setting, (args.env,))
    cfg.device = args.device
    cfg.rollout.env_processes, cfg.precision = args.env_processes, args.precision
    for assignment in args.set:
        apply_override(cfg, assignment)
    train(cfg, args.out, command=args.command_line)
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    from lambert_tutorial.results import make_figures
    from lambert_tutorial.sweep import default_jobs, sweep

    episodes = args.episodes or (QUICK_EVAL_EPISODES if args.preset == "quick" else EVAL_EPISODES)
    sweep(args.preset, args.out, seeds=args.seeds, jobs=args.jobs or default_jobs(), episodes=episodes,
          device=args.device, overrides=tuple(args.set), command=args.command_line,
          weights_only=args.final_weights_only)
    for path in make_figures(args.out, args.out / "figures"):
        print(f"wrote {path}")
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    from lambert_tutorial.evaluate import evaluate

    result = evaluate(args.run, args.episodes, args.device)
    print(f"{'':>20}  return  counterfactual  gap (the reading)")
    for level in ("per_phrase", "per_task"):
        for name, stats in result[level].items():
            print(f"{name!r:>20}: {stats['mean']:6.3f}  {stats['counterfactual']:14.3f}  {stats['gap']:+.3f}"
                  f"   over {stats['episodes']} episodes")
    print(f"wrote {args.run / 'per_mission.json'}")
    return 0


def cmd_figures(args: argparse.Namespace) -> int:
    from lambert_tutorial.results import make_figures

    for path in make_figures(args.runs, args.out):
        print(f"wrote {path}")
    return 0


def cmd_summarize(args: argparse.Namespace) -> int:
    import numpy as np

    from lambert_tutorial.results import first_step_reaching, smoothed_curve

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
    from lambert_tutorial.results import compare_table

    print("\n".join(compare_table(args.runs, args.baseline, args.last)))
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from lambert_tutorial.bench import run_bench

    run_bench(args.out, args.device, args.preset, args.updates, args.repeats, args.rounds, only=tuple(args.only))
    print(f"wrote {args.out}")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    """Tokenize one real observation and run the three (untrained) agents on it."""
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
    with torch.no_grad():
        for name in VARIANTS:
            agent = make_agent(ModelConfig(name=name), tokenizer)
            out = agent(tokens)
            probs = " ".join(f"{p:.2f}" for p in out.logits.softmax(-1)[0].tolist())
            print(f"{name:>13}: {count_parameters(agent):,} parameters, pi(.|o) = [{probs}], V(o) = {out.value[0]:.3f}")
    return 0


def add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--device", default="auto", choices=["auto", "cpu", "cuda"], help="where to run (default: auto)")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="lambert-tutorial", description="lamBERT (Miyazawa et al., 2020) rebuilt from scratch.")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=Parser)

    p = commands.add_parser("train", help="train one setting x model x seed (re-running resumes)")
    p.add_argument("--setting", required=True, choices=SETTINGS)
    p.add_argument("--model", required=True, choices=MODELS)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--preset", default="small", choices=list(PRESETS), help="quick | small | paper | starter")
    p.add_argument("--out", type=writable_dir, required=True, help="writes OUT/<setting>/<model>/seed<S>/")
    p.add_argument("--steps", type=positive_int, help="override the preset's total env steps")
    p.add_argument("--env", type=env_id, help="override the setting's tasks with this one gymnasium id")
    p.add_argument("--env-processes", default="auto", choices=ENV_PROCESS_CHOICES,
                   help="step each env in its own subprocess; auto: with 4+ cores (results are the same)")
    p.add_argument("--precision", default="auto", choices=PRECISIONS,
                   help="forward pass in bf16 autocast or fp32; auto: bf16 for lamBERT on cuda")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                   help="set any config field, e.g. --set ppo.lr=1e-3 --set rollout.n_envs=32 (repeatable)")
    add_common(p)
    p.set_defaults(func=cmd_train)

    p = commands.add_parser("reproduce", help="every setting x model x seed of a preset, then the figures")
    p.add_argument("--preset", default="small", choices=list(PRESETS))
    p.add_argument("--out", type=writable_dir, required=True)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--episodes", type=positive_int,
                   help=f"evaluation episodes per run and mission kind (default: {EVAL_EPISODES}; quick preset "
                        f"{QUICK_EVAL_EPISODES})")
    p.add_argument("--jobs", type=positive_int,
                   help="runs trained at once, the threads divided between them (default: one per core)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                   help="set a config field of every run, as for train")
    p.add_argument("--final-weights-only", action="store_true",
                   help="replace each finished run's checkpoint.pt by weights.pt, its final weights (as results/ "
                        "ships runs; such a run can no longer be lengthened)")
    add_common(p)
    p.set_defaults(func=cmd_reproduce)

    p = commands.add_parser("evaluate", help="reward per verb phrase of a run, and under counterfactual missions, "
                                             "to RUN/per_mission.json")
    p.add_argument("--run", type=existing_dir, required=True, help="a run directory (holding checkpoint.pt)")
    p.add_argument("--episodes", type=positive_int, default=300)
    add_common(p)
    p.set_defaults(func=cmd_evaluate)

    p = commands.add_parser("figures", help="reward_curves.png and reward_per_mission.png from runs")
    p.add_argument("--runs", type=existing_dir, required=True, help="the --out of train / reproduce")
    p.add_argument("--out", type=writable_dir, required=True, help="directory for the figures")
    p.set_defaults(func=cmd_figures)

    p = commands.add_parser("summarize", help="a run's smoothed return curve and when it first reaches a level")
    p.add_argument("--run", type=existing_dir, required=True, help="a run directory (holding log.csv)")
    p.add_argument("--level", type=float, default=0.8, help="return level to report (default 0.8)")
    p.add_argument("--window", type=positive_int, default=5, help="updates averaged (default 5)")
    p.set_defaults(func=cmd_summarize)

    p = commands.add_parser("compare", help="a markdown table of the runs under a directory: what each changes, "
                                            "its return under true and counterfactual missions")
    p.add_argument("--runs", type=existing_dir, required=True, help="a directory holding run directories")
    p.add_argument("--baseline", type=existing_dir, help="the run the others are compared to (default: the first)")
    p.add_argument("--last", type=positive_int, default=3, help="updates averaged for the return (default 3)")
    p.set_defaults(func=cmd_compare)

    p = commands.add_parser("bench", help="throughput: update, inference, training; side by side with torch-ac")
    p.add_argument("--out", type=Path, default=Path("bench.json"), help="where to write the figures (JSON)")
    p.add_argument("--preset", default="small", choices=list(PRESETS), help="sizes for (a)-(c) (default: small)")
    p.add_argument("--updates", type=positive_int, default=2, help="updates timed per training measurement")
    p.add_argument("--repeats", type=positive_int, default=5, help="repeats of the update/inference timings")
    p.add_argument("--rounds", type=positive_int, default=3, help="A/B rounds against torch-ac")
    p.add_argument("--only", nargs="+", choices=STAGES, default=list(STAGES), metavar="STAGE",
                   help=f"run only these stages ({', '.join(STAGES)}; default: all); 'jobs' times 1 training run "
                        "with every thread against one run per thread at once")
    add_common(p)
    p.set_defaults(func=cmd_bench)

    p = commands.add_parser("demo", help="tokenize a real MiniGrid observation and run the three agents on it")
    p.add_argument("--env", default=GOTO_OBJECT, choices=[GOTO_OBJECT, GOTO_DOOR, FETCH], help="gymnasium id")
    p.add_argument("--seed", type=int, default=0, help="environment and weight seed")
    p.set_defaults(func=cmd_demo)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args = build_parser().parse_args(argv)
    args.command_line = " ".join(["lambert-tutorial", *map(shlex.quote, argv)])  # recorded in history.json
    try:
        return args.func(args)
    except (ValueError, OSError, RuntimeError) as e:  # a request that cannot be met: one line, like a bad value
        print(f"lambert-tutorial {args.command}: error: {e}", file=sys.stderr)
        return 2
    except ArithmeticError as e:  # a run that went wrong numerically
        print(f"lambert-tutorial {args.command}: error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
