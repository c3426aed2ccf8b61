"""Reports from desim result files: fitness, statistics, accuracy/F1, network metrics and maps."""

from analysis.accuracy import (
    accuracy_table,
    error_rate_table,
    random_guess,
    run_predictions,
)
from analysis.fitness import fitness_table
from analysis.loading import AnalysisError, Experiment, load_experiment, read_scenario
from analysis.maps import draw_environment, jammer_zone_radius
from analysis.network import network_table, run_network
from analysis.paper import Paper, PaperError, load_paper
from analysis.paper_compare import beside_paper
from analysis.report import Report, report
from analysis.statistics import at_least_95, mann_whitney, reaches_95
from analysis.studies import bootstrap_median, study_table

__all__ = [
    "AnalysisError",
    "Experiment",
    "Paper",
    "PaperError",
    "Report",
    "accuracy_table",
    "at_least_95",
    "beside_paper",
    "bootstrap_median",
    "draw_environment",
    "error_rate_table",
    "fitness_table",
    "jammer_zone_radius",
    "load_experiment",
    "load_paper",
    "mann_whitney",
    "network_table",
    "random_guess",
    "reaches_95",
    "read_scenario",
    "report",
    "run_network",
    "run_predictions",
    "study_table",
]
