"""The 49-component observation pattern and its recording (desim/sensing/patterns.py)."""

import numpy as np
import pytest

from desim.errors import DesimError
from desim.sensing.observation import Observation
from desim.sensing.patterns import (
    PARTS,
    PATTERN_COMPONENTS,
    SENTINEL,
    WINDOWS,
    PatternBuilder,
    PatternRecorder,
    load_patterns,
)

COL = {name: i for i, (name, _) in enumerate(PATTERN_COMPONENTS)}


def make_obs(positions, n_agents, links, *, fill=None, buffer=10, sink=None, source=None,
             sink_pos=None, source_pos=None, rx=None, wall_dist=None, jam_dbm=None,
             noise_dbm=None, step=0):
    """An Observation filled by hand. links: (agent, device) pairs the agent decodes; their
    signal strength is ``rx[(agent, device)]`` or, by default, −40 − distance dBm."""
    pos = np.asarray(positions, float)
    A, n = n_agents, len(pos)
    nbr = np.zeros((A, n), bool)
    dist = np.full((A, n), np.inf)
    sig = np.full((A, n), -np.inf)
    for a, j in links:
        d = float(np.linalg.norm(pos[j] - pos[a]))
        nbr[a, j] = True
        dist[a, j] = d
        sig[a, j] = (rx or {}).get((a, j), -40.0 - d)
    sink = np.full(A, n - 1) if sink is None else np.asarray(sink)
    source = np.full(A, A) if source is None else np.asarray(source)
    return Observation(
        step=step, n_agents=A, buffer=buffer, max_speed=0.22, lidar_range=4.0, positions=pos,
        nbr=nbr, nbr_dist=dist, nbr_rx=sig,
        fill=np.zeros(n, np.int64) if fill is None else np.asarray(fill),
        wall_dist=np.full(A, np.inf) if wall_dist is None else np.asarray(wall_dist, float),
        wall_dir=np.zeros((A, 2)),
        jam_dbm=np.full(A, -np.inf) if jam_dbm is None else np.asarray(jam_dbm, float),
        jam_dir=np.zeros((A, 2)),
        noise_dbm=np.full(A, -100.0) if noise_dbm is None else np.asarray(noise_dbm, float),
        head=np.full(A, -1), sink=sink, source=source,
        sink_pos=pos[sink] if sink_pos is None else np.asarray(sink_pos, float),
        source_pos=pos[source] if source_pos is None else np.asarray(source_pos, float),
        packet_dest=np.zeros(0, np.int64),
        known_pos=np.repeat(pos[None, A:], A, axis=0),
    )


def scene():
    """3 agents + 2 nodes. Source node 3 at (−10, 0), sink node 4 at (12, 0).

    Agent 0 at the origin hears agent 1 (1 m west: closest, source-ward, NOT sink-ward), agent 2
    at (2, 2) (sink-ward, exactly 45° off the sink bearing) and both nodes. Agent 1 hears only
    agent 0; agent 2 hears nothing.
    """
    pos = [(0, 0), (-1, 0), (2, 2), (-10, 0), (12, 0)]
    links = [(0, 1), (0, 2), (0, 3), (0, 4), (1, 0)]
    return make_obs(pos, 3, links, fill=[2, 10, 0, 3, 0],
                    wall_dist=[1.26, np.inf, 0.04], jam_dbm=[-70.04, -np.inf, -55.56])


def test_components_are_49_in_design_order():
    """49 uniquely named components; the parts tile 0..49 and name the entries' parts."""
    assert len(PATTERN_COMPONENTS) == 49
    assert len({name for name, _ in PATTERN_COMPONENTS}) == 49
    assert dict(PARTS) == {"network": (0, 21), "packets": (21, 34), "distance": (34, 49)}
    for part, (a, b) in PARTS.items():
        assert all(p == part for _, p in PATTERN_COMPONENTS[a:b])
    names = [name for name, _ in PATTERN_COMPONENTS]
    assert names[:7] == ["neighbourhood_size", "sink_id", "source_id", "unique_sinks_10",
                         "sink_changes_10", "unique_sources_10", "source_changes_10"]
    assert names[18:21] == ["source_changes_1000", "jamming_strength", "noise_state"]
    assert names[21:24] == ["packets_held", "swarm_closest_has_packet", "swarm_closest_full"]
    assert names[33:36] == ["node_sourceward_full", "source_sink_distance",
                            "swarm_closest_distance"]
    assert names[41:43] == ["swarm_rough_sinkward_distance", "node_closest_distance"]
    assert names[48] == "wall_distance"


