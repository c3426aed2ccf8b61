"""Reading scenario files: bounded safe YAML (size, depth, aliases, expanded values), parsing
into a validated `Scenario`, the canonical form, its hash and writing it back."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

import yaml
from annotated_types import MaxLen
from pydantic import (
    ValidationError,
)

from desim.scenario.errors import (
    ScenarioError,
    _from_validation_error,
    _key_piece,
    _schema_child,
    _show,
    _type_word,
)
from desim.scenario.schema import Scenario

__all__ = ['MAX_YAML_ALIASES', 'MAX_YAML_BYTES', 'MAX_YAML_DEPTH', 'MAX_YAML_ITEMS', 'MAX_YAML_VALUES', 'dump_scenario', 'load_scenario', 'parse_scenario', 'read_mapping', 'scenario_hash', 'scenario_to_dict']


#: Limits on a YAML input file (docs/scenario-reference.md, "Limits"): far above any real
#: scenario or study, low enough that a hostile file is refused within about a second. All but
#: the byte limit are checked by `_scan` while the parser reads, before anything is composed;
#: an alias bomb (nine anchors of nine aliases each: 9**9 values from 600 bytes) is caught by
#: MAX_YAML_VALUES counted again as the aliases expand them, before any value is built.
MAX_YAML_BYTES = 4 * 1024 * 1024

MAX_YAML_DEPTH = 32

MAX_YAML_ALIASES = 1000

MAX_YAML_VALUES = 1_000_000


#: The most entries of one list or mapping where the scenario schema sets no tighter bound: a
#: study's explicit list of seeds (docs/experiments.md#limits) is the longest a file may hold.
MAX_YAML_ITEMS = 100_000

#: libyaml's parser and composer where PyYAML was built with it (several times faster than the
#: pure Python ones); the limits and the line numbers do not depend on which is used.
if getattr(yaml, "__with_libyaml__", False):
    _Parser: Any = yaml.cyaml.CParser
    _SafeBase: Any = yaml.CSafeLoader
else:  # pragma: no cover - PyYAML without libyaml
    _Parser = _SafeBase = yaml.SafeLoader


class _YamlLimit(yaml.YAMLError):
    """A file breaks one of the limits above; the message is the rule."""


class _UniqueKeyLoader(_SafeBase):  # type: ignore[misc, valid-type]
    """yaml.SafeLoader (same safety as yaml.safe_load; libyaml's when available) that rejects
    duplicate keys, which PyYAML would otherwise silently resolve to the last one, and files
    whose aliases expand beyond the limits above (counted over the node graph, before any
    Python object is constructed). The other limits are checked before composing, by `_scan`."""

    def construct_document(self, node: yaml.Node) -> Any:
        _check_expanded(node)
        return super().construct_document(node)

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: set[Any] = set()
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = self.construct_object(key_node, deep=True)
            try:
                duplicate = key in seen
            except TypeError:  # unhashable key: the base class reports it
                continue
            if duplicate:
                raise yaml.constructor.ConstructorError(
                    "while constructing a mapping", node.start_mark, f"duplicate key {_show(key)}", key_node.start_mark
                )
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


class _Open:
    """A list or mapping being read by `_scan`: where it is, its schema and how full it is."""

    __slots__ = ("mapping", "where", "ann", "limit", "line", "count", "key_next", "key")

    def __init__(self, mapping: bool, where: str, ann: Any, limit: int, line: int) -> None:
        self.mapping, self.where, self.ann, self.limit, self.line = mapping, where, ann, limit, line
        self.count = 0
        self.key_next = True   # a mapping's next node is a key
        self.key: Any = None   # the key whose value comes next


_KEY = object()  # `_scan`'s token for a node that is a mapping key
_NODE_START = (yaml.ScalarEvent, yaml.SequenceStartEvent, yaml.MappingStartEvent)
_COLLECTION_START = (yaml.SequenceStartEvent, yaml.MappingStartEvent)


def _scan(text: str) -> None:
    """Refuse a file beyond the limits while its parser events stream by, before anything is
    composed: nesting depth, alias uses, values, and the entries of each list and mapping.

    A list the scenario schema bounds (``walls``, a wall's ``polyline``, ``nodes``, ``jammers``,
    ``stages``, waypoints) may hold the schema's ``max_length`` entries; any other list or mapping
    MAX_YAML_ITEMS. So a file of 80,000 walls stops at its 10,001st, however small its
    bytes. Syntax errors surface here as they would when loading. Cost: one pass of the parser,
    no node or Python value kept."""
    def child(ann: Any, token: Any) -> tuple[Any, int, str]:
        key = (id(ann), token)
        hit = memo.get(key)
        if hit is None:
            inner, constraints, piece = _schema_child(ann, token) if ann is not None else \
                (None, [], f"[{token}]" if isinstance(token, int) else _key_piece(token))
            bound = min([c.max_length for c in constraints if isinstance(c, MaxLen)], default=MAX_YAML_ITEMS)
            hit = memo[key] = (inner, min(bound, MAX_YAML_ITEMS), piece)
        return hit

    memo: dict[tuple[int, Any], tuple[Any, int, str]] = {}
    stack: list[_Open] = []
    values = aliases = 0
    parser = _Parser(text)
    try:
        while parser.check_event():
            event = parser.get_event()
            if isinstance(event, (yaml.SequenceEndEvent, yaml.MappingEndEvent)):
                stack.pop()
                continue
            line = event.start_mark.line + 1
            alias = isinstance(event, yaml.AliasEvent)
            if alias:
                aliases += 1
                if aliases > MAX_YAML_ALIASES:
                    raise _YamlLimit(f"line {line}: more than {MAX_YAML_ALIASES} alias uses (*name)")
            elif isinstance(event, _NODE_START):
                values += 1
                if values > MAX_YAML_VALUES:
                    raise _YamlLimit(f"line {line}: more than {MAX_YAML_VALUES:,} values")
                if len(stack) >= MAX_YAML_DEPTH:
                    raise _YamlLimit(f"line {line}: nested more than {MAX_YAML_DEPTH} levels deep")
            else:
                continue  # stream and document events
            collection = isinstance(event, _COLLECTION_START)
            if not stack:
                if collection:
                    stack.append(_Open(isinstance(event, yaml.MappingStartEvent), "", Scenario,
                                       MAX_YAML_ITEMS, line))
                continue
            top = stack[-1]
            if top.mapping and top.key_next:   # a key: one more entry of its mapping
                top.key_next = False
                top.key = event.value if isinstance(event, yaml.ScalarEvent) else None
                token: Any = _KEY
            elif top.mapping:                  # the value of that key
                top.key_next = True
                token = top.key
            else:                              # an item of a list
                token = top.count
            if token is _KEY or not top.mapping:
                top.count += 1
                if top.count > top.limit:
                    what = top.where or "the top level"
                    raise _YamlLimit(f"line {top.line}: {what}: more than {top.limit:,} entries")
            if not collection:
                continue
            if token is _KEY or token is None:   # a list or mapping as a key, or its value
                ann, limit, where = None, MAX_YAML_ITEMS, f"{top.where}[...]"
            else:
                ann, limit, piece = child(top.ann, token)
                where = f"{top.where}{piece}".lstrip(".")
            stack.append(_Open(isinstance(event, yaml.MappingStartEvent), where, ann, limit, line))
    finally:
        parser.dispose()


def _check_expanded(root: yaml.Node) -> None:
    """Refuse a node graph whose aliases expand it beyond MAX_YAML_VALUES values or
    MAX_YAML_DEPTH levels, or that refers to itself. Iterative, each distinct node once."""
    size: dict[int, int] = {}
    depth: dict[int, int] = {}
    open_: set[int] = set()
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, children_done = stack.pop()
        key = id(node)
        if children_done:
            kids = _children(node)
            size[key] = 1 + sum(size[id(k)] for k in kids)
            depth[key] = 1 + max((depth[id(k)] for k in kids), default=0)
            open_.discard(key)
            if size[key] > MAX_YAML_VALUES:
                raise _YamlLimit(f"line {node.start_mark.line + 1}: aliases expand this value to more "
                                 f"than {MAX_YAML_VALUES:,} values")
            if depth[key] > MAX_YAML_DEPTH:
                raise _YamlLimit(f"line {node.start_mark.line + 1}: aliases nest this value more "
                                 f"than {MAX_YAML_DEPTH} levels deep")
            continue
        if key in size:
            continue
        if key in open_:
            raise _YamlLimit(f"line {node.start_mark.line + 1}: an alias refers to the value that contains it")
        open_.add(key)
        stack.append((node, True))
        stack.extend((k, False) for k in _children(node) if id(k) not in size)


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    return []


def read_mapping(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a YAML file whose top level must be a mapping (a scenario or a study).

    Raises ScenarioError with one line for a missing/unreadable file, a YAML syntax error
    (``FILE: line N: YAML syntax error: ...``), a file beyond the limits (MAX_YAML_*), an empty
    file or a top level that is not a mapping.
    """
    source = str(path)
    try:
        if os.path.getsize(path) > MAX_YAML_BYTES:
            raise ScenarioError(source, None, f"file is larger than {MAX_YAML_BYTES // 2**20} MiB "
                                              "(limit for scenario and study files)")
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(source, None, "file not found") from None
    except IsADirectoryError:
        raise ScenarioError(source, None, "is a directory, not a file") from None
    except UnicodeDecodeError:
        raise ScenarioError(source, None, "cannot read file: not UTF-8 text") from None
    except OSError as exc:
        raise ScenarioError(source, None, f"cannot read file: {exc.strerror or exc}") from None
    try:
        _scan(text)
        data = yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 - a SafeLoader subclass
    except _YamlLimit as exc:
        raise ScenarioError(source, None, f"{exc} (limit; docs/scenario-reference.md#limits)") from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f"line {mark.line + 1}: " if mark is not None else ""
        raise ScenarioError(source, None, f"{where}YAML syntax error: {exc.problem or exc.context}") from None
    except yaml.YAMLError as exc:
        raise ScenarioError(source, None, f"YAML syntax error: {exc}") from None
    except RecursionError:
        raise ScenarioError(source, None, f"nested more than {MAX_YAML_DEPTH} levels deep "
                                          "(limit; docs/scenario-reference.md#limits)") from None
    if data is None:
        raise ScenarioError(source, None, "file is empty (expected a mapping of keys)")
    if not isinstance(data, dict):
        raise ScenarioError(source, None, f"top level must be a mapping of keys, got {_type_word(data)}")
    return data


def parse_scenario(data: dict[str, Any], source: str = "<scenario>") -> Scenario:
    """Validate plain data (as read from YAML) into a Scenario.

    ``source`` names the file in error messages. Raises ScenarioError (one line) on the first
    schema, cross-reference or geometric problem.
    """
    if not isinstance(data, dict):
        raise ScenarioError(source, None, f"top level must be a mapping of keys, got {_type_word(data)}")
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        raise _from_validation_error(exc, source, Scenario) from None


def load_scenario(path: str | os.PathLike[str]) -> Scenario:
    """Read and validate a scenario YAML file; errors are one-line ScenarioErrors naming the file."""
    return parse_scenario(read_mapping(path), source=str(path))


def scenario_to_dict(sc: Scenario) -> dict[str, Any]:
    """Plain data (lists, dicts, str, float, int, None) with every default filled in.

    YAML- and JSON-dumpable; ``parse_scenario(scenario_to_dict(sc)) == sc``.
    """
    return sc.model_dump(mode="json", by_alias=True)


def scenario_hash(sc: Scenario) -> str:
    """sha256 hex digest of the canonical JSON (sorted keys, no whitespace) of the scenario."""
    canonical = json.dumps(scenario_to_dict(sc), sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(canonical.encode("utf-8")).hexdigest()


def dump_scenario(sc: Scenario, path: str | os.PathLike[str]) -> None:
    """Write the scenario, defaults filled, as YAML; atomically (temporary file, then rename)."""
    text = yaml.safe_dump(scenario_to_dict(sc), sort_keys=False, default_flow_style=None, allow_unicode=True)
    from desim.record.results import write_atomic_text

    write_atomic_text(Path(path), text)
