"""What the sub-commands share: progress options, the shipped designed directory, SIGTERM as a
clean stop, experiment-directory lines and the Dask client."""

from __future__ import annotations

import argparse
import sys

from desim.errors import DesimError

__all__ = []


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


def _respecified(specs: list, change, key: str, value) -> list:
    """``specs`` with every scenario replaced by ``change(scenario, path)`` (each distinct
    scenario once, so runs that shared one still do) and ``key: value`` recorded in the grid, so
    summaries and the report show the setting. A changed scenario has a new hash and run id."""
    import dataclasses

    cache: dict[int, object] = {}
    out = []
    for sp in specs:
        if id(sp.scenario) not in cache:
            cache[id(sp.scenario)] = change(sp.scenario, sp.scenario_path)
        out.append(dataclasses.replace(sp, scenario=cache[id(sp.scenario)],
                                       grid={**sp.grid, key: value}))
    return out


def _with_steps(specs: list, steps: int) -> list:
    """``specs`` with every scenario's ``steps`` set to ``steps`` (`_respecified`)."""
    from desim.scenario.fields import MAX_STEPS
    from desim.scenario.loading import parse_scenario, scenario_to_dict

    if not 1 <= steps <= MAX_STEPS:
        raise DesimError(f"--steps: {steps} must be 1..{MAX_STEPS:,}")
    return _respecified(specs, lambda sc, path: parse_scenario(
        {**scenario_to_dict(sc), "steps": steps}, source=path), "steps", steps)


def with_idle_stop(scenario, source: str):
    """``scenario`` with an ``idle_stop`` section at its defaults where it has none (``--idle-stop``:
    docs/scenario-reference.md, "Ending idle runs"); a new scenario, so a new hash and run id."""
    from desim.scenario.loading import parse_scenario, scenario_to_dict

    if scenario.idle_stop is not None:
        return scenario
    return parse_scenario({**scenario_to_dict(scenario), "idle_stop": {}}, source=source)


def idle_stop_specs(specs: list) -> list:
    """``specs`` with `with_idle_stop` applied to every scenario (``sweep --idle-stop``); the
    grid records ``idle_stop: on``."""
    return _respecified(specs, with_idle_stop, "idle_stop", "on")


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
