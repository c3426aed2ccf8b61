"""Command line: ``python -m desim <command> ...``."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from desim.errors import DesimError

__all__ = ["build_parser", "main"]

# A subcommand is three things: a one-line help, a function adding its arguments to its
# sub-parser, and a handler ``_cmd_<name>(args) -> exit status``. Library modules are imported
# inside the handlers so that ``desim --help`` stays fast and a broken optional part cannot
# stop the others.
_AddArgs = Callable[[argparse.ArgumentParser], None]
_Handler = Callable[[argparse.Namespace], int]


# ---------------------------------------------------------------------------------- validate


def _add_validate(p: argparse.ArgumentParser) -> None:
    p.add_argument("files", nargs="+", metavar="FILE", help="scenario or study YAML files")


def _validate_file(path: str) -> None:
    """Validate one file; a top-level ``study`` key makes it a study (expanded in full)."""
    from desim.scenario import parse_scenario, read_mapping

    data = read_mapping(path)
    if "study" in data:
        import os

        from desim.study import parse_study

        parse_study(data, source=path, base_dir=os.path.dirname(path) or ".").expand()
    else:
        parse_scenario(data, source=path)


def _cmd_validate(args: argparse.Namespace) -> int:
    """Print ``FILE: ok`` for each good file and the one-line error for each bad one; 2 if any bad."""
    bad = 0
    for path in args.files:
        try:
            _validate_file(path)
        except DesimError as exc:
            bad += 1
            print(exc, file=sys.stderr, flush=True)
        else:
            print(f"{path}: ok", flush=True)
    return 2 if bad else 0


# ------------------------------------------------------------------------ other subcommands
# --------------------------------------------------------------------------------------- run


def _add_run(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", metavar="FILE", help="scenario YAML file")
    p.add_argument("--controller", help="mb1, mb2, mb3, rand or rhgn (default: the scenario's)")
    p.add_argument("--seed", type=int, default=0, help="run seed (default 0)")
    p.add_argument("--steps", type=int, help="time limit T in steps (default: the scenario's)")
    p.add_argument("--out", default="results", help="directory for the run's files (default results/)")
    p.add_argument("--progress", action="store_true", help="show a progress bar")
    p.add_argument("--debug", action="store_true", help="check packet conservation every step")
    p.add_argument("--record-patterns", action="store_true",
                   help="store every agent's 49-component pattern every step (patterns.npz)")
    p.add_argument("--trace-every", type=int, default=1, metavar="N",
                   help="record agent traces every N steps (selections always; default 1)")
    p.add_argument("--no-early-stop", action="store_true",
                   help="run all T steps even when every packet is home")


def _cmd_run(args: argparse.Namespace) -> int:
    """Run one scenario, print its summary line and write its result files atomically."""
    import os

    from desim.results import write_run
    from desim.runner import run

    if args.steps is not None and args.steps < 1:
        raise DesimError(f"--steps: {args.steps} must be >= 1")
    if args.trace_every < 1:
        raise DesimError(f"--trace-every: {args.trace_every} must be >= 1")
    if not os.path.exists(args.file):
        raise DesimError(f"{args.file}: file not found")
    bar = None
    progress = None
    if args.progress:
        from tqdm import tqdm

        bar = tqdm(unit="step", desc="steps", dynamic_ncols=True)

        def progress(done: int, total: int) -> None:
            bar.total = total
            bar.n = done
            bar.refresh()

    try:
        result = run(args.file, args.controller, args.seed, steps=args.steps, debug=args.debug,
                     trace_every=args.trace_every, record_patterns=args.record_patterns,
                     early_stop=not args.no_early_stop, progress=progress)
    finally:
        if bar is not None:
            bar.close()
    path = write_run(result, args.out)
    s = result.summary
    print(f"{s['scenario']} {s['controller']} seed {s['seed']}: fitness {s['fitness']:.4f}  "
          f"delivered {s['p_s']}/{s['p']}  acks {s['acks_delivered']}/{s['p']}  "
          f"T_s {s['T_s']}/{s['T']}  {'completed' if s['completed'] else 'not completed'}  "
          f"simulated {s['sim_seconds']:.1f} s in {s['wall_seconds']:.1f} s wall")
    print(f"results: {path}")
    return 0


# >>> Add run, sweep, calibrate, generate, render here: write _add_<name>(parser) and
# >>> _cmd_<name>(args) -> int above this line, then register them in _COMMANDS below.


_COMMANDS: dict[str, tuple[str, _AddArgs, _Handler]] = {
    "validate": ("check scenario and study files; exit 2 if any is bad", _add_validate, _cmd_validate),
    "run": ("run one scenario and write its results", _add_run, _cmd_run),
    # "sweep": (..., _add_sweep, _cmd_sweep),
    # "calibrate": (..., _add_calibrate, _cmd_calibrate),
    # "generate": (..., _add_generate, _cmd_generate),
    # "render": (..., _add_render, _cmd_render),
}


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("desim")
    except PackageNotFoundError:
        return "unknown"


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every registered subcommand."""
    parser = argparse.ArgumentParser(
        prog="desim", description="Discrete-event co-simulation of relaying robot swarms."
    )
    parser.add_argument("--version", action="version", version=f"desim {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (help_text, add_args, handler) in _COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        add_args(p)
        p.set_defaults(handler=handler)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit status (0 ok, 2 user error, 130 interrupted).

    A DesimError is printed as its one-line message on stderr, never as a traceback.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "handler", None) is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        return args.handler(args)
    except DesimError as exc:
        print(exc, file=sys.stderr, flush=True)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr, flush=True)
        return 130
