"""Tests for analysis.paper: the paper's values, their checks, the report's "Beside the paper"."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import pandas as pd
import pytest
from test_analysis_loading import FITNESS, write_experiment

from analysis import AnalysisError, PaperError, load_paper, mann_whitney, report
from analysis.__main__ import main
from analysis.paper import PAPER_FILE
from analysis.paper_compare import beside_at_least_95, beside_text, paper_runs

#: The paper's LaTeX source (outside the repository; RHGN_PAPER_TEX overrides).
_TEX_CANDIDATES = [os.environ.get("RHGN_PAPER_TEX", ""),
                   str(Path(__file__).resolve().parents[2] / "shared/reference/rhgn-paper.tex"),
                   "/work/shared/reference/rhgn-paper.tex"]
TEX = next((Path(p) for p in _TEX_CANDIDATES if p and Path(p).is_file()), None)
needs_tex = pytest.mark.skipif(TEX is None, reason="rhgn-paper.tex not found (set RHGN_PAPER_TEX)")


def tex_table(label: str) -> list[list[str]]:
    """The cells of the tabular after `\\label{label}` in the .tex, LaTeX markup removed."""
    tex = TEX.read_text()
    start = tex.index(f"\\label{{{label}}}")
    body = tex[tex.index("\\begin{tabular}", start):tex.index("\\end{tabular}", start)]
    body = body.split("\n", 1)[1]  # drop \begin{tabular}{|l|c|...}
    rows = []
    for line in re.split(r"\\\\\s*\\hline", body):  # a row ends "\\ \hline"
        line = line.replace("\\hline", "").strip()
        if not line:
            continue
        cells = []
        for cell in line.split("&"):
            cell = re.sub(r"\\small\s*\$\\ll\\!\\!([0-9.]+)\$", r"≪\1", cell)
            cell = re.sub(r"\\textbf\{([^{}]*)\}", r"\1", cell)
            cells.append(cell.replace("\\%", "").strip())
        rows.append(cells)
    return rows


def _json_cell(value: object) -> str:
    return value if isinstance(value, str) else f"{value:g}"


# --------------------------------------------------------------------------------------------
# The data file
# --------------------------------------------------------------------------------------------


def test_shipped_file_loads_with_every_table() -> None:
    """paper.json loads; Tables 3-7 are there with their labels, units and row sets."""
    paper = load_paper()
    assert paper.path == PAPER_FILE
    got = {t.number: (t.kind, t.environments, t.unit, t.source.split("label{")[1].rstrip("}"))
           for t in paper.tables.values()}
    assert got == {3: ("mann_whitney", "designed", "p-value", "tab:designedMan"),
                   4: ("at_least_95", "designed", "percent", "tab:atLeast95"),
                   5: ("accuracy", "designed", "percent", "tab:F_1_des"),
                   6: ("mann_whitney", "generated", "p-value", "tab:genMan"),
                   7: ("at_least_95", "generated", "percent", "tab:table_gen")}
    assert paper.designed == ["1.1", "1.2", "1.3", "2.1", "2.2", "2.3", "3.1", "3.2"]
    assert list(paper.find("accuracy", "designed").rows) == ["1.1", "1.2", "1.3", "2.1", "2.2",
                                                             "2.3"]
    bound = paper.tables["table3"].rows["1.1"]["mb2"]
    assert (bound.printed, bound.value, bound.exact) == ("≪0.01", 0.01, False)


@needs_tex
@pytest.mark.parametrize("key,label", [("table3", "tab:designedMan"),
                                       ("table4", "tab:atLeast95")])
def test_designed_tables_match_the_tex(key: str, label: str) -> None:
    """Every cell of Tables 3 and 4 equals the .tex cell of the same row and column position."""
    rows = tex_table(label)[1:]  # row 0 holds the headings
    data = json.loads(PAPER_FILE.read_text())["tables"][key]
    assert [r[0] for r in rows] == list(data["rows"])
    for cells in rows:
        expected = dict(zip(data["columns"], cells[1:]))
        assert {c: _json_cell(v) for c, v in data["rows"][cells[0]].items()} == expected, cells[0]


@needs_tex
def test_table5_and_generated_tables_match_the_tex() -> None:
    """Table 5 (transposed in the .tex) and the one-row Tables 6 and 7 equal the .tex cells."""
    tables = json.loads(PAPER_FILE.read_text())["tables"]
    head, f1, acc = tex_table("tab:F_1_des")
    assert f1[0].startswith("F1") and acc[0].startswith("Accuracy")
    for env, f, a in zip(head[1:], f1[1:], acc[1:]):
        assert _json_cell(tables["table5"]["rows"][env]["f1"]) == f
        assert _json_cell(tables["table5"]["rows"][env]["accuracy"]) == a
    for key, label in (("table6", "tab:genMan"), ("table7", "tab:table_gen")):
        values = tex_table(label)[1]
        row = tables[key]["rows"]["generated"]
        assert [_json_cell(row[c]) for c in tables[key]["columns"]] == values, key


@needs_tex
def test_text_values_match_the_tex() -> None:
    """The 79.5% / 59.5% trained-environment rates and Env 3.1's 36% are the text's numbers."""
    tex = " ".join(TEX.read_text().split())
    m = re.search(r"overall match rate to the optimal \\gls\{mb\} in these six Env\. is "
                  r"([0-9.]+)\\% for \\gls\{rhgn\} and only ([0-9.]+)\\% for Rand\(MB\)", tex)
    done = re.search(r"\\gls\{rhgn\} achieves ([0-9.]+)\\% operation success", tex)
    text = load_paper().text
    assert (text["trained_max"].values["rhgn:max"].value,
            text["trained_max"].values["rand:max"].value) == (float(m[1]), float(m[2]))
    assert text["env31_completed"].values["rhgn"].value == float(done[1])


def _broken(tmp_path: Path, change) -> Path:
    data = json.loads(PAPER_FILE.read_text())
    change(data)
    path = tmp_path / "paper.json"
    path.write_text(json.dumps(data, ensure_ascii=False))
    return path


@pytest.mark.parametrize("change,message", [
    (lambda d: d["tables"]["table4"]["rows"]["1.2"].__setitem__("rhgn:mb2", 152),
     r"tables\.table4\.rows\.1\.2\.rhgn:mb2: a percent must lie in \[0, 100\], got 152"),
    (lambda d: d["tables"]["table3"]["rows"]["2.2"].__setitem__("rand", "n/a"),
     r"tables\.table3\.rows\.2\.2\.rand: must be a number or a bound"),
    (lambda d: d["tables"]["table5"]["rows"]["1.1"].pop("f1"),
     r"tables\.table5\.rows\.1\.1: must have exactly the columns f1, accuracy \(missing f1\)"),
    (lambda d: d["tables"]["table6"].__setitem__("unit", "percent"),
     r"tables\.table6\.unit: a mann_whitney table is in 'p-value'"),
    (lambda d: d["tables"]["table7"].pop("caption"), r"tables\.table7\.caption: missing"),
    (lambda d: d["tables"]["table7"].__setitem__("number", 4),
     r"tables\.table7\.number: 4 is also tables\.table4"),
])
def test_malformed_file_names_the_key(tmp_path: Path, change, message: str) -> None:
    """Each broken rule is a PaperError (an AnalysisError) naming the file and the key path."""
    path = _broken(tmp_path, change)
    with pytest.raises(PaperError, match=re.escape(str(path)) + ": " + message):
        load_paper(path)


def test_unreadable_file_is_a_clear_error(tmp_path: Path) -> None:
    """Not JSON, or no file at all: one PaperError naming the file."""
    bad = tmp_path / "paper.json"
    bad.write_text("{ not json")
    with pytest.raises(PaperError, match="paper.json: not valid JSON"):
        load_paper(bad)
    with pytest.raises(AnalysisError, match="missing.json: cannot be read"):
        load_paper(tmp_path / "missing.json")


# --------------------------------------------------------------------------------------------
# desim beside the paper
# --------------------------------------------------------------------------------------------


def _runs(rows: list[tuple[str, str, int, float, bool]]) -> pd.DataFrame:
    return pd.DataFrame([{"environment": e, "scenario": f"env-{e}", "scenario_hash": f"h{e}",
                          "controller": c, "seed": s, "fitness": f, "completed": done}
                         for e, c, s, f, done in rows])


def test_generated_runs_pool_and_overrides_are_left_out() -> None:
    """Runs labelled generated or named gen-* pool into one row; grid overrides are skipped."""
    runs = _runs([("generated", "mb1", 0, 0.5, True), ("generated", "rhgn", 0, 0.49, True),
                  ("gen-b", "mb1", 0, 0.4, True), ("gen-b", "rhgn", 0, 0.1, True),
                  ("1.1", "mb1", 0, 0.5, True), ("1.1", "rhgn", 0, 0.5, True),
                  ("2.3", "rhgn", 1, 0.2, True), ("other", "rhgn", 0, 0.2, True)])
    runs.loc[0:1, "scenario"] = "gen-000"
    runs["jammers[0].power_dbm"] = [None] * 6 + [3.0, None]
    paper = load_paper()
    designed, generated, skipped = paper_runs(runs, paper, ("jammers[0].power_dbm",))
    assert skipped == 1
    assert set(designed["environment"]) == {"1.1"}
    assert set(generated["environment"]) == {"generated"} and len(generated) == 4
    frame = beside_at_least_95(generated, paper.tables["table7"])
    got = frame.set_index("column").loc["rhgn:max"]
    # gen-000: 0.49 ≥ 0.475 passes; gen-b: 0.1 < 0.38 fails -> 1 of 2 instances.
    assert (got["n"], got["passed"], got["desim"], got["paper"], got["difference"]) == (
        2, 1, 50.0, 78.0, -28.0)


def test_runs_that_all_override_a_grid_key_leave_empty_tables_with_their_columns() -> None:
    """A sweep of R-HGN with one grid override only (``rhgn.carry: [0.5]``): every run is left
    out, and the two tables are empty but keep the runs' columns (the report then says so)."""
    runs = _runs([("1.1", "rhgn", 0, 0.5, True), ("gen-000", "rhgn", 0, 0.1, False)])
    runs["rhgn.carry"] = [0.5, 0.5]
    designed, generated, skipped = paper_runs(runs, load_paper(), ("rhgn.carry",))
    assert skipped == 2 and designed.empty and generated.empty
    assert {"scenario", "controller", "fitness"} <= set(designed) & set(generated)


