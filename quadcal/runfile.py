"""Run files: one saved invocation per YAML file, turned into the argument list of its click command.

    command: drop-test          # a quadcal experiment command
    profile: a1_rw              # optional: a profile name, or a YAML path relative to this file
    backend: mujoco             # optional
    params:                     # option names with underscores: no_wheels: true -> --no-wheels
      height: 0.5               #                                speed: [0.3, 0, 0] -> --speed 0.3 0 0
    sweep: {...}                # optional, read by `quadcal sweep` (quadcal.sweep)

The command's own click parser checks the values, so a run file and the equivalent command line
produce the same parameter objects. Errors name the file and the key.
"""

from __future__ import annotations

import difflib
import hashlib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import click

from quadcal import yaml_text
from quadcal.errors import InputError, brief
from quadcal.experiments.registry import EXPERIMENTS, ExperimentEntry
from quadcal.record.metadata import metadata_section

TOP_KEYS = ("command", "description", "profile", "backend", "params", "sweep")
# Options a run file may not set in `params`: where they belong instead.
RESERVED = {"profile": "the top-level 'profile' key", "backend": "the top-level 'backend' key",
            "out": "quadcal run --out", "overwrite": "quadcal run --overwrite", "json": "quadcal run --json"}
CLICK_MESSAGE_CHARS = 200
# click Context.meta key under which `quadcal run` leaves the LogExtras for the runner.
LOG_EXTRAS_KEY = "quadcal.log_extras"


@dataclass(frozen=True)
class RunFile:
    """A parsed run file; `overrides` are the `--set` assignments applied on top of `params`."""

    path: Path
    text: str
    command: str
    profile: str | None = None
    backend: str | None = None
    params: dict[str, Any] = field(default_factory=dict)
    sweep: dict[str, Any] | None = None
    overrides: tuple[str, ...] = ()

    @property
    def sha256(self) -> str:
        return hashlib.sha256(self.text.encode()).hexdigest()


@dataclass(frozen=True)
class LogExtras:
    """Metadata sections (name -> {key: JSON text}) and attachments (name, data, media type) for a run's log."""

    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: tuple[tuple[str, bytes, str], ...] = ()


def load_runfile(path: Path) -> RunFile:
    """Read and check the structure of a run file (not yet its parameters: see command_args)."""
    path = Path(path)
    text = yaml_text.read_file(path, "run file")
    data = yaml_text.load(text, str(path))
    if not isinstance(data, dict):
        raise InputError(f"{path}: expected a mapping with a 'command' key, got {type(data).__name__}")
    for key in data:
        if key not in TOP_KEYS:
            shown = str(key)[:60] if str(key).isprintable() else brief(key)  # a key with a newline stays one line
            raise InputError(f"{path}: {shown}: unknown key{did_you_mean(str(key)[:60], TOP_KEYS)}")
    if not isinstance(data.get("command"), str):
        raise InputError(f"{path}: command: required, the name of a quadcal command (e.g. drop-test)")
    for key in ("profile", "backend", "description"):
        if data.get(key) is not None and not isinstance(data[key], str):
            raise InputError(f"{path}: {key}: expected a string, got {brief(data[key])}")
    for key in ("params", "sweep"):
        if data.get(key) is not None and not isinstance(data[key], dict):
            raise InputError(f"{path}: {key}: expected a mapping, got {brief(data[key])}")
    return RunFile(path=path, text=text, command=data["command"], profile=_profile_ref(path, data.get("profile")),
                   backend=data.get("backend"), params=dict(data.get("params") or {}), sweep=data.get("sweep"))


def _profile_ref(path: Path, ref: str | None) -> str | None:
    """A profile path in a run file is relative to the file; a bare name stays a name."""
    if ref is None or not ref.endswith((".yaml", ".yml")) or Path(ref).is_absolute():
        return ref
    return str(path.parent / ref)


def with_overrides(runfile: RunFile, assignments: tuple[str, ...]) -> RunFile:
    """Apply `--set KEY=VALUE` assignments (VALUE is YAML: 0.3, true, [0.3, 0, 0]); KEY may be profile or backend."""
    params, top = dict(runfile.params), {}
    for assignment in assignments:
        key, sep, text = assignment.partition("=")
        key = key.strip().removeprefix("params.")
        if not sep or not key:
            raise InputError(f"--set {assignment}: expected KEY=VALUE")
        value = yaml_text.load(text, f"--set {assignment}")
        if key in ("profile", "backend"):
            top[key] = None if value is None else str(value)
        else:
            params[key] = value
    return replace(runfile, params=params, overrides=runfile.overrides + tuple(assignments),
                   profile=top.get("profile", runfile.profile), backend=top.get("backend", runfile.backend))


def experiment_of(runfile: RunFile) -> ExperimentEntry:
    """The registered experiment the run file's `command` names (tools such as `profile` are not runs)."""
    entry = EXPERIMENTS.get(runfile.command)
    if entry is None:
        raise InputError(f"{runfile.path}: command: unknown command '{runfile.command}'"
                         f"{did_you_mean(runfile.command, list(EXPERIMENTS))}")
    return entry


