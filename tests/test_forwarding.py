"""Packet choice of the greedy forwarder (Observation.greedy_forward)."""

from collections import deque

import numpy as np
from test_patterns import make_obs


def three_destinations(queue, room):
    """Agent 0 at the origin hears agent 1 (5 m east, nearer nodes 2 and 3) and node 4 (5 m
    west). Nodes: 2 at (10, 5), 3 at (10, −5), 4 at (−5, 0). ``queue``: destinations of agent
    0's packets, head first; ``room(agent, dest)`` says whether an agent has room."""
    pos = [(0, 0), (5, 0), (10, 5), (10, -5), (-5, 0)]
    obs = make_obs(pos, 2, [(0, 1), (0, 4), (1, 0)])
    dests = np.array(queue, np.int64)
    obs.packet_dest = dests
    obs.head = np.array([0, -1])
    queues = [deque(range(len(queue))), deque(), deque(), deque(), deque()]
    obs.queues = queues
    obs.room_for = lambda a, d: np.array([room(int(x), int(y)) for x, y in zip(a, d)], bool)
    return obs


def test_head_goes_first_when_it_can():
    obs = three_destinations([3, 2, 4], room=lambda a, d: True)
    target, packet = obs.greedy_forward(np.array([0]))
    assert (target[0], packet[0]) == (1, 0)


def test_every_other_destination_is_tried_when_the_head_is_blocked():
    # Agent 1 is full: the head (to node 3) and the first other destination (node 2) both
    # need it; the third destination, node 4, is a neighbour and takes its own packet.
    obs = three_destinations([3, 3, 2, 3, 4, 2], room=lambda a, d: False)
    target, packet = obs.greedy_forward(np.array([0]))
    assert (target[0], packet[0]) == (4, 4)


def test_the_first_packet_of_a_movable_destination_is_chosen_in_queue_order():
    # Agent 1 has room only for node-2 traffic: the first node-2 packet goes, not a later one.
    obs = three_destinations([3, 4, 2, 2], room=lambda a, d: d == 2)
    obs.nbr[0, 4] = False                      # node 4 out of range: its packet cannot move
    target, packet = obs.greedy_forward(np.array([0]))
    assert (target[0], packet[0]) == (1, 2)


def test_nothing_moves_when_no_destination_has_a_next_hop():
    obs = three_destinations([3, 2, 4], room=lambda a, d: False)
    obs.nbr[0, 4] = False
    target, packet = obs.greedy_forward(np.array([0]))
    assert (target[0], packet[0]) == (-1, -1)


def test_depth_limits_the_packets_looked_at():
    obs = three_destinations([3, 3, 3, 4], room=lambda a, d: False)
    target, packet = obs.greedy_forward(np.array([0]), depth=3)
    assert (target[0], packet[0]) == (-1, -1)
    target, packet = obs.greedy_forward(np.array([0]), depth=4)
    assert (target[0], packet[0]) == (4, 3)


# -- recovery: no greedy progress, but a route around a wall (DESIGN §4.6 liveness) -----------


def around_a_wall():
    """A packet for the source (node 4 at (10, 10)) held by agent 0 just east of a wall that
    blocks every link across it; the chain around the wall's end is 0 – 1 – 2 – 3 – source.
    No neighbour of agent 0 is nearer the source than agent 0 is: greedy forwarding has no hop
    (the livelock of a full relay at the wall). Node 5 is the sink."""
    from desim.net import kernels as net_kernels

    pos = [(41, 10), (45, 35), (35, 35), (20, 20), (10, 10), (70, 10)]
    pairs = [(0, 1), (1, 2), (2, 3), (3, 4)]
    links = [(a, b) for a, b in pairs] + [(b, a) for a, b in pairs if b < 4]
    obs = make_obs(pos, 4, links)
    adj = np.zeros((6, 6), bool)                 # [s, r]: r decodes s
    for a, b in pairs:
        adj[a, b] = adj[b, a] = True
    hops = net_kernels.hop_counts(adj, 4, 2)
    obs.hops = lambda: hops
    obs.queues = [deque() for _ in range(6)]
    obs.room_for = lambda a, d: np.ones(len(a), bool)
    obs.packet_dest = np.array([4], np.int64)
    return obs, hops


