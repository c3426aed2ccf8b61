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


def _designed_dir(given: str | None) -> str:
    """--scenarios, or the shipped designed environments (so calibrate and train work from any
    directory of an installed desim)."""
    if given:
        return given
    from desim.scenario.shipped import shipped_root

    root = shipped_root()
    return str(root / "designed") if root is not None else "scenarios/designed"


def _add_progress(p: argparse.ArgumentParser) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument("--progress", action="store_true", default=None,
                   help="show a progress bar (the default when stderr is a terminal)")
    g.add_argument("--no-progress", dest="progress", action="store_false",
                   help="no progress bar (the default when stderr is not a terminal)")


def _show_progress(args: argparse.Namespace) -> bool:
    """--progress / --no-progress as given; else on exactly when stderr is a terminal."""
    flag = getattr(args, "progress", None)
    return sys.stderr.isatty() if flag is None else bool(flag)


# ---------------------------------------------------------------------------------- validate


def _add_validate(p: argparse.ArgumentParser) -> None:
    p.add_argument("files", nargs="+", metavar="FILE", help="scenario or study YAML files")


def _validate_file(path: str) -> None:
    """Validate one file; a top-level ``study`` key makes it a study (expanded in full)."""
    from desim.scenario.loading import parse_scenario, read_mapping

    data = read_mapping(path)
    if "study" in data:
        import os

        from desim.scenario.study import parse_study

        parse_study(data, source=path, base_dir=os.path.dirname(path) or ".").expand()
    else:
        parse_scenario(data, source=path)


def _cmd_validate(args: argparse.Namespace) -> int:
    """Print ``FILE: ok`` for each good file and the one-line error for each bad one; 2 if any bad."""
    from desim.scenario.shipped import resolve

    bad = 0
    for path in args.files:
        try:
            _validate_file(resolve(path))
        except DesimError as exc:
            bad += 1
            print(exc, file=sys.stderr, flush=True)
        else:
            print(f"{path}: ok", flush=True)
    return 2 if bad else 0


# ------------------------------------------------------------------------ other subcommands
# --------------------------------------------------------------------------------------- run


def _add_run(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", metavar="FILE",
                   help="scenario YAML file, or the name of a shipped one (env-1.1; desim list)")
    p.add_argument("--controller", help="mb1, mb2, mb3, rand or rhgn (default: the scenario's)")
    p.add_argument("--seed", type=int, default=0, help="run seed (default 0)")
    p.add_argument("--steps", type=int, help="time limit T in steps (default: the scenario's)")
    p.add_argument("--out", default="results", help="directory for the run's files (default results/)")
    _add_progress(p)
    p.add_argument("--debug", action="store_true", help="check packet conservation every step")
    p.add_argument("--record-patterns", action="store_true",
                   help="store every agent's 49-component pattern every step (patterns.npz)")
    p.add_argument("--trace-every", type=int, default=1, metavar="N",
                   help="record agent traces every N steps (selections always; default 1)")
    p.add_argument("--no-early-stop", action="store_true",
                   help="run all T steps even when every packet is home")
    _add_record(p)


def _add_record(p: argparse.ArgumentParser) -> None:
    p.add_argument("--trace-hops", action="store_true",
                   help="also write hops.parquet: every hand-over (step, packet, from, to)")
    p.add_argument("--record", action="append", default=[], metavar="NAME",
                   help="also write NAME.parquet from a registered recorder (e.g. degree; "
                        "entry-point group desim.recorders); may be repeated")


def _check_record(names: list[str]) -> tuple[str, ...]:
    from desim.core import registry

    known = registry.names("desim.recorders")
    for n in names:
        if n not in known:
            raise DesimError(f"--record: {n!r} is not a registered recorder; known: {', '.join(known)}")
    return tuple(dict.fromkeys(names))


