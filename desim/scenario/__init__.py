"""Scenario and study files: the validated schema, YAML loading with its limits, one-line errors,
studies and the shipped scenarios."""

from desim.scenario.loading import dump_scenario, load_scenario, parse_scenario
from desim.scenario.schema import Scenario

__all__ = ["Scenario", "dump_scenario", "load_scenario", "parse_scenario"]
