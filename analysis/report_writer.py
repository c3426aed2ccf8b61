"""The report's blocks and how they are written: a `_Writer` collects text, tables and figures
into blocks, rendered once as report.md and once as a self-contained report.html."""

from __future__ import annotations

import base64
import html
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd
from matplotlib.figure import Figure

from analysis.accuracy import (
    RunPredictions,
)
from analysis.packets import (
    RunPackets,
)

__all__ = []


@dataclass(frozen=True)
class _Block:
    """One element of the document: heading, text, table (a display frame) or figure (a PNG)."""

    kind: str
    text: str = ""
    level: int = 2
    frame: pd.DataFrame | None = None
    path: Path | None = None
    csv: str | None = None


@dataclass(frozen=True)
class _RunScan:
    predictions: RunPredictions | None
    selections: pd.DataFrame | None
    network: dict[str, float] | None
    packets: RunPackets | None = None
    graph: dict | None = None


def _missing(value: Any) -> bool:
    return value is None or value == "" or bool(pd.isna(value))


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", str(text)).strip("_") or "x"


def _num(value: Any, digits: int = 3) -> str:
    if _missing(value):
        return ""
    if isinstance(value, float):
        return f"{value:.{digits}g}" if abs(value) < 1e-3 and value != 0 else f"{value:.{digits}f}"
    return str(value)


def _pct(value: float) -> str:
    return "" if _missing(value) else f"{100 * value:.1f}%"


@dataclass
class Report:
    """What `report` wrote: the two documents, every table (raw, as in its CSV) and figure."""

    out_dir: Path
    markdown: Path
    html: Path
    reference: str | None
    tables: dict[str, pd.DataFrame] = field(default_factory=dict)
    figures: dict[str, Path] = field(default_factory=dict)
    files: list[Path] = field(default_factory=list)
    failed: pd.DataFrame = field(default_factory=pd.DataFrame)


class _Writer:
    """Collects blocks, saves figures and CSV tables into the report directory."""

    def __init__(self, out_dir: Path, result: Report) -> None:
        self.out_dir, self.result, self.blocks = out_dir, result, []
        (out_dir / "figures").mkdir(parents=True, exist_ok=True)
        (out_dir / "tables").mkdir(parents=True, exist_ok=True)

    def heading(self, text: str, level: int = 2) -> None:
        self.blocks.append(_Block("heading", text, level))

    def text(self, text: str) -> None:
        self.blocks.append(_Block("text", text))

    def table(self, name: str, raw: pd.DataFrame, shown: pd.DataFrame, caption: str) -> None:
        path = self.out_dir / "tables" / f"{name}.csv"
        raw.to_csv(path, index=False)
        self.result.tables[name] = raw
        self.result.files.append(path)
        self.blocks.append(_Block("table", caption, frame=shown, csv=f"tables/{name}.csv"))

    def figure(self, name: str, fig: Figure, caption: str) -> None:
        path = self.out_dir / "figures" / f"{_slug(name)}.png"
        fig.savefig(path, dpi=100)
        self.result.figures[name] = path
        self.result.files.append(path)
        self.blocks.append(_Block("figure", caption, path=path))


def _markdown(blocks: list[_Block], out_dir: Path) -> str:
    lines = []
    for b in blocks:
        if b.kind == "heading":
            lines += ["#" * b.level + " " + b.text, ""]
        elif b.kind == "text":
            lines += [b.text, ""]
        elif b.kind == "table":
            f = b.frame
            cells = [[str(c).replace("|", "\\|") for c in row] for row in f.itertuples(index=False)]
            lines += [f"*{b.text}* ([csv]({b.csv}))", "",
                      "| " + " | ".join(map(str, f.columns)) + " |",
                      "|" + "---|" * len(f.columns)] + ["| " + " | ".join(r) + " |" for r in cells]
            lines.append("")
        else:
            lines += [f"![{b.text}]({b.path.relative_to(out_dir).as_posix()})", "", f"*{b.text}*",
                      ""]
    return "\n".join(lines)

_CSS = ("body{font-family:sans-serif;max-width:1100px;margin:2em auto;color:#222}"
        "table{border-collapse:collapse;margin:.5em 0 1.5em}td,th{border:1px solid #bbb;"
        "padding:2px 8px;text-align:right}th{background:#eee}caption{caption-side:top;"
        "text-align:left;font-style:italic;padding:4px 0}img{max-width:100%}"
        "figcaption{font-style:italic;margin-bottom:1.5em}")


def _html(blocks: list[_Block], title: str) -> str:
    """A self-contained page: inline CSS, figures as base64 PNG, no external reference."""
    esc = html.escape
    parts = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{esc(title)}</title>"
             f"<style>{_CSS}</style></head><body>"]
    for b in blocks:
        if b.kind == "heading":
            parts.append(f"<h{b.level}>{esc(b.text)}</h{b.level}>")
        elif b.kind == "text":
            parts.append(f"<p>{esc(b.text)}</p>")
        elif b.kind == "table":
            head = "".join(f"<th>{esc(str(c))}</th>" for c in b.frame.columns)
            body = "".join("<tr>" + "".join(f"<td>{esc(str(c))}</td>" for c in row) + "</tr>"
                           for row in b.frame.itertuples(index=False))
            parts.append(f"<table><caption>{esc(b.text)} (CSV: {esc(b.csv)})</caption>"
                         f"<tr>{head}</tr>{body}</table>")
        else:
            data = base64.b64encode(b.path.read_bytes()).decode("ascii")
            parts.append(f"<figure><img alt='{esc(b.text)}' src='data:image/png;base64,{data}'>"
                         f"<figcaption>{esc(b.text)}</figcaption></figure>")
    parts.append("</body></html>")
    return "\n".join(parts)
