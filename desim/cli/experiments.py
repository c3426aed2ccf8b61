"""Sub-commands about many runs: sweep, calibrate, train and report."""

from __future__ import annotations

import argparse
import sys

from desim.cli.common import (
    _add_directory_options,
    _add_progress,
    _client,
    _designed_dir,
    _directory_line,
    _on_sigterm,
    _show_progress,
    _sweep_duration,
    _Terminated,
    _with_steps,
    idle_stop_specs,
)
from desim.cli.runs import (
    _add_record,
    _check_record,
)
from desim.errors import DesimError

__all__ = []


def _add_sweep(p: argparse.ArgumentParser) -> None:
    p.add_argument("study", metavar="STUDY.yaml",
                   help="study file (docs/experiments.md), or the name of a shipped one "
                        "(paper-exp1; desim list)")
    p.add_argument("--out", metavar="DIR", help="experiment directory (default results/<study name>)")
    p.add_argument("--workers", type=int, metavar="K",
                   help="local worker processes (default: the usable cores)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on a Dask cluster instead, e.g. tcp://10.0.0.5:8786 (needs desim[dask])")
    _add_progress(p)
    p.add_argument("--trace-every", type=int, default=1, metavar="N",
                   help="record agent traces every N steps (selections always; default 1)")
    p.add_argument("--record-patterns", action="store_true",
                   help="store every agent's 49-component pattern every step (patterns.npz)")
    p.add_argument("--debug", action="store_true", help="check packet conservation every step")
    p.add_argument("--seeds", type=int, metavar="N",
                   help="run only the first N of the study's seeds (a quick look at a large "
                        "study; the runs are the same runs the full study makes, so a later full "
                        "sweep into the same directory skips them)")
    p.add_argument("--steps", type=int, metavar="N",
                   help="set every scenario's time limit T to N steps (a quick try of a study "
                        "without editing it); part of the run ids, and the report lists it as a "
                        "fixed setting")
    p.add_argument("--idle-stop", action="store_true",
                   help="end runs that have gone idle (no packet handed over for 20,000 steps, "
                        "or for 5,000 while nothing was sent and nothing moved more than 1 m; "
                        "docs/scenario-reference.md) "
                        "where a scenario sets no idle_stop of its own; part of the run ids")
    _add_directory_options(p)
    _add_record(p)


def _cmd_sweep(args: argparse.Namespace) -> int:
    """Run a study's runs (skipping complete ones); 0 if all complete, 1 if any failed or was
    lost, 2 for bad input, 130 if interrupted. Progress on stderr, the final line on stdout."""
    from desim.experiments.sweep import SweepInterrupted, default_out, run_specs
    from desim.experiments.tasks import RunOptions
    from desim.scenario.study import check_run_inputs, load_study

    if args.workers is not None and args.scheduler:
        raise DesimError("--workers: the local pool is not used with --scheduler; give one of them")
    if args.workers is not None and args.workers < 1:
        raise DesimError(f"--workers: {args.workers} must be >= 1")
    if args.trace_every < 1:
        raise DesimError(f"--trace-every: {args.trace_every} must be >= 1")
    from desim.scenario.shipped import resolve

    study = load_study(resolve(args.study, ("studies",)))
    specs = study.expand()
    if args.seeds is not None:
        if args.seeds < 1:
            raise DesimError(f"--seeds: {args.seeds} must be >= 1")
        keep = set(study.seeds[: args.seeds])
        specs = [sp for sp in specs if sp.seed in keep]
    if args.steps is not None:
        specs = _with_steps(specs, args.steps)
    if args.idle_stop:
        specs = idle_stop_specs(specs)
    check_run_inputs(specs)   # before compiling kernels or starting workers
    out = args.out or str(default_out(study))
    client = _client(args.scheduler) if args.scheduler else None
    options = RunOptions(debug=args.debug, trace_every=args.trace_every, record_patterns=args.record_patterns,
                         record=_check_record(args.record), trace_hops=args.trace_hops)
    interrupted = terminated = False
    if client is None:
        from desim.core.jit import ensure_compiled

        ensure_compiled()   # here, once, so that the workers load the kernels compiled
    _on_sigterm()
    try:
        report = run_specs(specs, out, workers=args.workers, client=client, progress=_show_progress(args),
                           options=options, desc=study.study, study=study.study, add=args.add,
                           stale=args.stale, exit_on_interrupt=True)
    except SweepInterrupted as exc:
        report, interrupted = exc.report, True
        terminated = isinstance(exc.__cause__, _Terminated)
        _hold_signals()
    finally:
        if client is not None:
            client.close()
    for rid, why in sorted(report.damaged.items())[:10]:
        print(f"damaged: {rid}: {why} (not kept: the sweep runs it again)", file=sys.stderr)
    if len(report.damaged) > 10:
        print(f"damaged: ... and {len(report.damaged) - 10} more", file=sys.stderr)
    shown = sorted(report.failed.items())[:10]
    for rid, error in shown:
        print(f"failed: {rid}: {error}", file=sys.stderr)
    if len(report.failed) > len(shown):
        print(f"failed: ... and {len(report.failed) - len(shown)} more (see runs/*/error.json)", file=sys.stderr)
    lost = f", {len(report.lost)} lost (worker died; sweep again to retry)" if report.lost else ""
    state = f", {report.not_run} not run: interrupted after" if interrupted else " in"
    print(f"{study.study}: {report.runs} runs: {len(report.done)} done, {len(report.failed)} failed, "
          f"{len(report.skipped)} skipped{lost}{state} {_sweep_duration(report.seconds)}; "
          f"summary: {report.out / 'summary.parquet'} "
          f"({_directory_line(report.out, report.summary)})", flush=True)
    if interrupted:
        return 143 if terminated else 130
    return 0 if report.ok else 1


