"""Reports: one pass over an experiment's result files, written as Markdown, HTML, PNG and CSV."""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

import pandas as pd

from analysis.accuracy import (
    run_predictions,
)
from analysis.loading import (
    AnalysisError,
    load_experiment,
    read_run_summary,
    read_scenario,
    read_trace,
)
from analysis.maps import run_selections
from analysis.network import (
    STEP_COLUMNS,
    run_graph_metrics,
    run_network,
)
from analysis.packets import (
    run_packets,
)
from analysis.paper import load_paper
from analysis.report_sections import (
    _accuracy,
    _comparisons,
    _fitness,
    _graph,
    _maps,
    _network,
    _overview,
    _packets,
    _paper,
    _studies,
)
from analysis.report_writer import (
    Report,
    _html,
    _markdown,
    _missing,
    _RunScan,
    _Writer,
)
from analysis.statistics import mb_controllers

__all__ = ["Report", "report"]

_AGENT_COLUMNS = ("step", "stage", "behaviour", "prediction", "selected", "x", "y")


def _scan_run(run_dir: str, controller: str, label: str | None) -> _RunScan:
    """Read one run's traces by column and reduce them to the report's per-run aggregates."""
    labels: list[str] = []
    if label is not None:
        labels = [str(x) for x in (read_run_summary(run_dir).get("labels") or [])]
    columns = []
    # Predictions are read only when they can be scored: the run's label set holds its truth.
    if label in labels:
        columns += ["step", "prediction"]
    # A fixed-MB controller selects one behaviour throughout: its map would be a single colour.
    if controller not in mb_controllers([controller]):
        columns += ["stage", "behaviour", "selected", "x", "y"]
    agents = read_trace(run_dir, "agents", columns) if columns else None
    predictions = selections = None
    if agents is not None and agents.num_rows:
        if {"step", "prediction"} <= set(agents.column_names):
            predictions = run_predictions(agents, controller, str(label), labels)
        if {"selected", "x", "y", "behaviour"} <= set(agents.column_names):
            selections = run_selections(agents)
    steps = read_trace(run_dir, "steps", list(dict.fromkeys([*STEP_COLUMNS, "stage"])))
    network = run_network(steps) if steps is not None and "connected" in steps.column_names \
        else None
    graph = None
    edges_path = Path(run_dir) / "edges.parquet"
    if edges_path.is_file() and steps is not None and "stage" in steps.column_names:
        summary = read_run_summary(run_dir)
        graph = run_graph_metrics(pd.read_parquet(edges_path), steps.to_pandas(),
                                  int(summary.get("n_agents", 0)), read_scenario(run_dir))
    return _RunScan(predictions, selections, network, run_packets(run_dir), graph)


def _scan_all(runs: pd.DataFrame, workers: int) -> list[_RunScan | None]:
    """`_scan_run` over every run with a directory, in row order (parallel when workers > 1)."""
    tasks = [(r.run_dir, r.controller, None if _missing(r.label) else str(r.label))
             for r in runs.assign(label=runs.get("label")).itertuples()]
    todo = [i for i, t in enumerate(tasks) if not _missing(t[0])]
    out: list[_RunScan | None] = [None] * len(tasks)
    if workers > 1 and len(todo) > 1:
        # forkserver, not fork: forking a process that holds pyarrow's thread pool can deadlock.
        with ProcessPoolExecutor(workers, mp_context=get_context("forkserver")) as pool:
            cols = list(zip(*(tasks[i] for i in todo)))
            done = pool.map(_scan_run, *cols, chunksize=max(1, len(todo) // (8 * workers)))
            for i, scan in zip(todo, done):
                out[i] = scan
    else:
        for i in todo:
            out[i] = _scan_run(*tasks[i])
    return out


def _writable(out_dir: str | Path) -> None:
    """Check, before any work, that the report directory can be created and written."""
    import tempfile

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise AnalysisError(f"--out: {out_dir}: exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out):
            pass
    except OSError as exc:
        raise AnalysisError(f"--out: {out_dir}: cannot write there ({exc.strerror or exc})") from None


def report(results_dir: str | Path, out_dir: str | Path, reference: str | None = None, *,
           seed: int = 0, workers: int = 1, paper: bool | str | Path = False) -> Report:
    """Write report.md, report.html, figures/*.png and tables/*.csv for an experiment.

    reference: the controller compared against the others (default rhgn when it has runs).
    seed: root seed of the study bootstrap. workers: processes for the trace pass (1 = serial).
    paper: True adds the section "Beside the paper" (the paper's published values from
    analysis/paper.json beside desim's, tables/paper_*.csv); a path reads another file of that
    format. Reads only result files; each trace is read by column and reduced per run, so memory
    stays flat in the number of runs. Raises AnalysisError for a missing directory or reference,
    PaperError (an AnalysisError) for a malformed paper file.
    """
    facts = None if paper is False else load_paper(None if paper is True else paper)
    _writable(out_dir)
    exp = load_experiment(results_dir)
    runs = exp.runs
    present = set(runs["controller"])
    if reference is not None and reference not in present:
        raise AnalysisError(f"--reference {reference}: no successful run of that controller; "
                            f"controllers present: {', '.join(exp.controllers) or 'none'}")
    if reference is None and "rhgn" in present:
        reference = "rhgn"
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    result = Report(out_dir=out, markdown=out / "report.md", html=out / "report.html",
                    reference=reference, failed=exp.failed)
    w = _Writer(out, result)
    w.heading("desim report", 1)
    _overview(w, exp)
    if len(runs):
        scans = _scan_all(runs, workers)
        _fitness(w, runs)
        _comparisons(w, runs, reference)
        _accuracy(w, [s.predictions for s in scans if s is not None and s.predictions])
        _maps(w, runs, scans)
        _network(w, runs, scans)
        _graph(w, runs, scans)
        _packets(w, runs, scans)
        _studies(w, exp, seed)
        if facts is not None:
            _paper(w, exp, result.tables.get("accuracy"), facts)
    result.markdown.write_text(_markdown(w.blocks, out))
    result.html.write_text(_html(w.blocks, f"desim report: {exp.root.name}"))
    result.files += [result.markdown, result.html]
    return result
