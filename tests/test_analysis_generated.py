"""analysis.generated: the paper's rules for generated environments, checked on the files."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import pytest
import yaml

from analysis.generated import RULES, check_file, check_files
from desim.experiments.generator import generate_scenario


def _write(tmp_path: Path, data: dict[str, Any], name: str = "g.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_generated_environments_follow_every_rule(tmp_path: Path) -> None:
    paths = [_write(tmp_path, generate_scenario(3, i), f"g{i}.yaml") for i in range(6)]
    table = check_files(paths)
    assert table[list(RULES)].all().all()
    assert (table["jam_margin_db"] > 0).all()


def _broken(rule: str) -> dict[str, Any]:
    data = copy.deepcopy(generate_scenario(3, 0))
    a, b = data["nodes"][0]["position"], data["nodes"][1]["position"]
    if rule == "nodes":
        data["nodes"] += [{"id": f"X{i}", "position": [50, 50]} for i in range(4)]
    elif rule == "stages":
        data["stages"] = [copy.deepcopy(data["stages"][0]) for _ in range(4)]
    elif rule == "packets":
        data["stages"][0]["packets"] += 7
    elif rule == "mobile":
        for s in data["stages"]:
            s.pop("waypoints", None)
    elif rule == "arena":
        data["walls"] = [{"start": [200, 200], "end": [210, 210], "attenuation_db": 10}]
    elif rule == "paths_clear":
        # A wall across the straight line from node 0's start to its first waypoint (or node 1).
        far = next(iter((data["stages"][0].get("waypoints") or {}).values()), [b])[0]
        mid = [(a[0] + far[0]) / 2, (a[1] + far[1]) / 2]
        data["walls"] = [{"start": [mid[0] - 0.5 * (far[1] - a[1]), mid[1] + 0.5 * (far[0] - a[0])],
                          "end": [mid[0] + 0.5 * (far[1] - a[1]), mid[1] - 0.5 * (far[0] - a[0])],
                          "attenuation_db": 10}]
        wp = data["stages"][0].setdefault("waypoints", {})
        wp.setdefault(data["nodes"][0]["id"], [far])
    elif rule == "jammer_centre":
        data["jammers"][0]["position"] = [1.0, 1.0]
    elif rule == "nodes_unjammed":
        data["jammers"][0]["power_dbm"] = 40
    elif rule == "jammer_switched":
        data["stages"][0]["jammers_active"] = ["nope"]
    return data


@pytest.mark.parametrize("rule", RULES)
def test_each_rule_fails_when_broken(tmp_path: Path, rule: str) -> None:
    result = check_file(_write(tmp_path, _broken(rule)))
    assert result[rule] is False or result[rule] == False  # noqa: E712 - numpy bools too
    others = [r for r in RULES if r != rule and not result[r]]
    # Breaking one rule may break a related one (a stronger jammer jams the centre too), never
    # the unrelated counts.
    assert "nodes" not in others and "stages" not in others
