"""Wording of scenario and study file errors: one line naming the file, the key and the rule.

`ScenarioError` carries the message ``FILE: key.path: rule``. The rest turns a pydantic
ValidationError into that line: the schema is walked along the error's location, so the key
path reads as the file spells it (aliases, ``[i]`` indices, quoted odd keys) and the rule is
worded from the field's type and constraints (``must be an integer >= 1, got -5``), with
"did you mean" hints for misspelt keys and literals. Offending values are shown as a user wrote
them in YAML (120, not 120.0). Nothing here knows a particular schema: the root model is passed
in, so scenario files (desim.scenario.schema) and study files (desim.scenario.study) read alike.
"""

from __future__ import annotations

import difflib
import math
import re
import types
import typing
from typing import Annotated, Any, Literal, Union

from annotated_types import Ge, Gt, Le, Lt
from pydantic import BaseModel, ValidationError
from pydantic.fields import FieldInfo

from desim.errors import DesimError

__all__ = ["ScenarioError"]


class ScenarioError(DesimError):
    """A scenario (or study) file breaks a rule; the message is ``FILE: key.path: rule``.

    Attributes: ``source`` (the file as the user named it), ``path`` (the key path such as
    ``stages[0].traffic.sink.in``, or None for file-level problems) and ``rule``.
    """

    def __init__(self, source: str, path: str | None, rule: str) -> None:
        self.source = source
        self.path = " ".join(str(path).split()) if path else None
        # One line, always: the command line prints the message as it is.
        self.rule = " ".join(str(rule).split())
        message = f"{source}: {self.path}: {self.rule}" if self.path else f"{source}: {self.rule}"
        super().__init__(message)

    def __reduce__(self) -> tuple[Any, ...]:
        # Runs go to worker processes; the default pickling would call __init__(message).
        return (type(self), (self.source, self.path, self.rule))


# --------------------------------------------------------------------------------------------
# Values and keys as they read in a message
# --------------------------------------------------------------------------------------------


def _num(x: float | int) -> str:
    """A number as a user wrote it: 120 rather than 120.0."""
    if isinstance(x, float) and math.isfinite(x) and x.is_integer() and abs(x) < 1e15:
        return str(int(x))
    return repr(x)


def _show(v: Any, limit: int = 60) -> str:
    """Short YAML-like rendering of an offending value for an error message.

    Bounded work whatever the value: containers are rendered item by item only until the text
    passes ``limit`` characters, so a value that YAML aliases expand to millions of items (or
    nests hundreds deep) costs no more than a short one.
    """
    out: list[str] = []
    budget = [limit + 1]  # characters still wanted; rendering stops once it is spent

    def emit(text: str) -> None:
        if budget[0] > 0:
            out.append(text[: budget[0]])
            budget[0] -= len(text)

    def walk(x: Any, depth: int) -> None:
        if budget[0] <= 0:
            return
        if depth > 8:
            emit("...")
        elif x is None:
            emit("null")
        elif isinstance(x, bool):
            emit("true" if x else "false")
        elif isinstance(x, (int, float)):
            emit(_num(x) if not isinstance(x, int) or x.bit_length() < 200 else "<huge integer>")
        elif isinstance(x, str):
            emit(repr(x[: limit + 1]))
        elif isinstance(x, (list, tuple, dict)):
            items = x.items() if isinstance(x, dict) else x
            emit("{" if isinstance(x, dict) else "[")
            for i, item in enumerate(items):
                if budget[0] <= 0:
                    return
                if i:
                    emit(", ")
                if isinstance(x, dict):
                    walk(item[0], depth + 1)
                    emit(": ")
                    walk(item[1], depth + 1)
                else:
                    walk(item, depth + 1)
            emit("}" if isinstance(x, dict) else "]")
        else:
            emit(repr(x)[: limit + 1])

    walk(v, 0)
    s = "".join(out)
    return s if len(s) <= limit else s[: limit - 3] + "..."


def _type_word(v: Any) -> str:
    if isinstance(v, (list, tuple)):
        return "a list"
    if isinstance(v, str):
        return f"the string {_show(v)}"
    return _show(v)


_PLAIN_KEY = re.compile(r"^[^\s.\[\]'\"]+$")


