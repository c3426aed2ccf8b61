"""The network: packets, buffers, hand-overs and acknowledgements (`traffic`), and the compiled
routing rules (next hops, greedy forwarding, hop counts, the nodes' hand-over)."""
