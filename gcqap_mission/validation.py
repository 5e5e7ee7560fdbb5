"""Pydantic validation errors as the user's problems: every one listed, each naming its field as
the user spells it, an unknown field with the known one it most likely meant.

Pydantic names a union's member in an error's location (``users.GeneratedUsers.count``,
``users.tuple[User, ...]``) and reports every member that failed; a user wrote neither. Walking the
location along the model's own fields drops those tags, keeps the member that the input was
meant for (its other members failed only because the input is not of their type) and knows, at an
unknown field, the fields the user could have meant. The CLI (exit 2) and the REST API (422, every
problem in ``errors``) both read :class:`~gcqap_mission.errors.ConfigError` built here.
"""

from __future__ import annotations

import difflib
import types
import typing
from collections.abc import Iterable, Sequence
from typing import Any

from pydantic import BaseModel, ValidationError

from gcqap_mission.errors import ConfigError

#: What a type error of pydantic expected, in the user's JSON words (pydantic's own message names
#: the model class: "Input should be a valid dictionary or instance of GeneratedUsers").
_EXPECTED = {
    "model_type": "an object",
    "model_attributes_type": "an object",
    "dict_type": "an object",
    "dataclass_type": "an object",
    "tuple_type": "a list",
    "list_type": "a list",
    "set_type": "a list",
    "float_type": "a number",
    "int_type": "an integer",
    "string_type": "a string",
    "bool_type": "true or false",
}


def closest(name: str, choices: Iterable[str]) -> str | None:
    """The choice a misspelt ``name`` most likely meant, or None when none is close."""
    close = difflib.get_close_matches(name, sorted(set(choices)), n=1, cutoff=0.6)
    return close[0] if close else None