def _key_piece(key: Any) -> str:
    """How a mapping key reads in a key path: ``.sink``, or ``['a b']`` when it is not plain."""
    if isinstance(key, str) and _PLAIN_KEY.match(key) and key.isprintable():
        return f".{key}"
    if isinstance(key, int) and not isinstance(key, bool):
        return f".{key}"
    return f"[{_show(key)}]"


def _pt(p: tuple[float, float]) -> str:
    return f"[{_num(p[0])}, {_num(p[1])}]"


def _ids(ids: typing.Iterable[str]) -> str:
    return ", ".join(ids)


# --------------------------------------------------------------------------------------------
# Pydantic errors -> one line
# --------------------------------------------------------------------------------------------


def _unwrap(ann: Any) -> tuple[Any, list[Any]]:
    """Strip Annotated and Optional; return the bare type and the constraints met on the way."""
    constraints: list[Any] = []
    while True:
        origin = typing.get_origin(ann)
        if origin is Annotated:
            args = typing.get_args(ann)
            for m in args[1:]:
                constraints.extend(m.metadata if isinstance(m, FieldInfo) else [m])
            ann = args[0]
        elif origin in (Union, types.UnionType):
            rest = [t for t in typing.get_args(ann) if t is not type(None)]
            if len(rest) != 1:
                return ann, constraints
            ann = rest[0]
        else:
            return ann, constraints


def _is_model(ann: Any) -> bool:
    return isinstance(ann, type) and issubclass(ann, BaseModel)


def _model_keys(model: type[BaseModel]) -> list[str]:
    """The file keys a model accepts (aliases where set)."""
    return [f.alias or name for name, f in model.model_fields.items()]


def _field_by_key(model: type[BaseModel], key: Any) -> FieldInfo | None:
    for name, f in model.model_fields.items():
        if (f.alias or name) == key:
            return f
    return None


def _schema_child(ann: Any, token: str | int) -> tuple[Any, list[Any], str]:
    """Step into the schema: the annotation under ``token``, its constraints and how the token
    reads in a key path (``.key`` or ``[i]``). Unknown places give annotation None."""
    bare, _ = _unwrap(ann)
    if _is_model(bare):
        f = _field_by_key(bare, token)
        if f is None:
            return None, [], _key_piece(token)
        inner, cons = _unwrap(f.annotation)
        return inner, list(f.metadata) + cons, _key_piece(token)
    origin = typing.get_origin(bare)
    args = typing.get_args(bare)
    if origin is dict:
        inner, cons = _unwrap(args[1])
        return inner, cons, _key_piece(token)
    if origin in (tuple, list) and isinstance(token, int):
        if origin is tuple and not (len(args) == 2 and args[1] is Ellipsis):
            elem = args[token] if 0 <= token < len(args) else None
        else:
            elem = args[0] if args else None
        inner, cons = _unwrap(elem) if elem is not None else (None, [])
        return inner, cons, f"[{token}]"
    return None, [], f"[{token}]" if isinstance(token, int) else _key_piece(token)


def _expected(ann: Any, constraints: list[Any]) -> str:
    """'an integer >= 1', 'a number from 0 to 100', ... for a leaf of the schema."""
    kind = "an integer" if ann is int else "a number"
    lo = next((c for c in constraints if isinstance(c, (Ge, Gt))), None)
    hi = next((c for c in constraints if isinstance(c, (Le, Lt))), None)
    if isinstance(lo, Ge) and isinstance(hi, Le):
        return f"{kind} from {_num(lo.ge)} to {_num(hi.le)}"
    parts = [kind]
    if isinstance(lo, Ge):
        parts.append(f">= {_num(lo.ge)}")
    elif isinstance(lo, Gt):
        parts.append(f"> {_num(lo.gt)}")
    if isinstance(hi, Le):
        parts.append(f"<= {_num(hi.le)}")
    elif isinstance(hi, Lt):
        parts.append(f"< {_num(hi.lt)}")
    return " ".join(parts)


def _did_you_mean(word: Any, choices: list[str]) -> str | None:
    close = difflib.get_close_matches(str(word), choices, n=1, cutoff=0.6)
    return close[0] if close else None


