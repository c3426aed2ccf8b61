"""The R-HGN controller: per-agent environment matching, belief sharing and behaviour selection."""

from __future__ import annotations

import math
import os
from typing import Any

import numba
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
from .rhgn_model import (
    PAPER_MAP,
    check_model,
    default_model_path,
    expected_choice,
    model_path,
    read_behaviour_map,
    read_carry,
    read_selection,
    valid_carry,
)

__all__ = ["PAPER_MAP", "RHGNController", "check_model", "default_model_path", "model_path",
           "read_behaviour_map"]

_NUMBER = {v: k for k, v in BEHAVIOUR_NAMES.items()}

#: The model last read, by (real path, mtime, size, mode): the runs of one process (a sweep
#: worker, a benchmark's warm-up and measured run) share it instead of each holding a copy.
#: Prediction never changes a model (the caches it fills are exact), so sharing is invisible.
_LOADED: dict[tuple, Any] = {}


def _load_model(path: str, mode: str | None):
    from rhgn import RHGN

    st = os.stat(path)
    key = (os.path.realpath(path), st.st_mtime_ns, st.st_size, mode)
    model = _LOADED.get(key)
    if model is None:
        model = RHGN.load(path, mode=mode)
        _LOADED.clear()
        _LOADED[key] = model
    return model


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
    collection, switches to the behaviour mapped to it and clears the collection (with ``carry``
    c > 0 it keeps the fraction c of it instead, `_reselect`). With ``select: expected`` it
    switches instead to the behaviour of the best expected fitness under its collection's mean
    (`behaviours.rhgn_model.expected_choice`, over the map's fitness table). Before its first
    selection it runs ``initial_behaviour``. Its prediction at a step is the environment it would
    select then (−1 while the collection is empty).

    With a model whose ``partial`` is "fallback", a tuple some of whose parts did not recall
    goes into a second, fallback collection of the agent's own. It is never shared; at a
    selection (and in the prediction) it is used only by an agent whose collection of complete
    tuples, its own and its neighbours', is empty.
    """

    name = "rhgn"

    def __init__(self, ctx: ControllerContext) -> None:
        from rhgn import ModelFileError

        opts = ctx.options or {}
        path = check_model(opts, ctx.scenario_dir)
        try:
            self.model = _load_model(path, opts.get("mode") or None)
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
        # rhgn.carry, else the one the model's behaviour map declares (else 0: the paper's)
        carry = opts.get("carry")
        self.carry = float(read_carry(path) if carry is None else carry)
        if not valid_carry(self.carry):
            raise DesimError(f"rhgn.carry: {self.carry!r} must be in [0, 1)")
        # rhgn.select, else the rule the behaviour map declares (else "label": the paper's)
        select, table = read_selection(path)
        self.select = str(opts.get("select") or select)
        if self.select == "expected" and table is None:
            raise DesimError(f"rhgn.select: expected needs a behaviour map with a fitness "
                             f"table beside {path} (`desim train` writes one)")
        if self.select == "expected":
            if missing := [lab for lab in self.labels if lab not in table]:
                raise DesimError(f"rhgn.select: expected: the fitness table beside {path} has "
                                 f"no row for the model's labels {', '.join(missing)}")
            numbers = sorted(next(iter(table.values())))
            self._fit_numbers = np.array(numbers, np.int8)
            self._fitness = np.array([[table[lab][b] for b in numbers] for lab in self.labels])
        first = _NUMBER[opts.get("initial_behaviour") or "mb1"]
        self.active = np.full(n, first, np.int8)
        self._selected = np.zeros(n, bool)       # the agents that selected at _selected_at
        self._no_selection = np.zeros(n, bool)
        self._no_selection.setflags(write=False)
        self._quiet = np.zeros(n, bool)          # no agent broadcasts (share: beacon)
        self._quiet.setflags(write=False)
        self._selected_at = -1
        self.behaviours = {num: make_behaviour(name, ctx)
                           for num, name in sorted(behaviour_numbers().items())}
        self.builder = PatternBuilder(n)
        k = len(self.labels)
        self.sum = np.zeros((n, k))
        self.count = np.zeros(n)       # tuples collected (fractional once `carry` scales it)
        # partial: "fallback": the agent's own tuples that some part did not recall
        self.fallback = self.model.partial == "fallback"
        self.psum = np.zeros((n, k)) if self.fallback else None
        self.pcount = np.zeros(n) if self.fallback else None
        self._offset = np.arange(n)
        self._choice = np.full(n, -1, np.int16)
        self._step = 0
        self._groups_of: bytes | None = None   # self.active the groups below were made for
        self._groups: list[tuple[Any, np.ndarray]] = []
        self._stream = self.model.stream(n)  # this run's batches: memo of the last patterns

    def decide(self, obs: Observation) -> Decision:
        self._step = obs.step
        pattern = self.builder.update(obs)
        proba, failed, complete = self._stream.predict(pattern)
        if self.fallback:
            _accumulate_split(self.sum, self.count, self.psum, self.pcount, proba, failed,
                              complete)
        else:
            _accumulate(self.sum, self.count, proba, failed)
        groups = self._behaviour_groups()
        if len(groups) == 1:   # one behaviour for the whole swarm: its decision, as an MB's
            beh, agents = groups[0]
            return beh.decide(obs, agents)
        out = Decision.idle(self.n)
        for beh, agents in groups:
            d = beh.decide(obs, agents)
            out.velocity[agents] = d.velocity
            out.target[agents] = d.target
            out.packet[agents] = d.packet
        return out

    def _behaviour_groups(self) -> list[tuple[Any, np.ndarray]]:
        """(behaviour, its agents) for each behaviour some agent runs, in behaviour order; made
        again only when ``active`` has changed."""
        key = self.active.tobytes()
        if key != self._groups_of:
            self._groups = [(beh, agents) for num, beh in self.behaviours.items()
                            if len(agents := np.flatnonzero(self.active == num))]
            self._groups_of = key
        return self._groups

    def _sharing(self, step: int) -> np.ndarray:
        """(A,) bool: agents whose turn to share it is and that have something to share."""
        return ((step + self._offset) % self.share_every == 0) & (self.count > 0)

    def broadcasting(self, step: int) -> np.ndarray:
        """Agents whose transmission this step is a belief frame (``share: frame`` only)."""
        if self.share != "frame":
            return self._quiet
        return self._sharing(step)

    def _share_on_beacons(self, step: int, obs: Observation) -> None:
        """``share: beacon``: each sharer's mean reaches the agents that decoded its beacon."""
        if _share_one(step, self.share_every, self.sum, self.count, obs.nbr) < 2:
            return  # none, or one sharer (added by the compiled loop)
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
        environment's behaviour and clears the collection (``carry`` 0, the paper's), or scales
        its sums and count by ``carry``: the collection's mean is unchanged and the next
        period's tuples are added to it with their full weight."""
        self._selected[:] = False
        self._selected_at = step
        choice = self._most_probable(self._no_selection)
        have = choice >= 0
        if have.any():
            if self.select == "expected":
                picks = expected_choice(self._means(have), self._fitness)
                self.active[have] = self._fit_numbers[picks]
            else:
                self.active[have] = self.map[choice[have]]
            self._selected[have] = True
            self._choice[have] = choice[have]
        for total, count in ((self.sum, self.count), (self.psum, self.pcount)):
            if total is None:
                continue
            if self.carry:
                total *= self.carry
                count *= self.carry
            else:
                total[:] = 0.0
                count[:] = 0

    def _means(self, rows: np.ndarray) -> np.ndarray:
        """(m, k) mean collection of the agents ``rows`` selects, from the collection
        `_most_probable` reads (the complete tuples, else the fallback ones)."""
        total, count = self.sum[rows], self.count[rows]
        if self.fallback:
            own = count > 0
            total = np.where(own[:, None], total, self.psum[rows])
            count = np.where(own, count, self.pcount[rows])
        return total / count[:, None]

    def prediction(self) -> np.ndarray:
        """(A,) label index each agent would select now; on a selection step, the one it chose
        (its collection has just been cleared)."""
        return self._most_probable(self.selected)

    def _most_probable(self, selected: np.ndarray) -> np.ndarray:
        """(A,) int16: each agent's most probable label, from its complete tuples (own and
        shared) or, with ``partial: fallback`` where it has none, its fallback collection's;
        −1 with neither; the choice made where ``selected``."""
        out = np.empty(self.n, np.int16)
        if self.fallback:
            _prediction(self.sum, self.count, self.psum, self.pcount, selected, self._choice,
                        out)
        else:
            _prediction(self.sum, self.count, _NO_SUM, _NO_COUNT, selected, self._choice, out)
        return out


