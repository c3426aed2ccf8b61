"""What the agents sense: the per-step `Observation` and its builder, the 49-component
observation patterns R-HGN classifies, and their compiled kernels."""
