"""The 49-component observation pattern every agent forms each step, and its recording."""

from __future__ import annotations

import os
from collections.abc import Iterable
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np

from desim.errors import DesimError
from desim.sensing.observation import Observation
from desim.sensing.pattern_kernels import (
    noise_states,
    pattern_selections,
    pattern_step,
    push_windows,
    round_columns,
)
from radio import noise_state
from radio.noise import NOISE_STATE_EDGES_DBM, TOP_EDGE_DBM

if TYPE_CHECKING:  # the simulation is only passed through to observers; no import cycle at runtime
    from desim.core.simulation import Simulation

__all__ = [
    "N_COMPONENTS", "PARTS", "PATTERN_COMPONENTS", "SENTINEL", "WINDOWS",
    "PatternBuilder", "PatternRecorder", "load_patterns",
]

Step = int
PathLike = str | os.PathLike

SENTINEL: float = -1.0
"""Value of a component that has no referent (no such neighbour, no wall, no jammer)."""

WINDOWS: tuple[Step, ...] = (10, 100, 500, 1000)
"""History windows (steps, the current one included) of the sink/source statistics."""


def _network_components() -> tuple[tuple[str, str], ...]:
    names = ["neighbourhood_size", "sink_id", "source_id"]
    for w in WINDOWS:
        names += [f"unique_sinks_{w}", f"sink_changes_{w}",
                  f"unique_sources_{w}", f"source_changes_{w}"]
    names += ["jamming_strength", "noise_state"]
    return tuple((n, "network") for n in names)


def _packet_components() -> tuple[tuple[str, str], ...]:
    names = ["packets_held"]
    for kind in ("swarm", "node"):
        for rel in ("closest", "sinkward", "sourceward"):
            names += [f"{kind}_{rel}_has_packet", f"{kind}_{rel}_full"]
    return tuple((n, "packets") for n in names)


def _distance_components() -> tuple[tuple[str, str], ...]:
    names = ["source_sink_distance"]
    for rel in ("closest", "sinkward", "sourceward"):
        names += [f"swarm_{rel}_distance", f"swarm_{rel}_rx"]
    names += ["swarm_rough_sinkward_distance"]
    for rel in ("closest", "sinkward", "sourceward"):
        names += [f"node_{rel}_distance", f"node_{rel}_rx"]
    names += ["wall_distance"]
    return tuple((n, "distance") for n in names)


PATTERN_COMPONENTS: tuple[tuple[str, str], ...] = (
    _network_components() + _packet_components() + _distance_components())
"""(name, part) of the 49 components in DESIGN §4.9 order (docs/observation.md defines each)."""

N_COMPONENTS: int = len(PATTERN_COMPONENTS)

# Read-only so that no caller can change the split the DHGN sub-HGNs rely on.
PARTS: Mapping[str, tuple[int, int]] = MappingProxyType(
    {"network": (0, 21), "packets": (21, 34), "distance": (34, 49)})
"""Half-open component index range [start, stop) of each DHGN part."""

_NOISE_EDGES = np.array(NOISE_STATE_EDGES_DBM, float)   # ascending
_COL = MappingProxyType({name: i for i, (name, _) in enumerate(PATTERN_COMPONENTS)})
_RING = max(WINDOWS)
# Relative slack of the ±45° test so a neighbour exactly on the edge is inside despite rounding.
_ANGLE_RTOL = 1e-9


def _cols(names: list[str]) -> np.ndarray:
    """Read-only (k,) index array of the named components (a constant, so not writable)."""
    idx = np.array([_COL[name] for name in names], np.intp)
    idx.setflags(write=False)
    return idx


# The neighbour selections (kind, relation), each giving one neighbour per agent or none; the
# last (roughly sink-ward) has a distance column only.
_SELECTIONS = (("swarm", "closest"), ("swarm", "sinkward"), ("swarm", "sourceward"),
               ("node", "closest"), ("node", "sinkward"), ("node", "sourceward"),
               ("swarm", "rough_sinkward"))
