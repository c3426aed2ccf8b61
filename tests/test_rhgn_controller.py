"""The R-HGN controller's selection: clearing the collection, or carrying a fraction of it."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from behaviours.rhgn_model import (
    check_model,
    default_model_path,
    expected_choice,
    read_carry,
    read_selection,
)
from desim.core.simulation import Simulation
from desim.errors import DesimError
from desim.scenario.errors import ScenarioError
from desim.scenario.loading import (
    parse_scenario,
    read_mapping,
    scenario_hash,
    scenario_to_dict,
)

ENV_1_1 = Path(__file__).resolve().parents[1] / "scenarios" / "designed" / "env-1.1.yaml"


def _scenario(**rhgn):
    data = dict(read_mapping(ENV_1_1))
    data["steps"] = 20
    if rhgn:
        data["rhgn"] = rhgn
    return parse_scenario(data, "env-1.1.yaml")


def _controller(carry: float | None, **rhgn):
    sc = _scenario(**rhgn) if carry is None else _scenario(carry=carry, **rhgn)
    sim = Simulation(sc, "rhgn", 0)
    sim.run()
    return sim.controller, sim.last_obs


def test_an_unset_carry_is_left_out_of_the_canonical_form() -> None:
    plain, zero, half = _scenario(), _scenario(carry=0.0), _scenario(carry=0.5)
    assert "carry" not in scenario_to_dict(plain)["rhgn"]
    assert scenario_to_dict(zero)["rhgn"]["carry"] == 0.0
    assert scenario_to_dict(half)["rhgn"]["carry"] == 0.5
    assert len({scenario_hash(plain), scenario_hash(zero), scenario_hash(half)}) == 3


def _model_with_map(tmp_path, **extra) -> str:
    """A copy of the shipped model whose behaviour map holds ``extra`` besides its own keys."""
    src = Path(default_model_path())
    dst = tmp_path / "model.npz"
    shutil.copyfile(src, dst)
    side = json.loads(src.with_suffix(".map.json").read_text())
    side.update(extra)
    (tmp_path / "model.map.json").write_text(json.dumps(side))
    return str(dst)


def test_an_unset_carry_is_the_one_the_model_declares_and_a_set_one_wins(tmp_path) -> None:
    model = _model_with_map(tmp_path, carry=0.25)
    assert _controller(None, model=model)[0].carry == 0.25
    assert _controller(0.0, model=model)[0].carry == 0.0
    assert _controller(0.75, model=model)[0].carry == 0.75
    assert _controller(None)[0].carry == read_carry(default_model_path())


def test_a_map_that_declares_no_carry_clears_the_collection(tmp_path) -> None:
    model = _model_with_map(tmp_path)
    side = tmp_path / "model.map.json"
    data = json.loads(side.read_text())
    data.pop("carry", None)
    side.write_text(json.dumps(data))
    assert read_carry(model) == 0.0
    assert _controller(None, model=model)[0].carry == 0.0


@pytest.mark.parametrize("bad", [1.0, -0.5, "half", True])
def test_a_bad_carry_in_the_behaviour_map_names_the_file_and_key(tmp_path, bad) -> None:
    model = _model_with_map(tmp_path, carry=bad)
    with pytest.raises(DesimError, match=r"model\.map\.json: carry: must be a number in \[0, 1\)"):
        check_model({"model": model}, None)


@pytest.mark.parametrize("bad", [1.0, -0.1, "half"])
def test_a_carry_outside_0_to_1_names_its_key(bad) -> None:
    with pytest.raises(ScenarioError, match=r"env-1\.1\.yaml: rhgn\.carry"):
        _scenario(carry=bad)


def _fill(ctl, sums: np.ndarray, counts: np.ndarray) -> None:
    ctl.sum[:] = sums
    ctl.count[:] = counts


def test_without_carry_a_selection_clears_the_collection() -> None:
    ctl, obs = _controller(0.0)
    assert ctl.carry == 0.0
    n, k = ctl.sum.shape
    rng = np.random.default_rng(1)
    sums = rng.random((n, k)) * 50
    _fill(ctl, sums, np.full(n, 50.0))
    ctl._reselect(499, obs)
    assert (ctl.sum == 0).all() and (ctl.count == 0).all()
    np.testing.assert_array_equal(ctl.active, ctl.map[np.argmax(sums, axis=1)])


def test_carry_scales_the_collection_and_keeps_its_mean() -> None:
    c = 0.5
    ctl, obs = _controller(c)
    n, k = ctl.sum.shape
    rng = np.random.default_rng(2)
    sums = rng.random((n, k)) * 40
    counts = rng.integers(1, 60, n).astype(float)
    _fill(ctl, sums, counts)
    ctl._reselect(499, obs)
    np.testing.assert_array_equal(ctl.active, ctl.map[np.argmax(sums, axis=1)])
    np.testing.assert_allclose(ctl.sum, c * sums, rtol=0, atol=0)
    np.testing.assert_allclose(ctl.count, c * counts, rtol=0, atol=0)
    np.testing.assert_allclose(ctl.sum / ctl.count[:, None], sums / counts[:, None], rtol=1e-15)


def test_a_carried_belief_outweighs_a_weaker_new_one_and_yields_to_a_stronger() -> None:
    """Period 1 says label 0 over 100 tuples; period 2 says label 1. With carry 0.5 the second
    selection takes argmax(0.5·S1 + S2): label 0 while period 2's evidence is under half of
    period 1's, label 1 once it is more. Without carry only period 2 counts."""
    for carry, new_weight, expected in [(0.5, 40.0, 0), (0.5, 60.0, 1), (0.0, 40.0, 1)]:
        ctl, obs = _controller(carry)
        n, k = ctl.sum.shape
        first = np.zeros((n, k))
        first[:, 0] = 100.0
        _fill(ctl, first, np.full(n, 100.0))
        ctl._reselect(499, obs)
        ctl.sum[:, 1] += new_weight
        ctl.count += new_weight
        ctl._step = 999          # the step the selection is made at, as the kernel's tick sets it
        ctl._reselect(999, obs)
        assert (ctl._choice == expected).all(), (carry, new_weight)
        # The prediction on the selection step is the choice just made.
        assert (ctl.prediction() == expected).all()


