"""The `lambert-tutorial` command: its parser, argument types and one function per subcommand."""

from lambert_tutorial.cli.parser import build_parser, main

__all__ = ["build_parser", "main"]