def _cmd_run(args: argparse.Namespace) -> int:
    """Run one scenario, print its summary line and write its result files atomically."""
    import os

    from desim.core.seeds import check_seed
    from desim.record.results import check_out_dir
    from desim.scenario.fields import MAX_STEPS
    from desim.scenario.shipped import resolve

    args.file = resolve(args.file, ("designed", "generated"))

    check_seed(args.seed, "--seed")
    record = _check_record(args.record)
    if args.steps is not None and not 1 <= args.steps <= MAX_STEPS:
        raise DesimError(f"--steps: {args.steps} must be 1..{MAX_STEPS:,}")
    if args.trace_every < 1:
        raise DesimError(f"--trace-every: {args.trace_every} must be >= 1")
    if not os.path.exists(args.file):
        raise DesimError(f"{args.file}: file not found")
    # Everything that can be checked before simulating is: the output, the scenario, the
    # controller. A run is never simulated only to be lost for want of a place to write it.
    check_out_dir(args.out)
    from desim.core.behaviour import check_controller
    from desim.scenario.loading import load_scenario

    scenario = load_scenario(args.file)
    problem = check_controller(args.controller or scenario.controller)
    if problem is not None:
        raise DesimError(f"--controller: {problem}")
    from desim.core.compose import check_memory
    from desim.core.runner import run
    from desim.record.results import write_run

    try:
        check_memory(scenario, args.steps or scenario.steps, args.trace_every)
    except DesimError as exc:
        raise DesimError(f"{args.file}: {exc}") from None
    bar = None
    progress = None
    if _show_progress(args):
        from tqdm import tqdm

        bar = tqdm(unit="step", desc="steps", dynamic_ncols=True)

        def progress(done: int, total: int) -> None:
            bar.total = total
            bar.n = done
            bar.refresh()

    try:
        result = run(scenario, args.controller, args.seed, steps=args.steps, debug=args.debug,
                     trace_every=args.trace_every, record_patterns=args.record_patterns,
                     early_stop=not args.no_early_stop, progress=progress,
                     scenario_dir=os.path.dirname(os.path.abspath(args.file)), recorders=list(record),
                     trace_hops=args.trace_hops)
    finally:
        if bar is not None:
            if bar.total:   # a run that ended early (everything home) ends its bar at 100%
                bar.n = bar.total
                bar.refresh()
            bar.close()
    path = write_run(result, args.out)
    s = result.summary
    print(f"{s['scenario']} {s['controller']} seed {s['seed']}: fitness {s['fitness']:.4f}  "
          f"delivered {s['p_s']}/{s['p']}  acks {s['acks_delivered']}/{s['p']}  "
          f"T_s {s['T_s']}/{s['T']}  {'completed' if s['completed'] else 'not completed'}  "
          f"simulated {s['sim_seconds']:.1f} s in {s['wall_seconds']:.1f} s wall")
    if s.get("stalled_packets"):
        print(f"warning: {s['stalled_packets']} packets did not move for 2000 steps while they "
              "had a route to their destination (livelock, DESIGN §4.6)", file=sys.stderr)
    print(f"results: {path}")
    return 0


# ------------------------------------------------------------------------------------- sweep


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
    _add_directory_options(p)
    _add_record(p)


def _add_directory_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--add", action="store_true",
                   help="sweep into a directory that holds another study's runs (refused "
                        "otherwise: one summary would mix both)")
    p.add_argument("--stale", choices=["refuse", "keep", "rerun"], default="refuse",
                   help="complete runs made by another desim version: refuse to go on (the "
                        "default), keep them, or run them again")


class _Terminated(KeyboardInterrupt):
    """SIGTERM (a batch scheduler's stop): handled exactly like Ctrl-C, exit status 143."""


def _on_sigterm() -> None:
    """Make SIGTERM raise `_Terminated` in the main thread, so a sweep stopped by Slurm keeps its
    finished runs and rebuilds its summary as it does on Ctrl-C."""
    import signal

    def handler(signum: int, frame: object) -> None:
        raise _Terminated()

    signal.signal(signal.SIGTERM, handler)


def _directory_line(out: object, table: object) -> str:
    """What an experiment directory holds, for the last line of a sweep."""
    from desim.experiments.directory import studies

    names = [str(r.get("name")) for r in studies(out)]
    held = f" of {len(names)} studies ({', '.join(names)})" if len(names) > 1 else \
        f" of study {names[0]}" if names else ""
    return f"the directory holds {len(table)} runs{held}"