def test_a_packet_with_no_greedy_hop_but_a_route_goes_around_and_never_back():
    """Held at each agent in turn, the packet goes 0 → 1 → 2 → 3 → source: into recovery at
    agent 0 (31.0 m from the source), by the hop gradient while farther than that (agents 1
    and 2; greedy would send it back to 0), greedy again at agent 3 (14.1 m)."""
    obs, hops = around_a_wall()
    assert hops[0, 0] == 4 and hops[3, 0] == 1
    path = [0]
    for _ in range(5):
        holder = path[-1]
        if holder >= 4:
            break
        obs.head = np.full(4, -1)
        obs.head[holder] = 0
        obs.queues[holder] = deque([0])
        obs._cache.pop("hop_args_geographic", None)
        target, packet = obs.greedy_forward(np.array([holder]))
        assert packet[0] == 0
        path.append(int(target[0]))
        obs.queues[holder] = deque()
        if holder == 0:
            np.testing.assert_allclose(obs.recovery()[0], np.hypot(31, 0), atol=1e-9)
    assert path == [0, 1, 2, 3, 4]
    assert obs.recovery()[0] == np.inf            # left recovery nearer than where it began


def test_pure_greedy_would_bounce_the_packet_back_to_the_wall():
    """The reason recovery is sticky: at agent 1 the greedy choice is agent 0 again."""
    obs, _ = around_a_wall()
    obs.head = np.array([-1, 0, -1, -1])
    obs.queues[1] = deque([0])
    target, _ = obs.greedy_forward(np.array([1]))
    assert target[0] == 0                          # greedy (not in recovery): back to the wall
    obs.recovery()[0] = 31.0                       # in recovery since agent 0
    obs._cache.pop("hop_args_geographic", None)
    target, _ = obs.greedy_forward(np.array([1]))
    assert target[0] == 2


def test_no_route_means_no_recovery():
    """Without the chain around the wall (agent 1 deaf to agent 2) the packet stays put."""
    from desim.net import kernels as net_kernels

    obs, _ = around_a_wall()
    adj = np.zeros((6, 6), bool)
    for a, b in [(0, 1), (2, 3), (3, 4)]:
        adj[a, b] = adj[b, a] = True
    hops = net_kernels.hop_counts(adj, 4, 2)
    obs.hops = lambda: hops
    obs.head = np.array([0, -1, -1, -1])
    obs.queues[0] = deque([0])
    target, _ = obs.greedy_forward(np.array([0]))
    assert target[0] == -1 and obs.recovery()[0] == np.inf


def test_destinations_are_served_in_turn():
    """Both the head (to node 3) and a node-2 packet can go to agent 1; the agent sends toward
    the destination it chose longest ago, so a packet behind a head whose link keeps failing
    still goes."""
    obs = three_destinations([3, 2], room=lambda a, d: True)
    last = np.full((5, 3), -1, np.int64)
    obs.last_tried = last
    assert obs.greedy_forward(np.array([0]))[1][0] == 0          # never chose either: the head
    last[0, 1] = 7                                               # node 3 (column 1) at step 7
    assert obs.greedy_forward(np.array([0]))[1][0] == 1          # node 2's turn
    last[0, 0] = 8
    assert obs.greedy_forward(np.array([0]))[1][0] == 0


class _Always(dict):
    """A forwarding memory that always says the last step needed the hop table."""

    def get(self, key, default=None):
        return True

    def __setitem__(self, key, value):
        self.seen = getattr(self, "seen", []) + [value]


def _run(scenario: str, controller: str, steps: int, memory):
    from desim.core.simulation import Simulation
    from desim.scenario.loading import load_scenario
    from desim.scenario.shipped import resolve

    sim = Simulation(load_scenario(resolve(scenario, ("designed",))), controller, 3,
                     steps=steps, early_stop=False)
    if memory != "default":
        sim.sensing._forwarding = memory
    sim.run()
    t = sim.traffic
    return sim, (sim.positions.copy(), t.delivered_data, [list(q) for q in t.queues],
                 t.recover.copy())


def test_going_straight_to_the_hop_table_changes_no_hop():
    """The search with the hop table gives the search without it wherever that one found a
    greedy hop for every packet, so whether a step starts with the table (the memory across
    steps) changes nothing: a whole Env 1.2 run (a wall: recovery around its end) and an
    Env 1.3 run are the same with the memory, without it, and with the table every step."""
    sim_agents, seen = 8, []
    for scenario in ("env-1.2", "env-1.3"):
        runs = {m: _run(scenario, "mb1", 1500, memory)
                for m, memory in (("default", "default"), ("none", None), ("always", _Always()))}
        ref = runs["default"][1]
        assert sum(len(q) for q in ref[2][:sim_agents]) > 20     # packets were forwarded
        for name in ("none", "always"):
            got = runs[name][1]
            assert np.array_equal(got[0], ref[0]) and got[1] == ref[1] and got[2] == ref[2]
            assert np.array_equal(got[3], ref[3])
        seen += runs["always"][0].sensing._forwarding.seen
    # The kernel reports both: steps that needed the table and steps that did not.
    assert any(seen) and not all(seen)