def _rule_for(err: dict[str, Any], ann: Any, constraints: list[Any], parent: Any) -> str:
    """Short wording for one pydantic error (type -> rule), naming the offending value."""
    t = err["type"]
    ctx = err.get("ctx") or {}
    got = _show(err.get("input"))
    if t == "missing":
        return "required key is missing"
    if t in ("extra_forbidden", "invalid_key"):  # invalid_key: a non-string key such as 5
        allowed = _model_keys(parent) if _is_model(parent) else []
        guess = _did_you_mean(err["loc"][-1], allowed)
        if guess:
            return f"unknown key (did you mean {guess!r}?)"
        return f"unknown key (allowed: {', '.join(allowed)})" if allowed else "unknown key"
    if t in ("integer_type", "number_type"):
        return f"must be {_expected(int if t == 'integer_type' else float, constraints)}, got {ctx.get('got', got)}"
    if t in ("greater_than", "greater_than_equal"):
        return f"must be {_expected(ann, constraints)}, got {got}"
    if t == "less_than_equal":
        return f"{got} is above {_num(ctx['le'])}"
    if t == "less_than":
        return f"{got} must be below {_num(ctx['lt'])}"
    if t == "finite_number":
        return f"must be a finite number, got {got}"
    if t == "string_type":
        return f"must be a string, got {got}"
    if t == "string_too_short":
        return "must not be empty"
    if t == "literal_error":
        rule = f"must be {ctx.get('expected', 'one of the allowed values')}, got {got}"
        if typing.get_origin(ann) is Literal:
            guess = _did_you_mean(err.get("input"), [str(a) for a in typing.get_args(ann)])
            if guess:
                rule += f" (did you mean {guess!r}?)"
        return rule
    if t in ("tuple_type", "list_type", "iterable_type"):
        return f"must be a list, got {got}"
    if t in ("dict_type", "model_type", "model_attributes_type", "mapping_type"):
        return f"must be a mapping, got {got}"
    if t == "too_short":
        return f"must have at least {_entries(ctx.get('min_length'))}, got {ctx.get('actual_length')}"
    if t == "too_long":
        return f"must have at most {_entries(ctx.get('max_length'))}, got {ctx.get('actual_length')}"
    if t in ("value_error", "assertion_error"):
        return str(ctx.get("error", err["msg"]))
    if t in ("point", "corners", "form", "ident", "name", "seeds", "grid_key", "unique", "controller",
             "limit"):
        return err["msg"]  # our own PydanticCustomErrors, already worded
    msg = err["msg"]
    return f"{msg[:1].lower()}{msg[1:]}, got {got}"


def _entries(n: Any) -> str:
    return f"{n} entry" if n == 1 else f"{n} entries"


def _located(err: dict[str, Any], root: type[BaseModel]) -> tuple[str | None, str]:
    """(key path, rule) for one pydantic error, with the schema walked along its location."""
    if err["type"] == "scenario_rule":
        return err["ctx"]["path"], err["ctx"]["rule"]
    loc = list(err["loc"])
    is_key = bool(loc) and loc[-1] == "[key]"
    if is_key:
        loc = loc[:-1]
    ann: Any = root
    parent: Any = None
    constraints: list[Any] = []
    path = ""
    for tok in loc:
        parent = ann
        ann, constraints, piece = _schema_child(ann, tok)
        path += piece
    if is_key:
        ann, constraints = str, []
    rule = _rule_for(err, ann, constraints, parent)
    # grid_key errors already speak of the key itself.
    prefix = is_key and err["type"] != "grid_key"
    return (path.lstrip(".") or None), (f"key {rule}" if prefix else rule)


def _first_error(exc: ValidationError) -> dict[str, Any]:
    errors = exc.errors(include_url=False)
    # An unknown key is the likeliest cause of the other errors (a misspelt required key also
    # shows up as "missing"), so it is the one to report.
    return next((e for e in errors if e["type"] in ("extra_forbidden", "invalid_key")), errors[0])


def _from_validation_error(exc: ValidationError, source: str, root: type[BaseModel]) -> ScenarioError:
    path, rule = _located(_first_error(exc), root)
    return ScenarioError(source, path, rule)
