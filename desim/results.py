"""A run's results (summary and traces) and their atomic writing (docs/results.md)."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

__all__ = ["RunResult", "run_id", "write_run", "read_run", "write_atomic_bytes",
           "write_atomic_text"]


def run_id(scenario_name: str, scenario_hash: str, controller: str, seed: int) -> str:
    """``<name>-<hash[:12]>-<controller>-s<seed>``: unique per (scenario content, controller,
    seed), readable in a directory listing."""
    safe = "".join(c if c.isalnum() or c in "._-" else "_" for c in scenario_name)
    return f"{safe}-{scenario_hash[:12]}-{controller}-s{seed}"


@dataclass
class RunResult:
    """What `desim.run` returns: ``summary`` (dict, docs/results.md) and ``traces``
    (``{"agents": DataFrame, "steps": DataFrame}``), plus the scenario as plain data."""

    summary: dict[str, Any]
    traces: dict[str, pd.DataFrame]
    scenario: dict[str, Any] = field(default_factory=dict)
    patterns: Any = None   # recorded observation patterns, when asked for

    @property
    def fitness(self) -> float:
        return float(self.summary["fitness"])


def write_atomic_text(path: Path, text: str) -> None:
    """Write a text file so that readers see the old content or the new, never a part."""
    write_atomic_bytes(path, text.encode())


def write_atomic_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write a file so that readers see the old content or the new, never a part."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_run(result: RunResult, out_dir: str | os.PathLike, name: str | None = None) -> Path:
    """Write ``summary.json``, ``agents.parquet``, ``steps.parquet`` and ``scenario.yaml`` into
    ``out_dir/<run id>/`` atomically: everything goes to a hidden temporary directory that is
    renamed into place when complete, so a run directory that exists is always whole.
    An existing directory of the same run is replaced."""
    import yaml

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    s = result.summary
    name = name or run_id(s["scenario"], s["scenario_hash"], s["controller"], s["seed"])
    final = out / name
    tmp = Path(tempfile.mkdtemp(dir=out, prefix=f".{name}.tmp-"))
    try:
        (tmp / "summary.json").write_text(json.dumps(s, indent=2, sort_keys=True) + "\n")
        for key, df in result.traces.items():
            df.to_parquet(tmp / f"{key}.parquet", index=False)
        (tmp / "scenario.yaml").write_text(yaml.safe_dump(result.scenario, sort_keys=False))
        if result.patterns is not None:
            result.patterns.save(tmp / "patterns.npz")
        if final.exists():
            old = out / f".{name}.old-{os.getpid()}"
            os.replace(final, old)
            os.replace(tmp, final)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return final


def read_run(run_dir: str | os.PathLike) -> RunResult:
    """Read a run directory written by `write_run`."""
    import yaml

    d = Path(run_dir)
    summary = json.loads((d / "summary.json").read_text())
    traces = {p.stem: pd.read_parquet(p) for p in sorted(d.glob("*.parquet"))}
    scen = yaml.safe_load((d / "scenario.yaml").read_text()) if (d / "scenario.yaml").exists() else {}
    return RunResult(summary, traces, scen)
