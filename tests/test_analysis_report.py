"""Tests for analysis.report and the command line: the report renders end to end."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from analysis import AnalysisError, report
from analysis.__main__ import main
from test_analysis_loading import FITNESS, write_experiment


@pytest.fixture(scope="module")
def rendered(tmp_path_factory: pytest.TempPathFactory):
    root = tmp_path_factory.mktemp("rep")
    return report(write_experiment(root / "exp"), root / "out")


def test_every_promised_file_exists_and_is_not_empty(rendered) -> None:
    """report.md, report.html, every figure and every CSV exist and hold bytes."""
    assert rendered.markdown.name == "report.md" and rendered.html.name == "report.html"
    assert rendered.markdown in rendered.files and rendered.html in rendered.files
    for path in rendered.files:
        assert path.is_file() and path.stat().st_size > 0, path
    for name in ("runs", "failed_runs", "fitness", "mann_whitney", "at_least_95", "mb_ceiling",
                 "accuracy", "confusion", "error_rate", "network"):
        assert (rendered.out_dir / "tables" / f"{name}.csv").is_file(), name
    figures = set(rendered.figures)
    assert {"fitness_1.1", "fitness_1.2", "fitness_gen-a", "fitness_all", "error_rate_rhgn",
            "map_1.1_rhgn", "map_1.1_rand", "map_gen-a_rhgn"} <= figures
    assert not any(f.startswith("map_") and f.endswith(("mb1", "mb2", "mb3")) for f in figures)


def test_html_is_self_contained(rendered) -> None:
    """No http(s) src/href, no <link>; every figure embedded as a base64 PNG."""
    page = rendered.html.read_text()
    assert not re.search(r"""(src|href)\s*=\s*['"]?\s*https?://""", page, re.I)
    assert "<link" not in page.lower()
    imgs = re.findall(r"<img[^>]*src='([^']*)'", page)
    assert len(imgs) == len(rendered.figures)
    assert all(src.startswith("data:image/png;base64,") for src in imgs)


def test_failed_runs_are_listed_and_excluded(rendered) -> None:
    """The failed run appears in both documents and in no statistic."""
    for doc in (rendered.markdown, rendered.html):
        assert "env-1.1-111111111111-rhgn-s3" in doc.read_text()
    fit = rendered.tables["fitness"].set_index(["environment", "controller"])
    assert fit.loc[("1.1", "rhgn"), "n"] == 3


def test_missing_controller_column_absent_in_documents(tmp_path: Path) -> None:
    """Without rand the report has no rand column, row or map."""
    no_rand = {k: v for k, v in FITNESS.items() if k[1] != "rand"}
    result = report(write_experiment(tmp_path / "exp", no_rand), tmp_path / "out")
    assert not re.search(r"\brand\b", result.markdown.read_text())
    assert not any("rand" in name for name in result.figures)


def test_without_reference_the_comparisons_say_so(tmp_path: Path) -> None:
    """No rhgn and no --reference: no comparison tables, a sentence instead."""
    only_mb = {k: v for k, v in FITNESS.items() if k[1].startswith("mb")}
    result = report(write_experiment(tmp_path / "exp", only_mb, failed=False), tmp_path / "out")
    assert result.reference is None
    assert "mann_whitney" not in result.tables and "at_least_95" not in result.tables
    assert "No reference controller" in result.markdown.read_text()
    explicit = report(tmp_path / "exp", tmp_path / "out2", reference="mb1")
    assert set(explicit.tables["mann_whitney"]["controller"]) == {"mb2", "mb3"}


def test_unknown_reference_is_an_error(tmp_path: Path) -> None:
    """--reference naming a controller without runs names the ones present."""
    with pytest.raises(AnalysisError, match="--reference nope: .*mb1, mb2"):
        report(write_experiment(tmp_path / "exp"), tmp_path / "out", reference="nope")


def test_parallel_trace_pass_gives_the_same_tables(tmp_path: Path, rendered) -> None:
    """workers > 1 reads the traces in worker processes with identical results."""
    result = report(write_experiment(tmp_path / "exp"), tmp_path / "out", workers=2)
    for name in ("accuracy", "network", "error_rate"):
        assert result.tables[name].equals(rendered.tables[name]), name


def test_command_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`python -m analysis report DIR --out OUT` writes the report; a bad dir exits 2."""
    exp = write_experiment(tmp_path / "exp")
    assert main(["report", str(exp), "--out", str(tmp_path / "out")]) == 0
    assert (tmp_path / "out" / "report.html").is_file()
    assert "report.md" in capsys.readouterr().out
    assert main(["report", str(tmp_path / "missing"), "--out", str(tmp_path / "o")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_runs_ended_idle_are_counted_per_environment(tmp_path: Path) -> None:
    """Runs a scenario's idle_stop ended are said so in the overview, per environment."""
    import json

    from test_analysis_loading import write_summary_parquet

    root = write_experiment(tmp_path / "exp", failed=False, parquet=False)
    idle = {"1.2-mb1-s0", "1.2-rhgn-s0", "gen-a-mb1-s0"}
    for path in sorted((root / "runs").glob("*/summary.json")):
        s = json.loads(path.read_text())
        s["idle_stopped"] = f"{s['label'] or s['scenario']}-{s['controller']}-s{s['seed']}" in idle
        s["end_step"] = 2 if s["idle_stopped"] else 4
        path.write_text(json.dumps(s))
    write_summary_parquet(root)
    text = report(root, tmp_path / "out").markdown.read_text()
    n = sum(len(v) for v in FITNESS.values())
    assert f"3 of {n} runs ended idle" in text
    assert re.search(r"ended idle \(.*\): 1\.2 2, gen-a 1\.", text)
    plain = report(write_experiment(tmp_path / "plain"), tmp_path / "out2").markdown.read_text()
    assert "ended idle" not in plain