def test_text_values_pool_the_six_trained_environments() -> None:
    """The pooled trained-environment share sums passes over 1.1-2.3; 3.1 completion per ctl."""
    trained = ["1.1", "1.2", "1.3", "2.1", "2.2", "2.3"]
    rows = []
    for i, env in enumerate(trained):
        for seed in range(2):
            rows += [(env, "mb1", seed, 0.5, True), (env, "rand", seed, 0.1, True),
                     (env, "rhgn", seed, 0.5 if (i + seed) % 3 else 0.1, True)]
    rows += [("3.1", "mb1", 0, -0.4, False), ("3.1", "rhgn", 0, 0.2, True),
             ("3.1", "rhgn", 1, -0.3, False), ("3.1", "rhgn", 2, 0.3, True)]
    frame = beside_text(_runs(rows), load_paper()).set_index(["value", "column"])
    rhgn = frame.loc[("trained_max", "rhgn:max")]
    assert (rhgn["n"], rhgn["desim"], rhgn["paper"]) == (12, pytest.approx(100 * 8 / 12), 79.5)
    assert frame.loc[("trained_max", "rand:max"), "desim"] == 0.0
    done = frame.loc[("env31_completed", "rhgn")]
    assert (done["n"], done["desim"], done["paper"]) == (3, pytest.approx(200 / 3), 36.0)
    assert frame.loc[("env31_completed", "mb1"), "desim"] == 0.0