def warm_up_kernels() -> None:
    """Compile the bookkeeping kernels of both partial rules (`desim.core.jit`'s warm-up: a run
    with the shipped model reaches only its own rule's)."""
    proba, flags = np.zeros((2, 2)), np.zeros(2, np.bool_)
    for a in (proba, flags):      # read-only, as `rhgn.stream.PredictStream` returns them
        a.setflags(write=False)
    total, count = np.zeros((2, 2)), np.zeros(2)
    _accumulate(total, count, proba, flags)
    _accumulate_split(total, count, np.zeros((2, 2)), np.zeros(2), proba, flags, flags)


# Compiled per-step bookkeeping (cached on disk, no fast-math): IEEE additions, one division
# and comparisons in the order of the array formulations they replace, so every value is the
# same to the last bit (benchmarks/identity_check.py checks whole runs).
_jit = numba.njit(cache=True, nogil=True)


@_jit
def _accumulate(total, count, proba, failed):
    """total[ok] += proba[ok]; count[ok] += 1 for the rows ok = ~failed."""
    for r in range(total.shape[0]):
        if not failed[r]:
            for j in range(total.shape[1]):
                total[r, j] += proba[r, j]
            count[r] += 1


@_jit
def _accumulate_split(total, count, ptotal, pcount, proba, failed, complete):
    """`_accumulate` of the complete rows into (total, count), of the others into
    (ptotal, pcount)."""
    for r in range(total.shape[0]):
        if failed[r]:
            continue
        if complete[r]:
            for j in range(total.shape[1]):
                total[r, j] += proba[r, j]
            count[r] += 1
        else:
            for j in range(total.shape[1]):
                ptotal[r, j] += proba[r, j]
            pcount[r] += 1


