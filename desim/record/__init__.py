"""Recording a run: traces, link statistics and edge changes, packet records, user recorders,
fitness, and the run directory on disk (`results`: write, read, atomic files)."""
