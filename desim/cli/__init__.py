"""The command line, ``python -m desim`` (one module per group of sub-commands)."""

from desim.cli.main import build_parser, main

__all__ = ["build_parser", "main"]