_HAS_COLS = _cols([f"{k}_{r}_has_packet" for k, r in _SELECTIONS[:6]])
_FULL_COLS = _cols([f"{k}_{r}_full" for k, r in _SELECTIONS[:6]])
_DIST_COLS = _cols([f"{k}_{r}_distance" for k, r in _SELECTIONS])
_RX_COLS = _cols([f"{k}_{r}_rx" for k, r in _SELECTIONS[:6]])
_NET_COLS = _cols(["neighbourhood_size", "sink_id", "source_id", "jamming_strength",
                   "noise_state"])
_MORE_COLS = _cols(["packets_held", "source_sink_distance", "wall_distance"])
_NBR_COLS = np.concatenate([_HAS_COLS, _FULL_COLS, _DIST_COLS, _RX_COLS])
_NBR_COLS.setflags(write=False)
_WINDOW_COLS = _cols([f"{q}_{w}" for w in WINDOWS for q in (
    "unique_sinks", "sink_changes", "unique_sources", "source_changes")])
# Metres and dBm: rounded to 0.1, non-finite (no referent) → SENTINEL.
_ROUND_COLS = _cols(["jamming_strength"] + [name for name, _ in PATTERN_COMPONENTS
                                            if name.endswith(("_distance", "_rx"))])


class PatternBuilder:
    """Forms every agent's 49-component pattern from the step's `Observation` (DESIGN §4.9).

    Call `update` once per step, in step order: the sink/source window statistics count calls,
    one call being one step. They are kept incrementally: a ring buffer of the last 1000 steps'
    sink and source node indices and change flags, and for each window a per-agent count of each
    node index, the number of distinct indices and the number of changes, all updated in O(A) per
    step and never recomputed from the history.

    Cost per step O(A·n) for A agents and n devices (finding the neighbour pairs; the selections
    are O(E) over the E ≤ A·n pairs); memory O(1000·A + A·N) for N network nodes.
    """

    def __init__(self, n_agents: int):
        if n_agents < 1:
            raise ValueError(f"n_agents: {n_agents} must be >= 1")
        self.n_agents = int(n_agents)
        A2 = 2 * self.n_agents                    # sinks in rows 0..A-1, sources in A..2A-1
        self._t = 0                               # updates so far
        self._ring_id = np.zeros((_RING, A2), np.int64)
        self._ring_chg = np.zeros((_RING, A2), np.int32)
        self._last = np.zeros(A2, np.int64)
        self._counts = np.zeros((len(WINDOWS), A2, 0), np.int32)   # grown to the node count
        self._unique = np.zeros((len(WINDOWS), A2), np.int64)
        self._changes = np.zeros((len(WINDOWS), A2), np.int64)
        self._windows = np.asarray(WINDOWS, np.int64)
        self.latest: np.ndarray | None = None
        """(A, 49) float64 pattern of the last `update`, None before the first."""

    def update(self, obs: Observation) -> np.ndarray:
        """(A, 49) float64 patterns of this step; also kept as `latest`.

        Values with a unit (m, dBm) are rounded to 0.1; counts, IDs, flags and the noise state are
        integers; SENTINEL (−1) marks a component with no referent. Cost O(A + links), over the
        observation's neighbour lists (`Observation.neighbour_lists`).
        """
        A = self.n_agents
        if obs.n_agents != A:
            raise ValueError(f"obs.n_agents: {obs.n_agents} must equal the builder's {A}")
        out = np.empty((A, N_COMPONENTS), np.float64)
        noise = np.ascontiguousarray(obs.noise_dbm, float)
        ptr, idx, ndist, nrx = obs.neighbour_lists()
        # The three parts in one compiled call (`desim.sensing.pattern_kernels.pattern_step`); the
        # parts write raw metres / dBm (±inf for no referent) and one pass rounds them all.
        status = pattern_step(
            out, _NET_COLS, _WINDOW_COLS, _NBR_COLS, _MORE_COLS, _ROUND_COLS, SENTINEL,
            np.ascontiguousarray(obs.positions, float), ptr, idx, ndist, nrx,
            np.ascontiguousarray(obs.fill, np.int64), int(obs.buffer),
            np.ascontiguousarray(obs.sink, np.int64), np.ascontiguousarray(obs.source, np.int64),
            np.ascontiguousarray(obs.sink_pos, float), np.ascontiguousarray(obs.source_pos, float),
            np.ascontiguousarray(obs.wall_dist, float), np.ascontiguousarray(obs.jam_dbm, float),
            noise, _NOISE_EDGES, TOP_EDGE_DBM, self._t, self._ring_id, self._ring_chg,
            self._last, self._counts, self._unique, self._changes, self._windows,
            1 - _ANGLE_RTOL)
        if status == 1:
            self._network(obs, out)               # grows the counts first (or raises)
            self._neighbours(obs, out)
            round_columns(out, _ROUND_COLS, SENTINEL)
        else:
            self._t += 1
            if status == 2:
                noise_state(noise)                # raises: NaN is not a power
        self.latest = out
        return out

    # -- network part -------------------------------------------------------------------------

    def _network(self, obs: Observation, out: np.ndarray) -> None:
        """The network part on arrays (the compiled `desim.sensing.pattern_kernels.pattern_network` does the
        same; this form runs, with `_neighbours`, when the window counts must first grow to a new
        node index)."""
        A = self.n_agents
        ar = np.arange(A)
        nbr = obs.nbr
        # An agent never counts itself, whatever the link list held.
        out[:, _COL["neighbourhood_size"]] = nbr.sum(axis=1) - nbr[ar, ar]
        ids = np.concatenate([obs.sink, obs.source]).astype(np.int64) - A
        out[:, _COL["sink_id"]] = ids[:A]
        out[:, _COL["source_id"]] = ids[A:]
        # Per window: unique sinks, sink changes, unique sources, source changes (§4.9 order).
        out[:, _WINDOW_COLS] = self._push(ids)
        out[:, _COL["jamming_strength"]] = obs.jam_dbm
        noise = np.ascontiguousarray(obs.noise_dbm, float)
        states = noise_states(noise, _NOISE_EDGES, TOP_EDGE_DBM)
        if states.min() < 0:
            noise_state(noise)                       # raises: NaN is not a power
        out[:, _COL["noise_state"]] = states

    def _push(self, ids: np.ndarray) -> np.ndarray:
        """Add one step's (2A,) node indices to the ring and the window counts, O(A) (compiled,
        `desim.sensing.pattern_kernels.push_windows`); returns the (A, 16) window columns."""
        if ids.size and ids.min() < 0:
            bad = int(ids.min()) + self.n_agents
            raise ValueError(f"sink/source device {bad} must be a network node (index >= "
                             f"{self.n_agents})")
        K = self._counts.shape[2]
        if ids.size and ids.max() >= K:
            # Grown, not sized up front, so the builder needs no node count; happens once per run.
            grow = int(ids.max()) + 1 - K
            self._counts = np.concatenate(
                [self._counts, np.zeros(self._counts.shape[:2] + (grow,), np.int32)], axis=2)
        block = push_windows(ids, self._t, self._ring_id, self._ring_chg, self._last,
                             self._counts, self._unique, self._changes, self._windows)
        self._t += 1
        return block

    # -- packets and distance parts -----------------------------------------------------------

    def _neighbours(self, obs: Observation, out: np.ndarray) -> None:
        """The packets and distance parts: for each agent, the closest neighbour of each of the
        seven selections (ties: the lower device index) and its packets, distance and signal,
        compiled (`desim.sensing.pattern_kernels.pattern_selections`): squared distances as x·x sums, the ±45°
        test as dot products (exact on the edge, no arccos)."""
        A = self.n_agents
        sink = np.ascontiguousarray(obs.sink_pos, float)
        src = np.ascontiguousarray(obs.source_pos, float)
        fill = np.ascontiguousarray(obs.fill, np.int64)
        pattern_selections(
            out, _NBR_COLS, _MORE_COLS, np.ascontiguousarray(obs.positions, float),
            *obs.neighbour_lists(), fill, int(obs.buffer), sink, src, np.ascontiguousarray(obs.wall_dist, float), A,
            1 - _ANGLE_RTOL)


