"""Click options built from an experiment's Params fields (quadcal.schema.param), so that the option's name, type,
default, unit, range and help text are written once, on the field.

Every generated option defaults to "not given" (None, an empty tuple, or an unset flag) and shows the field's
default in --help; `params_from_options` then builds the Params from the options given, so a default is only ever
the field's own. A bool field's flag sets the opposite of its default (`--no-wheels` → wheels=False)."""

from __future__ import annotations

import dataclasses
import types
from collections.abc import Callable
from typing import Any, TypeVar, Union, cast, get_args, get_origin, get_type_hints

import click

from quadcal.schema import field_unit

T = TypeVar("T")
Decorator = Callable[[Callable[..., Any]], Callable[..., Any]]


def params_options(cls: type, *, skip: tuple[str, ...] = ()) -> Decorator:
    """The options of every field of `cls` that names one (metadata "option"), `skip`ped ones not: the class's own
    fields in their order, then those it shares with its dataclass bases (the push options)."""
    hints = get_type_hints(cls)
    shared = {f.name for base in cls.__mro__[1:] if dataclasses.is_dataclass(base) for f in dataclasses.fields(base)}
    fields = sorted((f for f in dataclasses.fields(cast(Any, cls)) if "option" in f.metadata and f.name not in skip),
                    key=lambda f: f.name in shared)
    options = [_option(f, hints[f.name]) for f in fields]

    def decorate(command: Callable[..., Any]) -> Callable[..., Any]:
        for option in reversed(options):
            command = option(command)
        return command
    return decorate


def params_from_options(cls: type[T], options: dict[str, Any], **fixed: Any) -> T:
    """`cls` built from the given options (as params_options passes them: by field name, a flag by its own) plus
    `fixed` fields;
    options not given leave the field's default, except that giving one of a `one_of` group clears the others."""
    values: dict[str, Any] = {}
    by_name = {f.name: f for f in dataclasses.fields(cast(Any, cls))}
    by_dest = {_dest(f): f for f in by_name.values() if "option" in f.metadata}
    for dest, value in options.items():
        f = by_dest[dest]
        name = f.name
        if isinstance(f.default, bool):
            if value:
                values[name] = not f.default
        elif isinstance(value, tuple):
            if value:
                values[name] = value
        elif value is not None:
            values[name] = value
    for name in list(values):
        group = by_name[name].metadata.get("one_of")
        if group is not None:
            for other in by_name.values():
                if other.metadata.get("one_of") == group and other.name not in values:
                    values[other.name] = None
    return cls(**values, **fixed)


def _option(f: dataclasses.Field[Any], tp: Any) -> Decorator:
    meta = f.metadata
    unit = field_unit(f)
    notes = [n for n in (unit, _range_note(meta)) if n]
    help_text = meta.get("help", "").rstrip(".") + (f" ({'; '.join(notes)})." if notes else ".")
    base, nargs, multiple = _shape(tp)
    if isinstance(f.default, bool):
        return click.option(meta["option"], _dest(f), is_flag=True, default=False, help=help_text)
    kind: Any = click.Choice(meta["choices"]) if meta.get("choices") else base
    shown = _shown_default(f.default)
    if shown is not None:  # in the help text: the option's own default is "not given"
        help_text += f"  [default: {shown}]"
    kwargs: dict[str, Any] = {"type": kind, "default": () if multiple else None, "multiple": multiple,
                              "help": help_text}
    if nargs > 1:
        kwargs["nargs"] = nargs
    if meta.get("metavar"):
        kwargs["metavar"] = meta["metavar"]
    return click.option(meta["option"], f.name, **kwargs)


def _dest(f: dataclasses.Field[Any]) -> str:
    """The name click passes an option's value by: the field's, but a flag's own (no_wheels sets wheels=False)."""
    if isinstance(f.default, bool):
        return str(f.metadata["option"]).lstrip("-").replace("-", "_")
    return f.name


def _shape(tp: Any) -> tuple[Any, int, bool]:
    """(element type, values per use, repeatable) of a field type: float; float | None; tuple[float, float];
    tuple[float, ...] (a repeatable option)."""
    if get_origin(tp) in (Union, types.UnionType):
        tp = next(a for a in get_args(tp) if a is not type(None))
    if get_origin(tp) is tuple:
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return args[0], 1, True
        return args[0], len(args), False
    return tp, 1, False


def _shown_default(default: Any) -> str | None:
    if default is None or default is dataclasses.MISSING:
        return None
    items = default if isinstance(default, tuple) else (default,)
    return ", ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in items)


def _range_note(meta: Any) -> str | None:
    rng = meta.get("range")
    if rng is None:
        return None
    return f"in {'(' if meta.get('open_low') else '['}{rng[0]:g}, {rng[1]:g}]"
