"""Named, pluggable components found through entry points.

A component kind is an entry-point group: ``desim.propagation`` maps a name (the scenario's
``radio.model``) to a factory, ``desim.mac`` a ``mac.kind``. desim registers its own components in its pyproject.toml the same
way a user's package registers one, so an installed plug-in is found by every process that
imports desim, sweep and Dask workers included, with no edit to desim. A source tree run without
installing (no metadata) still finds the built-ins.
"""

from __future__ import annotations

import functools
import importlib
from collections.abc import Callable
from importlib.metadata import entry_points
from typing import Any

from desim.errors import DesimError

__all__ = ["BUILTIN", "GROUPS", "load", "names"]

#: The built-in components of each group, as ``module:attribute`` (the same as pyproject.toml's
#: entry points, so an uninstalled tree behaves as an installed one).
BUILTIN: dict[str, dict[str, str]] = {
    "desim.propagation": {
        "log_distance": "radio.propagation.log_distance:log_distance_from",
        "free_space": "radio.propagation.log_distance:free_space_from",
        "two_ray_ground": "radio.propagation.two_ray:two_ray_ground_from",
    },
    "desim.behaviours": {
        "mb1": "behaviours.mb1:MB1",
        "mb2": "behaviours.mb2:MB2",
        "mb3": "behaviours.mb3:MB3",
    },
    "desim.controllers": {
        "rand": "behaviours.controllers:RandomController",
        "rhgn": "behaviours:rhgn_controller",
    },
    "desim.recorders": {
        "degree": "desim.record.recorders:degree_recorder",
    },
    "desim.mac": {
        "csma": "radio.mac.csma:csma_from",
        "aloha": "radio.mac.aloha:aloha_from",
        "tdma": "radio.mac.tdma:tdma_from",
    },
}
GROUPS = tuple(BUILTIN)


@functools.lru_cache(maxsize=None)
def _targets(group: str) -> dict[str, str]:
    """name -> ``module:attribute`` of every component of ``group``: built-ins, then entry
    points (an entry point of a built-in's name replaces it). Read once per process."""
    found = dict(BUILTIN.get(group, {}))
    for ep in entry_points(group=group):
        found[ep.name] = ep.value
    return found


def names(group: str) -> list[str]:
    """The component names of ``group``, sorted. Reads package metadata, imports nothing."""
    return sorted(_targets(group))


def load(group: str, name: str) -> Callable[..., Any]:
    """The object ``name`` of ``group`` names (imported on first use); DesimError with a
    did-you-mean if the name is not registered or its target cannot be imported."""
    targets = _targets(group)
    if name not in targets:
        import difflib

        close = difflib.get_close_matches(name, list(targets), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise DesimError(f"{name!r} is not a registered {group} component{hint}; "
                         f"known: {', '.join(sorted(targets))}")
    module, _, attr = targets[name].partition(":")
    try:
        obj: Any = importlib.import_module(module)
        for part in attr.split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError) as exc:
        raise DesimError(f"{group} component {name!r}: cannot load {targets[name]} ({exc})") from None
    return obj
