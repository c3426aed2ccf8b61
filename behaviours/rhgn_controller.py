"""The R-HGN controller: per-agent environment matching, belief sharing and behaviour selection."""

from __future__ import annotations

import json
import os
from typing import Any

import numpy as np

from desim.core.behaviour import (
    Activity,
    ControllerContext,
    Decision,
    behaviour_numbers,
    make_behaviour,
)
from desim.errors import DesimError
from desim.sensing.observation import Observation
from desim.sensing.patterns import PatternBuilder

from .controllers import BEHAVIOUR_NAMES

__all__ = ["PAPER_MAP", "RHGNController", "default_model_path", "read_behaviour_map"]

#: The paper's environment → behaviour map (Table 2), used when a model has no map beside it.
PAPER_MAP = {"1.1": 1, "1.2": 2, "1.3": 1, "2.1": 1, "2.2": 1, "2.3": 3}

_NUMBER = {v: k for k, v in BEHAVIOUR_NAMES.items()}


def default_model_path() -> str:
    """The model trained on the designed environments that ships with desim."""
    return os.path.join(os.path.dirname(__file__), "models", "rhgn-designed.npz")


def read_behaviour_map(model_path: str) -> dict[str, int]:
    """The environment → behaviour map beside a model (``<model>.map.json``), else the paper's.

    The file must hold ``{"map": {label: n}}`` with each n a behaviour number of
    a registered behaviour (`desim.core.behaviour.behaviour_numbers`); anything else is a one-line DesimError naming the file and the key.
    """
    side = os.path.splitext(model_path)[0] + ".map.json"
    if not os.path.exists(side):
        return dict(PAPER_MAP)
    try:
        with open(side, encoding="utf-8") as fh:
            data = json.load(fh)
    except (OSError, ValueError) as err:
        raise DesimError(f"{side}: not a behaviour map ({' '.join(str(err).split())})") from None
    numbers = behaviour_numbers()
    known = ", ".join(str(n) for n in sorted(numbers))
    if not isinstance(data, dict) or not isinstance(data.get("map"), dict) or not data["map"]:
        got = "no map key" if not isinstance(data, dict) or "map" not in data else \
            f"got {json.dumps(data['map'])[:40]}"
        raise DesimError(f"{side}: map: must be a mapping of environment label to behaviour "
                         f"number ({known}), {got}")
    out: dict[str, int] = {}
    for label, number in data["map"].items():
        if isinstance(number, bool) or not isinstance(number, int) or number not in numbers:
            raise DesimError(f"{side}: map.{label}: must be a behaviour number ({known}), "
                             f"got {json.dumps(number)[:40]}")
        out[str(label)] = number
    return out