@pytest.fixture(scope="module")
def beside(tmp_path_factory: pytest.TempPathFactory):
    root = tmp_path_factory.mktemp("paper")
    fitness = {**FITNESS, ("gen-b", "mb1"): [0.30], ("gen-b", "rhgn"): [0.05]}
    return report(write_experiment(root / "exp", fitness), root / "out", paper=True)


def test_report_holds_the_section_with_both_values(beside) -> None:
    """--paper: a "Beside the paper" section, each table with desim's and the paper's cell."""
    md = beside.markdown.read_text()
    section = md[md.index("## Beside the paper"):]
    assert "Table 4 of the paper (rhgn-paper.tex, \\label{tab:atLeast95})" in section
    # Env 1.1, R-HGN against the best MB: desim 1 of 3 instances, the paper 98%.
    assert "| 1.1 | R-HGN: Max(MB) | 33.3% (1/3) | 98% | −64.7 pp |" in section
    assert "| 1.1 | mb2 | 1.00 (3/3) | ≪0.01 |  | no |" in section
    assert "Beside the paper" in beside.html.read_text()
    for name in ("paper_table3", "paper_table4", "paper_table5", "paper_table6",
                 "paper_table7"):
        assert (beside.out_dir / "tables" / f"{name}.csv").is_file(), name


