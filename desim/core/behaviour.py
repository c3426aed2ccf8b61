"""The protocol a behaviour and a controller implement, and the registry that names them."""

from __future__ import annotations

import threading
import typing
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable, Protocol

import numpy as np

from desim.errors import DesimError

if TYPE_CHECKING:
    from desim.sensing.observation import Observation

__all__ = [
    "NO_TX", "Activity", "Behaviour", "Controller", "ControllerContext", "Decision",
    "behaviour_class", "behaviour_names", "behaviour_numbers", "behaviour_parameters",
    "check_controller", "check_controller_inputs", "controller_activities", "controller_options", "controller_names", "known_controllers", "make_behaviour",
    "make_controller", "parameter_objects", "register_behaviour", "register_controller",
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
    # the scenario's ``behaviours`` section: {behaviour name: {parameter: value}}
    behaviour_params: dict[str, dict[str, Any]] = field(default_factory=dict)
    scenario_name: str = ""           # the scenario's ``name`` (Rand(MB) keys its draw on it)


@dataclass(frozen=True)
class Activity:
    """A controller's periodic work, a SimPy process of its own: ``run(step, obs)`` at the end of
    steps ``first``, ``first + every``, ... (after the move, before recording), with that step's
    observation. Activities of one step run in the order the controller lists them."""

    name: str
    first: int
    every: int
    run: Callable[[int, "Observation"], None]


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

    def activities(self) -> list[Activity]:
        """The controller's periodic work (belief sharing, reselection); none for a fixed MB."""
        ...

    def prediction(self) -> np.ndarray:
        """(A,) int: label index each agent would select now, −1 for none."""
        ...


def controller_activities(controller: Any) -> list[Activity]:
    """A controller's `Activity` list; a controller with only a per-step ``end_step(obs)`` (the
    older form) gets it as one activity every step."""
    acts = getattr(controller, "activities", None)
    if acts is not None:
        return list(acts())
    end_step = getattr(controller, "end_step", None)
    if end_step is None:
        return []
    return [Activity("end_step", 0, 1, lambda step, obs: end_step(obs))]


_BEHAVIOURS: dict[str, Callable[..., Behaviour]] = {}
_CONTROLLERS: dict[str, Callable[[ControllerContext], Controller]] = {}


def register_behaviour(name: str, factory: Callable[..., Behaviour]) -> None:
    """Make a behaviour class available by name (``mb1``...)."""
    _BEHAVIOURS[name] = factory


def register_controller(name: str, factory: Callable[[ControllerContext], Controller]) -> None:
    """Make a controller available by name (``mb1``, ``rand``, ``rhgn``...)."""
    _CONTROLLERS[name] = factory


_LOADED: list[bool] = []
_LOAD_LOCK = threading.RLock()


def _load_builtin() -> None:
    """Register the built-in behaviours and controllers (the ``behaviours`` package) and every
    plug-in of the entry-point groups ``desim.behaviours`` and ``desim.controllers``. Imported
    on first use, never at import time: desim does not depend on behaviours."""
    if _LOADED:
        return
    # Threads of one process (a Dask LocalCluster with processes=False) may come here at once:
    # the lock makes the others wait, and the flag is set only once everything is registered,
    # so no thread ever sees a half-filled registry.
    with _LOAD_LOCK:
        if _LOADED:
            return
        import behaviours  # noqa: F401 - registers mb1..mb3, rand and rhgn
        from desim.core import registry

        for name in registry.names("desim.behaviours"):
            if name not in _BEHAVIOURS:
                cls = registry.load("desim.behaviours", name)
                register_behaviour(name, cls)
                if name not in _CONTROLLERS:
                    from behaviours.controllers import FixedController

                    register_controller(name, lambda ctx, _n=name: FixedController(ctx, _n))
        for name in registry.names("desim.controllers"):
            if name not in _CONTROLLERS:
                register_controller(name, registry.load("desim.controllers", name))
        _LOADED.append(True)


def behaviour_class(name: str) -> Callable[..., Behaviour]:
    _load_builtin()
    try:
        return _BEHAVIOURS[name]
    except KeyError:
        raise DesimError(
            f"behaviour {name!r} is not known (known: {', '.join(sorted(_BEHAVIOURS))})"
        ) from None


def behaviour_names() -> list[str]:
    """Registered behaviour names (built-ins and plug-ins), from package metadata: nothing is
    imported. Each is also a controller that runs it for the whole run."""
    from desim.core import registry

    return sorted(set(registry.names("desim.behaviours")) | set(_BEHAVIOURS))


def behaviour_numbers() -> dict[int, str]:
    """Behaviour number (as traces record it) -> name, of every registered behaviour."""
    _load_builtin()
    return {int(cls.number): name for name, cls in sorted(_BEHAVIOURS.items())}


def behaviour_parameters(name: str) -> dict[str, tuple[type, Any]]:
    """The parameters a scenario may set for behaviour ``name`` (``behaviours.<name>.<key>``):
    {key: (type, default)}, from the fields of the dataclasses its class lists in
    ``parameter_classes``."""
    import dataclasses

    cls = behaviour_class(name)
    out: dict[str, tuple[type, Any]] = {}
    for pc in getattr(cls, "parameter_classes", ()):
        hints = typing.get_type_hints(pc)
        for f in dataclasses.fields(pc):
            out[f.name] = (hints.get(f.name, float), f.default)
    return out


def make_behaviour(name: str, ctx: ControllerContext) -> Behaviour:
    """Behaviour ``name`` for this run, with the scenario's parameters for it applied."""
    cls = behaviour_class(name)
    overrides = dict(ctx.behaviour_params.get(name) or {})
    if overrides:
        return cls(ctx.n_agents, ctx.rng, dt=ctx.dt, overrides=overrides)
    return cls(ctx.n_agents, ctx.rng, dt=ctx.dt)


def parameter_objects(classes: tuple[type, ...], overrides: dict[str, Any] | None) -> list[Any]:
    """One instance of each parameter dataclass, defaults replaced by ``overrides`` (keys of any
    of them; a key no class has is a DesimError)."""
    import dataclasses

    rest = dict(overrides or {})
    out = []
    for pc in classes:
        hints = typing.get_type_hints(pc)
        mine = {f.name: rest.pop(f.name) for f in dataclasses.fields(pc) if f.name in rest}
        # A scenario's numbers arrive as floats; integer parameters get ints (5e2 -> 500).
        mine = {k: int(v) if hints.get(k) is int else float(v) if hints.get(k) is float else v
                for k, v in mine.items()}
        out.append(pc(**mine))
    if rest:
        raise DesimError(f"behaviours: unknown parameter(s) {', '.join(sorted(rest))}")
    return out


def known_controllers() -> list[str]:
    """Every controller name: the registered behaviours (each a fixed controller), the
    registered controllers (entry points desim.behaviours and desim.controllers, read from
    package metadata without importing them) and any registered with `register_controller`."""
    from desim.core import registry

    return sorted(set(registry.names("desim.behaviours")) | set(registry.names("desim.controllers"))
                  | set(_CONTROLLERS))


def check_controller(name: str) -> str | None:
    """None if ``name`` is a known controller, else the rule it breaks (with a did-you-mean)."""
    known = known_controllers()
    if name in known:
        return None
    import difflib

    close = difflib.get_close_matches(name, known, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return f"{name!r} is not a known controller{hint}; known: {', '.join(known)}"


def controller_options(scenario: Any) -> dict[str, Any]:
    """The options a run builds its controller with (`ControllerContext.options`): the
    scenario's ``rhgn`` section as plain data, {} when it has none."""
    section = getattr(scenario, "rhgn", None)
    if section is None:
        return {}
    return section.model_dump() if hasattr(section, "model_dump") else dict(section)


def check_controller_inputs(name: str, options: dict[str, Any], scenario_dir: str | None) -> None:
    """Raise the one-line DesimError a run of controller ``name`` would raise on what it reads
    before it starts (for rhgn: the model file exists and its behaviour map is valid), without
    building the controller; nothing for a controller that reads nothing.

    A controller factory (a registered one or an entry point of desim.controllers) opts in with
    a ``check_inputs(options, scenario_dir)`` attribute, a staticmethod of a class for example;
    it must be cheap. `python -m desim validate` and every sweep call this before any run starts,
    so a study whose runs would all fail on a missing model fails at once with exit status 2.
    ``scenario_dir`` resolves relative paths as a run does (the scenario file's directory).
    """
    if name not in _CONTROLLERS and name in behaviour_names():
        return  # a behaviour run as a fixed controller reads nothing; no import needed
    _load_builtin()
    check = getattr(_CONTROLLERS.get(name), "check_inputs", None)
    if callable(check):
        check(dict(options), scenario_dir)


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
