"""The report renders end to end on the results of a real (short) sweep."""

from __future__ import annotations

import re

import yaml

import analysis
import desim


def test_report_on_a_real_short_sweep(tmp_path, small_dict):
    """A 2-controller × 2-seed sweep of a small jammed scenario gives a report whose promised
    files all exist and are non-empty, with a fitness row per controller and a self-contained
    HTML page."""
    small_dict["steps"] = 400
    small_dict["jammers"] = [{"id": "j", "position": [25, 30], "power_dbm": -10}]
    small_dict["stages"][0]["jammers_active"] = ["j"]
    (tmp_path / "small.yaml").write_text(yaml.safe_dump(small_dict))
    (tmp_path / "study.yaml").write_text(yaml.safe_dump(
        {"study": "tiny", "scenario": "small.yaml", "controllers": ["mb1", "mb3"], "seeds": 2}))
    out = tmp_path / "exp"
    table = desim.sweep(tmp_path / "study.yaml", workers=1, out=out)
    assert len(table) == 4
    assert "error" not in table or table["error"].isna().all()
    rep = analysis.report(out, tmp_path / "report")
    for f in rep.files:
        assert f.exists() and f.stat().st_size > 0, f
    assert rep.markdown.exists() and rep.html.exists()
    fit = next(t for name, t in rep.tables.items() if "fitness" in name)
    assert set(fit["controller"]) == {"mb1", "mb3"}
    html = rep.html.read_text()
    assert not re.search(r"""(src|href)\s*=\s*["'](https?:|//|[^"'#][^"':]*\.(png|css|js))""", html)