class PatternRecorder:
    """Observer ``recorder(sim, obs)`` that stores every agent's pattern every step.

    Patterns are stored as values × 10 rounded to int32, exact for the pattern's one-decimal
    values, in preallocated chunks of about ``chunk_rows`` rows (A rows per step) so that growth
    never copies what is already stored. Memory 4·49 + 6 bytes per (agent, step) row; cost per
    step that of `PatternBuilder.update` plus O(A).

    label: the run's environment label (R-HGN training target); None is stored as "".
    chunk_rows: rows per preallocated chunk, rounded down to whole steps (at least one step).
    """

    def __init__(self, label: str | None, *, chunk_rows: int = 1 << 16):
        if chunk_rows < 1:
            raise ValueError(f"chunk_rows: {chunk_rows} must be >= 1")
        self.label: str = "" if label is None else str(label)
        self._chunk_rows = int(chunk_rows)
        self._builder: PatternBuilder | None = None
        self._chunks: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []   # (x10, step, agent)
        self._fill = 0                      # rows used in the last chunk
        self._loaded: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.latest: np.ndarray | None = None
        """(A, 49) float64 pattern of the last recorded step, None before the first."""

    def __call__(self, sim: Simulation | None, obs: Observation) -> None:
        """Form and store this step's patterns; ``sim`` is unused (the observer protocol)."""
        A = obs.n_agents
        if self._builder is None:
            if A > np.iinfo(np.int16).max + 1:
                raise ValueError(f"n_agents: {A} must be <= 32768 (agent ids are stored as int16)")
            self._builder = PatternBuilder(A)
        pat = self._builder.update(obs)
        self.latest = pat
        x10 = np.rint(pat * 10.0).astype(np.int32)
        step = np.int32(obs.step)
        agents = np.arange(A, dtype=np.int16)
        done = 0
        while done < A:
            if not self._chunks or self._fill == self._chunks[-1][0].shape[0]:
                rows = max(A, self._chunk_rows // A * A)
                self._chunks.append((np.empty((rows, N_COMPONENTS), np.int32),
                                     np.empty(rows, np.int32), np.empty(rows, np.int16)))
                self._fill = 0
            buf, st, ag = self._chunks[-1]
            k = min(A - done, buf.shape[0] - self._fill)
            buf[self._fill:self._fill + k] = x10[done:done + k]
            st[self._fill:self._fill + k] = step
            ag[self._fill:self._fill + k] = agents[done:done + k]
            self._fill += k
            done += k

    def __len__(self) -> int:
        """Number of stored (agent, step) rows."""
        n = 0 if self._loaded is None else self._loaded[0].shape[0]
        full = sum(c[0].shape[0] for c in self._chunks[:-1])
        return n + full + (self._fill if self._chunks else 0)

    def _arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        parts = []
        if self._loaded is not None:
            parts.append(self._loaded)
        for i, chunk in enumerate(self._chunks):
            n = self._fill if i == len(self._chunks) - 1 else chunk[0].shape[0]
            parts.append(tuple(a[:n] for a in chunk))
        if not parts:
            return (np.zeros((0, N_COMPONENTS), np.int32), np.zeros(0, np.int32),
                    np.zeros(0, np.int16))
        return tuple(np.concatenate([p[k] for p in parts]) for k in range(3))  # type: ignore

    def patterns_x10(self) -> np.ndarray:
        """(rows, 49) int32: the stored patterns × 10 (exact integers), rows in recording order."""
        return self._arrays()[0]

    def patterns(self) -> np.ndarray:
        """(rows, 49) float64: the stored patterns (agent-major within each step)."""
        return self._arrays()[0] / 10.0

    @property
    def steps(self) -> np.ndarray:
        """(rows,) int32 step of each stored row."""
        return self._arrays()[1]

    @property
    def agents(self) -> np.ndarray:
        """(rows,) int16 agent index of each stored row."""
        return self._arrays()[2]

    def save(self, path: PathLike) -> None:
        """Write a compressed npz with no pickled objects: patterns_x10 (rows, 49) int32, step
        (rows,) int32, agent (rows,) int16, label 0-d unicode, components (49,) unicode names.

        numpy appends ".npz" to a path without that suffix.
        """
        x10, step, agent = self._arrays()
        np.savez_compressed(
            path, patterns_x10=x10, step=step, agent=agent, label=np.array(self.label, dtype=str),
            components=np.array([name for name, _ in PATTERN_COMPONENTS], dtype=str))

    @classmethod
    def load(cls, path: PathLike) -> PatternRecorder:
        """A recorder holding the patterns of one file written by `save` (for reading; recording
        into it starts fresh windows). Raises DesimError on a file that is not such a record."""
        data = _read(path)
        rec = cls(data["label"])
        rec._loaded = (data["patterns_x10"], data["step"], data["agent"])
        if len(data["step"]):
            last = data["step"] == data["step"][-1]
            rec.latest = data["patterns_x10"][last] / 10.0
        return rec


def _read(path: PathLike) -> dict[str, Any]:
    """Validated arrays of one pattern file."""
    p = os.fspath(path)
    if os.path.isdir(p):              # a run directory written by desim.record.results.write_run
        p = os.path.join(p, "patterns.npz")
    try:
        with np.load(p, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError) as e:
        raise DesimError(f"{p}: cannot read a pattern file ({e}); write it with "
                         f"PatternRecorder.save") from e
    need = ("patterns_x10", "step", "agent", "label", "components")
    missing = [k for k in need if k not in data]
    if missing:
        raise DesimError(f"{p}: missing arrays {missing}; a pattern file holds {list(need)}")
    names = tuple(str(s) for s in data["components"])
    expected = tuple(name for name, _ in PATTERN_COMPONENTS)
    if names != expected:
        raise DesimError(f"{p}: components do not match this desim's {N_COMPONENTS}-component "
                         f"pattern; re-record the run")
    x10 = data["patterns_x10"]
    rows = x10.shape[0] if x10.ndim == 2 else -1
    if x10.ndim != 2 or x10.shape[1] != N_COMPONENTS or data["step"].shape != (rows,) \
            or data["agent"].shape != (rows,):
        raise DesimError(f"{p}: patterns_x10 {x10.shape}, step {data['step'].shape} and agent "
                         f"{data['agent'].shape} must be (rows, {N_COMPONENTS}), (rows,), (rows,)")
    return {"patterns_x10": x10.astype(np.int32, copy=False),
            "step": data["step"].astype(np.int32, copy=False),
            "agent": data["agent"].astype(np.int16, copy=False),
            "label": str(data["label"][()])}


def load_patterns(paths: PathLike | Iterable[PathLike]) -> tuple[np.ndarray, np.ndarray]:
    """(patterns (rows, 49) float64, labels (rows,) str) of one or many pattern files, in order.

    Each path is a file written by `PatternRecorder.save` or a run directory holding
    ``patterns.npz``; every row takes its file's label (R-HGN training over many runs).
    """
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    pats, labels = [], []
    for path in paths:
        data = _read(path)
        pats.append(data["patterns_x10"])
        # np.full(..., dtype=str) would truncate the label to one character; repeat keeps it.
        labels.append(np.repeat(np.array(data["label"], dtype=str), len(data["step"])))
    if not pats:
        return np.zeros((0, N_COMPONENTS)), np.zeros(0, dtype=np.str_)
    return np.concatenate(pats) / 10.0, np.concatenate(labels)