def _fallback_model(tmp_path, partial: str = "fallback") -> str:
    """A copy of the shipped model (and its map) whose ``partial`` is ``partial``."""
    from rhgn import RHGN

    src = Path(default_model_path())
    model = RHGN.load(src)
    model._partial = partial
    dst = tmp_path / f"{partial}.npz"
    model.save(dst)
    shutil.copyfile(src.with_suffix(".map.json"), tmp_path / f"{partial}.map.json")
    return str(dst)


def test_fallback_tuples_count_only_for_an_agent_with_no_complete_tuple(tmp_path) -> None:
    """partial: fallback. Agent 0 has complete tuples (label 0) and fallback ones (label 1):
    it selects label 0. Agent 1 has only fallback ones (label 2): it selects label 2, and
    predicts it before the selection. An agent with neither keeps its behaviour. A selection
    clears both collections."""
    ctl, obs = _controller(0.0, model=_fallback_model(tmp_path))
    assert ctl.fallback
    n, k = ctl.sum.shape
    ctl.sum[:], ctl.count[:], ctl.psum[:], ctl.pcount[:] = 0.0, 0, 0.0, 0
    ctl.sum[0, 0], ctl.count[0] = 3.0, 3
    ctl.psum[0, 1], ctl.pcount[0] = 10.0, 10
    ctl.psum[1, 2], ctl.pcount[1] = 5.0, 5
    before = ctl.active.copy()
    pred = ctl.prediction()
    assert pred[0] == 0 and pred[1] == 2 and (pred[2:] == -1).all()
    # The compiled prediction is the array form's on random collections, some empty.
    rng = np.random.default_rng(4)
    saved = [a.copy() for a in (ctl.sum, ctl.count, ctl.psum, ctl.pcount)]
    for _ in range(50):
        ctl.sum[:], ctl.psum[:] = rng.random((n, k)), rng.random((n, k))
        ctl.count[:], ctl.pcount[:] = rng.integers(0, 2, n), rng.integers(0, 2, n)
        none = ctl.count <= 0          # the array form: complete tuples, else the fallback's
        total = np.where(none[:, None], ctl.psum, ctl.sum)
        count = np.where(none, ctl.pcount, ctl.count)
        want = np.where(count > 0, np.argmax(total, axis=1), -1)
        np.testing.assert_array_equal(ctl.prediction(), want)
    ctl.sum[:], ctl.count[:], ctl.psum[:], ctl.pcount[:] = saved
    ctl._step = 499
    ctl._reselect(499, obs)
    assert ctl.active[0] == ctl.map[0] and ctl.active[1] == ctl.map[2]
    np.testing.assert_array_equal(ctl.active[2:], before[2:])
    for arr in (ctl.sum, ctl.count, ctl.psum, ctl.pcount):
        assert (arr == 0).all()


