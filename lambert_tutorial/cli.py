"""The `lambert-tutorial` command line."""

from __future__ import annotations

import argparse
import sys

import torch

from lambert_tutorial.agents import VARIANTS, count_parameters, make_agent
from lambert_tutorial.config import ModelConfig
from lambert_tutorial.envs import FETCH, GOTO_DOOR, GOTO_OBJECT, make_vector_env
from lambert_tutorial.runtime import seed_everything
from lambert_tutorial.tokenizer import N_CELLS, Tokenizer


def demo(args: argparse.Namespace) -> int:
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


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="lambert-tutorial", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)
    p = commands.add_parser("demo", help="tokenize a real MiniGrid observation and run the three agents on it")
    p.add_argument("--env", default=GOTO_OBJECT, choices=[GOTO_OBJECT, GOTO_DOOR, FETCH], help="gymnasium id")
    p.add_argument("--seed", type=int, default=0, help="environment and weight seed")
    p.set_defaults(func=demo)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