class RHGNController:
    """R-HGN behaviour selection (paper §3.2, DESIGN §4.12).

    Every step each agent forms its 49-component pattern and recalls its probability tuple, which
    it adds to its collection. Every ``share_every`` steps it shares the mean of its collection
    (agent a on steps with ``(step + a) % share_every == 0``, staggered); an agent that receives
    one adds it to its collection with the weight of its own. With ``share: beacon`` (the
    default) the mean rides on the agent's beacon: it reaches exactly the agents that decoded
    that beacon this step (``Observation.nbr``, the neighbour-sensing rule with jamming) and
    costs no data slot; the sharers' means are taken before any is added, so all of a step's
    sharing is simultaneous. With ``share: frame`` it is a dedicated broadcast that replaces the
    agent's data transmission that step and contends like data (`broadcasting`). Every ``select_every`` steps the agent takes the most probable environment of its
    collection, switches to the behaviour mapped to it and clears the collection. Before its first
    selection it runs ``initial_behaviour``. Its prediction at a step is the environment it would
    select then (−1 while the collection is empty).
    """

    name = "rhgn"

    def __init__(self, ctx: ControllerContext) -> None:
        from rhgn import RHGN, ModelFileError

        opts = ctx.options or {}
        path = opts.get("model") or default_model_path()
        if not os.path.isabs(path) and ctx.scenario_dir and opts.get("model"):
            path = os.path.join(ctx.scenario_dir, path)
        if not os.path.exists(path):
            raise DesimError(f"rhgn.model: {path}: model file not found "
                             "(train one with `python -m desim train`)")
        try:
            self.model = RHGN.load(path, mode=opts.get("mode") or None)
        except ModelFileError as err:
            raise DesimError(str(err)) from None
        self.labels = [str(x) for x in self.model.labels]
        bmap = read_behaviour_map(path)
        self.map = np.array([bmap.get(lab, 1) for lab in self.labels], np.int8)
        n = ctx.n_agents
        self.n = n
        self.share_every = int(opts.get("share_every") or 10)
        self.share = str(opts.get("share") or "beacon")
        if self.share not in ("beacon", "frame"):
            raise DesimError(f"rhgn.share: {self.share!r} must be 'beacon' or 'frame'")
        self.select_every = int(opts.get("select_every") or 500)
        first = _NUMBER[opts.get("initial_behaviour") or "mb1"]
        self.active = np.full(n, first, np.int8)
        self._selected = np.zeros(n, bool)       # the agents that selected at _selected_at
        self._no_selection = np.zeros(n, bool)
        self._no_selection.setflags(write=False)
        self._selected_at = -1
        self.behaviours = {num: make_behaviour(name, ctx)
                           for num, name in sorted(behaviour_numbers().items())}
        self.builder = PatternBuilder(n)
        k = len(self.labels)
        self.sum = np.zeros((n, k))
        self.count = np.zeros(n, np.int64)
        self._offset = np.arange(n)
        self._choice = np.full(n, -1, np.int16)
        self._step = 0

    def decide(self, obs: Observation) -> Decision:
        self._step = obs.step
        pattern = self.builder.update(obs)
        proba, failed = self.model.predict_proba_many(pattern)
        ok = ~failed
        self.sum[ok] += proba[ok]
        self.count[ok] += 1
        out = Decision.idle(self.n)
        for num, beh in self.behaviours.items():
            agents = np.flatnonzero(self.active == num)
            if len(agents):
                d = beh.decide(obs, agents)
                out.velocity[agents] = d.velocity
                out.target[agents] = d.target
                out.packet[agents] = d.packet
        return out

    def _sharing(self, step: int) -> np.ndarray:
        """(A,) bool: agents whose turn to share it is and that have something to share."""
        return ((step + self._offset) % self.share_every == 0) & (self.count > 0)

    def broadcasting(self, step: int) -> np.ndarray:
        """Agents whose transmission this step is a belief frame (``share: frame`` only)."""
        if self.share != "frame":
            return np.zeros(self.n, bool)
        return self._sharing(step)

    def _share_on_beacons(self, step: int, obs: Observation) -> None:
        """``share: beacon``: each sharer's mean reaches the agents that decoded its beacon."""
        sharing = self._sharing(step)
        if not sharing.any():
            return
        senders = np.flatnonzero(sharing)
        heard = np.asarray(obs.nbr[:, senders], bool)          # (A, k): [r, s] r decoded s
        heard[senders, np.arange(len(senders))] = False          # never from itself
        if not heard.any():
            return
        means = self.sum[senders] / self.count[senders, None]    # before any is added
        self.sum += heard.astype(float) @ means
        self.count += heard.sum(axis=1)

    def belief(self, agent: int) -> Any:
        return self.sum[agent] / self.count[agent]

    def receive_belief(self, agent: int, payload: Any) -> None:
        self.sum[agent] += payload
        self.count[agent] += 1

    @property
    def selected(self) -> np.ndarray:
        """(A,) bool: the agents that reselected at the current step (none on other steps)."""
        return self._selected if self._selected_at == self._step else self._no_selection

    def activities(self) -> list[Activity]:
        """Belief sharing on the beacons (one process per stagger group: agent a shares at steps
        with (step + a) % share_every == 0), then reselection every ``select_every`` steps."""
        acts = []
        if self.share == "beacon":
            for group in sorted({(-a) % self.share_every for a in range(self.n)}):
                acts.append(Activity("share", group, self.share_every, self._share_on_beacons))
        acts.append(Activity("reselect", self.select_every - 1, self.select_every, self._reselect))
        return acts

    def _reselect(self, step: int, obs: Observation) -> None:
        """Each agent with a collection takes its most probable environment, switches to that
        environment's behaviour and clears the collection."""
        self._selected[:] = False
        self._selected_at = step
        have = self.count > 0
        if have.any():
            choice = np.argmax(self.sum[have], axis=1)
            self.active[have] = self.map[choice]
            self._selected[have] = True
            self._choice[have] = choice
        self.sum[:] = 0.0
        self.count[:] = 0

    def prediction(self) -> np.ndarray:
        """(A,) label index each agent would select now; on a selection step, the one it chose
        (its collection has just been cleared)."""
        out = np.full(self.n, -1, np.int16)
        have = self.count > 0
        if have.any():
            out[have] = np.argmax(self.sum[have], axis=1)
        out[self.selected] = self._choice[self.selected]
        return out
