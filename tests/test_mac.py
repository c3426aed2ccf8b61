"""Medium access (radio.mac, ``mac.kind``): CSMA (default), slotted ALOHA and TDMA, each against
its rule, in every designed environment, and against each other as the physics says."""

from __future__ import annotations

from importlib.metadata import entry_points
from typing import Any

import numpy as np
import pytest

import desim
import radio.channel
from desim.core import registry
from desim.scenario.schema import ScenarioError
from desim.scenario.loading import load_scenario, parse_scenario, scenario_hash, scenario_to_dict
from radio.mac import Csma, SlottedAloha, Tdma, contend_now

DESIGNED = ["env-1.1", "env-1.2", "env-1.3", "env-2.1", "env-2.2", "env-2.3", "env-3.1", "env-3.2"]


class _FakeChannel:
    """Records starts; carrier sense reports busy once anything has started (one shared room)."""

    def __init__(self) -> None:
        self.started: list[tuple[int, int]] = []
        self.sensed = 0

    def clear_to_send(self, s: int) -> bool:
        self.sensed += 1
        return not self.started

    def start(self, s: int, t: int) -> None:
        self.started.append((s, t))


def _intents(senders: list[int]) -> list[tuple[int, int, int]]:
    return [(s, (s + 1) % 10, 100 + s) for s in senders]


def test_tdma_lets_only_the_owner_of_the_step_transmit() -> None:
    mac = Tdma(n_devices=10)
    for step in range(25):
        ch = _FakeChannel()
        started = contend_now(mac, ch, _intents(list(range(10))), step)
        assert started == _intents([step % 10]) and ch.sensed == 0
    short = Tdma(n_devices=10, frame=4)
    assert [i[0] for i in contend_now(short, _FakeChannel(), _intents(list(range(10))), 6)] == [2, 6]


def test_aloha_sends_with_probability_p_and_never_senses() -> None:
    rng = np.random.default_rng(7)
    mac = SlottedAloha(rng, p=0.3)
    sent = 0
    trials = 4000
    for step in range(trials // 10):
        ch = _FakeChannel()
        sent += len(contend_now(mac, ch, _intents(list(range(10))), step))
        assert ch.sensed == 0
    # Binomial(4000, 0.3): mean 1200, sd 29; 4.5 sd bounds.
    assert abs(sent - 1200) < 4.5 * np.sqrt(trials * 0.3 * 0.7)
    everyone = SlottedAloha(rng, p=1.0)
    assert len(contend_now(everyone, _FakeChannel(), _intents(list(range(10))), 0)) == 10
    with pytest.raises(ValueError, match="transmit_probability"):
        SlottedAloha(rng, p=0.0)


def test_csma_senses_and_backs_off() -> None:
    mac = Csma(np.random.default_rng(3), n_devices=10, backoff_slots=16)
    ch = _FakeChannel()
    started = contend_now(mac, ch, _intents(list(range(10))), 0)
    # The first slot's senders find the channel clear; later slots find it busy and defer.
    assert 1 <= len(started) < 10 and ch.sensed == 10
    deferred = [s for s in range(10) if (s, (s + 1) % 10) not in ch.started]
    assert all(mac.cw[s] == 32 for s in deferred)
    assert all(mac.cw[s[0]] == 16 for s in started)


def test_macs_are_entry_points_and_keys_validate() -> None:
    eps = {ep.name: ep.value for ep in entry_points(group="desim.mac")}
    assert eps == registry.BUILTIN["desim.mac"]
    base = scenario_to_dict(load_scenario("scenarios/designed/env-2.2.yaml"))
    with pytest.raises(ScenarioError, match=r"mac.kind: 'alhoa' is not a MAC \(did you mean 'aloha'\?\)"):
        parse_scenario({**base, "mac": {"kind": "alhoa"}}, "e.yaml")
    with pytest.raises(ScenarioError, match="mac.transmit_probability"):
        parse_scenario({**base, "mac": {"kind": "aloha", "transmit_probability": 1.5}}, "e.yaml")
    # CSMA at its defaults is left out of the canonical form: the hash is the one of no mac key.
    same = parse_scenario({**base, "mac": {"kind": "csma"}}, "e.yaml")
    assert scenario_hash(same) == scenario_hash(load_scenario("scenarios/designed/env-2.2.yaml"))


@pytest.mark.parametrize("kind", ["aloha", "tdma"])
@pytest.mark.parametrize("env", DESIGNED)
def test_every_designed_environment_runs_under_each_mac(env: str, kind: str) -> None:
    data = scenario_to_dict(load_scenario(f"scenarios/designed/{env}.yaml"))
    data.update(steps=300, mac={"kind": kind})
    result = desim.run(parse_scenario(data, f"{env}.yaml"), "mb1", 0, debug=True)
    assert result.summary["T"] == 300 and result.scenario["mac"] == {"kind": kind}


def _losses(kind: str, monkeypatch: pytest.MonkeyPatch, **mac: Any) -> tuple[int, int, int]:
    """(unicast transmissions started, of them not taken by their target, steps with two or
    more transmissions) in Env 2.2 with MB-1, seed 0, 2,000 steps."""
    counts = {"sent": 0, "lost": 0, "busy": 0}
    real = radio.channel.StepChannel.resolve

    def counting(self: Any) -> Any:
        rec = real(self)
        uni = rec.targets >= 0
        counts["sent"] += int(uni.sum())
        taken = np.array([rec.taken[t] == k for k, t in enumerate(rec.targets) if t >= 0], bool)
        counts["lost"] += int((~taken).sum())
        counts["busy"] += int(len(rec.senders) >= 2)
        return rec

    monkeypatch.setattr(radio.channel.StepChannel, "resolve", counting)
    data = scenario_to_dict(load_scenario("scenarios/designed/env-2.2.yaml"))
    data.update(steps=2000, mac={"kind": kind, **mac})
    desim.run(parse_scenario(data, "e.yaml"), "mb1", 0, early_stop=False)
    monkeypatch.undo()
    return counts["sent"], counts["lost"], counts["busy"]


def test_aloha_collides_more_than_csma_and_tdma_never_overlaps(monkeypatch: pytest.MonkeyPatch) -> None:
    """Same swarm, same offered load: without carrier sense (ALOHA, p = 1) a larger share of
    unicasts is lost than with CSMA; TDMA with one step per device never puts two transmissions
    in one step."""
    c_sent, c_lost, _ = _losses("csma", monkeypatch)
    a_sent, a_lost, a_busy = _losses("aloha", monkeypatch, transmit_probability=1.0)
    t_sent, t_lost, t_busy = _losses("tdma", monkeypatch)
    assert a_sent > c_sent and a_busy > 0
    assert a_lost / a_sent > c_lost / c_sent + 0.1
    assert t_busy == 0 and t_sent > 0
