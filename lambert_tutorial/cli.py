"""The `lambert-tutorial` command line: train, reproduce, evaluate, figures, demo."""

from __future__ import annotations

import argparse
import os
import shlex
import sys
from pathlib import Path

import torch

from lambert_tutorial import __version__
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
    run = train(cfg, args.out, command=args.command_line)
    print(f"run directory: {run}\nnext: lambert-tutorial evaluate --run {run} --episodes {EVAL_EPISODES}\n"
          f"      lambert-tutorial figures --runs {args.out} --out {Path(args.out) / 'figures'}")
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
    word = result["color_word"]
    layers = ", ".join(f"{w:.2f}" for w in word["cls_attention_by_layer"]) or "-"
    print(f"the color word: swapped for another, pi(.|o) changes by {word['policy_tv']:.3f} (total variation); "
          f"[CLS] attention on it per layer: {layers}")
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
    p.add_argument("--device", default="auto", choices=["auto", "cpu", "cuda"], help="where to run")


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Defaults shown after each option's help (not for required ones); the description and example as written."""

    def _get_help_string(self, action):
        if action.default in (None, False, []) or action.required:
            return action.help
        return super()._get_help_string(action)


def command(commands, name: str, summary: str, example: str, func) -> argparse.ArgumentParser:
    """A subcommand whose --help has a description, an example and the defaults."""
    p = commands.add_parser(name, help=summary, description=summary[0].upper() + summary[1:] + ".",
                            epilog=f"example:\n  {example}", formatter_class=HelpFormatter)
    p.set_defaults(func=func)
    return p


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="lambert-tutorial", description="lamBERT (Miyazawa et al., 2020) rebuilt from scratch.",
                    epilog="start with: lambert-tutorial demo; then lambert-tutorial COMMAND --help")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    commands = parser.add_subparsers(dest="command", parser_class=Parser, metavar="COMMAND")

    p = command(commands, "train", "train one setting x model x seed (re-running the same command resumes)",
                "lambert-tutorial train --setting multitask --model lambert --seed 0 --preset small --out runs", cmd_train)
    p.add_argument("--setting", required=True, choices=SETTINGS, help="the paper's three settings (sec. 4.1.2)")
    p.add_argument("--model", required=True, choices=MODELS, help="the paper's three models (Fig. 3)")
    p.add_argument("--seed", type=int, default=0, help="python, numpy, torch and mask RNGs; env i gets seed + i")
    p.add_argument("--preset", default="small", choices=list(PRESETS), help="sizes and budgets (config.py)")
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

    p = command(commands, "reproduce", "every setting x model x seed of a preset (multitask first), then the figures",
                "lambert-tutorial reproduce --preset quick --out runs/quick", cmd_reproduce)
    p.add_argument("--preset", default="small", choices=list(PRESETS), help="sizes and budgets (config.py)")
    p.add_argument("--out", type=writable_dir, required=True, help="writes OUT/<setting>/<model>/seed<S>/")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="seeds of every setting and model")
    p.add_argument("--episodes", type=positive_int,
                   help=f"evaluation episodes per run and mission kind; default {EVAL_EPISODES}, quick preset "
                        f"{QUICK_EVAL_EPISODES}")
    p.add_argument("--jobs", type=positive_int,
                   help="runs trained at once, the threads divided between them; default: one per core")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                   help="set a config field of every run, as for train")
    p.add_argument("--final-weights-only", action="store_true",
                   help="replace each finished run's checkpoint.pt by weights.pt, its final weights (as results/ "
                        "ships runs; such a run can no longer be lengthened)")
    add_common(p)

    p = command(commands, "evaluate", "reward per verb phrase of a run, and under counterfactual missions "
                "(RUN/per_mission.json)", "lambert-tutorial evaluate --run runs/multitask/lambert/seed0 --episodes 1000",
                cmd_evaluate)
    p.add_argument("--run", type=existing_dir, required=True, help="a run directory (holding checkpoint.pt or weights.pt)")
    p.add_argument("--episodes", type=positive_int, default=EVAL_EPISODES, help="episodes per mission kind")
    add_common(p)

    p = command(commands, "figures", "the paper's figures (reward curves, reward per instruction, attention) from runs",
                "lambert-tutorial figures --runs runs --out runs/figures", cmd_figures)
    p.add_argument("--runs", type=existing_dir, required=True, help="the --out of train / reproduce")
    p.add_argument("--out", type=writable_dir, required=True, help="directory for the figures")

    p = command(commands, "summarize", "a run's smoothed return curve and when it first reaches a level",
                "lambert-tutorial summarize --run runs/scratch/cnn-gru/seed0 --level 0.8", cmd_summarize)
    p.add_argument("--run", type=existing_dir, required=True, help="a run directory (holding log.csv)")
    p.add_argument("--level", type=float, default=0.8, help="return level to report")
    p.add_argument("--window", type=positive_int, default=5, help="updates averaged")

    p = command(commands, "compare", "a markdown table of the runs under a directory: what each changes, its return "
                "under true and counterfactual missions", "lambert-tutorial compare --runs results/ablations", cmd_compare)
    p.add_argument("--runs", type=existing_dir, required=True, help="a directory holding run directories")
    p.add_argument("--baseline", type=existing_dir, help="the run the others are compared to; default: the first")
    p.add_argument("--last", type=positive_int, default=3, help="updates averaged for the return")

    p = command(commands, "bench", "throughput: update, inference, training, jobs; side by side with torch-ac",
                "lambert-tutorial bench --preset small --updates 2 --repeats 5 --rounds 3", cmd_bench)
    p.add_argument("--out", type=Path, default=Path("bench.json"), help="where to write the figures (JSON)")
    p.add_argument("--preset", default="small", choices=list(PRESETS), help="sizes for (a)-(c)")
    p.add_argument("--updates", type=positive_int, default=2, help="updates timed per training measurement")
    p.add_argument("--repeats", type=positive_int, default=5, help="repeats of the update/inference timings")
    p.add_argument("--rounds", type=positive_int, default=3, help="A/B rounds against torch-ac")
    p.add_argument("--only", nargs="+", choices=STAGES, default=list(STAGES), metavar="STAGE",
                   help=f"run only these stages ({', '.join(STAGES)}); 'jobs' times 1 training run "
                        "with every thread against one run per thread at once")
    add_common(p)

    p = command(commands, "demo", "tokenize a real MiniGrid observation and run the three agents on it (seconds)",
                "lambert-tutorial demo --env MiniGrid-GoToDoor-5x5-v0", cmd_demo)
    p.add_argument("--env", default=GOTO_OBJECT, choices=[GOTO_OBJECT, GOTO_DOOR, FETCH], help="gymnasium id")
    p.add_argument("--seed", type=int, default=0, help="environment and weight seed")
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:  # no command: say what there is
        parser.print_help()
        return 2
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
