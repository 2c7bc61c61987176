"""Typed loading of nested YAML mappings into frozen dataclasses, validated once.

Each dataclass field may carry `metadata={"range": (lo, hi)}` (inclusive; with `"open_low": True` the low end is
excluded) or `{"choices": (...)}`. Errors name the file and the dotted key path and say what was expected:
    profiles/a1.yaml: limits.joint_torque_nm: expected a number in [0, 100], got -3
Unknown keys get a "did you mean" from the known ones.

An experiment's Params fields are declared with `param(...)`: the default, the command-line option that sets it,
its help text, unit, range or choices, all in one place. The CLI builds its options from this metadata
(quadcal.cli.params_options) and `check_fields` range-checks an instance, the error naming the option:
    --height: expected a number in [0.05, 3] m, got -1

`json_schema(cls)` exports the same schema as JSON Schema (draft 2020-12) for editors: ranges as
minimum/maximum, choices as enum, defaults, and the unit that a field name's suffix states (UNIT_SUFFIXES).
"""

from __future__ import annotations

import dataclasses
import difflib
import types
import typing
from pathlib import Path
from typing import Any, TypeVar, Union, cast, get_args, get_origin, get_type_hints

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
    fields = {f.name: f for f in dataclasses.fields(cast(Any, cls)) if f.init}
    for name in data:
        if name not in fields:
            text = str(name) if len(str(name)) <= 60 and str(name).isprintable() else brief(str(name))  # one line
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
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return load_dataclass(tp, value, source, key)
    if origin is tuple:
        items = get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise SchemaError(source, key, f"expected a list, got {_describe(value)}")
        if len(items) == 2 and items[1] is Ellipsis:
            n = meta.get("length")
            if n is not None and len(value) != n:
                raise SchemaError(source, key, f"expected a list of {n} values, got {len(value)}")
            return tuple(_convert(items[0], v, source, f"{key}[{i}]", meta) for i, v in enumerate(value))
        if len(value) != len(items):
            raise SchemaError(source, key, f"expected a list of {len(items)} values, got {len(value)}")
        return tuple(_convert(a, v, source, f"{key}[{i}]", meta) for i, (a, v) in enumerate(zip(items, value)))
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
    if not _in_range(value, meta):
        raise SchemaError(source, key, f"expected a number{_range_text(meta)}, got {brief(value)}")


def _in_range(value: float, meta: typing.Mapping[str, Any]) -> bool:
    """Within the field's range (False for NaN); True without one."""
    rng = meta.get("range")
    if rng is None:
        return True
    above = rng[0] < value if meta.get("open_low") else rng[0] <= value
    return above and value <= rng[1]


def _range_text(meta: typing.Mapping[str, Any]) -> str:
    rng = meta.get("range")
    if rng is None:
        return ""
    return f" in {'(' if meta.get('open_low') else '['}{rng[0]:g}, {rng[1]:g}]"


def _describe(value: Any) -> str:
    if value is None:
        return "null"
    return f"{type(value).__name__} {brief(value)}"


def _join(prefix: str, name: str) -> str:
    return f"{prefix}.{name}" if prefix else name


# Field-name suffix -> unit (quadcal names carry their units); longest suffix first.
UNIT_SUFFIXES: tuple[tuple[str, str], ...] = (
    ("_nm_s_per_rad", "N·m·s/rad"), ("_rad_per_nms", "rad/(N·m·s)"), ("_nm_per_rad", "N·m/rad"),
    ("_n_s_per_m", "N·s/m"), ("_n_per_m", "N/m"), ("_rad_s", "rad/s"), ("_kgm2", "kg·m²"), ("_nms", "N·m·s"),
    ("_m_s", "m/s"), ("_nm", "N·m"), ("_rpm", "rpm"), ("_rad", "rad"), ("_kg", "kg"), ("_ms", "ms"), ("_mm", "mm"),
    ("_deg", "deg"), ("_hz", "Hz"), ("_m", "m"), ("_s", "s"), ("_n", "N"),
)
JSON_SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"


def unit_of(name: str) -> str | None:
    """The unit a field name states by its suffix (`torque_nm` -> N·m), or None."""
    return next((unit for suffix, unit in UNIT_SUFFIXES if name.endswith(suffix)), None)


def json_schema(cls: type) -> dict[str, Any]:
    """A JSON Schema (draft 2020-12) of the dataclass `cls` as load_dataclass reads it: nested dataclasses
    in $defs, unknown keys refused, keys without a default required."""
    defs: dict[str, Any] = {}
    top = _object_schema(cls, defs)
    return {"$schema": JSON_SCHEMA_DIALECT, **top, "$defs": {k: v for k, v in defs.items() if k != cls.__name__}}


def _object_schema(cls: type, defs: dict[str, Any]) -> dict[str, Any]:
    hints = get_type_hints(cls)
    properties: dict[str, Any] = {}
    required = []
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        prop = _value_schema(hints[f.name], f.metadata, defs)
        notes = [text for text in (unit_of(f.name), _range_note(f.metadata)) if text]
        if notes:
            prop["description"] = "; ".join(notes)
        if f.default is not dataclasses.MISSING:
            if not dataclasses.is_dataclass(f.default):  # a section's default is its fields' defaults
                prop["default"] = _json_value(f.default)
        elif f.default_factory is not dataclasses.MISSING:
            prop["default"] = _json_value(f.default_factory())
        else:
            required.append(f.name)
        properties[f.name] = prop
    out: dict[str, Any] = {"type": "object", "properties": properties, "additionalProperties": False}
    if required:
        out["required"] = required
    doc = (cls.__doc__ or "").strip()
    if doc and not doc.startswith(f"{cls.__name__}("):  # not dataclass's generated signature
        out["description"] = " ".join(doc.split())
    return out