def test_neighbourhood_size_and_ids():
    """Neighbourhood size counts swarm and node neighbours; IDs are node indices (device − A)."""
    p = PatternBuilder(3).update(scene())
    assert p.shape == (3, 49) and p.dtype == np.float64
    assert list(p[:, COL["neighbourhood_size"]]) == [4, 1, 0]
    assert list(p[:, COL["sink_id"]]) == [1, 1, 1]
    assert list(p[:, COL["source_id"]]) == [0, 0, 0]


def test_self_link_is_not_a_neighbour():
    """A link from an agent to itself counts neither as a neighbour nor as the closest one."""
    obs = make_obs([(0, 0), (3, 0), (10, 0)], 2, [(0, 0), (0, 1)])
    obs.nbr_dist[0, 0] = 0.0
    p = PatternBuilder(2).update(obs)
    assert p[0, COL["neighbourhood_size"]] == 1
    assert p[0, COL["swarm_closest_distance"]] == 3.0


def test_swarm_selection_when_closest_is_not_sinkward():
    """Agent 0: closest = source-ward = agent 1 (1 m, full); sink-ward = agent 2 (2.8 m, empty)."""
    p = PatternBuilder(3).update(scene())[0]
    assert p[COL["packets_held"]] == 2
    assert (p[COL["swarm_closest_has_packet"]], p[COL["swarm_closest_full"]]) == (1, 1)
    assert (p[COL["swarm_sinkward_has_packet"]], p[COL["swarm_sinkward_full"]]) == (0, 0)
    assert (p[COL["swarm_sourceward_has_packet"]], p[COL["swarm_sourceward_full"]]) == (1, 1)
    assert p[COL["swarm_closest_distance"]] == 1.0
    assert p[COL["swarm_closest_rx"]] == -41.0
    assert p[COL["swarm_sinkward_distance"]] == 2.8          # sqrt(8) = 2.828
    assert p[COL["swarm_sinkward_rx"]] == -42.8              # −40 − 2.828
    assert p[COL["swarm_sourceward_distance"]] == 1.0
    assert p[COL["swarm_sourceward_rx"]] == -41.0
    assert p[COL["swarm_rough_sinkward_distance"]] == 2.8    # exactly on the 45° edge: inside


def test_node_selection_and_node_never_full():
    """Agent 0's closest and source-ward node is the source (10 m, 3 packets, never full even
    above the agents' buffer); its sink-ward node is the sink itself (12 m, empty)."""
    obs = scene()
    obs.fill[3] = 50
    p = PatternBuilder(3).update(obs)[0]
    assert (p[COL["node_closest_has_packet"]], p[COL["node_closest_full"]]) == (1, 0)
    assert (p[COL["node_sinkward_has_packet"]], p[COL["node_sinkward_full"]]) == (0, 0)
    assert (p[COL["node_sourceward_has_packet"]], p[COL["node_sourceward_full"]]) == (1, 0)
    assert p[COL["node_closest_distance"]] == 10.0 and p[COL["node_closest_rx"]] == -50.0
    assert p[COL["node_sinkward_distance"]] == 12.0 and p[COL["node_sinkward_rx"]] == -52.0
    assert p[COL["node_sourceward_distance"]] == 10.0 and p[COL["node_sourceward_rx"]] == -50.0
    assert p[COL["source_sink_distance"]] == 22.0


