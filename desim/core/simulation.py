"""The simulation kernel: one run of one scenario, scheduled step by step on a SimPy environment."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import simpy

import radio

from desim.core import kernels as core_kernels

from desim.net import kernels as net_kernels

from desim.sensing import kernels as sensing_kernels
from desim.core.behaviour import NO_TX, ControllerContext, make_controller
from desim.errors import DesimError
from desim.record.linkstats import LinkStats
from desim.core.seeds import Streams
from desim.sensing.observation import Observation, Sensing
from desim.net.traffic import Traffic
from desim.record.trace import Trace

__all__ = ["Simulation"]

# Phase offset inside a step (SimPy's clock counts steps), in DESIGN §3 order. Sensing,
# decisions, contention (its mini-slots ordered within one call, see Simulation._contend),
# reception, the agents' move and the mobile nodes' move run at the step's start in one
# resumption of the step process (no other process acts in between); the periodic work at
# _PERIODIC, where the stage process can react to a finished stage.
_PERIODIC = 0.90
#: Liveness (DESIGN §4.6): a packet that has not moved for _STALL_STEPS steps while its holder
#: has a route to its destination is flagged; checked every _STALL_EVERY steps.
_STALL_STEPS = 2000
_STALL_EVERY = 100


def _primary_pair(out_pct: np.ndarray, in_pct: np.ndarray) -> tuple[int, int]:
    """The stage's main origin → destination (highest out %, highest in % among the others;
    first in file order on ties). Traces report its connectivity."""
    o = int(np.argmax(out_pct))
    w = in_pct.astype(float).copy()
    w[o] = -1.0
    return o, int(np.argmax(w))


def _served_pairs(out_pct: np.ndarray, in_pct: np.ndarray) -> list[tuple[int, int]]:
    """The stage's traffic pairs, dealt out to the agents as home pairs (`Sensing`): every node
    with ``out`` > 0 to every other node with ``in`` > 0, heaviest first (out % × in %, file
    order on ties), one orientation per pair of nodes (A→B and B→A are the same chain). The
    first is `_primary_pair`'s when the main origin's heaviest destination is unique."""
    cand = []
    for o in np.flatnonzero(out_pct > 0):
        for d in np.flatnonzero(in_pct > 0):
            if d != o:
                cand.append((-float(out_pct[o] * in_pct[d]), int(o), int(d)))
    cand.sort()
    pairs: list[tuple[int, int]] = []
    seen: set[frozenset] = set()
    for _, o, d in cand:
        if frozenset((o, d)) not in seen:
            seen.add(frozenset((o, d)))
            pairs.append((o, d))
    return pairs or [_primary_pair(out_pct, in_pct)]


#: Bytes a run holds per pair of devices (the dense received-power, link and neighbour
#: matrices of a step, measured: 2,000 agents take about 330 MB above the interpreter's own).
_BYTES_PER_PAIR = 100
#: Bytes per agent per recorded trace step (behaviour, prediction, selected, x, y), times three
#: for the growing arrays and the frame and file built from them at the end.
_BYTES_PER_TRACE_CELL = 12 * 3


def make_path_loss(settings: Any) -> "radio.PathLoss":
    """The path-loss model a scenario's ``radio`` settings name (``model``, default
    log_distance), built by its registered factory (desim.core.registry, group desim.propagation)."""
    from desim.core import registry

    data = {**_RADIO_MODEL_DEFAULTS, **dict(settings)}   # fields, defaults included
    try:
        return registry.load("desim.propagation", data["model"])(data)
    except (ValueError, KeyError) as exc:
        raise DesimError(f"radio.model: {data['model']}: {exc}") from None


_RADIO_MODEL_DEFAULTS = {"model": "log_distance", "frequency_hz": 2.4e9, "antenna_height_m": 0.2,
                         "path_loss_exponent": 2.5, "reference_distance_m": 1.0,
                         "reference_loss_db": 40.05}


def make_mac(sc: Any, rng: np.random.Generator, n_devices: int) -> Any:
    """The medium-access rule a scenario's ``mac.kind`` names (default csma), built by its
    registered factory (desim.core.registry, group desim.mac) with the run's mac stream."""
    from desim.core import registry

    mac = dict(sc.mac)   # the fields themselves: the canonical form leaves defaults out
    try:
        return registry.load("desim.mac", mac["kind"])(mac, dict(sc.radio), rng=rng,
                                                       n_devices=n_devices)
    except ValueError as exc:
        raise DesimError(f"mac: {exc}") from None


