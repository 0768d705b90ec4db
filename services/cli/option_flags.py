"""Command-line flags made from a pydantic model's fields, so a CLI and an API share one
contract: a flag is the field's name with dashes, its help the field's description and
default, its choices and type the field's annotation.

A flag left off is absent from the parsed namespace (argparse.SUPPRESS), so the model's
own default applies and `set_options` returns only what the user gave.
"""

from __future__ import annotations

import argparse
import json
import types
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Literal, Union, get_args, get_origin

from pydantic import BaseModel
from pydantic.fields import FieldInfo

NONE_WORD = "none"  # on the command line, an optional option's null


def add_option_flags(
    parser: argparse.ArgumentParser, model: type[BaseModel], aliases: Mapping[str, Sequence[str]] | None = None
) -> None:
    """One flag per field of `model`; `aliases` adds older spellings of a field's flag."""
    for name, field in model.model_fields.items():
        flags = [flag_name(name), *(aliases or {}).get(name, ())]
        parser.add_argument(*flags, dest=name, default=argparse.SUPPRESS, help=_help(field), **_parsing(field))


def set_options(args: argparse.Namespace, model: type[BaseModel]) -> dict[str, Any]:
    """The fields of `model` that were given on the command line."""
    return {name: getattr(args, name) for name in model.model_fields if hasattr(args, name)}


def flag_name(field: str) -> str:
    return "--" + field.replace("_", "-")


def _help(field: FieldInfo) -> str:
    default = NONE_WORD if field.default is None else field.default
    return f"{field.description} (default: {default})".replace("%", "%%")


def _parsing(field: FieldInfo) -> dict[str, Any]:
    """argparse's action, type and choices for the field's annotation."""
    kinds = [kind for kind in _union_members(field.annotation) if kind is not type(None)]
    optional = len(kinds) < len(_union_members(field.annotation))
    (kind,) = kinds
    if kind is bool:
        return {"action": argparse.BooleanOptionalAction}
    if get_origin(kind) is Literal:
        return {"choices": get_args(kind)}
    if isinstance(kind, type) and issubclass(kind, BaseModel):  # given as JSON, validated with the options
        return {"type": _or_none(_json_object) if optional else _json_object, "metavar": "JSON"}
    return {"type": _or_none(kind) if optional else kind, "metavar": kind.__name__.upper()}


def _json_object(text: str) -> dict[str, Any]:
    value = json.loads(text)
    if not isinstance(value, dict):
        raise ValueError("not a JSON object")
    return value


_json_object.__name__ = "JSON object"  # argparse names the type in its error message


def _union_members(annotation: Any) -> tuple[Any, ...]:
    return get_args(annotation) if get_origin(annotation) in (Union, types.UnionType) else (annotation,)


def _or_none(kind: type) -> Callable[[str], Any]:
    def parse(text: str) -> Any:
        return None if text.lower() == NONE_WORD else kind(text)

    parse.__name__ = kind.__name__  # argparse names the type in its error message
    return parse
