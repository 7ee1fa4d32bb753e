"""Check scenario parameters against a component's constructor signature.

A component's ``__init__`` keyword arguments, with their type hints and defaults,
are its parameter schema. This module turns TOML values into constructor
arguments: it rejects unknown names (suggesting the closest), checks each value
against the annotation (``float`` accepts integers, tuples accept TOML arrays) and
says which type was expected.
"""

from __future__ import annotations

import inspect
import types
import typing
from collections.abc import Mapping, Sequence
from difflib import get_close_matches
from typing import Any


class ParamTypeError(Exception):
    """A value that does not fit its annotation; ``expected`` describes the type."""

    def __init__(self, expected: str, got: Any):
        super().__init__(expected)
        self.expected = expected
        self.got = got


def signature_params(cls: type) -> dict[str, inspect.Parameter]:
    """Keyword parameters of ``cls.__init__`` (excluding ``self`` and ``*args``)."""
    sig = inspect.signature(cls.__init__)
    return {
        name: p
        for name, p in sig.parameters.items()
        if name != "self" and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)
    }


def type_hints(cls: type) -> dict[str, Any]:
    try:
        return typing.get_type_hints(cls.__init__)
    except Exception:  # noqa: BLE001 - unresolvable hints: fall back to no checking
        return {}


def describe(annotation: Any) -> str:
    """Human-readable name of an annotation (``"float"``, ``"one of 'a', 'b'"``…)."""
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if annotation is inspect.Parameter.empty or annotation is Any:
        return "any value"
    if annotation is type(None):
        return "nothing (omit the key)"
    if origin is typing.Literal:
        return "one of " + ", ".join(repr(a) for a in args)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(describe(a) for a in args if a is not type(None))
    if origin in (tuple, Sequence, list) or annotation in (tuple, list):
        if origin is tuple and args and args[-1] is not Ellipsis:
            return f"an array of {len(args)} " + "/".join(sorted({describe(a) for a in args}))
        inner = describe(args[0]) if args else "values"
        return f"an array of {inner}"
    if origin in (dict, Mapping) or annotation in (dict, Mapping):
        return "a table"
    if isinstance(annotation, type):
        return {"float": "a number", "int": "an integer", "bool": "true or false", "str": "a string"}.get(
            annotation.__name__, annotation.__name__
        )
    return str(annotation)


def coerce(value: Any, annotation: Any) -> Any:
    """Return ``value`` converted for ``annotation`` or raise :class:`ParamTypeError`."""
    if annotation is inspect.Parameter.empty or annotation is Any:
        return value
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    fail = ParamTypeError(describe(annotation), value)
    if origin is typing.Literal:
        if value in args and not (isinstance(value, bool) and not any(isinstance(a, bool) for a in args)):
            return value
        raise fail
    if origin in (typing.Union, types.UnionType):
        for a in args:
            try:
                return coerce(value, a)
            except ParamTypeError:
                continue
        raise fail
    if annotation is type(None):
        if value is None:
            return None
        raise fail
    if annotation is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        raise fail
    if annotation is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise fail
    if annotation is bool:
        if isinstance(value, bool):
            return value
        raise fail
    if annotation is str:
        if isinstance(value, str):
            return value
        raise fail
    if origin is tuple or annotation is tuple:
        if not isinstance(value, (list, tuple)):
            raise fail
        if args and args[-1] is Ellipsis:
            return tuple(coerce(v, args[0]) for v in value)
        if args:
            if len(value) != len(args):
                raise fail
            return tuple(coerce(v, a) for v, a in zip(value, args, strict=True))
        return tuple(value)
    if origin in (list, Sequence) or annotation is list:
        if not isinstance(value, (list, tuple)):
            raise fail
        return [coerce(v, args[0]) for v in value] if args else list(value)
    if origin in (dict, Mapping) or annotation in (dict, Mapping):
        if not isinstance(value, Mapping):
            raise fail
        if len(args) == 2:
            return {coerce(k, args[0]): coerce(v, args[1]) for k, v in value.items()}
        return dict(value)
    if isinstance(annotation, type):
        if isinstance(value, annotation):
            return value
        raise fail
    return value


def closest(name: str, candidates: Sequence[str]) -> list[str]:
    return get_close_matches(name, list(candidates), n=3, cutoff=0.5)
