"""The scenarios and studies that ship with desim, found by name from any directory.

``desim run env-1.1`` and ``desim sweep paper-exp1`` resolve a name that is not a file to the
shipped ``designed/<name>.yaml``, ``studies/<name>.yaml`` or ``generated/<name>.yaml`` (package
``desim_scenarios``; the checkout's ``scenarios/`` directory).
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

__all__ = ["SECTIONS", "resolve", "shipped", "shipped_root"]

SECTIONS = ("designed", "studies", "generated")


def shipped_root() -> Path | None:
    """The directory of the shipped scenarios, or None when desim_scenarios is not installed."""
    spec = importlib.util.find_spec("desim_scenarios")
    if spec is None or not spec.submodule_search_locations:
        return None
    return Path(list(spec.submodule_search_locations)[0])


def shipped() -> dict[str, list[str]]:
    """{section: [names]} of every shipped file."""
    root = shipped_root()
    if root is None:
        return {s: [] for s in SECTIONS}
    return {s: sorted(p.stem for p in (root / s).glob("*.yaml") if p.stem != "study")
            for s in SECTIONS}


def resolve(name: str, sections: tuple[str, ...] = SECTIONS) -> str:
    """``name`` itself when it is a file; else the shipped file of that name (``.yaml``
    optional) in the first of ``sections`` that has one; else ``name`` (the caller reports
    the missing file)."""
    if os.path.exists(name) or os.sep in name or "/" in name:
        return name
    root = shipped_root()
    if root is None:
        return name
    stem = name[:-5] if name.endswith(".yaml") else name
    for s in sections:
        p = root / s / f"{stem}.yaml"
        if p.is_file():
            return str(p)
    return name
