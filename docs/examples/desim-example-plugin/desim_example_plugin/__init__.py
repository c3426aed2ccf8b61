"""Example desim plug-in: MB-4, a dual-slope path-loss model and p-persistent CSMA."""