def test_report_values_are_the_report_statistics(beside) -> None:
    """The section's desim numbers are those of the report's own tables, not a second rule."""
    t3, t4 = beside.tables["paper_table3"], beside.tables["paper_table4"]
    mwu = beside.tables["mann_whitney"].set_index(["environment", "controller"])
    for r in t3.itertuples():
        assert r.desim_p == mwu.loc[(r.environment, r.controller), "p"]
    share = beside.tables["at_least_95"].set_index(["environment", "controller", "versus"])
    for r in t4.itertuples():
        ctl, versus = r.column.split(":")
        assert r.desim == pytest.approx(100 * share.loc[(r.environment, ctl, versus), "share"])
    acc = beside.tables["accuracy"].set_index(["controller", "environment"])
    t5 = beside.tables["paper_table5"].set_index(["environment", "measure"])
    assert t5.loc[("1.1", "f1"), "desim"] == pytest.approx(100 * acc.loc[("rhgn", "1.1"), "f1"])
    assert t5.loc[("1.1", "f1"), "paper"] == 93.3


def test_report_pools_generated_environments(beside) -> None:
    """gen-a (2 seeds) and gen-b (1 seed) make one generated row of 3 instances."""
    t6 = beside.tables["paper_table6"]
    assert t6[["environment", "controller", "n_reference", "n_controller"]].values.tolist() == [
        ["generated", "mb1", 3, 3]]
    runs = pd.DataFrame({"environment": "generated", "controller": ["rhgn"] * 3 + ["mb1"] * 3,
                         "fitness": [-0.52, 0.10, 0.05, -0.50, 0.20, 0.30]})
    assert t6["desim_p"].iloc[0] == mann_whitney(runs, "rhgn")["p"].iloc[0]
    assert t6["paper"].iloc[0] == "0.91"
    t7 = beside.tables["paper_table7"].set_index("column")
    assert (t7.loc["rhgn:max", "n"], t7.loc["rhgn:max", "passed"]) == (3, 1)
    assert "rand:max" not in t7.index  # no rand run in a generated environment


def test_without_the_flag_there_is_no_section(tmp_path: Path) -> None:
    """The section and its CSVs appear only when asked for."""
    result = report(write_experiment(tmp_path / "exp"), tmp_path / "out")
    assert "Beside the paper" not in result.markdown.read_text()
    assert not any(name.startswith("paper_") for name in result.tables)


def test_command_line_flag(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`python -m analysis report DIR --out OUT --paper` writes the section."""
    exp = write_experiment(tmp_path / "exp")
    assert main(["report", str(exp), "--out", str(tmp_path / "out"), "--paper"]) == 0
    assert "## Beside the paper" in (tmp_path / "out" / "report.md").read_text()
    assert (tmp_path / "out" / "tables" / "paper_table4.csv").is_file()


def test_no_matching_run_says_so(tmp_path: Path) -> None:
    """An experiment with no paper environment gets a sentence, not an empty table."""
    root = write_experiment(tmp_path / "exp", {("gen-a", "mb1"): [0.2]}, failed=False)
    for run in (root / "runs").iterdir():  # rename gen-a so that it matches no paper row
        summary = json.loads((run / "summary.json").read_text())
        summary["scenario"] = "other"
        (run / "summary.json").write_text(json.dumps(summary))
    (root / "summary.parquet").unlink()
    result = report(root, tmp_path / "out", paper=True)
    assert "No run matches a row of the paper's tables" in result.markdown.read_text()
    assert not any(name.startswith("paper_") for name in result.tables)


def test_runs_that_only_end_idle_runs_early_are_compared() -> None:
    """``idle_stop`` (``desim sweep --idle-stop``) changes no result, so its runs stay in the
    comparison; another override beside it still leaves a run out."""
    runs = _runs([("1.1", "mb1", 0, 0.5, True), ("1.1", "rhgn", 0, 0.5, True),
                  ("gen-000", "mb1", 0, 0.1, False), ("gen-000", "rhgn", 0, 0.1, False)])
    runs["idle_stop"] = ["on"] * 4
    runs["rhgn.carry"] = [None, 0.5, None, None]
    designed, generated, skipped = paper_runs(runs, load_paper(), ("idle_stop", "rhgn.carry"))
    assert skipped == 1
    assert list(designed["controller"]) == ["mb1"]
    assert sorted(generated["controller"]) == ["mb1", "rhgn"]
