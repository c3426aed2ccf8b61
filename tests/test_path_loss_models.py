"""Free-space (Friis) and two-ray ground path loss against their closed forms, the registry that
names them (``radio.model``), and runs under each model behaving as the physics says."""

from __future__ import annotations

import math
from importlib.metadata import entry_points

import numpy as np
import pytest

import desim
from desim.core import registry
from desim.errors import DesimError
from desim.scenario.schema import ScenarioError
from desim.scenario.loading import load_scenario, parse_scenario, scenario_hash, scenario_to_dict
from radio import Channel, FreeSpace, Jammers, LogDistance, Shadowing, TwoRayGround, Walls

C = 299_792_458.0
DESIGNED = ["env-1.1", "env-1.2", "env-1.3", "env-2.1", "env-2.2", "env-2.3", "env-3.1", "env-3.2"]


def _designed(name: str, **radio: object) -> dict:
    data = scenario_to_dict(load_scenario(f"scenarios/designed/{name}.yaml"))
    data["radio"].update(radio)
    return data


# ------------------------------------------------------------------------- closed forms


@pytest.mark.parametrize("f", [900e6, 2.4e9, 5.8e9])
@pytest.mark.parametrize("d", [1.0, 2.5, 10.0, 37.0, 120.0])
def test_free_space_is_friis(f: float, d: float) -> None:
    lam = C / f
    assert FreeSpace(f).loss_db(d) == pytest.approx(20 * math.log10(4 * math.pi * d / lam), abs=1e-9)


def test_free_space_at_one_metre_is_the_log_distance_reference() -> None:
    """At 2.4 GHz and 1 m Friis gives 40.05 dB, the log-distance default's PL(d0)."""
    fs = FreeSpace(2.4e9)
    assert fs.reference_loss_db == pytest.approx(40.05, abs=0.01)
    assert fs.exponent == 2.0 and fs.loss_db(0.3) == fs.loss_db(1.0)


@pytest.mark.parametrize(("ht", "hr"), [(0.2, 0.2), (1.0, 1.5), (0.5, 0.1)])
def test_two_ray_ground_pieces_and_crossover(ht: float, hr: float) -> None:
    f = 2.4e9
    lam = C / f
    model = TwoRayGround(f, ht, hr, reference_distance_m=0.5)
    dc = 4 * math.pi * ht * hr / lam
    assert model.crossover_m == pytest.approx(dc)
    for d in np.geomspace(max(0.5, dc / 4), dc * 0.999, 5):
        assert model.loss_db(d) == pytest.approx(20 * math.log10(4 * math.pi * d / lam), abs=1e-9)
    for d in np.geomspace(dc * 1.001, dc * 40, 5):
        assert model.loss_db(d) == pytest.approx(40 * math.log10(d) - 20 * math.log10(ht * hr), abs=1e-9)
    # Continuous at the crossover: both pieces give 20 log10(16 π² ht hr / λ²) there.
    expected = 20 * math.log10(16 * math.pi**2 * ht * hr / lam**2)
    if dc >= 0.5:
        assert model.loss_db(dc) == pytest.approx(expected, abs=1e-9)
        assert model.loss_db(dc * (1 + 1e-9)) == pytest.approx(expected, abs=1e-6)


@pytest.mark.parametrize("model", [FreeSpace(2.4e9), TwoRayGround(2.4e9, 0.2, 0.2),
                                   TwoRayGround(5e9, 1.0, 1.0, reference_distance_m=2.0)])
def test_distance_for_loss_inverts_loss(model) -> None:
    d = np.geomspace(model.reference_distance_m, 500.0, 200)
    assert np.allclose(model.distance_for_loss(model.loss_db(d)), d, rtol=1e-9)
    assert model.distance_for_loss(model.min_loss_db - 0.1) == 0.0
    assert model.distance_for_loss(np.inf) == np.inf
    assert np.all(np.diff(model.loss_db(d)) > 0)


def test_models_refuse_bad_parameters() -> None:
    with pytest.raises(ValueError, match="frequency_hz: -1 must be > 0"):
        FreeSpace(-1)
    with pytest.raises(ValueError, match="tx_height_m: 0 must be > 0"):
        TwoRayGround(2.4e9, 0, 1)


# ---------------------------------------------------------------- channel and jammers