def did_you_mean(name: str, choices: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the choice closest to ``name``, or ``""`` when none is close."""
    close = closest(name, choices)
    return f" (did you mean {close!r}?)" if close else ""


def _unwrap(annotation: Any) -> Any:
    while typing.get_origin(annotation) is typing.Annotated:
        annotation = typing.get_args(annotation)[0]
    return annotation


def _is_union(annotation: Any) -> bool:
    return typing.get_origin(annotation) is typing.Union or isinstance(annotation, types.UnionType)


def _model_of(annotation: Any) -> type[BaseModel] | None:
    annotation = _unwrap(annotation)
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    return None


def _field_names(model: type[BaseModel]) -> list[str]:
    names = list(model.model_fields)
    names += [f.alias for f in model.model_fields.values() if f.alias]
    return names


class _Walk:
    """One error's location read along the model: the user's path, the union members taken and
    the model that owns the last step (for a suggestion)."""

    def __init__(self, model: type[BaseModel] | None, loc: Sequence[Any]) -> None:
        self.path: list[str] = []
        self.branches: list[tuple[tuple[str, ...], str]] = []  # (path at the union, member tag)
        self.owner: type[BaseModel] | None = None
        self.at_branch_root = False
        self.branch_kinds: list[str] = []  # what each member of the last union takes
        current: Any = model
        for part in loc:
            text = str(part)
            if text.startswith("function-"):  # a validator's wrapper, not a place in the input
                continue
            current = _unwrap(current)
            self.at_branch_root = False
            if current is not None and _is_union(current):
                members = [_unwrap(m) for m in typing.get_args(current)]
                chosen = next((m for m in members if _tag(m) == text), None)
                if chosen is not None:
                    self.branches.append((tuple(self.path), text))
                    self.branch_kinds = list(dict.fromkeys(_kind(m) for m in members))
                    self.at_branch_root = True
                    current = chosen
                    continue
            model_here = _model_of(current)
            if model_here is not None:
                self.owner = model_here
                self.path.append(text)
                field = model_here.model_fields.get(text)
                current = None if field is None else field.annotation
                continue
            self.owner = None
            origin = typing.get_origin(current)
            args = [a for a in typing.get_args(current) if a is not Ellipsis]
            self.path.append(text)
            if origin in (tuple, list, set, frozenset) and args and isinstance(part, int):
                current = args[0] if len(args) == 1 or origin is not tuple else _nth(args, part)
            elif origin is dict and len(args) == 2:
                current = args[1]
            else:
                current = None


def _kind(annotation: Any) -> str:
    """What a value of ``annotation`` is in the user's JSON words."""
    if _model_of(annotation) is not None:
        return "an object"
    origin = typing.get_origin(annotation) or annotation
    if origin in (tuple, list, set, frozenset):
        return "a list"
    if origin is dict:
        return "an object"
    names = {float: "a number", int: "an integer", str: "a string", bool: "true or false"}
    return names.get(origin, _type_repr(annotation))


def _nth(args: list[Any], index: int) -> Any:
    return args[index] if index < len(args) else None


def _tag(member: Any) -> str:
    """The name pydantic gives a union member in a location."""
    model = _model_of(member)
    if model is not None:
        return model.__name__
    return _type_repr(member)


def _type_repr(annotation: Any) -> str:
    origin = typing.get_origin(annotation)
    if origin is None:
        return getattr(annotation, "__name__", repr(annotation))
    args = ", ".join("..." if a is Ellipsis else _type_repr(a) for a in typing.get_args(annotation))
    return f"{getattr(origin, '__name__', repr(origin))}[{args}]"


def problems(
    errors: Sequence[Any], model: type[BaseModel] | None, *, prefix: Sequence[str] = ()
) -> list[tuple[str | None, str]]:
    """Every problem of pydantic ``errors`` (``ValidationError.errors()``) against ``model``, as
    (field, message): the field dotted as the user spells it (with ``prefix`` in front), the
    message with a suggestion for an unknown field; a union member's errors only where the input
    was of its type (all members wrong: one problem listing what would do)."""
    walked = [(_Walk(model, e.get("loc", ())), e) for e in errors]
    # A union's member that failed only as a whole on a type error was not what the user meant,
    # when another member got further; when none did, say what each member expects.
    deeper: set[tuple[str, ...]] = set()
    for w, e in walked:
        for at, _tag_name in w.branches[:-1]:
            deeper.add(at)
        if w.branches and not (w.at_branch_root and e.get("type") in _EXPECTED):
            deeper.add(w.branches[-1][0])
    out: list[tuple[str | None, str]] = []
    said: set[tuple[str, ...]] = set()
    for w, e in walked:
        if w.branches and w.at_branch_root and e.get("type") in _EXPECTED:
            at = w.branches[-1][0]
            if at in deeper or at in said:
                continue
            said.add(at)  # every member's kind: a discriminated union reports only the one tried
            message = f"should be {' or '.join(w.branch_kinds)}"
        else:
            message = _message(w, e)
        field = ".".join([*prefix, *w.path]) or None
        out.append((field, message))
    return list(dict.fromkeys(out))


def _message(w: _Walk, error: Any) -> str:
    kind = error.get("type", "")
    if kind == "extra_forbidden":
        names = _field_names(w.owner) if w.owner is not None else []
        return "unknown field" + did_you_mean(w.path[-1] if w.path else "", names)
    if kind in _EXPECTED and kind.startswith(("model", "dict", "dataclass")):
        return f"should be {_EXPECTED[kind]}"
    return str(error.get("msg", "invalid value")).removeprefix("Value error, ")


def config_error(
    exc: ValidationError, model: type[BaseModel] | None, *, prefix: Sequence[str] = ()
) -> ConfigError:
    """A :class:`ConfigError` of every problem of ``exc`` (see :func:`problems`): ``field`` and
    the message are the first's, ``also`` holds the others."""
    found = problems(exc.errors(), model, prefix=prefix) or [(None, "invalid value")]
    (field, message), *others = found
    return ConfigError(message, field=field, also=others)


__all__ = ["closest", "config_error", "did_you_mean", "problems"]
