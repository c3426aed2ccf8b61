"""The simulation kernel: one run of one scenario, scheduled step by step on a SimPy environment."""

from __future__ import annotations

import math
import time
from typing import Any, Callable

import numpy as np
import simpy

import radio
from desim.core.behaviour import (
    NO_TX,
    ControllerContext,
    controller_activities,
    controller_options,
    make_controller,
)
from desim.core.compose import (
    check_memory,
    make_mac,
    make_path_loss,
    place_agents,
    primary_pair,
    served_pairs,
)
from desim.core.medium import receive
from desim.core.motion import move_agents, move_nodes
from desim.core.seeds import Streams
from desim.core.state import SimState, snapshot
from desim.errors import DesimError
from desim.net import kernels as net_kernels
from desim.net.liveness import STALL_EVERY, IdleWatch, check_stalls
from desim.net.traffic import Traffic
from desim.record.linkstats import LinkStats
from desim.record.trace import Trace
from desim.sensing import kernels as sensing_kernels
from desim.sensing.observation import Observation, Sensing

__all__ = ["Simulation"]

# Phases inside a step (SimPy's clock counts steps), DESIGN §3 order. Each activity is a SimPy
# process of its own that wakes at its phase of every step it has work in:
#   0.0  the agents' tick: sense, decide (`_agents`)
#   0.1  the medium: the MAC's occupied mini-slots in [0.1, 0.5) (`_medium`), then
#   0.5  reception (SNIR) and what each agent heard
#   0.6  the agents' movement tick (`_movement`)
#   0.7  the mobile nodes, only while a stage has waypoints left (`_node_mobility`)
#   0.8  the controller's periodic activities, each on its own period (belief sharing every
#        share_every steps, reselection every select_every steps: `_activity`)
#   0.9  recording, liveness and the stage's completion (`_recording`); the stage process
#        (`_stages`) reacts to a finished stage at the same instant.
_SENSE, _CONTEND, _CONTEND_SPAN, _RECEIVE, _MOVE, _NODES, _ACTIVITY, _RECORD = (
    0.0, 0.1, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)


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
    early_stop: end at the first step at which every packet is delivered and acknowledged, or
        once idle by the scenario's ``idle_stop`` (off: every run lasts T, as the benchmark's).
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
        self.positions[:A] = place_agents(sc, self.walls, self.streams.placement)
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
        self._lists = None       # sparse form: the channel's senders' lists of the geometry
        self._base_key = None          # (channel generation or None, jammers) of _base_mw
        self._silent_key = None        # _base_key of the silence the noise arrays now hold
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
        self.sensing = Sensing(A, self.positions[A:], served_pairs(*self._stage_pcts[0]),
                               noise_limit_dbm=float(r.sensitivity_dbm - r.snir_threshold_db))
        self._waypoints: dict[int, list[np.ndarray]] = {}
        self._node_step = float(sc.node_speed) * self.dt    # m a mobile node moves per step

        # -- controller -------------------------------------------------------------------------
        labels = list(getattr(sc, "_labels", []) or [])
        ctx = ControllerContext(n_agents=A, rng=self.streams.behaviour, options=controller_options(sc),
                                labels=labels, scenario_dir=scenario_dir, dt=self.dt,
                                behaviour_params={k: dict(v) for k, v in sc.behaviours.items()},
                                scenario_name=str(sc.name))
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
        self.idle = IdleWatch(sc.idle_stop, self.positions) if sc.idle_stop and early_stop else None
        self.stopped_idle, self.last_transmission = False, -1   # idle_stop; last step sending

        # -- kernel -----------------------------------------------------------------------------
        self.env = env = simpy.Environment()
        self._finished = env.event()
        self._stage_done = env.event()
        self._nodes_moving = env.event()   # triggered when a stage with waypoints starts
        self._intents: list[tuple[int, int, int]] = []
        env.process(self._stages())
        env.process(self._agents())
        env.process(self._medium())
        env.process(self._movement())
        env.process(self._node_mobility())
        acts = controller_activities(self.controller)
        for i, act in enumerate(acts):   # in list order within the activity phase
            env.process(self._activity(act.first, act.every, (_RECORD - _ACTIVITY) * i / len(acts),
                                       act.run))
        env.process(self._recording())

    # ------------------------------------------------------------------------------------------
    @staticmethod
    def _pct(stage: Any, node_id: str, key: str) -> float:
        tr = stage.traffic.get(node_id) if hasattr(stage.traffic, "get") else None
        return 0.0 if tr is None else float(getattr(tr, "in_" if key == "in" else key))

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
        self.sensing.set_default_pairs(served_pairs(out, inn))
        self._pair = tuple(self.A + i for i in primary_pair(out, inn))
        self._waypoints = {}
        for nid, pts in (st.waypoints or {}).items():
            self._waypoints[self.A + self.node_ids.index(nid)] = [np.asarray(p, float) for p in pts]

    def _stages(self):
        """Stage changes and jammer schedules: each stage starts when the previous one's data
        and acknowledgements are all home; after the last, the run is finished."""
        for index in range(len(self.scenario.stages)):
            self._begin_stage(index)
            if self._waypoints and not self._nodes_moving.triggered:
                self._nodes_moving.succeed()
            yield self._stage_done
            self._stage_done = self.env.event()
        if self.early_stop and not self._finished.triggered:
            self._finished.succeed()

    def _agents(self):
        """The agents' tick, at each step's start: sense, then decide (velocities and intents)."""
        env = self.env
        for k in range(self.T):
            yield env.timeout(k + _SENSE - env.now)
            self.traffic.now = k
            self.last_obs = obs = self._sense(k)
            self._intents = self._decide(obs)

    def _medium(self):
        """The shared channel, each step: the MAC's transmissions as events at their mini-slots
        (only occupied ones: a MAC yields a slot before it acts in it), then reception."""
        env = self.env
        width = _CONTEND_SPAN / max(1, int(getattr(self.mac, "slots", 1)))
        for k in range(self.T):
            yield env.timeout(k + _CONTEND - env.now)
            self._step_channel = ch = self.channel.begin_step(self.streams.radio, self.active_jammers)
            started: list[tuple[int, int, int]] = []
            if self._intents:
                contention = self.mac.contend(ch, self._intents, k)
                if not hasattr(contention, "send"):     # a MAC that returns its list at once
                    started = list(contention)
                else:
                    try:
                        while True:
                            slot = next(contention)
                            yield env.timeout(k + _CONTEND + width * slot - env.now)
                    except StopIteration as done:
                        started = done.value or []
            yield env.timeout(k + _RECEIVE - env.now)
            receive(self, started)

    def _movement(self):
        """The agents' movement tick."""
        env = self.env
        for k in range(self.T):
            yield env.timeout(k + _MOVE - env.now)
            move_agents(self)

    def _node_mobility(self):
        """Mobile nodes follow their stage's waypoints in straight lines at node_speed; idle (no
        event) while no stage has waypoints left."""
        env = self.env
        while True:
            yield self._nodes_moving
            k = math.ceil(env.now - _NODES)   # this step's phase, or the next step's
            while any(self._waypoints.values()):
                yield env.timeout(k + _NODES - env.now)
                move_nodes(self)
                k += 1
            self._nodes_moving = env.event()

    def _activity(self, first: int, every: int, offset: float, action) -> Any:
        """One of the controller's periodic activities: ``action(step, obs)`` at steps
        first, first + every, ... (belief sharing, reselection)."""
        env = self.env
        for k in range(first, self.T, every):
            yield env.timeout(k + _ACTIVITY + offset - env.now)
            action(k, self.last_obs)

    def _recording(self):
        """End of each step: traces, link statistics, liveness and the stage's completion; the
        run's end (completion, or T)."""
        env = self.env
        for k in range(self.T):
            yield env.timeout(k + _RECORD - env.now)
            if self._periodic(k, self.last_obs):
                # Let the stage process react to the finished stage within this step (next
                # stage's packets exist from step k+1; a finished run ends at T_s = k+1).
                yield env.timeout(0)
                if self._finished.triggered:
                    self.end_step = k + 1
                    return
            if self.progress is not None and (k + 1) % 500 == 0:
                self.progress(k + 1, self.T)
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
        else:
            # Every device's senders as lists: the agents' neighbours, and the hop counts'.
            self._lists = self.channel.beacon_lists(self.active_jammers)
            nb = self.sensing.neighbours(self.positions, self._lists)
        self._hops = None
        pos = self.positions[:A]
        if self.has_walls:
            wd, wdir = self.walls.nearest_unchecked(pos)     # positions validated by the channel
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

    def hop_matrix(self) -> np.ndarray:
        """(n, N) hops from every device to every node over the beacon graph; cached with the
        geometry (recomputed only after something moved). Breadth-first from each node over
        the reversed links (`desim.net.kernels.hop_counts`, or `hop_counts_lists` over the
        channel's senders' lists beyond its dense form); hop counts are small integers, exact
        as float64, inf where no route."""
        if self._hops is None:
            if self.channel.dense:
                self._hops = net_kernels.hop_counts(
                    self.channel.beacon_adjacency(self.active_jammers), self.A, self.N)
            else:
                # The senders' lists of the geometry: no (n, n) matrix for a large swarm.
                ptr, idx = self._lists[:2]
                self._hops = net_kernels.hop_counts_lists(ptr, idx, self.A, self.N)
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
        obs.stage = self.stage
        obs.recover = self.traffic.recover
        obs.last_tried = self.traffic.last_tried
        obs.hops = self.hop_matrix
        obs.undecoded_dbm = self.undecoded_dbm
        obs.loud_dir = self.loud_dir
        for f in self.observers:
            f(self, obs)
        self.last_obs = obs
        return obs

    def _decide(self, obs: Observation) -> list[tuple[int, int, int]]:
        """Intents (sender, target, packet); target radio.BROADCAST, packet −1: a belief frame."""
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
                                    self.channel.node_rx_dbm(A),
                                    np.ascontiguousarray(obs.nbr, bool), obs.room_array(),
                                    np.ascontiguousarray(self.positions), self.sensitivity)
        return [(A + c, t, h) for c, (t, h) in enumerate(zip(targets.tolist(), heads))
                if t >= 0]

    def _periodic(self, step: int, obs: Observation) -> bool:
        """End of step: the controller's, the trace and link statistics; True when the stage
        finished this step (its event is then triggered)."""
        self.trace.record(step, self.stage, self.controller, self.positions[: self.A])
        self.links.record(step, self.stage, self.channel.mean_rx_budget, self._pair,
                          self.traffic.delivered_data, self.transmissions, self._pos_version)
        if self.debug:
            self.traffic.check_conservation(step)
        if (step + 1) % STALL_EVERY == 0:
            check_stalls(self, step, obs)
        if self.traffic.stage_done and not self._stage_done.triggered:
            if self.stage == len(self.scenario.stages) - 1 and self.completed_step is None:
                self.completed_step = step + 1
            self._stage_done.succeed()
            return True
        if self.idle is not None and (step + 1) % STALL_EVERY == 0 and self.idle.idle(
                step, self.positions, self.traffic.last_handover, self.stage,
                self.last_transmission):
            self.stopped_idle, self.end_step = True, step + 1   # T_s stays T: not completed
            self._finished.succeed()
            return True
        return False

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
        return snapshot(self)