@pytest.mark.parametrize("model", [FreeSpace(2.4e9), TwoRayGround(2.4e9, 0.2, 0.2)])
@pytest.mark.parametrize("n", [6, 60])  # dense and sparse channel forms
def test_channel_budget_is_tx_minus_loss_minus_walls(model, n: int) -> None:
    rng = np.random.default_rng(4)
    pos = rng.uniform(0, 40, (n, 2))
    walls = Walls(np.array([[[20.0, -5.0], [20.0, 45.0]]]), np.array([7.0]))
    jammers = Jammers([[5.0, 5.0]], [3.0], model, walls)
    ch = Channel(model, walls, jammers, shadowing=Shadowing(0.0))
    ch.update(pos)
    got = ch.mean_rx_dbm
    d = np.hypot(*(pos[:, None] - pos[None]).transpose(2, 0, 1))
    crosses = (pos[:, None, 0] < 20) != (pos[None, :, 0] < 20)
    want = 12.0 - model.loss_db(d) - 7.0 * crosses
    keep = (d <= ch.link_range_m) & ~np.eye(n, dtype=bool)
    assert np.allclose(got[keep], want[keep])
    jd = np.hypot(pos[:, 0] - 5, pos[:, 1] - 5)
    jam = jammers.power_dbm_at(pos, [True])[:, 0]
    assert np.allclose(jam, 3.0 - model.loss_db(jd) - 7.0 * (pos[:, 0] >= 20))


def test_link_ranges_follow_the_physics() -> None:
    """At 12 dBm and −65 dBm sensitivity (77 dB of budget): Friis reaches 70 m, log-distance
    with n = 2.5 30 m, two-ray ground with 0.2 m antennas 16.8 m (40 dB per decade)."""
    def reach(model):
        return Channel(model, None, None, shadowing=Shadowing(0.0)).link_range_m

    fs, ld, tr = reach(FreeSpace()), reach(LogDistance()), reach(TwoRayGround())
    assert fs == pytest.approx(10 ** ((77 - 40.052) / 20), rel=1e-6)
    assert ld == pytest.approx(10 ** ((77 - 40.05) / 25), rel=1e-6)
    assert tr == pytest.approx(0.2 * 10 ** (77 / 40), rel=1e-6)
    assert tr < ld < fs


# ------------------------------------------------------------------ registry and scenario


def test_built_in_models_are_entry_points() -> None:
    eps = {ep.name: ep.value for ep in entry_points(group="desim.propagation")}
    assert eps == registry.BUILTIN["desim.propagation"]
    assert registry.names("desim.propagation") == ["free_space", "log_distance", "two_ray_ground"]


def test_unknown_model_is_one_line_with_a_hint() -> None:
    with pytest.raises(ScenarioError) as info:
        parse_scenario(_designed("env-1.1", model="two_ray"), "e.yaml")
    assert str(info.value) == ("e.yaml: radio.model: 'two_ray' is not a path-loss model (did you mean "
                               "'two_ray_ground'?); known: free_space, log_distance, two_ray_ground")
    with pytest.raises(DesimError, match="is not a registered desim.propagation component"):
        registry.load("desim.propagation", "nope")


def test_default_model_keeps_the_scenario_hash() -> None:
    """The model keys are written only when not at their defaults: every scenario of the default
    model keeps its hash (and so its run ids); naming the default explicitly changes nothing."""
    base = load_scenario("scenarios/designed/env-1.1.yaml")
    same = parse_scenario(_designed("env-1.1", model="log_distance", frequency_hz=2.4e9), "e.yaml")
    assert scenario_hash(same) == scenario_hash(base)
    assert "model" not in scenario_to_dict(base)["radio"]
    other = parse_scenario(_designed("env-1.1", model="free_space"), "e.yaml")
    assert scenario_hash(other) != scenario_hash(base)
    assert scenario_to_dict(other)["radio"]["model"] == "free_space"


@pytest.mark.parametrize("model", ["free_space", "two_ray_ground"])
@pytest.mark.parametrize("env", DESIGNED)
def test_every_designed_environment_runs_under_each_model(env: str, model: str) -> None:
    data = _designed(env, model=model)
    data["steps"] = 300
    result = desim.run(parse_scenario(data, f"{env}.yaml"), "mb1", 0, debug=True)
    assert result.summary["T"] == 300 and result.summary["stalled_packets"] == 0
    assert result.scenario["radio"]["model"] == model


def test_range_changes_delivery_the_way_the_physics_says() -> None:
    """Env 1.1 (no jammer), MB-1, 2,000 steps, seed 0: with Friis's 70 m links the swarm reaches
    the sink and delivers; with log-distance (30 m) and two-ray ground (16.8 m) it has not yet.
    Env 2.2 (one jammer): free space delivers most, two-ray ground none."""
    def delivered(env: str, model: str) -> tuple[int, float]:
        data = _designed(env, model=model)
        data["steps"] = 2000
        r = desim.run(parse_scenario(data, "e.yaml"), "mb1", 0)
        return r.summary["p_s"], float(r.traces["steps"]["connected"].mean())

    fs, ld, tr = (delivered("env-2.2", m) for m in ("free_space", "log_distance", "two_ray_ground"))
    assert fs[0] > ld[0] > tr[0] == 0
    assert fs[1] > ld[1]
    assert delivered("env-1.1", "free_space")[0] > delivered("env-1.1", "log_distance")[0]