def memory_estimate(sc: Any, steps: int, trace_every: int = 1) -> int:
    """Bytes a run of scenario ``sc`` for ``steps`` steps may hold at its peak, beyond the
    interpreter and libraries (~300 MB): the pairwise matrices, the traces, the buffers and the
    packet table. An upper estimate: early stop usually ends a run sooner."""
    n = sc.swarm.size + len(sc.nodes)
    pairs = _BYTES_PER_PAIR * n * n
    traces = _BYTES_PER_TRACE_CELL * sc.swarm.size * (steps // max(1, trace_every) + 1)
    buffers = 16 * n * sc.swarm.buffer
    packets = 100 * sc.total_packets
    return int(pairs + traces + buffers + packets)


def _available_bytes() -> int | None:
    """MemAvailable of /proc/meminfo (Linux), or None where it cannot be read."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def check_memory(sc: Any, steps: int, trace_every: int = 1) -> None:
    """Refuse (DesimError, before anything is allocated) a run whose `memory_estimate` exceeds
    the memory this machine has available, rather than fail part-way with a numpy traceback."""
    need = memory_estimate(sc, steps, trace_every)
    have = _available_bytes()
    if have is not None and need > have:
        raise DesimError(
            f"swarm.size: a run of {sc.swarm.size:,} agents for {steps:,} steps needs about "
            f"{need / 2**30:.1f} GiB and this machine has {have / 2**30:.1f} GiB available "
            "(estimate; fewer agents or steps, or --trace-every N, use less; "
            "docs/scenario-reference.md#limits)")


@dataclass(frozen=True)
class SimState:
    """`Simulation.state`: where a run is. Positions in metres; ``behaviour`` the active
    behaviour number of each agent; ``buffer_fill`` packets each agent holds."""

    step: int
    stage: int
    positions: np.ndarray        # (A, 2) agents
    node_positions: np.ndarray   # (N, 2) network nodes
    behaviour: np.ndarray        # (A,) int8
    buffer_fill: np.ndarray      # (A,) int
    delivered: int
    acknowledged: int
    packets: int
    finished: bool
    completed_step: int | None


class Simulation:
    """Everything of one run: world state as numpy arrays over devices, the radio channel, the
    traffic, the controller and the SimPy environment that orders their work.

    Devices are indexed agents ``0..A−1`` then network nodes ``A..A+N−1``.

    Parameters
    ----------
    scenario: a validated `desim.scenario.schema.Scenario`.
    controller: controller name (``mb1``, ``mb2``, ``mb3``, ``rand``, ``rhgn``).
    seed: run seed, combined with the scenario's own seed into the run's root SeedSequence.
    steps: override of the scenario's T.
    early_stop: end at the first step at which every packet is delivered and acknowledged
        (the benchmark turns it off to time full-length runs).
    debug: check packet conservation every step.
    observers: callables ``f(sim, obs)`` called after sensing each step (pattern recording).
    """

    def __init__(
        self,
        scenario: Any,
        controller: str = "mb1",
        seed: int = 0,
        *,
        steps: int | None = None,
        early_stop: bool = True,
        debug: bool = False,
        trace_every: int = 1,
        observers: list[Callable[["Simulation", Observation], None]] | None = None,
        scenario_dir: str | None = None,
        progress: Callable[[int, int], None] | None = None,
    ) -> None:
        sc = scenario
        self.scenario = sc
        self.controller_name = controller
        self.seed = int(seed)
        self.T = int(steps if steps is not None else sc.steps)
        if self.T <= 0:
            raise DesimError(f"steps: {self.T} must be >= 1")
        check_memory(sc, self.T, trace_every)
        self.dt = float(sc.step_seconds)
        self.early_stop = early_stop
        self.debug = debug
        self.observers = list(observers or [])
        self.progress = progress
        self.streams = Streams(sc.seed, self.seed)

        sw = sc.swarm
        self.A = A = int(sw.size)
        self.node_ids = [nd.id for nd in sc.nodes]
        self.N = N = len(self.node_ids)
        self.n = A + N
        self.max_speed = float(sw.max_speed)
        self.radius = float(sw.collision_radius)
        self.buffer = int(sw.buffer)
        self.lidar_range = float(sw.lidar_range)
        self.arena = (float(sc.arena.width), float(sc.arena.height))

        # -- radio ------------------------------------------------------------------------------
        r = sc.radio
        self.path_loss = make_path_loss(r)
        segs, att = sc.wall_segments()
        self.walls = radio.Walls(segs, att)
        self.has_walls = len(segs) > 0
        self.jammer_ids = [j.id for j in sc.jammers]
        jpos = np.array([j.position for j in sc.jammers], float).reshape(-1, 2)
        jpow = np.array([j.power_dbm for j in sc.jammers], float)
        self.jammers = radio.Jammers(jpos, jpow, self.path_loss, self.walls)
        self.shadowing = radio.Shadowing(r.shadowing_sigma_db, r.shadowing)
        self.channel = radio.Channel(
            self.path_loss, self.walls, self.jammers,
            tx_power_dbm=r.tx_power_dbm, noise_floor_dbm=r.noise_floor_dbm,
            sensitivity_dbm=r.sensitivity_dbm, snir_threshold_db=r.snir_threshold_db,
            carrier_sense_dbm=r.carrier_sense_dbm, shadowing=self.shadowing,
        )
        self.sensitivity = float(r.sensitivity_dbm)
        self.noise_floor = float(r.noise_floor_dbm)
        self.backoff_base = int(r.backoff_slots)
        self.mac = make_mac(sc, self.streams.mac, self.n)

        # -- world ------------------------------------------------------------------------------
        self.positions = np.zeros((self.n, 2))
        self.positions[A:] = np.array([nd.position for nd in sc.nodes], float)
        #: (step, node, x, y) at the start and whenever a node moved (nodes.parquet)
        self.node_track: list[tuple[int, int, float, float]] = [
            (0, i, float(x), float(y)) for i, (x, y) in enumerate(self.positions[A:].tolist())]
        self.positions[:A] = self._place_agents(self.streams.placement)
        self.active_jammers = np.zeros(len(self.jammer_ids), bool)
        self._jamming = False          # some jammer is active
        self._jam_key = self.active_jammers.tobytes()   # the active set, as cache keys
        self._jam_off = np.zeros(0, np.intp)   # indices of the inactive jammers
        self.noise_dbm = np.full(A, self.noise_floor)
        self.undecoded_dbm = np.full(A, -np.inf)
        self.loud_dir = np.zeros((A, 2))
        self.velocity = np.zeros((A, 2))
        self._pos_version = 0
        self._geom_key = None
        self._base_key = None          # (channel generation or None, jammers) of _base_mw
        # Sensed with no walls: distance inf, direction (0, 0); with no jammer active: power
        # -inf, direction (0, 0) (shared, read-only).
        self._no_walls = (np.full(A, np.inf), np.zeros((A, 2)))
        self._no_jamming = (np.full(A, -np.inf), np.zeros((A, 2)))
        for arr in self._no_walls + self._no_jamming:
            arr.setflags(write=False)
        self._wall_d, self._wall_dir = self._no_walls
        self._base_mw = np.zeros(A)    # floor + active jammers at each agent, mW (via dBm)
        self._floor_mw = 10.0 ** (self.noise_floor / 10.0)
        # What a step with no transmission receives: nothing.
        self._silence = radio.Reception([], [], np.empty((0, self.n)), np.zeros(self.n), None,
                                        self.sensitivity, float(r.snir_threshold_db))

        # -- traffic ----------------------------------------------------------------------------
        self.traffic = Traffic(A, N, self.buffer)
        self.total_packets = int(sum(st.packets for st in sc.stages))
        self.stage = -1
        self._stage_pcts: list[tuple[np.ndarray, np.ndarray]] = []
        for st in sc.stages:
            out = np.array([self._pct(st, nid, "out") for nid in self.node_ids], float)
            inn = np.array([self._pct(st, nid, "in") for nid in self.node_ids], float)
            self._stage_pcts.append((out, inn))
        self.sensing = Sensing(A, self.positions[A:], _served_pairs(*self._stage_pcts[0]),
                               noise_limit_dbm=float(r.sensitivity_dbm - r.snir_threshold_db))
        self._waypoints: dict[int, list[np.ndarray]] = {}
        self._node_step = float(sc.node_speed) * self.dt    # m a mobile node moves per step

        # -- controller -------------------------------------------------------------------------
        labels = list(getattr(sc, "_labels", []) or [])
        options = {}
        if getattr(sc, "rhgn", None) is not None:
            options = sc.rhgn.model_dump() if hasattr(sc.rhgn, "model_dump") else dict(sc.rhgn)
        ctx = ControllerContext(n_agents=A, rng=self.streams.behaviour, options=options,
                                labels=labels, scenario_dir=scenario_dir, dt=self.dt,
                                behaviour_params={k: dict(v) for k, v in sc.behaviours.items()})
        self.controller = make_controller(controller, ctx)

        # -- outputs ----------------------------------------------------------------------------
        self.trace = Trace(self.T, A, trace_every)
        self.links = LinkStats(self.sensitivity)
        self.end_step: int | None = None
        self.completed_step: int | None = None   # T_s of a run that delivered everything
        self.transmissions = 0
        self.stalls: dict[int, tuple[int, int]] = {}   # packet -> (holder, step first flagged)
        self.starved: dict[int, tuple[int, int]] = {}  # the same for contention-starved packets
        self.blocked: dict[int, tuple[int, int]] = {}  # ... and for back-pressure (next hops full)
        self.last_obs: Observation | None = None

        # -- kernel -----------------------------------------------------------------------------
        self.env = simpy.Environment()
        self._finished = self.env.event()
        self._stage_done = self.env.event()
        self.env.process(self._stages())
        self.env.process(self._steps())

    # ------------------------------------------------------------------------------------------
    @staticmethod
    def _pct(stage: Any, node_id: str, key: str) -> float:
        tr = stage.traffic.get(node_id) if hasattr(stage.traffic, "get") else None
        if tr is None:
            return 0.0
        return float(getattr(tr, "in_" if key == "in" else key))

    def _place_agents(self, rng: np.random.Generator) -> np.ndarray:
        """Uniform in the start region, clear of walls by the collision radius (rejection)."""
        start = self.scenario.swarm.start
        out = np.zeros((self.A, 2))
        filled = 0
        for _ in range(1000):
            k = max(4 * (self.A - filled), 16)
            if getattr(start, "rect", None) is not None:
                (x0, y0), (x1, y1) = start.rect
                pts = np.column_stack([rng.uniform(min(x0, x1), max(x0, x1), k),
                                       rng.uniform(min(y0, y1), max(y0, y1), k)])
            else:
                c = np.asarray(start.center, float)
                rad = float(start.radius) * np.sqrt(rng.random(k))
                ang = rng.uniform(0, 2 * np.pi, k)
                pts = c + np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])
            w, h = self.arena
            inside = ((pts[:, 0] >= self.radius) & (pts[:, 0] <= w - self.radius)
                      & (pts[:, 1] >= self.radius) & (pts[:, 1] <= h - self.radius))
            dist, _ = self.walls.distance_to_nearest(pts)
            good = pts[inside & (dist > self.radius)]
            take = min(len(good), self.A - filled)
            out[filled:filled + take] = good[:take]
            filled += take
            if filled == self.A:
                return out
        raise DesimError("swarm.start: no room for the agents clear of walls in the start region")

    # -- periodic processes ---------------------------------------------------------------------
    def _begin_stage(self, index: int) -> None:
        sc = self.scenario
        st = sc.stages[index]
        self.stage = index
        out, inn = self._stage_pcts[index]
        self.traffic.start_stage(index, int(st.packets), out, inn, self.streams.traffic)
        active = set(st.jammers_active)
        self.active_jammers = np.array([j in active for j in self.jammer_ids], bool)
        self._jamming = bool(self.active_jammers.any())
        self._jam_key = self.active_jammers.tobytes()
        self._jam_off = np.flatnonzero(~self.active_jammers)   # inactive jammers
        self.shadowing.reset()
        self.sensing.set_default_pairs(_served_pairs(out, inn))
        self._pair = tuple(self.A + i for i in _primary_pair(out, inn))
        self._waypoints = {}
        for nid, pts in (st.waypoints or {}).items():
            self._waypoints[self.A + self.node_ids.index(nid)] = [np.asarray(p, float) for p in pts]

    def _stages(self):
        """Stage changes and jammer schedules: each stage starts when the previous one's data
        and acknowledgements are all home; after the last, the run is finished."""
        for index in range(len(self.scenario.stages)):
            self._begin_stage(index)
            yield self._stage_done
            self._stage_done = self.env.event()
        if self.early_stop and not self._finished.triggered:
            self._finished.succeed()

    def _move_nodes(self) -> None:
        """Mobile nodes follow their stage's waypoints in straight lines at node_speed."""
        for dev, pts in self._waypoints.items():
            budget = self._node_step
            pos = self.positions[dev]
            while pts and budget > 0:
                vec = pts[0] - pos
                d = float(np.hypot(*vec))
                if d <= budget:
                    pos = pts.pop(0).copy()
                    budget -= d
                else:
                    pos = pos + vec * (budget / d)
                    budget = 0.0
            if np.any(self.positions[dev] != pos):
                self.positions[dev] = pos
                self._pos_version += 1
                self.node_track.append((self.traffic.now, dev - self.A, float(pos[0]), float(pos[1])))

    def _steps(self):
        """The step loop: sense, decide, contend, receive, move the agents then the mobile nodes,
        periodic work (DESIGN §3)."""
        env = self.env
        for k in range(self.T):
            self.traffic.now = k
            obs = self._sense(k)
            intents = self._decide(obs)
            self._contend(intents)
            self._receive(intents)
            self._move()
            self._move_nodes()
            yield env.timeout(k + _PERIODIC - env.now)
            if self._periodic(k, obs):
                # Let the stage process react to the finished stage within this step (next
                # stage's packets exist from step k+1; a finished run ends at T_s = k+1).
                yield env.timeout(0)
                if self._finished.triggered:
                    self.end_step = k + 1
                    return
            if self.progress is not None and (k + 1) % 500 == 0:
                self.progress(k + 1, self.T)
            yield env.timeout(k + 1 - env.now)
        self.end_step = self.T
        if not self._finished.triggered:
            self._finished.succeed()

    # -- phases ---------------------------------------------------------------------------------
    def _geometry(self):
        """Everything sensed that depends only on positions and the active jammers: beacon
        neighbours, LIDAR wall distances, jamming power and direction. Recomputed only when a
        device moved or the jammer set changed (agents in equilibrium leave it untouched)."""
        key = (self._pos_version, self._jam_key)
        if key == self._geom_key:
            return self._geom
        A = self.A
        self.channel.update(self.positions)
        if self.channel.dense:
            nb = self.channel.beacon_matrix(self.active_jammers, A)
            self._links = None                   # the link list only if hop counts are asked
        else:
            self._links = self.channel.beacon_links(self.active_jammers)
            nb = self.sensing.neighbours(self.positions, self._links)
        self._hops = None
        pos = self.positions[:A]
        if self.has_walls:
            wd, wdir = self.walls._nearest(pos)     # positions validated by the channel
            self._wall_d, self._wall_dir = wd, wdir     # unclipped, for the move phase
            wd, wdir = sensing_kernels.lidar_view(wd, wdir, self.lidar_range)
        else:
            wd, wdir = self._no_walls                 # inf and (0, 0), never written
        if self._jamming:
            # The summed power of the active jammers and the direction of the strongest.
            pw = self.channel.jammer_dbm(A)           # Jammers.power_dbm_at, all active
            if self._jam_off.size:
                pw[:, self._jam_off] = -np.inf
            # Some jammer is active and its power finite: the sum is positive, its log finite.
            jdbm = 10.0 * np.log10(np.power(10.0, pw / 10.0).sum(axis=1))
            jdir = sensing_kernels.strongest_direction(pw, self.jammers.positions, pos)
        else:
            jdbm, jdir = self._no_jamming
        self._geom = (nb, (wd, wdir), (jdbm, jdir))
        self._geom_key = key
        return self._geom

    def _hop_matrix(self) -> np.ndarray:
        """(n, N) hops from every device to every node over the beacon graph; cached with the
        geometry (recomputed only after something moved). Breadth-first from each node over
        the reversed links (`desim.net.kernels.hop_counts`); hop counts are small integers, exact
        as float64, inf where no route."""
        if self._hops is None:
            if self.channel.dense:
                links = self.channel.beacon_adjacency(self.active_jammers)
            else:
                if self._links is None:
                    self._links = self.channel.beacon_links(self.active_jammers)
                src, dst, _ = self._links
                links = np.zeros((self.n, self.n), bool)
                links[src, dst] = True
            self._hops = net_kernels.hop_counts(links, self.A, self.N)
        return self._hops

    def _sense(self, step: int) -> Observation:
        nb, walls_sense, jam_sense = self._geometry()
        # Traffic.head of every agent: the first column of the queued table sensing reads too.
        heads = self.traffic.queued(self.buffer)[:, 0].copy()
        obs = self.sensing.observe(
            step, self.positions, nb, self.traffic.fill, heads,
            self.traffic.origins, self.traffic.dests, walls_sense, jam_sense,
            self.noise_dbm, self.buffer, self.max_speed, self.lidar_range,
            self.traffic.queues, self.traffic.room_for, self.traffic.by_dest,
            self.traffic.room_table, self.traffic.queued,
        )
        obs.extra["stage"] = self.stage
        obs.extra["recover"] = self.traffic.recover
        obs.extra["last_tried"] = self.traffic.last_tried
        obs.extra["hops"] = self._hop_matrix
        obs.extra["undecoded_dbm"] = self.undecoded_dbm
        obs.extra["loud_dir"] = self.loud_dir
        for f in self.observers:
            f(self, obs)
        self.last_obs = obs
        return obs

    def _decide(self, obs: Observation) -> list[tuple[int, int, int]]:
        """Intents as (sender, target, packet); target radio.BROADCAST with packet −1 for a
        belief broadcast."""
        A = self.A
        dec = self.controller.decide(obs)
        self.velocity = dec.velocity
        intents: list[tuple[int, int, int]] = []
        bcast = self.controller.broadcasting(obs.step)
        for a, b, t, p in zip(range(A), np.asarray(bcast).tolist(),
                              np.asarray(dec.target).tolist(), np.asarray(dec.packet).tolist()):
            if b:
                intents.append((a, radio.BROADCAST, -1))
            elif t != NO_TX and p >= 0:
                intents.append((a, int(t), int(p)))
        intents.extend(self._node_intents(obs))
        sent = [i for i in intents if i[2] >= 0]
        self.traffic.tried([i[0] for i in sent], [i[2] for i in sent])
        return intents

    def _node_intents(self, obs: Observation) -> list[tuple[int, int, int]]:
        """Each node with waiting packets hands its head packet to the agent in range with room
        that is closest to the packet's destination (or straight to the destination node);
        compiled (`desim.net.kernels.handover`)."""
        A = self.A
        heads = [q[0] if q else -1 for q in self.traffic.queues[A:]]     # Traffic.head
        if max(heads) < 0:
            return []
        targets = net_kernels.handover(np.array(heads, np.int64), self.traffic.dests,
                                    self.channel.mean_rx_dbm,
                                    np.ascontiguousarray(obs.nbr, bool), obs.room_array(),
                                    np.ascontiguousarray(self.positions), self.sensitivity)
        return [(A + c, t, h) for c, (t, h) in enumerate(zip(targets.tolist(), heads))
                if t >= 0]

    def _contend(self, intents: list[tuple[int, int, int]]) -> None:
        """Open the step's channel and let the MAC (``mac.kind``, radio.mac) start the intents it
        admits; CSMA by default."""
        self._step_channel = ch = self.channel.begin_step(self.streams.radio, self.active_jammers)
        self._started = self.mac.contend(ch, intents, self.traffic.now) if intents else []

    def _receive(self, intents) -> None:
        ch = self._step_channel
        started = self._started
        self.transmissions = len(started)
        A = self.A
        if not started:
            self._hearing(None)
            return
        rec = ch.resolve()
        taken = rec.taken.tolist()
        for k, (snd, tgt, pkt) in enumerate(started):
            if tgt == radio.BROADCAST:
                payload = self.controller.belief(snd)
                for r in rec.decoded_by(k):
                    if r < A:
                        self.controller.receive_belief(int(r), payload)
            elif taken[tgt] == k and self.traffic.has_room(tgt, pkt):
                self.traffic.sent(pkt, True)
                self.traffic.transfer(pkt, snd, tgt)
            else:
                self.traffic.sent(pkt, False)
        self._hearing(rec)

    def _hearing(self, rec: radio.Reception | None) -> None:
        """What each agent heard this step, sensed at the next: total noise (floor + jammers +
        other transmissions, DESIGN §4.3) and the part of it above the floor that it could not
        decode (jammers, collisions, overheard weaker packets) with the direction of the
        strongest undecoded transmission — MB-3's jamming detector and its false positives.

        Per agent compiled (`desim.core.kernels.hearing`): sums run in transmission order as
        numpy's column sum does; the dB conversions stay numpy ufuncs. ``rec`` None: nothing
        was transmitted (the noise is the floor and the jammers')."""
        A = self.A
        # With no jammer active the noise is the floor wherever the agents are.
        key = (self.channel._gen if self._jamming else None, self._jam_key)
        if self._base_key != key:
            noise_dbm = self.channel._noise_mw_dbm(self.active_jammers)[1]  # Channel.noise_dbm
            self._base_mw = 10.0 ** (noise_dbm[:A] / 10.0)
            self._base_key = key
        if rec is None:
            rec = self._silence
        levels, self.loud_dir, positive = core_kernels.hearing(
            rec.rx_mw, np.asarray(rec.senders, np.int64), np.asarray(rec.captured, np.int64),
            self._base_mw, self._floor_mw, np.ascontiguousarray(self.positions), A)
        if positive:
            db = 10.0 * np.log10(levels)
        else:
            with np.errstate(divide="ignore"):
                db = 10.0 * np.log10(levels)
        self.noise_dbm, self.undecoded_dbm = db

    def _move(self) -> None:
        """Clip each commanded velocity to max speed, step, stay in the arena and stop at walls
        (`desim.core.kernels.move_agents`); the rare agents near a wall take the exact swept-disc
        test on arrays."""
        A = self.A
        w, h = self.arena
        r = self.radius
        pos = self.positions[:A]
        # Dead band (in the kernel): a commanded move under 0.1 mm is no move, so agents at
        # equilibrium keep every position-dependent computation cached.
        new, v, step_len, moved = core_kernels.move_agents(
            np.ascontiguousarray(self.velocity, float), np.ascontiguousarray(pos),
            self.max_speed, self.dt, r, w, h)
        self.velocity = v                  # as commanded after the speed limit and dead band
        # Only agents whose LIDAR wall distance (sensed this step from the same positions) is
        # within reach of this move need the exact swept-disc test; most steps none do.
        if self.has_walls:
            near = (step_len > 0) & (self._wall_d <= r + step_len + 1e-6)
            if near.any():
                idx = np.flatnonzero(near)
                ok = self.walls.motion_clear(pos[idx], new[idx], r)
                blocked = idx[~ok]
                if len(blocked):
                    # Slide along the wall: drop the velocity component toward the closest wall.
                    nrm = self._wall_dir[blocked]
                    vb = v[blocked]
                    into = np.sum(vb * nrm, axis=1, keepdims=True)
                    vt = vb - np.maximum(into, 0.0) * nrm
                    # ... and step 1 mm off it, so a slide at exactly the collision radius is
                    # not refused by the strict clearance test.
                    alt = pos[blocked] + vt * self.dt - 1e-3 * nrm
                    ok2 = self.walls.motion_clear(pos[blocked], alt, r)
                    new[blocked] = np.where(ok2[:, None], alt, pos[blocked])
                    moved = bool((new != pos).any())
        if moved:
            self.positions[:A] = new
            self._pos_version += 1

    def _periodic(self, step: int, obs: Observation) -> bool:
        """End of step: the controller's, the trace and link statistics; True when the stage
        finished this step (its event is then triggered)."""
        self.controller.end_step(obs)
        self.trace.record(step, self.stage, self.controller, self.positions[: self.A])
        self.links.record(step, self.stage, lambda: self.channel.mean_rx_dbm, self._pair,
                          self.traffic.delivered_data, self.transmissions, self._pos_version)
        if self.debug:
            self.traffic.check_conservation(step)
        if (step + 1) % _STALL_EVERY == 0:
            self._check_stalls(step, obs)
        if self.traffic.stage_done and not self._stage_done.triggered:
            if self.stage == len(self.scenario.stages) - 1 and self.completed_step is None:
                self.completed_step = step + 1
            self._stage_done.succeed()
            return True
        return False

    def _check_stalls(self, step: int, obs: Observation) -> None:
        """Flag packets that have not moved for `_STALL_STEPS` steps while the beacon graph
        connects their holder to their destination (`Traffic.stalled`). Livelocked ones (the
        holder never chose to send them although a neighbour on a route had room) are recorded
        in ``stalls`` (packet → holder, step first flagged; the summary's ``stalled_packets``)
        and in debug mode are an error; ``blocked`` (every neighbour on a route full) and
        ``starved`` (sent, never through) are recorded for the summary."""
        if not self.traffic.count:
            return
        A, N = self.A, self.N
        hops = self._hop_matrix()
        reach = np.isfinite(hops[:A])                              # (A, N)
        nbr_nodes = np.asarray(obs.nbr[:, A:], bool)                 # (A, N): a hears node c
        room = np.asarray(obs.room_array(), bool)                    # (A, N)
        # A node reaches another directly (the hand-over rule's mean budget) or through an
        # agent that hears it and has a route on.
        direct = self.channel.mean_rx_dbm[A:, A:] >= self.sensitivity
        via = (nbr_nodes.T.astype(np.int64) @ reach.astype(np.int64)) > 0
        # Progress: a neighbour with room and fewer hops (a node: an agent in range with room
        # and a route, or the destination itself in range).
        nbr = np.asarray(obs.nbr, bool)                              # (A, n)
        progress = np.zeros((self.n, N), bool)
        for c in range(N):
            fewer = hops[:, c][None, :] < hops[:A, c][:, None]       # (A, n): j nearer than a
            ok = np.zeros(self.n, bool)
            ok[:A] = room[:, c]
            ok[A + c] = True
            progress[:A, c] = (nbr & fewer & ok[None, :]).any(axis=1)
            progress[A:, c] = ((nbr_nodes & (room[:, c] & reach[:, c])[:, None]).any(axis=0)
                               | direct[:, c])
        found, blocked, starved = self.traffic.stalled(step + 1, hops, direct | via,
                                                       _STALL_STEPS, progress)
        for pkt, holder in blocked:
            self.blocked.setdefault(pkt, (holder, step + 1))
        for pkt, holder in starved:
            self.starved.setdefault(pkt, (holder, step + 1))
        for pkt, holder in found:
            if pkt not in self.stalls:
                self.stalls[pkt] = (holder, step + 1)
                if self.debug:
                    raise AssertionError(
                        f"step {step + 1}: packet {pkt} has not been sent for {_STALL_STEPS} "
                        f"steps at device {holder} while a neighbour on a route to its "
                        f"destination has room (livelock, DESIGN §4.6)")

    # -- running --------------------------------------------------------------------------------
    def run(self, until: int | None = None) -> "Simulation":
        """Run to completion or T; with ``until``, only up to step ``until`` (steps
        0..until−1 simulated), so a notebook can step a run, look at `state`, and go on with
        another ``run(until=...)`` or ``run()``. A run stepped in parts gives exactly the
        results of one run. Cost per step O(A·n) plus the radio's per-link work."""
        t0 = time.perf_counter()
        if not self.finished:
            if until is None:
                self.env.run(until=self._finished)
                self._done = True
            else:
                if isinstance(until, bool) or not isinstance(until, int) or until < 0:
                    raise DesimError(f"until: {until!r} must be a step >= 0")
                target = min(int(until), self.T)
                if target > self.env.now:
                    self.env.run(until=target)
                # Ended within the part just run: every event before `target` is processed,
                # the steps process's bookkeeping of the end included.
                self._done = bool(self._finished.triggered)
        self.wall_seconds = getattr(self, "wall_seconds", 0.0) + time.perf_counter() - t0
        return self

    @property
    def finished(self) -> bool:
        """True once the run has ended (completion, or T)."""
        return bool(getattr(self, "_done", False))

    @property
    def state(self) -> "SimState":
        """A read-only snapshot of the run now (arrays are copies marked read-only)."""
        def frozen(a: np.ndarray) -> np.ndarray:
            out = np.array(a, copy=True)
            out.setflags(write=False)
            return out

        tr = self.traffic
        return SimState(
            step=int(min(self.env.now, self.T)) if not self.finished else int(self.end_step or self.T),
            stage=int(max(self.stage, 0)),
            positions=frozen(self.positions[: self.A]),
            node_positions=frozen(self.positions[self.A:]),
            behaviour=frozen(self.controller.active),
            buffer_fill=frozen(tr.fill[: self.A]),
            delivered=int(tr.delivered_data), acknowledged=int(tr.delivered_acks),
            packets=int(self.total_packets), finished=self.finished,
            completed_step=self.completed_step,
        )
