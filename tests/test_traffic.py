"""Packets, buffers, acknowledgements and the conservation invariant."""

import numpy as np
import pytest
from scipy import stats

from desim.net.traffic import ACK, DATA, Traffic, draw_pairs


def test_origins_follow_out_percentages():
    """Origins drawn with out 70/30 match those shares (chi-square goodness of fit, 99%)."""
    rng = np.random.default_rng(1)
    o, d = draw_pairs(rng, 20_000, np.array([70.0, 30.0, 0.0]), np.array([0.0, 50.0, 50.0]))
    counts = np.bincount(o, minlength=3)
    assert counts[2] == 0
    _, p = stats.chisquare(counts[:2], f_exp=[14_000, 6_000])
    assert p > 0.01


def test_destination_never_equals_origin_and_is_renormalised():
    """With all-to-all 1/3 traffic a packet never targets its origin, and each of the two other
    nodes gets half of an origin's packets."""
    rng = np.random.default_rng(2)
    pct = np.array([33.0, 33.0, 33.0])
    o, d = draw_pairs(rng, 30_000, pct, pct)
    assert not np.any(o == d)
    from_0 = d[o == 0]
    share = np.mean(from_0 == 1)
    half_width = 2.58 * np.sqrt(0.25 / len(from_0))
    assert abs(share - 0.5) < half_width


def _two_node_traffic(packets=5, buffer=2):
    t = Traffic(n_agents=2, n_nodes=2, buffer=buffer)
    t.start_stage(0, packets, np.array([100.0, 0.0]), np.array([0.0, 100.0]),
                  np.random.default_rng(0))
    return t


def test_packets_start_at_their_origin_node():
    """A new stage puts every data packet in its origin node's queue (device index A + node)."""
    t = _two_node_traffic()
    assert t.fill.tolist() == [0, 0, 5, 0]
    assert set(t.origins.tolist()) == {2} and set(t.dests.tolist()) == {3}


def test_delivery_emits_an_acknowledgement_back_to_the_origin():
    """Data reaching its destination makes the destination hold an ack addressed to the origin;
    the ack's delivery completes the stage once every packet is home."""
    t = _two_node_traffic(packets=1)
    pkt = t.head(2)
    t.transfer(pkt, 2, 0)
    assert t.fill.tolist() == [1, 0, 0, 0]
    assert t.transfer(pkt, 0, 3) is True
    ack = t.head(3)
    assert t.kind(ack) == ACK and t.dests[ack] == 2 and t.kind(pkt) == DATA
    assert not t.stage_done
    t.transfer(ack, 3, 1)
    t.transfer(ack, 1, 2)
    assert t.stage_done and t.delivered_data == 1 and t.delivered_acks == 1
    t.check_conservation(0)


def test_agent_buffer_room_and_node_room():
    """An agent holds at most buffer − 1 packets for one destination (one slot stays free for
    the other direction); nodes always have room."""
    t = _two_node_traffic(packets=5, buffer=3)
    pkt = t.head(2)
    for _ in range(2):
        t.transfer(t.head(2), 2, 0)
    nxt = t.head(2)
    assert not t.has_room(0, nxt) and t.has_room(1, nxt) and t.has_room(2, nxt)
    t.transfer(pkt, 0, 3)                      # deliver one: an ack for node 0 appears at 3
    ack = t.head(3)
    t.transfer(ack, 3, 0)                      # the ack still fits beside the data
    assert t.fill[0] == 2 and t.has_room(0, nxt)
    t.transfer(nxt, 2, 0)
    assert t.fill[0] == 3 and not t.has_room(0, t.head(2))


def test_conservation_check_detects_a_duplicate():
    """The debug invariant fails when a packet sits in two queues."""
    t = _two_node_traffic(packets=2)
    t.queues[0].append(t.head(2))
    t.fill[0] += 1
    with pytest.raises(AssertionError):
        t.check_conservation(3)


def test_reservation_keeps_a_slot_for_every_unrepresented_destination():
    """With three nodes and buffer 4, an agent holding only packets for node B accepts at most
    2 of them (fill + 1 + 2 empty destinations ≤ 4), then still takes one for C and one for A."""
    t = Traffic(n_agents=1, n_nodes=3, buffer=4)
    A, B, C = 1, 2, 3
    agent = np.array([0])
    assert t.room_for(agent, np.array([B]))[0]          # 0 + 1 + 2 <= 4
    t.fill[0], t.by_dest[0, B - 1] = 2, 2
    assert not t.room_for(agent, np.array([B]))[0]      # 2 + 1 + 2 > 4
    assert t.room_for(agent, np.array([C]))[0]          # 2 + 1 + 1 <= 4
    t.fill[0], t.by_dest[0, C - 1] = 3, 1
    assert t.room_for(agent, np.array([A]))[0]          # 3 + 1 + 0 <= 4
    assert not t.room_for(agent, np.array([B]))[0]      # 3 + 1 + 1 > 4


def test_queued_table_follows_the_queues():
    """queued(depth) is every agent's first packets read off its queue, -1 padded, after random
    hand-overs, relays and deliveries (some past the buffer: the table widens), for depths
    below, at and above the buffer."""
    from itertools import islice

    rng = np.random.default_rng(5)
    t = Traffic(n_agents=3, n_nodes=2, buffer=2)
    t.start_stage(0, 30, np.array([50.0, 50.0]), np.array([50.0, 50.0]), rng)
    for _ in range(200):
        held = [d for d in range(5) if t.queues[d]]
        src = int(rng.choice(held))
        pkt = int(rng.choice(list(t.queues[src])))
        dst = int(rng.choice([d for d in range(5) if d != src]))
        t.transfer(pkt, src, dst)
        for depth in (1, 2, 5):
            ref = [(list(islice(q, depth)) + [-1] * depth)[:depth] for q in t.queues[:3]]
            assert np.array_equal(t.queued(depth), np.array(ref, np.int64).reshape(3, depth))
