"""desim's compiled kernels (desim/core, net and sensing kernels.py) against straightforward array
formulations."""

import numpy as np
import pytest

from desim.core import kernels as core_kernels

from desim.sensing import kernels as sensing_kernels


def _hearing_reference(rx_mw, senders, captured, base_mw, floor_mw, P, A):
    """desim.core.kernels.hearing in numpy: column sums with each sender's own row zeroed."""
    m = rx_mw.shape[0]
    heard = rx_mw[:, :A].copy()
    for k, s in enumerate(senders):
        if s < A:
            heard[k, s] = 0.0
    total = base_mw[:A] + heard.sum(axis=0) if m else base_mw[:A].copy()
    decoded = np.zeros(A)
    undecoded_rx = heard.copy()
    for j in range(A):
        if m and captured[j] >= 0:
            decoded[j] = heard[captured[j], j]
            undecoded_rx[captured[j], j] = 0.0
    undecoded = np.maximum(total - decoded - floor_mw, 0.0)
    loud = np.zeros((A, 2))
    for j in range(A):
        if m and undecoded_rx[:, j].max() > 0:
            v = P[senders[np.argmax(undecoded_rx[:, j])]] - P[j]
            if np.linalg.norm(v) > 0:
                loud[j] = v / np.linalg.norm(v)
    return np.stack([total, undecoded]), loud, bool((undecoded > 0).all())


@pytest.mark.parametrize("seed", range(4))
def test_hearing_equals_the_array_formulation(seed):
    """Totals, undecoded parts (clipped at 0), loudest undecoded direction and the all-positive
    flag, with 0 to 5 transmissions, agent and node senders, captures and zero-power links."""
    rng = np.random.default_rng(seed)
    for _ in range(50):
        A, N = int(rng.integers(1, 9)), int(rng.integers(1, 4))
        n = A + N
        m = min(int(rng.integers(0, 6)), n)     # one transmission per sender at most
        senders = rng.permutation(n)[:m].astype(np.int64)
        rx_mw = 10.0 ** (rng.uniform(-110.0, -50.0, (m, n)) / 10.0)
        rx_mw[rng.random((m, n)) < 0.3] = 0.0
        captured = np.where(rng.random(n) < 0.5, rng.integers(0, max(m, 1), n), -1) if m \
            else np.full(n, -1)
        captured = captured.astype(np.int64)
        floor_mw = 1e-10
        base_mw = floor_mw + np.where(rng.random(A) < 0.3, 0.0, rng.uniform(0, 1e-9, A))
        P = rng.uniform(0.0, 50.0, (n, 2))
        P[senders[:1]] = P[:1]                    # a sender on top of agent 0: no direction
        levels, loud, positive = core_kernels.hearing(rx_mw, senders, captured, base_mw, floor_mw, P, A)
        ref_levels, ref_loud, ref_positive = _hearing_reference(
            rx_mw, senders, captured, base_mw, floor_mw, P, A)
        assert np.array_equal(levels, ref_levels)
        assert np.allclose(loud, ref_loud, rtol=0, atol=1e-15)
        assert positive == ref_positive


def test_move_agents_reports_whether_any_position_changed():
    """The moved flag is (new != old).any(): false for commands inside the dead band or
    against the arena edge, true as soon as one agent steps."""
    rng = np.random.default_rng(0)
    for _ in range(200):
        A = int(rng.integers(1, 6))
        P = rng.uniform(0.5, 9.5, (A, 2))
        P[rng.random(A) < 0.3] = [0.5, 0.5]           # in the corner of the arena
        v = rng.uniform(-1.0, 1.0, (A, 2)) * (rng.random((A, 1)) < 0.5) * 10.0 ** -rng.uniform(
            0, 5, (A, 1))
        v[rng.random(A) < 0.3] = [-1.0, -1.0]         # pushing into that corner
        new, vel, step, moved = core_kernels.move_agents(v, P, 1.0, 0.1, 0.5, 10.0, 10.0)
        assert moved == bool((new != P).any())


def test_assumed_positions_of_both_ends():
    """Each agent's assumed sink and source positions: a node's remembered position, an
    agent's true one."""
    rng = np.random.default_rng(1)
    for _ in range(50):
        A, N = int(rng.integers(1, 8)), int(rng.integers(1, 4))
        known = rng.uniform(0, 50, (A, N, 2))
        P = rng.uniform(0, 50, (A + N, 2))
        sinks, sources = (rng.integers(0, A + N, A) for _ in range(2))
        sink_pos, source_pos = sensing_kernels.assumed_positions(known, P, sinks, sources)
        for got, devs in ((sink_pos, sinks), (source_pos, sources)):
            ref = np.array([known[a, d - A] if d >= A else P[d] for a, d in enumerate(devs)])
            assert np.array_equal(got, ref.reshape(A, 2))
