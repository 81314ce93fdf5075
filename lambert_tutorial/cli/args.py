"""The command line's argument types and look: one-line errors, help with a description, an example and the
defaults."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from lambert_tutorial.envs import make_env


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit code 2), as a user expects of a bad value."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n")


def positive_int(text: str) -> int:
    value = int(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {value}")
    return value


def non_negative_int(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be 0 or more, got {value}")
    return value


def non_negative_float(text: str) -> float:
    value = float(text)
    if not value >= 0:  # also refuses nan
        raise argparse.ArgumentTypeError(f"must be 0 or more, got {text}")
    return value


def existing_dir(text: str) -> Path:
    path = Path(text)
    if not path.is_dir():
        raise argparse.ArgumentTypeError(f"directory {text!r} does not exist")
    return path


def run_dir(text: str) -> Path:
    """A run directory (config.json and log.csv); a directory that is not one names what it expected and the runs
    found below it."""
    from lambert_tutorial.runs.directory import RunDir, run_dirs

    path = existing_dir(text)
    if RunDir(path).is_run():
        return path
    below = [str(r.path) for r in run_dirs(path)]
    found = (f"runs below it: {', '.join(below[:3])}" + (f" and {len(below) - 3} more" if len(below) > 3 else "")
             if below else "no run below it either")
    raise argparse.ArgumentTypeError(f"{text!r} is not a run directory (one holding {RunDir.CONFIG} and "
                                     f"{RunDir.LOG}, such as DIR/<setting>/<model>/seed<S>); {found}")


def writable_dir(text: str) -> Path:
    """An output directory that exists or can be created: its nearest existing ancestor must be a directory."""
    path = Path(text)
    existing = next(p for p in (path, *path.parents) if p.exists())
    if not existing.is_dir():
        raise argparse.ArgumentTypeError(f"cannot write to {text!r}: {str(existing)!r} is a file, not a directory")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"cannot write to {text!r}: directory {str(existing)!r} is not writable")
    return path


def gif_file(text: str) -> Path:
    """A .gif file to write, in a directory that exists or can be created."""
    path = Path(text)
    if path.suffix.lower() != ".gif" or path.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is not a .gif file name")
    try:
        writable_dir(str(path.parent))
    except argparse.ArgumentTypeError as e:
        raise argparse.ArgumentTypeError(f"{text!r}: {e}") from None
    return path


def env_id(text: str) -> str:
    try:
        make_env(text).close()
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None
    return text


def add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--device", default="auto", choices=["auto", "cpu", "cuda"], help="where to run")


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Defaults shown after each option's help (not for required ones); the description and example as written."""

    def _get_help_string(self, action):
        if action.default in (None, False, []) or action.required or "(default:" in (action.help or ""):
            return action.help  # a help that names its default says it in words, not as a machine's path
        return super()._get_help_string(action)


def command(commands, name: str, summary: str, example: str, func) -> argparse.ArgumentParser:
    """A subcommand whose --help has a description, an example and the defaults."""
    # argparse %-formats a help string, not a description
    p = commands.add_parser(name, help=summary.replace("%", "%%"), description=summary[0].upper() + summary[1:] + ".",
                            epilog=f"example:\n  {example}", formatter_class=HelpFormatter)
    p.set_defaults(func=func)
    return p
