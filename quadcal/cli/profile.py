"""`quadcal profile ...`: look at robot profiles without running anything."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import click


@click.group("profile")
def profile() -> None:
    """Robot profiles: show the resolved values, validate, diff two, export the JSON Schema or a URDF.

    PROFILE is a shipped profile's name (a1_rw) or a path to a YAML file."""


@profile.command("show")
@click.argument("ref", metavar="PROFILE")
@click.option("--json", "as_json", is_flag=True, help="Print as JSON: path, chain, and every key with its source.")
def show_cmd(ref: str, as_json: bool) -> None:
    """The resolved profile, its inheritance chain, and which file set each key (or `default`)."""
    from quadcal.profile_inspect import show_profile

    shown = show_profile(ref)
    if as_json:
        click.echo(json.dumps({"path": str(shown.path), "chain": [str(p) for p in shown.chain],
                               "keys": [{"key": k.key, "value": k.value, "set_by": k.set_by} for k in shown.keys]},
                              indent=2))
        return
    click.echo(f"profile: {shown.path}")
    click.echo("chain: " + " <- ".join(p.name for p in reversed(shown.chain)))
    click.echo(_table([("key", "value", "set by"), *((k.key, _text(k.value), k.set_by) for k in shown.keys)]))


@profile.command("validate")
@click.argument("refs", metavar="PROFILE...", nargs=-1, required=True)
def validate_cmd(refs: tuple[str, ...]) -> None:
    """Validate profiles as a run would (keys, types, ranges, files, the MuJoCo model, wheel joints):
    `PATH: ok` for each, or one error line and exit 2 at the first that fails."""
    from quadcal.profile_inspect import validate_profile

    for ref in refs:
        click.echo(f"{validate_profile(ref)}: ok")


@profile.command("diff")
@click.argument("a", metavar="PROFILE_A")
@click.argument("b", metavar="PROFILE_B")
@click.option("--json", "as_json", is_flag=True, help="Print the changes as JSON.")
def diff_cmd(a: str, b: str, as_json: bool) -> None:
    """What changes from PROFILE_A to PROFILE_B (both resolved): `+` added, `-` removed, `~` changed keys.
    Exit 0 whether or not they differ."""
    from quadcal.profile_inspect import diff_profiles

    changes = diff_profiles(a, b)
    if as_json:
        click.echo(json.dumps([{"key": c.key, "change": c.kind, "before": c.before, "after": c.after}
                               for c in changes], indent=2))
        return
    marks = {"added": "+", "removed": "-", "changed": "~"}
    for c in changes:
        value = {"added": _text(c.after), "removed": _text(c.before)}.get(
            c.kind, f"{_text(c.before)} -> {_text(c.after)}")
        click.echo(f"{marks[c.kind]} {c.key}: {value}")
    if not changes:
        click.echo("no differences")


@profile.command("schema")
@click.option("--out", "out_path", type=click.Path(path_type=Path, dir_okay=False), default=None,
              help="Write the schema to this file instead of printing it.")
def schema_cmd(out_path: Path | None) -> None:
    """The JSON Schema (draft 2020-12) of a profile file, with ranges, units and defaults, for editors."""
    from quadcal.profile_inspect import profile_json_schema

    text = json.dumps(profile_json_schema(), indent=2, ensure_ascii=False) + "\n"
    if out_path is None:
        click.echo(text, nl=False)
    else:
        out_path.write_text(text)
        click.echo(f"{out_path}: written")


@profile.command("urdf")
@click.argument("ref", metavar="PROFILE")
@click.option("--belief", is_flag=True,
              help="The controllers' model (mass_properties applied) instead of the simulated robot (payloads).")
@click.option("--out", "out_path", type=click.Path(path_type=Path, dir_okay=False), default=None,
              help="Write the URDF to this file instead of printing it.")
def urdf_cmd(ref: str, belief: bool, out_path: Path | None) -> None:
    """A URDF of the robot (wheel module included) from the same MJCF the runs use, e.g. for Foxglove."""
    from quadcal.model.urdf import robot_urdf
    from quadcal.profile import load_profile

    text = robot_urdf(load_profile(ref).profile, truth=not belief)
    if out_path is None:
        click.echo(text, nl=False)
    else:
        out_path.write_text(text)
        click.echo(f"{out_path}: written")


def _text(value: Any) -> str:
    return value if isinstance(value, str) else json.dumps(value)


def _table(rows: list[tuple[str, str, str]]) -> str:
    widths = [max(len(row[i]) for row in rows) for i in range(2)]
    return "\n".join(f"{row[0].ljust(widths[0])}  {row[1].ljust(widths[1])}  {row[2]}" for row in rows)