def test_sentinels_when_no_referent():
    """Agent 1 has no source-ward or node neighbour and agent 2 no neighbour at all: those
    components are −1; agent 1's one neighbour is closest, sink-ward and roughly sink-ward."""
    p = PatternBuilder(3).update(scene())
    a1, a2 = p[1], p[2]
    assert a1[COL["swarm_closest_distance"]] == 1.0
    assert a1[COL["swarm_sinkward_distance"]] == 1.0
    assert a1[COL["swarm_rough_sinkward_distance"]] == 1.0
    assert (a1[COL["swarm_closest_has_packet"]], a1[COL["swarm_closest_full"]]) == (1, 0)
    for what in ("has_packet", "full", "distance", "rx"):
        assert a1[COL[f"swarm_sourceward_{what}"]] == SENTINEL
        for rel in ("closest", "sinkward", "sourceward"):
            assert a1[COL[f"node_{rel}_{what}"]] == SENTINEL
            assert a2[COL[f"swarm_{rel}_{what}"]] == SENTINEL
            assert a2[COL[f"node_{rel}_{what}"]] == SENTINEL
    assert a2[COL["swarm_rough_sinkward_distance"]] == SENTINEL
    assert a2[COL["source_sink_distance"]] == 22.0


def test_wall_and_jamming_rounding_and_sentinels():
    """Wall distance and jamming strength are rounded to 0.1; inf / −inf become −1."""
    p = PatternBuilder(3).update(scene())
    assert list(p[:, COL["wall_distance"]]) == [1.3, SENTINEL, 0.0]
    assert list(p[:, COL["jamming_strength"]]) == [-70.0, SENTINEL, -55.6]


def test_noise_state_at_bin_edges():
    """Noise states: lower edges belong to the upper state; exactly 0 dBm is 5, above 0 is 6."""
    dbm = [-200, -95.0001, -95, -85.5001, -85.5, -71.25, -47.5, -23.7501, -23.75, 0, 1e-9]
    want = [0, 0, 1, 1, 2, 3, 4, 4, 5, 5, 6]
    A = len(dbm)
    pos = [(i, 50) for i in range(A)] + [(0, 0), (100, 0)]
    p = PatternBuilder(A).update(make_obs(pos, A, [], noise_dbm=dbm))
    assert list(p[:, COL["noise_state"]]) == want


def test_rough_sinkward_edge_and_beyond():
    """A neighbour 46° off the sink bearing is not roughly sink-ward; ones at +45° and −45° are
    (also with non-integer coordinates); the closer one wins."""
    c, s = np.cos(np.radians(46)), np.sin(np.radians(46))
    pos = [(0, 0), (c, s), (1.5, 1.5), (2, -2), (-10, 0), (10, 0)]
    obs = make_obs(pos, 4, [(0, 1), (0, 2), (0, 3)])
    p = PatternBuilder(4).update(obs)[0]
    assert p[COL["swarm_closest_distance"]] == 1.0
    assert p[COL["swarm_sinkward_distance"]] == 1.0          # 46° still gets closer to the sink
    assert p[COL["swarm_rough_sinkward_distance"]] == 2.1    # (1.5, 1.5): 2.121 m, at 45°

    pos = [(0.1, 0.3), (0.1 + 1.1, 0.3 + 1.1), (0.1, -5.0), (5.1, 0.3)]  # 45° ± float error
    p = PatternBuilder(2).update(make_obs(pos, 2, [(0, 1)]))[0]
    assert p[COL["swarm_rough_sinkward_distance"]] == 1.6    # 1.556 m


def test_sinkward_uses_assumed_sink_position():
    """Sink-ward is judged against obs.sink_pos (the assumed position), not the node's true one."""
    pos = [(0, 0), (-2, 0), (3, 0), (-10, 0), (10, 0)]
    links = [(0, 1), (0, 2)]
    p = PatternBuilder(3).update(make_obs(pos, 3, links))[0]
    assert p[COL["swarm_sinkward_distance"]] == 3.0
    assumed = np.array([[-20.0, 0.0]] * 3)                    # agents believe the sink is west
    p = PatternBuilder(3).update(make_obs(pos, 3, links, sink_pos=assumed))[0]
    assert p[COL["swarm_sinkward_distance"]] == 2.0
    assert p[COL["source_sink_distance"]] == 10.0             # |(−20, 0) − (−10, 0)|


