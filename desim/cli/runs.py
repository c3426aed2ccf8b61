"""Sub-commands about one scenario or run: validate, run, render, replay, list and generate."""

from __future__ import annotations

import argparse
import sys

from desim.cli.common import (
    _add_progress,
    _show_progress,
    with_idle_stop,
)
from desim.errors import DesimError

__all__ = []


def _add_validate(p: argparse.ArgumentParser) -> None:
    p.add_argument("files", nargs="+", metavar="FILE", help="scenario or study YAML files")


def _validate_file(path: str) -> None:
    """Validate one file; a top-level ``study`` key makes it a study (expanded in full). What
    the runs' controllers read before they start is checked too: the rhgn model file exists
    and its behaviour map is valid (check_controller_inputs; the model is not loaded)."""
    import os

    from desim.scenario.loading import parse_scenario, read_mapping

    data = read_mapping(path)
    if "study" in data:
        from desim.scenario.study import check_run_inputs, parse_study

        check_run_inputs(parse_study(data, source=path, base_dir=os.path.dirname(path) or ".").expand())
    else:
        from desim.core.behaviour import check_controller_inputs, controller_options

        scenario = parse_scenario(data, source=path)
        check_controller_inputs(scenario.controller, controller_options(scenario),
                                os.path.dirname(os.path.abspath(path)))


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
                   help="run all T steps even when every packet is home (or the run is idle)")
    p.add_argument("--idle-stop", action="store_true",
                   help="end the run if it goes idle (docs/scenario-reference.md, \"Ending idle runs\"), "
                        "where the scenario sets no idle_stop of its own")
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
    if args.idle_stop:
        scenario = with_idle_stop(scenario, args.file)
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
    from desim.core.jit import ensure_compiled

    ensure_compiled()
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
          + (f"ended idle at step {s['end_step']:,}  " if s.get("idle_stopped") else "")
          + f"simulated {s['end_step'] * scenario.step_seconds:.1f} s in {s['wall_seconds']:.1f} s wall")
    if s.get("stalled_packets"):
        print(f"warning: {s['stalled_packets']} packets did not move for 2000 steps while they "
              "had a route to their destination (livelock, DESIGN §4.6)", file=sys.stderr)
    print(f"results: {path}")
    return 0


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


def _add_replay(p: argparse.ArgumentParser) -> None:
    p.add_argument("run_dir", metavar="RUN_DIR", help="a run's result directory (results/<run id>)")
    p.add_argument("--out", required=True, metavar="FILE",
                   help="animation to write: .gif, .mp4 (needs ffmpeg) or .html (a self-contained "
                        "player with play/pause and a slider)")
    p.add_argument("--every", type=int, metavar="N",
                   help="steps per frame (default: the fewest that give at most 200 frames)")
    p.add_argument("--start", type=int, metavar="STEP", help="first step drawn (default: the run's first)")
    p.add_argument("--end", type=int, metavar="STEP", help="last step drawn (default: the run's last)")


def _cmd_replay(args: argparse.Namespace) -> int:
    """Draw a run (docs/replay.md); every input is checked before the first frame is drawn."""
    from analysis.replay import replay

    steps = replay(args.run_dir, args.out, every=args.every, start=args.start, end=args.end)
    print(f"{args.out}: written, {len(steps)} frames of steps {steps[0]}..{steps[-1]}")
    return 0