def _with_steps(specs: list, steps: int) -> list:
    """``specs`` with every scenario's ``steps`` set to ``steps``: the scenario (so its hash and
    run id) changes, and the grid records ``steps`` so summaries and the report show it."""
    import dataclasses

    from desim.scenario.fields import MAX_STEPS
    from desim.scenario.loading import parse_scenario, scenario_to_dict

    if not 1 <= steps <= MAX_STEPS:
        raise DesimError(f"--steps: {steps} must be 1..{MAX_STEPS:,}")
    cache: dict[int, object] = {}
    out = []
    for sp in specs:
        key = id(sp.scenario)
        if key not in cache:
            cache[key] = parse_scenario({**scenario_to_dict(sp.scenario), "steps": steps},
                                        source=sp.scenario_path)
        out.append(dataclasses.replace(sp, scenario=cache[key], grid={**sp.grid, "steps": steps}))
    return out


def _sweep_duration(seconds: float) -> str:
    m, s = divmod(int(round(seconds)), 60)
    h, m = divmod(m, 60)
    return f"{h}h{m:02d}m{s:02d}s" if h else f"{m}m{s:02d}s" if m else f"{seconds:.1f} s"


def _client(address: str):
    """A Dask ``distributed.Client`` for ``--scheduler ADDRESS``, or a one-line error."""
    try:
        from distributed import Client
    except ImportError:
        raise DesimError("--scheduler: Dask is not installed; pip install 'desim[dask]'") from None
    try:
        return Client(address, timeout=20)
    except (OSError, TimeoutError, ValueError) as exc:
        raise DesimError(f"--scheduler: cannot connect to {address} ({exc})") from None


def _cmd_sweep(args: argparse.Namespace) -> int:
    """Run a study's runs (skipping complete ones); 0 if all complete, 1 if any failed or was
    lost, 2 for bad input, 130 if interrupted. Progress on stderr, the final line on stdout."""
    from desim.experiments.sweep import (
        RunOptions,
        SweepInterrupted,
        default_out,
        run_specs,
    )
    from desim.scenario.study import load_study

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
    out = args.out or str(default_out(study))
    client = _client(args.scheduler) if args.scheduler else None
    options = RunOptions(debug=args.debug, trace_every=args.trace_every, record_patterns=args.record_patterns,
                         record=_check_record(args.record), trace_hops=args.trace_hops)
    interrupted = terminated = False
    _on_sigterm()
    try:
        report = run_specs(specs, out, workers=args.workers, client=client, progress=_show_progress(args),
                           options=options, desc=study.study, study=study.study, add=args.add,
                           stale=args.stale)
    except SweepInterrupted as exc:
        report, interrupted = exc.report, True
        terminated = isinstance(exc.__cause__, _Terminated)
    finally:
        if client is not None:
            client.close()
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


# ---------------------------------------------------------------------------------- generate


