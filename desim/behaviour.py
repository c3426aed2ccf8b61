"""The protocol a behaviour and a controller implement, and the registry that names them."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Protocol

import numpy as np

from .errors import DesimError

if TYPE_CHECKING:
    from .sensing import Observation

__all__ = [
    "NO_TX", "Behaviour", "Controller", "ControllerContext", "Decision",
    "controller_names", "make_controller", "register_behaviour", "register_controller",
    "behaviour_class",
]

#: ``Decision.target`` value of an agent that sends nothing this step.
NO_TX = -1


@dataclass
class Decision:
    """What a set of k agents does this step.

    velocity: (k, 2) float64, m/s (the kernel clips to max speed and stops at walls)
    target: (k,) int64 next-hop device index, or NO_TX
    packet: (k,) int64 packet id to send to ``target`` (ignored where target is NO_TX)
    """

    velocity: np.ndarray
    target: np.ndarray
    packet: np.ndarray

    @classmethod
    def idle(cls, k: int) -> "Decision":
        return cls(np.zeros((k, 2)), np.full(k, NO_TX, np.int64), np.full(k, -1, np.int64))


class Behaviour(Protocol):
    """A motion-and-forwarding rule (MB-1, MB-2, MB-3).

    One instance serves the whole swarm; per-agent memory lives in arrays indexed by agent, so an
    agent that switches away and back keeps (or resets, by the behaviour's own rule) its memory.
    """

    number: int  # 1, 2 or 3: the code written into traces

    def decide(self, obs: "Observation", agents: np.ndarray) -> Decision:
        """Velocity and transmission intent for ``agents`` ((k,) int indices)."""
        ...


@dataclass
class ControllerContext:
    """What a controller is built from: everything of one run, nothing global."""

    n_agents: int
    rng: np.random.Generator          # the run's "behaviour" stream
    options: dict[str, Any]           # the scenario's controller options (e.g. the rhgn section)
    labels: list[str]                 # environment labels a predicting controller chooses from
    scenario_dir: str | None = None   # for resolving relative model paths
    dt: float = 0.1                   # step length, s


class Controller(Protocol):
    """Chooses each agent's active behaviour and turns observations into decisions."""

    name: str
    active: np.ndarray      # (A,) int8: active behaviour number per agent
    selected: np.ndarray    # (A,) bool: agents that (re)selected this step
    labels: list[str]

    def decide(self, obs: "Observation") -> Decision: ...

    def broadcasting(self, step: int) -> np.ndarray:
        """(A,) bool: agents whose transmission this step is a belief broadcast."""
        ...

    def belief(self, agent: int) -> Any: ...

    def receive_belief(self, agent: int, payload: Any) -> None: ...

    def end_step(self, obs: "Observation") -> None: ...

    def prediction(self) -> np.ndarray:
        """(A,) int: label index each agent would select now, −1 for none."""
        ...


_BEHAVIOURS: dict[str, Callable[..., Behaviour]] = {}
_CONTROLLERS: dict[str, Callable[[ControllerContext], Controller]] = {}


def register_behaviour(name: str, factory: Callable[..., Behaviour]) -> None:
    """Make a behaviour class available by name (``mb1``...)."""
    _BEHAVIOURS[name] = factory


def register_controller(name: str, factory: Callable[[ControllerContext], Controller]) -> None:
    """Make a controller available by name (``mb1``, ``rand``, ``rhgn``...)."""
    _CONTROLLERS[name] = factory


def _load_builtin() -> None:
    # Imported on first use, never at import time: desim does not depend on behaviours.
    import behaviours  # noqa: F401


def behaviour_class(name: str) -> Callable[..., Behaviour]:
    _load_builtin()
    try:
        return _BEHAVIOURS[name]
    except KeyError:
        raise DesimError(
            f"behaviour {name!r} is not known (known: {', '.join(sorted(_BEHAVIOURS))})"
        ) from None


#: The controllers desim ships (behaviours/): known without importing them, so validating a
#: file stays fast. A controller registered with `register_controller` is known as well.
BUILTIN_CONTROLLERS = ("mb1", "mb2", "mb3", "rand", "rhgn")


def check_controller(name: str) -> str | None:
    """None if ``name`` is a known controller, else the rule it breaks (with a did-you-mean)."""
    known = sorted(set(BUILTIN_CONTROLLERS) | set(_CONTROLLERS))
    if name in known:
        return None
    import difflib

    close = difflib.get_close_matches(name, known, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return f"{name!r} is not a known controller{hint}; known: {', '.join(known)}"


def controller_names() -> list[str]:
    _load_builtin()
    return sorted(_CONTROLLERS)


def make_controller(name: str, ctx: ControllerContext) -> Controller:
    _load_builtin()
    try:
        factory = _CONTROLLERS[name]
    except KeyError:
        import difflib

        close = difflib.get_close_matches(name, list(_CONTROLLERS), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise DesimError(
            f"controller: {name!r} is not known{hint}; known: {', '.join(sorted(_CONTROLLERS))}"
        ) from None
    return factory(ctx)
