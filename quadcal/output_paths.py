"""Where a command may write besides its run folder, and what it may never write over.

Profiles: a calibrated profile (`--write-profile`) never replaces a file of its input profile's `inherits:`
chain (the input and every parent: writing onto one would leave a cycle or a changed parent), and never an
existing file unless `--force`.

Run files and sweeps: the options that name a file to write (OUTPUT_KEYS) are confined to the run folder.
In a run file's `params` (and `--set`, which is how a sweep sets its points) such a value is a relative path
without `..`, taken inside the run folder; an absolute path or one that climbs out is refused. Only an
option on the command line names a path anywhere.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path, PurePath
from typing import Any

from quadcal.errors import InputError
from quadcal.profile import ProfileFile, inheritance_chain

OUTPUT_KEYS = ("video", "write_profile", "out_reference")  # run-file keys whose value is a file to write


def inherits_chain(profile_file: ProfileFile) -> list[Path]:
    """The profile's file and every file its `inherits:` names, nearest first, resolved."""
    return [path.resolve() for path, _ in reversed(inheritance_chain(profile_file.path))]


def check_profile_target(path: Path, source: ProfileFile, *, force: bool) -> None:
    """InputError unless a calibrated profile may be written to `path` (see the module's rules)."""
    path = Path(path)
    target = path.resolve()
    if target in inherits_chain(source):
        role = "the input profile" if target == source.path.resolve() else "a profile the input inherits"
        raise InputError(f"--write-profile {path}: refusing to overwrite {role}")
    if path.is_dir():
        raise InputError(f"--write-profile {path}: is a folder")
    if path.exists() and not force:
        raise InputError(f"--write-profile {path}: file exists; give --force to replace it")


def confined_outputs(params: Mapping[str, Any], where: str) -> dict[str, PurePath]:
    """The run file's output keys, each checked to be a relative path that stays inside the run folder."""
    out: dict[str, PurePath] = {}
    for key in OUTPUT_KEYS:
        value = params.get(key)
        if value is None:
            continue
        rel = PurePath(value) if isinstance(value, str) else None
        if rel is None or rel.is_absolute() or ".." in rel.parts or not rel.parts:
            raise InputError(f"{where}: params.{key}: expected a file name inside the run folder (a relative "
                             "path without '..'); a path elsewhere can only be given on the command line")
        out[key] = rel
    return out


def output_option(key: str) -> str:
    """The command-line option of an output key: write_profile -> --write-profile."""
    return "--" + key.replace("_", "-")