def test_fallback_keeps_the_none_model_s_collection_and_collects_the_rest(tmp_path) -> None:
    """Before the first selection both runs are MB-1 from the same seed, so the agents see the
    same patterns. The complete collection of a partial: fallback run (own tuples and shared
    means) is then, to the bit, the collection of a run of the same model with partial none,
    and the fallback collection holds the tuples that "none" drops (some part not recalled)."""
    runs = []
    for model in (_fallback_model(tmp_path, "none"), _fallback_model(tmp_path)):
        data = dict(read_mapping(ENV_1_1))
        data["steps"] = 450
        data["rhgn"] = {"model": model}
        sim = Simulation(parse_scenario(data, "env-1.1.yaml"), "rhgn", 3)
        sim.run()
        runs.append(sim.controller)
    none, fall = runs
    assert none.sum.tobytes() == fall.sum.tobytes()
    assert none.count.tobytes() == fall.count.tobytes()
    assert fall.pcount.sum() > 0            # some agent-steps had a part that did not recall
    assert (fall.pcount <= 450).all()
    np.testing.assert_allclose(fall.psum.sum(axis=1), fall.pcount)  # tuples sum to 1


# -- select: expected ------------------------------------------------------------------------

_LABELS = ["1.1", "1.2", "1.3", "2.1", "2.2", "2.3"]


def _shipped_table() -> dict:
    return json.loads(Path(default_model_path()).with_suffix(".map.json").read_text())


def test_expected_choice_of_a_certain_collection_is_the_robust_map() -> None:
    """A collection certain of one environment selects that environment's entry of the robust
    map, derived by `derive_map` from the same medians."""
    import pandas as pd

    from desim.experiments.training import derive_map

    rng = np.random.default_rng(4)
    for _ in range(50):
        f = rng.choice([-1.0, -0.5, 0.3, 0.6, 0.62, 0.8], size=(6, 3))
        rows = [(lab, f"mb{b + 1}", f[i, b]) for i, lab in enumerate(_LABELS) for b in range(3)]
        table = pd.DataFrame(rows, columns=["env", "controller", "median"])
        robust = derive_map(table, rule="robust")
        got = expected_choice(np.eye(6), f) + 1
        assert got.tolist() == [robust[lab] for lab in _LABELS]


