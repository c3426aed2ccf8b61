"""R-HGN end to end: pattern-recording runs → trained model → an rhgn-controlled run."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
import yaml

import desim
from desim.experiments.training import TRAINING_ENVIRONMENTS, train
from desim.scenario.loading import parse_scenario


def _tiny_envs(tmp_path, small_dict):
    d = tmp_path / "designed"
    d.mkdir()
    for i, label in enumerate(TRAINING_ENVIRONMENTS):
        sc = dict(small_dict, name=f"env-{label}", label=label, steps=600)
        # Environments differ in their node distance, so their patterns differ.
        sc["nodes"] = [{"id": "source", "position": [10, 20]},
                       {"id": "sink", "position": [22 + 4 * i, 20]}]
        (d / f"env-{label}.yaml").write_text(yaml.safe_dump(sc))
    return d


def test_train_then_run_rhgn(tmp_path, small_dict):
    """Training writes a model and its behaviour map; an rhgn run with that model records a
    prediction (one of the six labels) for every agent once it has recalled something, and
    every agent reselects at step 499."""
    designed = _tiny_envs(tmp_path, small_dict)
    model = tmp_path / "model.npz"
    rep = train(1, str(designed), str(model), str(tmp_path / "work"), workers=1, every=5,
                carry=0.25)
    assert model.exists() and rep["patterns"] > 0 and rep["runs"] == 18
    side = json.loads((tmp_path / "model.map.json").read_text())
    bmap = side["map"]
    assert side["carry"] == 0.25      # read by runs that leave rhgn.carry unset
    assert set(bmap) == set(TRAINING_ENVIRONMENTS) and set(bmap.values()) <= {1, 2, 3}
    # The map's fitness table is each MB's median fitness in each environment of these runs.
    runs = pd.read_parquet(tmp_path / "work" / "summary.parquet")
    med = runs.groupby(["label", "controller"]).fitness.median()
    assert side["select"] == "label" and set(side["fitness"]) == set(TRAINING_ENVIRONMENTS)
    for env, row in side["fitness"].items():
        assert row == {str(b): float(med[(env, f"mb{b}")]) for b in (1, 2, 3)}

    sc_dict = yaml.safe_load((designed / "env-1.1.yaml").read_text())
    sc_dict["rhgn"] = {"model": str(model)}
    r = desim.run(parse_scenario(sc_dict, "rhgn.yaml"), "rhgn", seed=3, early_stop=False)
    ag = r.traces["agents"]
    assert r.summary["labels"] == list(TRAINING_ENVIRONMENTS)
    predicted = ag["prediction"].notna()
    assert predicted.mean() > 0.5
    assert set(ag.loc[predicted, "prediction"].astype(str)) <= set(TRAINING_ENVIRONMENTS)
    sel = ag[ag["selected"]]
    assert set(sel["step"]) == {499} and len(sel) == small_dict["swarm"]["size"]
    expected = np.array([bmap[str(p)] for p in sel["prediction"]])
    assert np.array_equal(sel["behaviour"].to_numpy(), expected)


def test_train_fits_only_the_seeds_asked_for_in_a_work_dir_that_holds_more(tmp_path, small_dict):
    """A work directory that already holds 2 seeds' runs, trained with --seeds 1, gives the
    model file and behaviour map of a fresh 1-seed training, byte for byte (not 2 seeds')."""
    designed = _tiny_envs(tmp_path, small_dict)
    work = tmp_path / "work"
    two = train(2, str(designed), str(tmp_path / "two.npz"), str(work), workers=1, every=5)
    again = train(1, str(designed), str(tmp_path / "again.npz"), str(work), workers=1, every=5)
    fresh = train(1, str(designed), str(tmp_path / "fresh.npz"), str(tmp_path / "w1"),
                  workers=1, every=5)
    assert two["runs"] == 36 and again["runs"] == fresh["runs"] == 18
    assert again["patterns"] == fresh["patterns"] < two["patterns"]
    assert (tmp_path / "again.npz").read_bytes() == (tmp_path / "fresh.npz").read_bytes()
    side = [json.loads((tmp_path / f"{n}.map.json").read_text()) for n in ("again", "fresh")]
    assert side[0] == side[1]


def test_a_second_round_adds_the_rhgn_runs_of_the_first_rounds_model(tmp_path, small_dict):
    """``rounds=2``: the first round's model (kept in the work directory) is byte for byte the
    one a 1-round training gives; the second round runs R-HGN with it once per environment and
    seed (6 runs more, pattern files of their own) and fits on all 24 runs' patterns, so its
    model has more patterns; the behaviour map stays the MB runs'."""
    import pandas as pd

    designed = _tiny_envs(tmp_path, small_dict)
    one = train(1, str(designed), str(tmp_path / "one.npz"), str(tmp_path / "w1"), workers=1,
                every=5)
    two = train(1, str(designed), str(tmp_path / "two.npz"), str(tmp_path / "w2"), workers=1,
                every=5, rounds=2)
    assert one["runs"] == 18 and two["runs"] == 24 and two["patterns"] > one["patterns"]
    first = tmp_path / "w2" / "round-1.npz"
    assert first.read_bytes() == (tmp_path / "one.npz").read_bytes()
    assert (tmp_path / "two.npz").read_bytes() != first.read_bytes()
    summary = pd.read_parquet(tmp_path / "w2" / "summary.parquet")
    rhgn = summary[summary["controller"] == "rhgn"]
    assert len(rhgn) == 6 and set(rhgn["rhgn.model"]) == {str(first.absolute())}
    maps = [json.loads((tmp_path / f"{n}.map.json").read_text()) for n in ("one", "two")]
    assert maps[0]["map"] == maps[1]["map"] and (maps[0]["rounds"], maps[1]["rounds"]) == (1, 2)
    with pytest.raises(desim.DesimError, match="--rounds"):
        train(1, str(designed), str(tmp_path / "x.npz"), str(tmp_path / "w3"), rounds=0)


def test_behaviour_map_best_and_robust():
    """Medians shaped like the designed environments': MB-1 and MB-3 alike without a jammer,
    MB-3 far better with one. ``best`` keeps the top median (ties: the lower MB); ``robust``
    takes, of the MBs within 5 % of the top, the one with the best mean over environments."""
    import pandas as pd

    from desim.experiments.training import derive_map

    med = {"1.1": (0.652, 0.356, 0.651), "1.2": (-1.0, 0.711, -1.0), "1.3": (0.485, -1.0, 0.488),
           "2.1": (0.797, 0.770, 0.797), "2.2": (0.776, 0.746, 0.776),
           "2.3": (-0.984, -1.0, 0.610)}
    t = pd.DataFrame([{"env": e, "controller": f"mb{i + 1}", "median": m}
                      for e, v in med.items() for i, m in enumerate(v)])
    assert derive_map(t, "best") == {"1.1": 1, "1.2": 2, "1.3": 3, "2.1": 1, "2.2": 1, "2.3": 3}
    assert derive_map(t, "robust") == {"1.1": 3, "1.2": 2, "1.3": 3, "2.1": 3, "2.2": 3,
                                       "2.3": 3}
    # 6 % below the best is outside the leniency: 1.1 with MB-3 at 0.61 stays MB-1.
    t.loc[(t.env == "1.1") & (t.controller == "mb3"), "median"] = 0.61
    assert derive_map(t, "robust")["1.1"] == 1


def test_quanta_come_from_component_names_and_globs():
    """``--quantum`` keys are component names or globs; later keys win; the rest keep 0.1."""
    from desim.experiments.training import quanta_for
    from desim.sensing.patterns import PATTERN_COMPONENTS

    names = [n for n, _ in PATTERN_COMPONENTS]
    w = quanta_for({"*_distance": 1.0, "wall_distance": 0.5, "*_rx": 2.0})
    for name, width in zip(names, w):
        want = 0.5 if name == "wall_distance" else 1.0 if name.endswith("_distance") else \
            2.0 if name.endswith("_rx") else 0.1
        assert width == want, name
    assert sum(v != 0.1 for v in w) == 15      # the distance part: 8 distances, 7 powers


def _refused_before_any_run(tmp_path, capsys, flag: str, cases) -> None:
    """`desim train FLAG VALUE` for each (VALUE, words) of ``cases``: exit 2 with one line that
    holds ``words``, and no training run made (the work directory stays empty)."""
    from desim.cli.main import main

    work = tmp_path / "w"
    for bad, words in cases:
        code = main(["train", flag, bad, "--work", str(work), "--model", str(tmp_path / "m.npz")])
        err = capsys.readouterr().err.strip()
        assert code == 2 and words in err and "\n" not in err, err
    assert not work.exists() or not any(work.iterdir())


def test_train_refuses_a_bad_quantum_before_any_run(tmp_path, capsys):
    """A glob that matches nothing, or a width that is not a multiple of 0.1, is one line and
    exit 2, before a single training run (the work directory stays empty)."""
    _refused_before_any_run(tmp_path, capsys, "--quantum", (
        ("nosuch_*=1", "matches no pattern component"), ("*_distance=0.15", "multiple of 0.1"),
        ("*_distance", "COMPONENT=WIDTH")))


def test_train_refuses_a_bad_uncertain_part_before_any_run(tmp_path, capsys):
    """``--uncertain PART=SHARE``: an unknown part, a share outside [0, 1) or a missing share
    is one line and exit 2 before any training run; a good one is the model's per-part
    tuple."""
    from desim.experiments.training import uncertain_for

    _refused_before_any_run(tmp_path, capsys, "--uncertain", (
        ("space=0.5", "is not a part"), ("distance=1", "in [0, 1)"),
        ("distance=nan", "in [0, 1)"), ("distance", "PART=SHARE")))
    assert uncertain_for({"distance": 0.6}) == (0.0, 0.0, 0.6)
    assert uncertain_for({"network": 0.5, "packets": 0.25}) == (0.5, 0.25, 0.0)
    assert uncertain_for({}) is None


@pytest.mark.parametrize("width", [0.1, 0.2, 1, 2.5, 1e6, 0.15, 0, -1, 1e6 + 0.1, float("nan"),
                                   float("inf")])
def test_train_and_the_model_accept_the_same_widths(width):
    """``desim train --quantum`` accepts a width exactly when the model does (one shared check),
    so a width the command passes never fails later inside the fit."""
    from desim.cli.experiments import _quanta
    from desim.errors import DesimError
    from rhgn import RHGN

    try:
        RHGN(["a", "b"], parts=[[0]], quanta=[width])
        model_ok = True
    except ValueError:
        model_ok = False
    try:
        _quanta([f"wall_distance={width}"])
        cli_ok = True
    except DesimError:
        cli_ok = False
    assert cli_ok == model_ok
    assert model_ok == (width in (0.1, 0.2, 1, 2.5, 1e6))


@pytest.mark.parametrize("bad", [1.0, -0.1])
def test_train_refuses_a_carry_outside_0_to_1_before_any_run(tmp_path, bad):
    from desim.errors import DesimError

    with pytest.raises(DesimError, match=r"--carry: .* must be a number in \[0, 1\)"):
        train(1, str(tmp_path / "none"), str(tmp_path / "m.npz"), str(tmp_path / "work"),
              workers=1, carry=bad)
    assert not (tmp_path / "work").exists()