def command_args(runfile: RunFile, command: click.Command) -> list[str]:
    """The argument list for `command` (without its name); unknown keys get a "did you mean"."""
    options = _options_by_key(command)
    defaults = click.Context(command, info_name=runfile.command)  # for Option.get_default only; never invoked
    argv: list[str] = []
    for top in ("profile", "backend"):
        value = getattr(runfile, top)
        if value is not None:
            argv += [f"--{top}", value]
    for key, value in runfile.params.items():
        where = f"{runfile.path}: params.{key}"
        if key in RESERVED:
            raise InputError(f"{where}: not a parameter; set it with {RESERVED[key]}")
        option, negated = options.get(key, (None, False))
        if option is None:
            known = [k for k in options if k not in RESERVED]
            dests = {o.name: k for k, (o, _) in options.items() if o.name and k not in RESERVED}
            guess = difflib.get_close_matches(key, known + list(dests), n=1)
            hint = f" (did you mean '{dests.get(guess[0], guess[0])}'?)" if guess else f" (known: {', '.join(known)})"
            raise InputError(f"{where}: unknown parameter of '{runfile.command}'{hint}")
        argv += _option_args(option, value, where, negated, defaults)
    return argv


def check_args(runfile: RunFile, command: click.Command, argv: list[str],
               parent: click.Context | None = None) -> click.Context:
    """Parse `argv` with the command's own parser (types, choices, counts) without running it."""
    try:
        return command.make_context(runfile.command, list(argv), parent=parent)
    except click.ClickException as exc:  # click's message quotes the value: cut it, however large the value
        message = exc.format_message()
        message = message if len(message) <= CLICK_MESSAGE_CHARS else message[:CLICK_MESSAGE_CHARS - 3] + "..."
        raise InputError(f"{runfile.path}: {_error_key(exc)}{message}") from None


def log_extras(runfile: RunFile, argv: list[str]) -> LogExtras:
    """The "runfile" metadata section (path, sha256, text, overrides, argv) and the file as an attachment."""
    section = {"path": str(runfile.path), "sha256": runfile.sha256, "text": runfile.text,
               "overrides": list(runfile.overrides), "argv": [runfile.command, *argv]}
    return LogExtras(metadata={"runfile": metadata_section(section)},
                     attachments=((runfile.path.name, runfile.text.encode(), "application/yaml"),))


def _options_by_key(command: click.Command) -> dict[str, tuple[click.Option, bool]]:
    """Run-file keys (long option names with underscores) -> (option, whether the key is its --no-x name)."""
    out: dict[str, tuple[click.Option, bool]] = {}
    for param in command.params:
        if isinstance(param, click.Option):
            for opt, negated in [(o, False) for o in param.opts] + [(o, True) for o in param.secondary_opts]:
                if opt.startswith("--"):
                    out.setdefault(opt[2:].replace("-", "_"), (param, negated))
    return out


def _option_args(option: click.Option, value: Any, where: str, negated: bool, ctx: click.Context) -> list[str]:
    """One key's value as command-line words; `negated` when the key names the option's --no-x form.

    A flag without an --x/--no-x pair is only written when it is to be on; set to its default state (off,
    per `Option.get_default`) it adds no words, and only a flag that defaults to on cannot be switched off."""
    name = option.opts[0]
    if isinstance(value, dict):
        raise InputError(f"{where}: expected a value or a list, got a mapping")
    if value is None:
        return []
    if option.is_flag:
        if not isinstance(value, bool):
            raise InputError(f"{where}: {name} is a flag: expected true or false, got {brief(value)}")
        if value != negated:
            return [name]
        if option.secondary_opts:
            return [option.secondary_opts[0]]
        if option.get_default(ctx):
            raise InputError(f"{where}: {name} cannot be switched off")
        return []
    if option.multiple:
        items = value if isinstance(value, list) else [value]
        return [word for item in items for word in [name, *_words(item)]]
    return [name, *_words(value)]


def _words(value: Any) -> list[str]:
    items = value if isinstance(value, list) else [value]
    return [("true" if v else "false") if isinstance(v, bool) else str(v) for v in items]


def _error_key(exc: click.ClickException) -> str:
    """'params.KEY: ' for an error about one option, else ''."""
    param = getattr(exc, "param", None)
    if isinstance(param, click.Option) and param.opts[0].startswith("--"):
        key = param.opts[0][2:].replace("-", "_")
        return f"{key}: " if key in ("profile", "backend") else f"params.{key}: "
    return ""


def did_you_mean(word: str, choices: tuple[str, ...] | list[str]) -> str:
    guess = difflib.get_close_matches(word, list(choices), n=1)
    return f" (did you mean '{guess[0]}'?)" if guess else f" (expected one of: {', '.join(choices)})"
