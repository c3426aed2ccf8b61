"""rhgn: the R-HGN classifier (Robotic Hierarchical Graph Neurons) as a pure library.

`HGN` is one hierarchical graph-neuron memory (one-shot store, exact or nearest recall);
`RHGN` composes one HGN per part of the observation with probability tuples and an upper HGN,
and reads and writes model files. Arrays in, arrays out: no simulation, no I/O besides model files.
"""

from __future__ import annotations

from .composition import DEFAULT_PARTS, MODES, RHGN, RHGNStats
from .hgn import HGN, QUANTUM, HGNStats, quantise
from .modelfile import ModelFileError

__all__ = ["DEFAULT_PARTS", "HGN", "HGNStats", "MODES", "ModelFileError", "QUANTUM", "RHGN",
           "RHGNStats", "quantise"]
