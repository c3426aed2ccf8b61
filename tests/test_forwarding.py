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
    obs.extra.update(queues=queues,
                     room_for=lambda a, d: np.array([room(int(x), int(y)) for x, y in zip(a, d)],
                                                    bool))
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