@_jit
def _share_one(step, every, total, count, nbr):
    """The number of agents sharing this step (``(step + a) % every == 0`` with a collection).

    With exactly one, its mean is added to the agents that decoded it as ``heard @ means``
    adds it: every row gains heard * mean (a product with one term is exact) and the hearers'
    counts one. With two or more nothing is changed (the caller's matrix product does it).
    """
    n, k = total.shape
    sender = -1
    found = 0
    for a in range(n):
        if (step + a) % every == 0 and count[a] > 0:
            found += 1
            sender = a
    if found != 1:
        return found
    heard = False
    for r in range(n):
        if r != sender and nbr[r, sender]:
            heard = True
    if not heard:
        return 1
    mean = np.empty(k)
    for j in range(k):
        mean[j] = total[sender, j] / count[sender]
    for r in range(n):
        h = 1.0 if r != sender and nbr[r, sender] else 0.0
        for j in range(k):
            total[r, j] += h * mean[j]
        if h > 0.0:
            count[r] += 1
    return 1


_NO_SUM = np.zeros((0, 0))
_NO_COUNT = np.zeros(0)


@_jit
def _prediction(total, count, ptotal, pcount, selected, choice, out):
    """out[r]: np.argmax(total[r]) (the first maximum, or the first NaN) where count[r] > 0,
    else the same of ptotal[r] where pcount (empty: no fallback collection) has pcount[r] > 0,
    else -1; choice[r] where selected[r]."""
    fallback = pcount.shape[0] > 0
    for r in range(total.shape[0]):
        best = -1
        use_p = count[r] <= 0 and fallback and pcount[r] > 0
        row = ptotal if use_p else total
        if count[r] > 0 or use_p:
            best = 0
            bv = row[r, 0]
            if not math.isnan(bv):
                for j in range(1, total.shape[1]):
                    v = row[r, j]
                    if math.isnan(v):
                        best = j
                        break
                    if v > bv:
                        best = j
                        bv = v
        out[r] = choice[r] if selected[r] else best
