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

__all__ = ["RunResult", "check_out_dir", "check_out_file", "run_id", "write_run", "read_run",
           "write_atomic_bytes", "write_atomic_text", "write_parquet"]


def _umask() -> int:
    """The process's umask (read by setting it and putting it back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def public(path: str | os.PathLike, directory: bool = False) -> None:
    """Give a file made by mkstemp (0600) or a directory made by mkdtemp (0700) the permissions
    an ordinary open() or mkdir() would: 0666 or 0777 less the umask. Results on a shared
    filesystem are then readable by whoever the umask allows, as every other file is."""
    os.chmod(path, (0o777 if directory else 0o666) & ~_umask())


def check_out_dir(path: str | os.PathLike, what: str = "--out") -> Path:
    """Create directory ``path`` if needed and check that a file can be written in it, before
    any work is done; a one-line DesimError (``--out: afile: exists and is not a directory``)
    otherwise. Returns the path."""
    from desim.errors import DesimError

    p = Path(path)
    if p.exists() and not p.is_dir():
        raise DesimError(f"{what}: {path}: exists and is not a directory")
    try:
        p.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=p, prefix=".desim-write-check.")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise DesimError(f"{what}: {path}: cannot write there ({exc.strerror or exc})") from None
    return p


def check_out_file(path: str | os.PathLike, what: str = "--out") -> Path:
    """Check that file ``path`` can be written (its directory is created if needed) before any
    work is done; a one-line DesimError otherwise."""
    from desim.errors import DesimError

    p = Path(path)
    if p.is_dir():
        raise DesimError(f"{what}: {path}: is a directory, not a file")
    if len(p.name.encode()) > 255:
        raise DesimError(f"{what}: {path}: file name longer than 255 bytes")
    check_out_dir(p.parent if str(p.parent) else ".", what)
    return p

def run_id(scenario_name: str, scenario_hash: str, controller: str, seed: int,
           early_stop: bool = True) -> str:
    """``<name>-<hash[:12]>-<controller>-s<seed>``: unique per (scenario content, controller,
    seed), readable in a directory listing. A run with early stop off (every step simulated, so
    longer traces) ends in ``-full``. At most 64 + 12 + 64 + 20 + 8 characters: names are bounded
    at validation, so an id always fits a file name."""
    safe = "".join(c if c.isalnum() or c in "._-" else "_" for c in scenario_name)[:64]
    ctl = "".join(c if c.isalnum() or c in "._-" else "_" for c in controller)[:64]
    return f"{safe}-{scenario_hash[:12]}-{ctl}-s{seed}" + ("" if early_stop else "-full")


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

    def link_graph(self, step: int):
        """The `networkx.Graph` of usable links at ``step`` (both directions at or above the
        sensitivity, on the mean budget): devices 0..n−1 as nodes (agents first, then network
        nodes) with ``kind`` ("agent" or "node"), ``name`` (agent index or node id) and
        ``pos`` (x, y metres at that step, when recorded), edges with ``rx_dbm`` (the weaker
        direction when the link was made). Replayed from the run's edge changes (edges.parquet),
        so O(changes up to ``step``); see `link_graphs` for many steps in one pass."""
        return next(iter(self.link_graphs([step]).values()))

    def link_graphs(self, steps) -> dict[int, Any]:
        """`link_graph` of each of ``steps`` (any order), replaying the edge changes once."""
        import networkx as nx

        edges = self.traces.get("edges")
        if edges is None:
            raise ValueError("this run has no edges trace (made before desim recorded one)")
        A = int(self.summary["n_agents"])
        names = [n["id"] for n in self.scenario.get("nodes", [])]
        agents = self.traces.get("agents")
        nodes = self.traces.get("nodes")
        wanted = sorted(set(int(s) for s in steps))
        out: dict[int, Any] = {}
        current: dict[tuple[int, int], float] = {}
        rows = edges.sort_values("step", kind="stable").itertuples(index=False)
        pending = next(rows, None)
        for step in wanted:
            while pending is not None and pending.step <= step:
                key = (int(pending.i), int(pending.j))
                if pending.added:
                    current[key] = float(pending.rx_dbm)
                else:
                    current.pop(key, None)
                pending = next(rows, None)
            g = nx.Graph(step=step)
            for a in range(A):
                g.add_node(a, kind="agent", name=a)
            for k, nid in enumerate(names):
                g.add_node(A + k, kind="node", name=nid)
            if agents is not None and len(agents):
                at = agents[agents["step"] == step]
                for a, x, y in zip(at["agent"].tolist(), at["x"].tolist(), at["y"].tolist()):
                    g.nodes[int(a)]["pos"] = (x, y)
            if nodes is not None and len(nodes):
                known = nodes[nodes["step"] <= step].groupby("node", observed=True).last()
                for nid, row in known.iterrows():
                    g.nodes[A + names.index(str(nid))]["pos"] = (float(row["x"]), float(row["y"]))
            g.add_edges_from((i, j, {"rx_dbm": v}) for (i, j), v in sorted(current.items()))
            out[step] = g
        return out


def write_atomic_text(path: Path, text: str) -> None:
    """Write a text file so that readers see the old content or the new, never a part."""
    write_atomic_bytes(path, text.encode())


def write_atomic_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write a file so that readers see the old content or the new, never a part."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        public(tmp)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


#: Rows per row group of a written trace. A long trace (agents.parquet of 50,000 steps holds
#: 400,000 rows) is converted and written one row group at a time, so writing it needs memory
#: for one group: the Parquet writer's dictionary encoders hold a group's distinct values
#: (24 MB for the agents' positions of Env 2.3 in one group; docs/performance.md, "Memory").
ROW_GROUP_ROWS = 16_384


def write_parquet(df: pd.DataFrame, path: str | os.PathLike,
                  rows: int = ROW_GROUP_ROWS) -> None:
    """``df.to_parquet(path, index=False)``, written ``rows`` rows at a time: each slice is
    converted to Arrow and written as one row group. The file reads back as the same frame
    (the same columns, values and dtypes, categorical and nullable ones included); only its
    row groups differ from a one-shot write."""
    if len(df) <= rows:
        df.to_parquet(path, index=False)
        return
    import pyarrow as pa
    import pyarrow.parquet as pq

    first = pa.Table.from_pandas(df.iloc[:rows], preserve_index=False)
    with pq.ParquetWriter(path, first.schema, compression="snappy") as writer:
        writer.write_table(first)
        del first
        for start in range(rows, len(df), rows):
            writer.write_table(pa.Table.from_pandas(df.iloc[start:start + rows],
                                                    preserve_index=False,
                                                    schema=writer.schema))


def write_run(result: RunResult, out_dir: str | os.PathLike, name: str | None = None) -> Path:
    """Write ``summary.json``, ``agents.parquet``, ``steps.parquet`` and ``scenario.yaml`` into
    ``out_dir/<run id>/`` atomically: everything goes to a hidden temporary directory that is
    renamed into place when complete, so a run directory that exists is always whole.
    An existing directory of the same run is replaced."""
    import yaml

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    s = result.summary
    name = name or run_id(s["scenario"], s["scenario_hash"], s["controller"], s["seed"],
                          s.get("early_stop", True))
    final = out / name
    remove_orphans(out)
    tmp = Path(tempfile.mkdtemp(dir=out, prefix=f".{name}.tmp-{_tmp_tag()}-"))
    try:
        public(tmp, directory=True)
        (tmp / "summary.json").write_text(json.dumps(s, indent=2, sort_keys=True) + "\n")
        for key, df in result.traces.items():
            write_parquet(df, tmp / f"{key}.parquet")
        (tmp / "scenario.yaml").write_text(yaml.safe_dump(result.scenario, sort_keys=False))
        if result.patterns is not None:
            result.patterns.save(tmp / "patterns.npz")
        if final.exists():
            old = out / f".{name}.old-{_tmp_tag()}-0"
            os.replace(final, old)
            os.replace(tmp, final)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return final


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_orphans(out: str | os.PathLike) -> None:
    """Remove the hidden temporary directories ``.<run id>.tmp-<pid>-*`` that a writer killed
    mid-write (kill -9) left in ``out``: those whose process is gone. A live writer's are kept."""
    import re

    pattern = re.compile(r"^\..+\.(?:tmp|old)-(\d+)-([0-9a-f]{8})-")
    try:
        entries = list(Path(out).iterdir())
    except OSError:
        return
    host = _host_tag()
    for p in entries:
        m = pattern.match(p.name)
        # Only this host's: a pid means nothing on another machine sharing the filesystem.
        if m and m.group(2) == host and int(m.group(1)) != os.getpid() and not _alive(int(m.group(1))):
            shutil.rmtree(p, ignore_errors=True)


def _host_tag() -> str:
    import hashlib
    import socket

    return hashlib.sha1(socket.gethostname().encode()).hexdigest()[:8]


def _tmp_tag() -> str:
    """``<pid>-<host hash>``: names a writer's temporaries so orphans can be told from work."""
    return f"{os.getpid()}-{_host_tag()}"


def read_run(run_dir: str | os.PathLike) -> RunResult:
    """Read a run directory written by `write_run`."""
    import yaml

    d = Path(run_dir)
    summary = json.loads((d / "summary.json").read_text())
    traces = {p.stem: pd.read_parquet(p) for p in sorted(d.glob("*.parquet"))}
    scen = yaml.safe_load((d / "scenario.yaml").read_text()) if (d / "scenario.yaml").exists() else {}
    return RunResult(summary, traces, scen)
