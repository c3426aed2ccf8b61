"""Command line: ``python -m desim <command> ...``."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence

from desim.cli.common import (
    _Terminated,
)
from desim.cli.experiments import (
    _add_calibrate,
    _add_report,
    _add_sweep,
    _add_train,
    _cmd_calibrate,
    _cmd_report,
    _cmd_sweep,
    _cmd_train,
)
from desim.cli.runs import (
    _add_generate,
    _add_list,
    _add_render,
    _add_replay,
    _add_run,
    _add_validate,
    _cmd_generate,
    _cmd_list,
    _cmd_render,
    _cmd_replay,
    _cmd_run,
    _cmd_validate,
)
from desim.errors import DesimError

__all__ = ["build_parser", "main"]

# Arrow's default allocator (mimalloc) keeps about 20 MB of arenas once a run's results are
# written, on top of the run's own peak; the system allocator does not (docs/performance.md,
# "Memory"). Set before anything imports pyarrow, so the command and the worker processes it
# starts use it; a value the user set is kept.
os.environ.setdefault("ARROW_DEFAULT_MEMORY_POOL", "system")

# A subcommand is three things: a one-line help, a function adding its arguments to its
# sub-parser, and a handler ``_cmd_<name>(args) -> exit status``. Library modules are imported
# inside the handlers so that ``desim --help`` stays fast and a broken optional part cannot
# stop the others.
_AddArgs = Callable[[argparse.ArgumentParser], None]
_Handler = Callable[[argparse.Namespace], int]


# ---------------------------------------------------------------------------------- validate


# ------------------------------------------------------------------------ other subcommands
# --------------------------------------------------------------------------------------- run


# ------------------------------------------------------------------------------------- sweep


# ---------------------------------------------------------------------------------- generate


# ------------------------------------------------------------------------------------ render


# --------------------------------------------------------------------------------- calibrate


# ------------------------------------------------------------------------------------- train


# ------------------------------------------------------------------------------------ report


# -------------------------------------------------------------------------------------- list


# >>> Add run, sweep, calibrate, generate, render here: write _add_<name>(parser) and
# >>> _cmd_<name>(args) -> int above this line, then register them in _COMMANDS below.


_COMMANDS: dict[str, tuple[str, _AddArgs, _Handler]] = {
    "validate": ("check scenario and study files; exit 2 if any is bad", _add_validate, _cmd_validate),
    "run": ("run one scenario and write its results", _add_run, _cmd_run),
    "sweep": ("run a study's runs in worker processes or on a Dask cluster, resumably", _add_sweep, _cmd_sweep),
    "calibrate": ("check that each MB wins and fails where the paper says (designed environments)",
                  _add_calibrate, _cmd_calibrate),
    "train": ("record the MBs' patterns in Env 1.1-2.3 and train an R-HGN model",
              _add_train, _cmd_train),
    "generate": ("write generated environments and their study (experiment two)", _add_generate, _cmd_generate),
    "render": ("draw a scenario (walls, nodes, jammer zones, start region) to a PNG",
               _add_render, _cmd_render),
    "replay": ("draw a run (agents, links, jammers, counters) as a .gif, .mp4 or .html animation",
               _add_replay, _cmd_replay),
    "report": ("write report.md, report.html, figures and tables for an experiment directory "
               "(the same as python -m analysis report)", _add_report, _cmd_report),
    "list": ("list the shipped scenarios and studies (each name works as a FILE or STUDY)",
             _add_list, _cmd_list),
}


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("desim")
    except PackageNotFoundError:
        return "unknown"


#: One example per subcommand, the last line of its --help.
_EXAMPLES = {
    "validate": "python -m desim validate scenarios/designed/*.yaml scenarios/studies/jammer-power.yaml",
    "run": "python -m desim run env-2.3 --controller rhgn --seed 4 --out results",
    "sweep": "python -m desim sweep jammer-power --seeds 2 --steps 5000 --out results/jp-quick",
    "calibrate": "python -m desim calibrate --seeds 20 --out results/calibration --report calibration.md",
    "train": "python -m desim train --seeds 3 --model models/rhgn-designed.npz",
    "generate": "python -m desim generate --count 50 --seed 0 --out scenarios/generated",
    "render": "python -m desim render env-1.3 --out env-1.3.png",
    "replay": "python -m desim replay results/env-1.2-2cb1f4f5a10c-mb2-s0 --every 50 --out run.html",
    "report": "python -m desim report results/jammer-power --out reports/jammer-power --paper",
    "list": "python -m desim list --paths",
}


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every registered subcommand."""
    parser = argparse.ArgumentParser(
        prog="desim", description="Discrete-event co-simulation of relaying robot swarms."
    )
    parser.add_argument("--version", action="version", version=f"desim {_version()}")
    parser.add_argument("-v", "--verbose", action="store_true",
                        help="log what desim does (skipped runs, worker restarts, timings) on stderr")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (help_text, add_args, handler) in _COMMANDS.items():
        example = _EXAMPLES.get(name)
        p = sub.add_parser(name, help=help_text, description=help_text,
                           epilog=f"example:\n  {example}" if example else None,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        add_args(p)
        p.set_defaults(handler=handler)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit status (0 ok, 2 user error, 130 interrupted).

    A DesimError is printed as its one-line message on stderr, never as a traceback.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.verbose:
        import logging

        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("%(name)s: %(message)s"))
        logging.getLogger("desim").addHandler(handler)
        logging.getLogger("desim").setLevel(logging.INFO)
    if getattr(args, "handler", None) is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        return args.handler(args)
    except DesimError as exc:
        print(exc, file=sys.stderr, flush=True)
        return 2
    except _Terminated:
        print("terminated", file=sys.stderr, flush=True)
        return 143
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr, flush=True)
        return 130
    except BrokenPipeError:
        # `desim list | head`: the reader left; nothing is lost and nothing needs saying.
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as exc:
        # The last resort: outputs are checked before work starts, but a disk can fill or a
        # directory vanish mid-command. One line, never a traceback.
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        print(f"error: {where}{exc.strerror or exc}", file=sys.stderr, flush=True)
        return 2