def _hold_signals() -> None:
    """An interrupted sweep's command exits next: later SIGINT and SIGTERM must not land in its
    report or its exit. The sweep left them swallowed by a Python handler
    (``exit_on_interrupt``), but the interpreter's finalisation resets every Python-level
    handler to the default, and a second Ctrl-C arriving then kills the process (status −2).
    Ignored at the OS level (SIG_IGN, which finalisation leaves alone) they die with the
    process, which exits with the status of the first signal it handled."""
    import signal

    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, signal.SIG_IGN)


def _add_calibrate(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seeds", type=int, default=20, help="seeds per environment and MB (default 20)")
    p.add_argument("--workers", type=int, help="worker processes (default: the usable cores)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run on a Dask cluster instead")
    p.add_argument("--scenarios", default=None, metavar="DIR",
                   help="directory of env-1.1.yaml ... env-3.2.yaml (default: the shipped "
                        "designed environments)")
    p.add_argument("--out", default="results/calibration", metavar="DIR",
                   help="experiment directory; re-running resumes (default results/calibration)")
    p.add_argument("--report", metavar="MD", help="also write the table as Markdown here")
    p.add_argument("--idle-stop", action="store_true",
                   help="end runs that have gone idle, as desim sweep --idle-stop (such a run "
                        "scores as one run to T that delivers nothing more); the run ids are "
                        "those of such a sweep, so its runs are reused")
    _add_progress(p)
    _add_directory_options(p)


def _cmd_calibrate(args: argparse.Namespace) -> int:
    """Run MB-1..MB-3 on the eight designed environments; print the table and PASS/FAIL per
    expectation; exit 0 only if every expectation passes (1 otherwise)."""
    import datetime
    import shlex

    from desim.experiments.calibration import render, run_calibration

    if args.seeds < 1:
        raise DesimError(f"--seeds: {args.seeds} must be >= 1")
    client = _client(args.scheduler) if args.scheduler else None
    if args.report:
        from desim.record.results import check_out_file

        check_out_file(args.report, "--report")
    _on_sigterm()
    table, best, checks, report = run_calibration(args.seeds, args.workers, _designed_dir(args.scenarios),
                                                  args.out, client=client, progress=_show_progress(args),
                                                  add=args.add, stale=args.stale,
                                                  respec=idle_stop_specs if args.idle_stop else None)
    cmd = "python -m desim " + " ".join(shlex.quote(a) for a in sys.argv[1:]) \
        if sys.argv[1:2] == ["calibrate"] else f"python -m desim calibrate --seeds {args.seeds}"
    text = render(table, best, checks, cmd, datetime.date.today().isoformat(),
                  failed=len(report.failed))
    print(text)
    if args.report:
        from pathlib import Path

        from desim.record.results import write_atomic_text

        Path(args.report).parent.mkdir(parents=True, exist_ok=True)
        write_atomic_text(Path(args.report), text)
    return 0 if all(c.passed for c in checks) and report.ok else 1


def _add_train(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seeds", type=int, default=3, help="seeds per environment and MB (default 3)")
    p.add_argument("--every", type=int, default=10,
                   help="use every N-th step's patterns of every agent (default 10)")
    p.add_argument("--workers", type=int, help="worker processes (default: the usable cores)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run on a Dask cluster instead")
    p.add_argument("--scenarios", default=None, metavar="DIR",
                   help="directory of the designed environments (default: the shipped ones)")
    p.add_argument("--work", default="results/training", metavar="DIR",
                   help="experiment directory of the pattern-recording runs (resumable; "
                        "the model is fitted on the --seeds asked for, whatever else it holds)")
    p.add_argument("--mode", choices=["exact", "nearest", "fallback", "snap"], default="exact",
                   help="the model's recall mode (default exact; docs/rhgn.md)")
    p.add_argument("--counting", choices=["frequency", "presence"], default="frequency",
                   help="tuples from every occurrence of a pattern (frequency, the default) or "
                        "from the runs that produced it, up to --cap times each (presence)")
    p.add_argument("--cap", type=int, default=1, metavar="N",
                   help="with --counting presence: occurrences counted per run (default 1)")
    p.add_argument("--no-balance", action="store_true",
                   help="priors in proportion to each environment's training patterns instead "
                        "of equal priors (the default balances)")
    p.add_argument("--quantum", action="append", default=[], metavar="COMPONENT=WIDTH",
                   help="compare a pattern component (a name or glob of docs/observation.md, "
                        "e.g. '*_distance') in bins of WIDTH, a multiple of 0.1 (default 0.1 "
                        "everywhere); may be repeated, kept in the model file")
    p.add_argument("--compose", choices=["upper", "mean"], default="upper",
                   help="the parts' composition: the upper HGN (default) or their mean")
    p.add_argument("--partial", choices=["mean", "none", "fallback"], default="mean",
                   help="what a pattern with a part that does not recall predicts: the mean of "
                        "the parts that did (default), or nothing, so the agent's collection "
                        "gets no tuple from it that step (none: the paper's exact recall), or "
                        "the mean, counted only by an agent that has no complete tuple "
                        "(fallback)")
    p.add_argument("--uncertain", action="append", default=[], metavar="PART=SHARE",
                   help="the upper HGN sees PART's (network, packets or distance) most probable "
                        "label as 'uncertain' where it holds less than SHARE of the part's "
                        "tuple (default: never); may be repeated, kept in the model file")
    p.add_argument("--carry", type=float, default=0.0, metavar="C",
                   help="the fraction of its collection an agent keeps at a selection, written "
                        "into the behaviour map for runs that leave rhgn.carry unset (default 0: "
                        "cleared, the paper's rule)")
    p.add_argument("--rounds", type=int, default=1, metavar="N",
                   help="after the MB runs' model, N - 1 rounds that each add the patterns of "
                        "R-HGN runs with the last round's model (same environments and seeds) "
                        "and fit again (default 1: the MB runs only)")
    p.add_argument("--map", choices=["robust", "best"], default="robust", dest="map_rule",
                   help="behaviour map: best median per environment (best), or of the MBs within "
                        "5%% of it the one best over all environments (robust, the default)")
    p.add_argument("--select", choices=["label", "expected"], default="label",
                   help="the selection rule written into the behaviour map for runs that leave "
                        "rhgn.select unset: the most probable environment's behaviour (label, "
                        "the paper's and the default), or the behaviour of the best expected "
                        "fitness under the agent's collection (expected; docs/rhgn.md)")
    p.add_argument("--model", default="models/rhgn-designed.npz", metavar="PATH",
                   help="model file to write, its behaviour map beside it (default "
                        "models/rhgn-designed.npz in the current directory; use it with "
                        "rhgn.model in a scenario)")
    p.add_argument("--replace-shipped", action="store_true",
                   help="allow --model to be the model that ships with desim (refused otherwise)")
    _add_progress(p)
    p.add_argument("--stale", choices=["refuse", "keep", "rerun"], default="refuse",
                   help="pattern-recording runs made by another desim version: refuse (the "
                        "default), keep them, or run them again")


def _cmd_train(args: argparse.Namespace) -> int:
    """Record the MBs' patterns in Env 1.1-2.3 and train an R-HGN model on them."""
    from desim.experiments.training import train

    if args.seeds < 1 or args.every < 1 or args.cap < 1:
        raise DesimError("--seeds, --every and --cap must be >= 1")
    import os

    from behaviours.rhgn_controller import default_model_path
    from desim.record.results import check_out_file

    if os.path.abspath(args.model) == os.path.abspath(default_model_path()) and not args.replace_shipped:
        raise DesimError(f"--model: {args.model} is the model that ships with desim; give "
                         "--replace-shipped to overwrite it, or another path")
    check_out_file(args.model, "--model")
    quanta = _quanta(args.quantum)
    client = _client(args.scheduler) if args.scheduler else None
    _on_sigterm()
    rep = train(args.seeds, _designed_dir(args.scenarios), args.model, args.work, workers=args.workers, stale=args.stale,
                every=args.every, mode=args.mode, client=client, progress=_show_progress(args),
                counting=args.counting, cap=args.cap, balance=not args.no_balance,
                compose=args.compose, map_rule=args.map_rule, quanta=quanta,
                partial=args.partial, carry=args.carry, rounds=args.rounds,
                uncertain=_uncertain(args.uncertain), select=args.select)
    print(f"{args.model}: trained on {rep['patterns']} patterns from {rep['runs']} runs; "
          f"behaviour map {rep['map']}")
    return 0


def _uncertain(items: list[str]) -> dict[str, float]:
    """{part: share} from ``--uncertain PART=SHARE`` items (checked here, one line each)."""
    from desim.experiments.training import uncertain_for

    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        try:
            out[name] = float(value)
        except ValueError:
            sep = ""
        if not sep or not name:
            raise DesimError(f"--uncertain: {item!r} must be PART=SHARE (e.g. 'distance=0.6')")
    uncertain_for(out)  # every name a part, every share in [0, 1)
    return out


def _quanta(items: list[str]) -> dict[str, float]:
    """{component glob: width} from ``--quantum NAME=WIDTH`` items (checked here, one line each)."""
    from desim.experiments.training import quanta_for
    from rhgn.tables import quantum_steps

    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        try:
            width = float(value)
            quantum_steps(width)
        except ValueError:
            sep = ""
        if not sep or not name:
            raise DesimError(f"--quantum: {item!r} must be COMPONENT=WIDTH with WIDTH a positive "
                             "multiple of 0.1 up to 1e6 (e.g. '*_distance=1')")
        out[name] = width
    quanta_for(out)  # every name must match a component
    return out


def _add_report(p: argparse.ArgumentParser) -> None:
    p.add_argument("results_dir", metavar="RESULTS_DIR",
                   help="experiment directory (runs/<run_id>/... + summary.parquet)")
    p.add_argument("--out", required=True, metavar="REPORT_DIR", help="output directory")
    p.add_argument("--reference", default=None,
                   help="controller compared against the others (default: rhgn when present)")
    p.add_argument("--seed", type=int, default=0, help="bootstrap seed for study intervals")
    p.add_argument("--workers", type=int, default=1, help="processes reading traces (default 1)")
    p.add_argument("--paper", action="store_true",
                   help="add 'Beside the paper': the paper's published tables beside desim's")


def _cmd_report(args: argparse.Namespace) -> int:
    """`python -m analysis report`, as a desim command: same options, errors and exit codes."""
    from analysis.__main__ import main as analysis_main

    argv = ["report", args.results_dir, "--out", args.out, "--seed", str(args.seed),
            "--workers", str(args.workers)]
    if args.reference:
        argv += ["--reference", args.reference]
    if args.paper:
        argv.append("--paper")
    return analysis_main(argv)
