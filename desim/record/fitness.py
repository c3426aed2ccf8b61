"""The swarm's fitness for the data-transfer task (DESIGN §4.7)."""

from __future__ import annotations

__all__ = ["fitness"]


def fitness(delivered: int, packets: int, end_step: int, time_limit: int) -> float:
    """``p_s/p − T_s/T``.

    A run that completes before T scores ``1 − T_s/T > 0``; one that reaches T scores
    ``p_s/p − 1 ≤ 0``. ``end_step`` is T_s, the number of steps the run took.
    """
    if packets <= 0 or time_limit <= 0:
        raise ValueError(f"packets ({packets}) and time_limit ({time_limit}) must be positive")
    if not 0 <= delivered <= packets:
        raise ValueError(f"delivered {delivered} must lie in [0, {packets}]")
    if not 0 <= end_step <= time_limit:
        raise ValueError(f"end_step {end_step} must lie in [0, {time_limit}]")
    return delivered / packets - end_step / time_limit