def test_equidistant_neighbour_is_not_sinkward():
    """A neighbour exactly as far from the sink as the agent is neither sink- nor source-ward."""
    obs = make_obs([(0, 3), (0, -3), (-10, 0), (10, 0)], 2, [(0, 1)])
    p = PatternBuilder(2).update(obs)[0]
    assert p[COL["swarm_closest_distance"]] == 6.0
    assert p[COL["swarm_sinkward_distance"]] == SENTINEL
    assert p[COL["swarm_sourceward_distance"]] == SENTINEL
    assert p[COL["swarm_rough_sinkward_distance"]] == SENTINEL   # 90° off the sink bearing


def test_equal_distances_go_to_the_lower_device():
    """Of two neighbours equally close, the lower device index is the closest one."""
    pos = [(0, 0), (0, 2), (0, -2), (-10, 0), (10, 0)]
    for fill, want in (([0, 5, 0, 0, 0], 1), ([0, 0, 5, 0, 0], 0)):
        obs = make_obs(pos, 3, [(0, 2), (0, 1)], fill=fill)
        p = PatternBuilder(3).update(obs)[0]
        assert p[COL["swarm_closest_has_packet"]] == want


def test_distance_and_signal_rounding():
    """Distances and signal strengths are rounded to 0.1 (2.86 → 2.9, −61.26 → −61.3)."""
    pos = [(0, 0), (2.86, 0), (-10, 0), (10, 0)]
    p = PatternBuilder(2).update(make_obs(pos, 2, [(0, 1)], rx={(0, 1): -61.26}))[0]
    assert p[COL["swarm_closest_distance"]] == 2.9
    assert p[COL["swarm_closest_rx"]] == -61.3


def _brute(hist, w):
    """(unique, changes) over the last w entries of hist (current one included)."""
    k = len(hist) - 1
    lo = max(0, k - w + 1)
    changes = sum(1 for s in range(max(1, lo), k + 1) if hist[s] != hist[s - 1])
    return len(set(hist[lo:k + 1])), changes


def test_windows_match_brute_force_over_1200_steps():
    """Unique sinks/sources and changes for every window equal a brute force over the explicit
    history at every step of a 1200-step sequence (a slow and a fast changing agent)."""
    A, N, T = 2, 6, 1200
    rng = np.random.default_rng(7)
    pos = [(0, 0), (1, 0)] + [(10 * i, 20) for i in range(N)]
    seqs = np.zeros((T, 2, A), np.int64)                      # [step, sink/source, agent]
    cur = np.array([[A, A + 1], [A + 2, A + 3]])
    for t in range(T):
        flip = rng.random((2, A)) < np.array([[0.01, 0.4], [0.05, 0.7]])
        cur = np.where(flip, A + rng.integers(0, N, (2, A)), cur)
        seqs[t] = cur
    b = PatternBuilder(A)
    for t in range(T):
        p = b.update(make_obs(pos, A, [], sink=seqs[t, 0], source=seqs[t, 1], step=t))
        for a in range(A):
            sinks = list(seqs[:t + 1, 0, a])
            sources = list(seqs[:t + 1, 1, a])
            got = p[a, COL["unique_sinks_10"]:COL["source_changes_1000"] + 1].reshape(4, 4)
            want = [(*_brute(sinks, w), *_brute(sources, w)) for w in WINDOWS]
            assert got.tolist() == [list(x) for x in want], (t, a)
    assert seqs[:, 0, 1].tolist() != seqs[:, 0, 0].tolist()


def test_first_step_has_no_change():
    """On the first step every window holds one sink and no change."""
    pos = [(0, 0), (1, 0), (5, 5), (9, 9)]
    p = PatternBuilder(2).update(make_obs(pos, 2, []))
    for w in WINDOWS:
        assert p[0, COL[f"unique_sinks_{w}"]] == 1 and p[0, COL[f"sink_changes_{w}"]] == 0