def _value_schema(tp: Any, meta: typing.Mapping[str, Any], defs: dict[str, Any]) -> dict[str, Any]:
    origin = get_origin(tp)
    if origin in (Union, types.UnionType):
        args = [a for a in get_args(tp) if a is not type(None)]
        inner = _value_schema(args[0], meta, defs)
        return {"anyOf": [inner, {"type": "null"}]} if type(None) in get_args(tp) else inner
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        if tp.__name__ not in defs:
            defs[tp.__name__] = {}  # reserve the name first: a dataclass may refer to itself
            defs[tp.__name__] = _object_schema(tp, defs)
        return {"$ref": f"#/$defs/{tp.__name__}"}
    if origin is tuple:
        items = get_args(tp)
        if len(items) == 2 and items[1] is Ellipsis:
            out = {"type": "array", "items": _value_schema(items[0], meta, defs)}
            if meta.get("length") is not None:
                out.update(minItems=meta["length"], maxItems=meta["length"])
            return out
        return {"type": "array", "prefixItems": [_value_schema(a, meta, defs) for a in items], "items": False,
                "minItems": len(items), "maxItems": len(items)}
    if origin is dict:
        return {"type": "object", "additionalProperties": _value_schema(get_args(tp)[1], meta, defs)}
    if tp in (float, int):
        out = {"type": "number" if tp is float else "integer"}
        if meta.get("range") is not None:
            low = "exclusiveMinimum" if meta.get("open_low") else "minimum"
            out.update({low: meta["range"][0], "maximum": meta["range"][1]})
        return out
    if tp is bool:
        return {"type": "boolean"}
    if tp is str:
        return {"type": "string", "enum": list(meta["choices"])} if meta.get("choices") else {"type": "string"}
    if tp is Path:
        return {"type": "string", "description": "a file path"}
    raise TypeError(f"unsupported schema type {tp!r}")


def _range_note(meta: typing.Mapping[str, Any]) -> str | None:
    return _range_text(meta).strip() or None


def _json_value(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return _json_value(dataclasses.asdict(value))
    if isinstance(value, dict):
        return {str(k): _json_value(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_value(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    return value


def rng(lo: float, hi: float, **extra: Any) -> dict[str, Any]:
    """Field metadata for an inclusive numeric range."""
    return {"range": (lo, hi), **extra}


def param(default: Any, option: str | None = None, help: str = "", *, range: tuple[float, float] | None = None,
          open_low: bool = False, choices: tuple[str, ...] | None = None, unit: str | None = None,
          metavar: str | None = None, one_of: str | None = None) -> Any:
    """A Params field: its default and the metadata the CLI, `check_fields` and json_schema read.

    `option` is the command-line flag that sets it (None: not on the command line); a bool field's flag sets the
    opposite of its default (`wheels = param(True, "--no-wheels", ...)`). `range` bounds a number or each number
    of a tuple; `unit` defaults to what the field name's suffix states. Fields sharing a `one_of` group are
    alternatives: setting one on the command line clears the others' defaults."""
    meta: dict[str, Any] = {"help": help}
    for key, value in (("option", option), ("range", range), ("choices", choices), ("unit", unit),
                       ("metavar", metavar), ("one_of", one_of)):
        if value is not None:
            meta[key] = value
    if open_low:
        meta["open_low"] = True
    return dataclasses.field(default=default, metadata=meta)


def field_unit(f: dataclasses.Field[Any]) -> str | None:
    """A field's unit: its metadata's, else its name's suffix's."""
    return f.metadata.get("unit") or unit_of(f.name)


def option_name(f: dataclasses.Field[Any]) -> str:
    """How errors name a field: its command-line option, else the field name."""
    return str(f.metadata.get("option", f.name))


def check_fields(obj: Any) -> None:
    """Range and choice checks of a dataclass instance from its fields' metadata; None values are not checked.
    An InputError names the option: `--height: expected a number in [0.05, 3] m, got -1`."""
    hints = get_type_hints(type(obj))
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if value is None:
            continue
        many = isinstance(value, tuple)
        items = value if many else (value,)
        got = " ".join(_word(v) for v in items) or "none"
        if "range" in f.metadata and not all(_in_range(v, f.metadata) for v in items):
            whole = _base_type(hints[f.name]) is int
            what = ("each value" if many else "a whole number" if whole else "a number") + _range_text(f.metadata)
            unit = field_unit(f)
            raise InputError(f"{option_name(f)}: expected {what}{' ' + unit if unit else ''}, got {got}")
        choices = f.metadata.get("choices")
        if choices and not all(v in choices for v in items):
            raise InputError(f"{option_name(f)}: expected {'each one of' if many else 'one of'} "
                             f"{', '.join(choices)}, got {got}")


def _base_type(tp: Any) -> Any:
    """int for `int`, `int | None` and `tuple[int, ...]`; the type itself otherwise."""
    if get_origin(tp) in (Union, types.UnionType, tuple):
        args = [a for a in get_args(tp) if a is not type(None) and a is not Ellipsis]
        return _base_type(args[0]) if args else tp
    return tp


def _word(value: Any) -> str:
    return f"{value:g}" if isinstance(value, float) else brief(value)
