"""The `lambert-tutorial` command line: the parser of every subcommand and the entry point."""

from __future__ import annotations

import argparse
import contextlib
import os
import shlex
import sys
from pathlib import Path

from lambert_tutorial import __version__
from lambert_tutorial.agents import MODEL_NAMES
from lambert_tutorial.analysis.robustness import COUNTED
from lambert_tutorial.bench import STAGES
from lambert_tutorial.cli.args import (Parser, add_common, command, env_id, existing_dir, gif_file,
                                       non_negative_float, non_negative_int, positive_int, run_dir, writable_dir)
from lambert_tutorial.cli.commands import (DEMO_RUN, EVAL_EPISODES, FORMATS, QUICK_EVAL_EPISODES, SHIPPED_SWEEP, cmd_bench,
                                           cmd_claims, cmd_compare, cmd_decisive, cmd_demo, cmd_evaluate, cmd_explore, cmd_export_explorer, cmd_robustness, cmd_figures, cmd_health, cmd_reproduce,
                                           cmd_summarize, cmd_tables, cmd_train, cmd_tune,
                                           cmd_visualize)
from lambert_tutorial.config import PRESETS, SETTINGS
from lambert_tutorial.envs import FETCH, GOTO_DOOR, GOTO_OBJECT
from lambert_tutorial.runtime import ENV_PROCESS_CHOICES, PRECISIONS


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="lambert-tutorial", description="lamBERT (Miyazawa et al., 2020) rebuilt from scratch.",
                    epilog="start with: lambert-tutorial demo; then lambert-tutorial COMMAND --help")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    commands = parser.add_subparsers(dest="command", parser_class=Parser, metavar="COMMAND")

    p = command(commands, "train", "train one setting x model x seed (re-running the same command resumes)",
                "lambert-tutorial train --setting multitask --model lambert --seed 0 --preset small --out runs", cmd_train)
    p.add_argument("--setting", required=True, choices=SETTINGS, help="the paper's three settings (sec. 4.1.2)")
    p.add_argument("--model", required=True, choices=MODEL_NAMES, help="the paper's three models (Fig. 3)")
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
    p.add_argument("--tensorboard", action="store_true",
                   help="also write log.csv's scalars to RUN/tensorboard/ (pip install -e '.[tensorboard]')")
    add_common(p)

    p = command(commands, "reproduce", "every setting x model x seed of a preset (multitask first), then the figures",
                "lambert-tutorial reproduce --preset quick --out runs/quick", cmd_reproduce)
    p.add_argument("--preset", default="small", choices=list(PRESETS), help="sizes and budgets (config.py)")
    p.add_argument("--out", type=writable_dir, required=True, help="writes OUT/<setting>/<model>/seed<S>/")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="seeds of every setting and model")
    p.add_argument("--models", nargs="+", choices=MODEL_NAMES, default=list(MODEL_NAMES),
                   help="train these models' runs only (a transfer run needs its multitask run in OUT)")
    p.add_argument("--settings", nargs="+", choices=SETTINGS, default=list(SETTINGS),
                   help="train these settings' runs only (they start in the order multitask, transfer, scratch)")
    p.add_argument("--episodes", type=non_negative_int,
                   help=f"evaluation episodes per run and mission kind (0: no evaluation); default {EVAL_EPISODES}, "
                        f"quick preset {QUICK_EVAL_EPISODES}")
    p.add_argument("--jobs", type=positive_int,
                   help="runs trained at once, the threads divided between them; default: one per core")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                   help="set a config field of every run, as for train")
    p.add_argument("--final-weights-only", action="store_true",
                   help="replace each finished run's checkpoint.pt by weights.pt, its final weights (as results/ "
                        "ships runs; such a run can no longer be lengthened)")
    p.add_argument("--tensorboard", action="store_true",
                   help="also write log.csv's scalars to RUN/tensorboard/ (pip install -e '.[tensorboard]')")
    p.add_argument("--ray", nargs="?", const="local", metavar="ADDRESS",
                   help="run each run as a task on a Ray cluster: its address, or auto for the one `ray start` "
                        "joined on this machine; alone: a Ray on this machine. OUT must be on storage every node sees")
    p.add_argument("--ray-cpus", type=positive_int, default=1, help="with --ray: CPUs (and torch threads) per run")
    p.add_argument("--ray-gpus", type=non_negative_float, default=0.0,
                   help="with --ray: GPUs per run, a fraction to share one (0: the runs train on CPU)")
    add_common(p)

    p = command(commands, "evaluate", "reward per verb phrase of a run, and under counterfactual missions "
                "(RUN/per_mission.json)", "lambert-tutorial evaluate --run runs/multitask/lambert/seed0 --episodes 1000",
                cmd_evaluate)
    p.add_argument("--run", type=run_dir, required=True, help="a run directory (holding checkpoint.pt or weights.pt)")
    p.add_argument("--episodes", type=positive_int, default=EVAL_EPISODES, help="episodes per mission kind")
    p.add_argument("--out", type=Path, help="write the evaluation here instead of RUN/per_mission.json")
    p.add_argument("--force", action="store_true",
                   help="replace RUN/per_mission.json even where it holds more episodes or is a shipped result")
    add_common(p)

    p = command(commands, "visualize", "watch a run's agent play: a GIF of episodes, the mission as title, the "
                "reward at the end", "lambert-tutorial visualize --run runs/multitask/lambert/seed0 --attention "
                "--gif play.gif", cmd_visualize)
    p.add_argument("--run", type=run_dir, required=True, help="a run directory (with checkpoint.pt or weights.pt)")
    p.add_argument("--gif", type=gif_file, required=True, help="the animation to write")
    p.add_argument("--env", type=env_id, help="gymnasium id to play (default: the run's first task)")
    p.add_argument("--episodes", type=positive_int, default=3, help="episodes, one after another")
    p.add_argument("--seed", type=int, default=0, help="episode k is reset with seed + k; also seeds --sample")
    p.add_argument("--sample", action="store_true",
                   help="sample each action from pi(.|o), as in training (default: its most likely action)")
    p.add_argument("--attention", action="store_true",
                   help="beside each picture, the layer-2 [CLS] attention over the agent's view (lamBERT models)")
    p.add_argument("--max-steps", type=positive_int, help="end an episode after this many steps (default: the task's)")
    p.add_argument("--fps", type=positive_int, default=4, help="pictures per second")

    p = command(commands, "figures", "the paper's figures (reward curves, reward per instruction, attention) from runs",
                "lambert-tutorial figures --runs runs --out runs/figures", cmd_figures)
    p.add_argument("--runs", type=existing_dir, required=True, help="the --out of train / reproduce")
    p.add_argument("--out", type=writable_dir, required=True, help="directory for the figures")
    p.add_argument("--include-unfinished", action="store_true",
                   help="draw the curves of runs still training too (default: finished runs only)")

    p = command(commands, "health", "is a run's network still responding to what it sees and is told: the health "
                "measures of its log (health.py) on one rollout of its final model, and whether they read as a collapse",
                "lambert-tutorial health --run results/first-sweep/multitask/lambert-noml/seed0", cmd_health)
    p.add_argument("--run", nargs="+", type=run_dir, required=True, help="run directories (checkpoint or weights)")
    add_common(p)

    p = command(commands, "summarize", "a run's smoothed return curve and when it first reaches a level",
                "lambert-tutorial summarize --run runs/scratch/cnn-gru/seed0 --level 0.8", cmd_summarize)
    p.add_argument("--run", type=run_dir, required=True, help="a run directory (holding log.csv)")
    p.add_argument("--level", type=float, default=0.8, help="return level to report")
    p.add_argument("--window", type=positive_int, default=5, help="updates averaged")

    p = command(commands, "compare", "a markdown table of the runs under a directory: what each changes, its return "
                "under true and counterfactual missions", "lambert-tutorial compare --runs results/ablations", cmd_compare)
    p.add_argument("--runs", type=existing_dir, required=True, help="a directory holding run directories")
    p.add_argument("--baseline", type=existing_dir, help="the run the others are compared to; default: the first")
    p.add_argument("--last", type=positive_int, default=3, help="updates averaged for the return")

    p = command(commands, "claims", "the paper's claims against the runs of a sweep: our numbers (means with 95% t "
                "intervals over seeds, paired where runs share a seed) and a verdict by a stated rule",
                "lambert-tutorial claims --runs results/small --format text", cmd_claims)
    p.add_argument("--runs", type=existing_dir, required=True, help="a sweep's directory (OUT of reproduce)")
    p.add_argument("--beside", type=existing_dir, metavar="DIR", help="another sweep's directory: also print each "
                   "claim's verdict on DIR beside its verdict on --runs, and whether it changed (default: --runs alone)")
    p.add_argument("--format", choices=FORMATS, default="markdown",
                   help="markdown (as docs/results.md holds it), text (wrapped to the terminal) or json (for scripts)")

    p = command(commands, "tables", "the per-seed result tables of a sweep (markdown, each under its <!-- table NAME "
                "--> line, as docs/results.md holds them): evaluate's figures, curve points and wall times of every "
                "finished, evaluated run, and the runs' health from their logs",
                "lambert-tutorial tables --runs results/small", cmd_tables)
    p.add_argument("--runs", type=existing_dir, required=True, help="a sweep's directory (OUT of reproduce)")
    p.add_argument("--format", choices=FORMATS, default="markdown",
                   help="markdown (as docs/results.md holds it), text (aligned columns) or json (for scripts)")

    p = command(commands, "robustness", "how often lamBERT and w/o ML fail (collapsed, or not reading a task at the "
                "end; docs/robustness.md): per sweep directory and pooled, with Clopper-Pearson intervals and exact "
                "tests", "lambert-tutorial robustness --runs results/robustness/lr0.001 --setting scratch",
                cmd_robustness)
    p.add_argument("--runs", nargs="+", type=existing_dir, required=True, help="sweep directories, one group each")
    p.add_argument("--setting", choices=SETTINGS, default="scratch", help="the setting whose runs are counted")
    p.add_argument("--count", choices=COUNTED, default="failed",
                   help="what the rates and tests count: failed (collapsed or not reading, the design's outcome) or "
                        "collapsed alone (the follow-up's)")

    p = command(commands, "decisive", "the decisive experiment (docs/decisive.md): the pilot's pick, then lamBERT "
                "against w/o ML paired by seed on every endpoint over the pairs that have it (paired t, exact "
                "sign-flip p, verdict), and the runs' health", "lambert-tutorial decisive --runs results/decisive",
                cmd_decisive)
    p.add_argument("--runs", type=existing_dir, default=Path("results/decisive"),
                   help="the experiment's directory (default: results/decisive)")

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
    p.add_argument("--subnormals-run", type=existing_dir, metavar="RUN",
                   help="for the 'subnormals' stage: a trained run whose model is timed with subnormals kept and "
                        "flushed, e.g. results/first-sweep/transfer/lambert-noml/seed1")
    add_common(p)

    p = command(commands, "tune", "the comparison's tuning protocol (docs/ablations.md): every model on the same grid "
                "of lr x B, multitask, 2 seeds; resumable; then the table and each model's choice by the fixed rule",
                "lambert-tutorial tune --out results/tuning --jobs 2", cmd_tune)
    p.add_argument("--out", type=Path, required=True, help="writes OUT/lr<lr>_B<B>/multitask/<model>/seed<S>/")
    p.add_argument("--models", nargs="+", choices=MODEL_NAMES, default=list(MODEL_NAMES), help="models to tune")
    p.add_argument("--jobs", type=positive_int, default=None, help="runs trained at once; default: one per core")
    p.add_argument("--report-only", action="store_true",
                   help="train nothing: the table of the runs, the points' means and the choices")

    p = command(commands, "demo", "tokenize a real MiniGrid observation and run a trained agent on it beside the "
                "same network untrained (seconds)", "lambert-tutorial demo --env MiniGrid-Fetch-5x5-N2-v0", cmd_demo)
    p.add_argument("--env", default=GOTO_DOOR, choices=[GOTO_OBJECT, GOTO_DOOR, FETCH], help="gymnasium id")
    p.add_argument("--seed", type=int, default=0, help="environment seed (and the untrained agents' weights)")
    p.add_argument("--run", type=Path, default=DEMO_RUN,
                   help="the trained run to show (default: results/small/multitask/lambert/seed0, the shipped multitask "
                        "lamBERT of seed 0)")
    p.add_argument("--untrained", action="store_true", help="show the three agents untrained instead")

    p = command(commands, "explore", "the attention explorer alone, in a browser: the multitask lamBERT beside w/o ML "
                "on one scene, step by step, replayed under an instruction you type (Voila on 127.0.0.1; the "
                "notebooks extra)", "lambert-tutorial explore --port 8866", cmd_explore)
    p.add_argument("--runs", type=existing_dir, default=SHIPPED_SWEEP,
                   help="a sweep's directory holding multitask lamBERT and w/o ML runs (default: results/small, the "
                        "shipped sweep)")
    p.add_argument("--seed", type=int, default=0, help="the runs' seed, and the first scene's")
    p.add_argument("--env", default=GOTO_DOOR, choices=[GOTO_DOOR, FETCH, GOTO_OBJECT], help="the first scene's task")
    p.add_argument("--port", type=positive_int, default=8866, help="the port on 127.0.0.1")

    p = command(commands, "export-explorer", "record the static explorer's scenes (6 GoToDoor, 6 Fetch, each under "
                "every mission naming a thing in it) with a sweep's multitask lamBERT and w/o ML into the data file "
                "its page draws, no Python behind it (site/_extra/explorer/)",
                "lambert-tutorial export-explorer --out site/_extra/explorer", cmd_export_explorer)
    p.add_argument("--runs", type=existing_dir, help="a sweep's directory (default: results/small, the shipped sweep)")
    p.add_argument("--seed", type=int, default=0, help="the runs' seed")
    p.add_argument("--out", type=writable_dir, required=True, help="writes OUT/explorer-data.json")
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
    except BrokenPipeError:  # the reader went away (`| head`): stop quietly, as other command-line tools do
        with contextlib.suppress(OSError, ValueError):  # and keep Python's flush at exit from failing again
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except (ValueError, OSError, RuntimeError) as e:  # a request that cannot be met: one line, like a bad value
        print(f"lambert-tutorial {args.command}: error: {e}", file=sys.stderr)
        return 2
    except ArithmeticError as e:  # a run that went wrong numerically
        print(f"lambert-tutorial {args.command}: error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