def test_latest_is_the_last_update():
    """`latest` is the array the last update returned."""
    b = PatternBuilder(3)
    assert b.latest is None
    out = b.update(scene())
    assert b.latest is out


def _record(label, steps):
    """A recorder fed ``steps`` steps of the scene with agent 1 moving, and the builder output."""
    rec = PatternRecorder(label)
    outs = []
    for t in range(steps):
        obs = scene()
        obs.step = 100 + t
        obs.positions[1] = (-1 - 0.37 * t, 0.13 * t)
        obs.nbr_dist[0, 1] = np.linalg.norm(obs.positions[1])
        obs.nbr_dist[1, 0] = obs.nbr_dist[0, 1]
        rec(None, obs)
        outs.append(rec.latest.copy())
    return rec, np.vstack(outs)


def test_recorder_integer_coding_is_exact():
    """Stored × 10 int32 values decode to exactly the builder's one-decimal patterns."""
    rec, want = _record("1.1", 5)
    assert rec.patterns_x10().dtype == np.int32
    assert np.array_equal(rec.patterns(), want)
    assert rec.patterns_x10()[0, COL["swarm_sinkward_rx"]] == -428
    assert list(rec.steps) == [s for s in range(100, 105) for _ in range(3)]
    assert list(rec.agents) == [0, 1, 2] * 5
    assert len(rec) == 15 and rec.label == "1.1"


def test_recorder_grows_past_one_chunk():
    """Rows beyond the first preallocated chunk are kept, in order."""
    rec = PatternRecorder("x", chunk_rows=4)                  # chunks of one 3-agent step
    for t in range(7):
        obs = scene()
        obs.step = t
        obs.fill[0] = t
        rec(None, obs)
    assert len(rec) == 21
    assert list(rec.patterns()[::3, COL["packets_held"]]) == list(range(7))
    assert list(rec.steps[::3]) == list(range(7))


def test_save_load_round_trip(tmp_path):
    """save → load gives back the same patterns, steps, agents, label and latest pattern."""
    rec, want = _record("2.3", 4)
    path = tmp_path / "patterns.npz"
    rec.save(path)
    back = PatternRecorder.load(path)
    assert np.array_equal(back.patterns(), want)
    assert np.array_equal(back.steps, rec.steps) and np.array_equal(back.agents, rec.agents)
    assert back.label == "2.3"
    assert np.array_equal(back.latest, rec.latest)
    with np.load(path, allow_pickle=False) as z:
        assert z["patterns_x10"].dtype == np.int32 and z["step"].dtype == np.int32
        assert z["agent"].dtype == np.int16 and z["label"].shape == ()
        assert list(z["components"]) == [name for name, _ in PATTERN_COMPONENTS]


def test_load_patterns_concatenates_files_with_labels(tmp_path):
    """load_patterns over two files (one given as its run directory) stacks rows in order, each
    row labelled by its file."""
    r1, w1 = _record("1.1", 3)
    r2, w2 = _record("1.2", 2)
    r1.save(tmp_path / "a.npz")
    (tmp_path / "run").mkdir()
    r2.save(tmp_path / "run" / "patterns.npz")
    pats, labels = load_patterns([tmp_path / "a.npz", tmp_path / "run"])
    assert np.array_equal(pats, np.vstack([w1, w2]))
    assert labels.tolist() == ["1.1"] * 9 + ["1.2"] * 6
    one, lab = load_patterns(str(tmp_path / "a.npz"))
    assert np.array_equal(one, w1) and set(lab) == {"1.1"}


def test_load_rejects_foreign_file(tmp_path):
    """A npz that is not a pattern record is a DesimError naming the file."""
    path = tmp_path / "other.npz"
    np.savez(path, x=np.zeros(3))
    with pytest.raises(DesimError, match="other.npz: missing arrays"):
        load_patterns(path)
