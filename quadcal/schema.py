"""Typed loading of nested YAML mappings into frozen dataclasses, validated once.

Each dataclass field may carry `metadata={"range": (lo, hi)}` (inclusive) or `{"choices": (...)}`.
Errors name the file and the dotted key path and say what was expected:
    profiles/a1.yaml: limits.joint_torque_nm: expected a number in [0, 100], got -3
Unknown keys get a "did you mean" from the known ones.
"""

from __future__ import annotations

import dataclasses
import difflib
import types
import typing
from pathlib import Path
from typing import Any, TypeVar, Union, get_args, get_origin, get_type_hints

from quadcal.errors import InputError, brief

T = TypeVar("T")


class SchemaError(InputError):
    """A value that does not fit its schema; `key` is the dotted path."""

    def __init__(self, source: str, key: str, message: str):
        super().__init__(f"{source}: {key or '<top>'}: {message}")
        self.key = key


def load_dataclass(cls: type[T], data: Any, source: str, key: str = "") -> T:
    """Build `cls` from a mapping, checking keys, types, ranges and choices; missing keys take defaults."""
    if not isinstance(data, dict):
        raise SchemaError(source, key, f"expected a mapping, got {_describe(data)}")
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    for name in data:
        if name not in fields:
            text = str(name) if len(str(name)) <= 60 else brief(str(name))
            guess = difflib.get_close_matches(text, list(fields), n=1)
            hint = f" (did you mean '{guess[0]}'?)" if guess else f" (known keys: {', '.join(fields)})"
            raise SchemaError(source, _join(key, text), f"unknown key{hint}")
    values: dict[str, Any] = {}
    for name, f in fields.items():
        sub = _join(key, name)
        if name in data:
            values[name] = _convert(hints[name], data[name], source, sub, f.metadata)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise SchemaError(source, sub, "required key is missing")
    return cls(**values)


def _convert(tp: Any, value: Any, source: str, key: str, meta: typing.Mapping[str, Any]) -> Any:
    origin = get_origin(tp)
    if origin in (Union, types.UnionType):
        args = [a for a in get_args(tp) if a is not type(None)]
        if value is None:
            if type(None) in get_args(tp):
                return None
            raise SchemaError(source, key, "must not be null")
        return _convert(args[0], value, source, key, meta)
    if dataclasses.is_dataclass(tp):
        return load_dataclass(tp, value, source, key)
    if origin is tuple:
        args = get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise SchemaError(source, key, f"expected a list, got {_describe(value)}")
        if len(args) == 2 and args[1] is Ellipsis:
            n = meta.get("length")
            if n is not None and len(value) != n:
                raise SchemaError(source, key, f"expected a list of {n} values, got {len(value)}")
            return tuple(_convert(args[0], v, source, f"{key}[{i}]", meta) for i, v in enumerate(value))
        if len(value) != len(args):
            raise SchemaError(source, key, f"expected a list of {len(args)} values, got {len(value)}")
        return tuple(_convert(a, v, source, f"{key}[{i}]", meta) for i, (a, v) in enumerate(zip(args, value)))
    if origin is dict:
        if not isinstance(value, dict):
            raise SchemaError(source, key, f"expected a mapping, got {_describe(value)}")
        _, vt = get_args(tp)
        return {str(k): _convert(vt, v, source, _join(key, str(k)), meta) for k, v in value.items()}
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SchemaError(source, key, f"expected a number{_range_text(meta)}, got {_describe(value)}")
        value = float(value)
        _check_range(value, source, key, meta)
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise SchemaError(source, key, f"expected a whole number{_range_text(meta)}, got {_describe(value)}")
        _check_range(value, source, key, meta)
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise SchemaError(source, key, f"expected true or false, got {_describe(value)}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise SchemaError(source, key, f"expected a string, got {_describe(value)}")
        choices = meta.get("choices")
        if choices and value not in choices:
            guess = difflib.get_close_matches(value, choices, n=1)
            hint = f" (did you mean '{guess[0]}'?)" if guess else ""
            raise SchemaError(source, key, f"expected one of {', '.join(choices)}, got {brief(value)}{hint}")
        return value
    if tp is Path:
        if not isinstance(value, str):
            raise SchemaError(source, key, f"expected a file path, got {_describe(value)}")
        return Path(value)
    raise TypeError(f"unsupported schema type {tp!r} at {key}")


def _check_range(value: float, source: str, key: str, meta: typing.Mapping[str, Any]) -> None:
    rng = meta.get("range")
    if rng is not None and not (rng[0] <= value <= rng[1]):
        raise SchemaError(source, key, f"expected a number{_range_text(meta)}, got {brief(value)}")


def _range_text(meta: typing.Mapping[str, Any]) -> str:
    rng = meta.get("range")
    return f" in [{rng[0]:g}, {rng[1]:g}]" if rng is not None else ""


def _describe(value: Any) -> str:
    if value is None:
        return "null"
    return f"{type(value).__name__} {brief(value)}"


def _join(prefix: str, name: str) -> str:
    return f"{prefix}.{name}" if prefix else name


def rng(lo: float, hi: float, **extra: Any) -> dict[str, Any]:
    """Field metadata for an inclusive numeric range."""
    return {"range": (lo, hi), **extra}