def _add_generate(p: argparse.ArgumentParser) -> None:
    p.add_argument("--count", type=int, default=50, metavar="N", help="environments to write (default 50)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="generator seed (default 0)")
    p.add_argument("--out", default="scenarios/generated", metavar="DIR",
                   help="directory for gen-000.yaml... and study.yaml (default scenarios/generated)")


def _cmd_generate(args: argparse.Namespace) -> int:
    """Write N generated scenario files and a study over them (experiment two)."""
    from desim.core.seeds import check_seed
    from desim.experiments.generator import generate
    from desim.record.results import check_out_dir

    check_seed(args.seed, "--seed")
    if 1 <= args.count <= 1000:   # else generate() words the rule
        check_out_dir(args.out)
    paths = generate(args.count, args.seed, args.out)
    print(f"wrote {len(paths)} scenarios ({paths[0].name} to {paths[-1].name}) and "
          f"{paths[0].parent / 'study.yaml'}")
    return 0


# ------------------------------------------------------------------------------------ render


def _add_render(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", metavar="FILE", help="scenario YAML file, or a shipped one's name")
    p.add_argument("--out", required=True, metavar="PNG", help="picture to write (.png)")
    p.add_argument("--stage", type=int, help="shade the jammers active in this stage (default: any)")


def _cmd_render(args: argparse.Namespace) -> int:
    """Draw a scenario (arena, walls by attenuation, nodes, jammer zones, start region)."""
    import os

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from analysis import draw_environment
    from analysis.maps import environment_legend
    from desim.record.results import check_out_file, write_atomic_bytes
    from desim.scenario.loading import load_scenario, scenario_to_dict
    from desim.scenario.shipped import resolve

    if not args.out.lower().endswith(".png"):
        raise DesimError(f"--out: {args.out}: render writes PNG pictures; give a name ending in .png")
    check_out_file(args.out)
    sc = load_scenario(resolve(args.file, ("designed", "generated")))
    if args.stage is not None and not 0 <= args.stage < len(sc.stages):
        raise DesimError(f"--stage: {args.stage} is not a stage of {args.file} "
                         f"(0..{len(sc.stages) - 1})")
    data = scenario_to_dict(sc)
    # 6 inches wide at 110 dpi; the height follows the arena's aspect, capped at 4:1 either
    # way so that a 100 m x 100 km arena gives a 660 x 2,680 px picture, not 660 x 660,000.
    aspect = min(4.0, max(0.25, sc.arena.height / sc.arena.width))
    fig, ax = plt.subplots(figsize=(6, 6 * aspect + 1.0))
    draw_environment(ax, data, stage=args.stage)
    environment_legend(ax, data)
    ax.set_title(f"{sc.name}" + (f" (label {sc.label})" if sc.label else ""), fontsize=10)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal" if 0.25 <= sc.arena.height / sc.arena.width <= 4.0 else "auto")
    fig.tight_layout()
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    out = os.path.abspath(args.out)
    os.makedirs(os.path.dirname(out), exist_ok=True)
    write_atomic_bytes(out, buf.getvalue())
    print(f"{args.out}: written")
    return 0


# --------------------------------------------------------------------------------- calibrate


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
                                                  add=args.add, stale=args.stale)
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


# ------------------------------------------------------------------------------------- train


def _add_train(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seeds", type=int, default=3, help="seeds per environment and MB (default 3)")
    p.add_argument("--every", type=int, default=10,
                   help="use every N-th step's patterns of every agent (default 10)")
    p.add_argument("--workers", type=int, help="worker processes (default: the usable cores)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run on a Dask cluster instead")
    p.add_argument("--scenarios", default=None, metavar="DIR",
                   help="directory of the designed environments (default: the shipped ones)")
    p.add_argument("--work", default="results/training", metavar="DIR",
                   help="experiment directory of the pattern-recording runs (resumable)")
    p.add_argument("--mode", choices=["exact", "nearest", "fallback"], default="exact",
                   help="the model's recall mode (default exact; docs/rhgn.md)")
    p.add_argument("--counting", choices=["frequency", "presence"], default="frequency",
                   help="tuples from every occurrence of a pattern (frequency, the default) or "
                        "from the runs that produced it, up to --cap times each (presence)")
    p.add_argument("--cap", type=int, default=1, metavar="N",
                   help="with --counting presence: occurrences counted per run (default 1)")
    p.add_argument("--no-balance", action="store_true",
                   help="priors in proportion to each environment's training patterns instead "
                        "of equal priors (the default balances)")
    p.add_argument("--compose", choices=["upper", "mean"], default="upper",
                   help="the parts' composition: the upper HGN (default) or their mean")
    p.add_argument("--map", choices=["robust", "best"], default="robust", dest="map_rule",
                   help="behaviour map: best median per environment (best), or of the MBs within "
                        "5%% of it the one best over all environments (robust, the default)")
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
    client = _client(args.scheduler) if args.scheduler else None
    _on_sigterm()
    rep = train(args.seeds, _designed_dir(args.scenarios), args.model, args.work, workers=args.workers, stale=args.stale,
                every=args.every, mode=args.mode, client=client, progress=_show_progress(args),
                counting=args.counting, cap=args.cap, balance=not args.no_balance,
                compose=args.compose, map_rule=args.map_rule)
    print(f"{args.model}: trained on {rep['patterns']} patterns from {rep['runs']} runs; "
          f"behaviour map {rep['map']}")
    return 0


# ------------------------------------------------------------------------------------ report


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


# -------------------------------------------------------------------------------------- list


def _add_list(p: argparse.ArgumentParser) -> None:
    p.add_argument("--paths", action="store_true", help="print each file's path too")


def _cmd_list(args: argparse.Namespace) -> int:
    """Print the shipped scenarios and studies, by section; each name works as FILE or STUDY."""
    from desim.scenario.shipped import shipped, shipped_root

    root = shipped_root()
    if root is None:
        raise DesimError("no shipped scenarios found (package desim_scenarios is not installed)")
    for section, names in shipped().items():
        print(f"{section} ({len(names)}):")
        for name in names:
            print(f"  {name}" + (f"  {root / section / (name + '.yaml')}" if args.paths else ""))
    return 0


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
