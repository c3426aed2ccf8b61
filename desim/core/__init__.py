"""The kernel: the composition root that builds a run from a validated scenario, the SimPy
processes of a step, the behaviour and controller protocols, the component registry, seeds and
the `run` entry point."""