def test_expected_choice_weighs_every_environment_of_the_collection() -> None:
    """A collection 60 % Env 2.2 and 40 % Env 1.2 under the shipped medians: the most probable
    label maps to MB-3, but MB-3's expected fitness is 0.6·0.779 − 0.4 = 0.067 against MB-2's
    0.6·0.743 + 0.4·0.746 = 0.744, so the expected rule selects MB-2. The rule by hand: the
    behaviours within 5 % of the best expected fitness, then the best mean over labels."""
    fit = _shipped_table()["fitness"]
    f = np.array([[fit[lab][str(b)] for b in (1, 2, 3)] for lab in _LABELS])
    p = np.zeros((1, 6))
    p[0, _LABELS.index("2.2")], p[0, _LABELS.index("1.2")] = 0.6, 0.4
    assert expected_choice(p, f).tolist() == [1]          # column 1: MB-2
    rng = np.random.default_rng(5)
    for _ in range(200):
        q = rng.dirichlet(np.full(6, 0.3), size=1)
        e = (q @ f)[0]
        near = [b for b in range(3) if e[b] >= e.max() - 0.05 * abs(e.max())]
        want = max(near, key=lambda b: (f[:, b].mean(), -b))
        assert expected_choice(q, f).tolist() == [want]


def test_select_expected_switches_agents_by_their_collections(tmp_path) -> None:
    """In a run with ``select: expected`` a selection takes each agent's behaviour from its
    mean collection by `expected_choice`; with the label rule, from its most probable label."""
    model = _model_with_map(tmp_path)
    ctl, obs = _controller(None, model=model, select="expected")
    lab, _ = _controller(None, model=model)
    assert ctl.select == "expected" and lab.select == _shipped_table().get("select", "label")
    n, k = ctl.sum.shape
    sums = np.zeros((n, k))
    sums[:, _LABELS.index("2.2")] = 30.0
    sums[: n // 2, _LABELS.index("1.2")] = 20.0       # first half: 60 / 40, second: all 2.2
    for c in (ctl, lab):
        _fill(c, sums, np.full(n, 50.0))
        c._reselect(499, obs)
    assert ctl.active[: n // 2].tolist() == [2] * (n // 2)
    assert ctl.active[n // 2:].tolist() == [lab.map[_LABELS.index("2.2")]] * (n - n // 2)
    assert lab.active.tolist() == [lab.map[_LABELS.index("2.2")]] * n
    assert (ctl.prediction() == lab.prediction()).all()     # the prediction is the label's


@pytest.mark.parametrize("extra, key", [
    ({"select": "vote"}, "select"),
    ({"select": "expected", "fitness": None}, "fitness"),
    ({"select": "label", "fitness": [0.5]}, "fitness"),
    ({"select": "expected", "fitness": {"1.1": {"1": 0.5}}}, "fitness"),
    ({"select": "expected", "fitness": {lab: {"1": 0.5, "2": "x"} for lab in _LABELS}},
     r"fitness\.1\.1"),
    ({"select": "expected", "fitness": {lab: {"1": 0.5, "9": 0.1} for lab in _LABELS}},
     r"fitness\.1\.1"),
    ({"select": "expected", "fitness": {**{lab: {"1": 0.5, "2": 0.1} for lab in _LABELS},
                                        "2.3": {"1": 0.5}}}, r"fitness\.2\.3"),
])
def test_a_bad_selection_in_the_behaviour_map_names_the_file_and_key(tmp_path, extra,
                                                                        key) -> None:
    model = _model_with_map(tmp_path, **extra)
    with pytest.raises(DesimError, match=rf"model\.map\.json: {key}"):
        check_model({"model": model}, None)


def test_select_expected_without_a_fitness_table_is_refused(tmp_path) -> None:
    model = _model_with_map(tmp_path, select="label")
    side = tmp_path / "model.map.json"
    data = json.loads(side.read_text())
    data.pop("fitness", None)
    side.write_text(json.dumps(data))
    assert read_selection(model) == ("label", None)
    with pytest.raises(DesimError, match=r"rhgn\.select: expected needs a behaviour map"):
        _controller(None, model=model, select="expected")


def test_an_unset_select_is_left_out_of_the_canonical_form() -> None:
    plain, label = _scenario(), _scenario(select="label")
    assert "select" not in scenario_to_dict(plain)["rhgn"]
    assert scenario_to_dict(label)["rhgn"]["select"] == "label"
    assert scenario_hash(plain) != scenario_hash(label)
    with pytest.raises(ScenarioError, match=r"env-1\.1\.yaml: rhgn\.select"):
        _scenario(select="vote")
