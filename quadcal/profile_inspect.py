"""Looking at profiles without running anything: the resolved values with the file that set each key,
a diff of two profiles by dotted key, and the profile's JSON Schema for editors.

Keys are dotted paths into the resolved profile (`limits.torque_nm`); list items of mappings get an index
(`wheels[0].name`); other lists are one value (`limits.hip_rad`). A key is set by the last file of the
inheritance chain that names it, or by the whole list it belongs to; keys no file names are `default`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from quadcal.errors import ProfileError
from quadcal.profile import Profile, inheritance_chain, load_profile
from quadcal.schema import json_schema

DEFAULT = "default"
Key = tuple[str | int, ...]  # mapping keys and list indices


@dataclass(frozen=True)
class ResolvedKey:
    key: str
    value: Any
    set_by: str  # a file of the chain, or DEFAULT


@dataclass(frozen=True)
class ResolvedProfile:
    path: Path
    chain: list[Path]  # root first, ending with path
    keys: list[ResolvedKey]


@dataclass(frozen=True)
class Change:
    key: str
    kind: str  # "added", "removed" or "changed" (from the first profile to the second)
    before: Any
    after: Any


def validate_profile(ref: str | Path) -> Path:
    """Load and validate a profile as a run does, then build its MuJoCo model (robot, wheel module, scene)
    and check that every wheel names a joint of it; ProfileError (exit 2) on the first problem."""
    import mujoco

    from quadcal.model.builder import load_mujoco

    loaded = load_profile(ref)
    model = load_mujoco(loaded.profile)
    for i, wheel in enumerate(loaded.profile.wheels):
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, wheel.joint) < 0:
            raise ProfileError(f"{loaded.path}: wheels[{i}].joint: no joint '{wheel.joint}' in the robot model "
                               f"({loaded.profile.model.wheel_module_mjcf})")
    return loaded.path


def show_profile(ref: str | Path) -> ResolvedProfile:
    """The validated, resolved profile, every key with the file of the chain that set it."""
    loaded = load_profile(ref)
    chain = inheritance_chain(ref)
    keys = []
    for parts, value in _leaves(loaded.resolved_dict(), ()):
        keys.append(ResolvedKey(_dotted(parts), value, _set_by(chain, parts)))
    return ResolvedProfile(path=loaded.path, chain=[p for p, _ in chain], keys=keys)


def diff_profiles(a: str | Path, b: str | Path) -> list[Change]:
    """Keys added, removed or changed from profile a to profile b (both validated and resolved)."""
    before = {_dotted(k): v for k, v in _leaves(load_profile(a).resolved_dict(), ())}
    after = {_dotted(k): v for k, v in _leaves(load_profile(b).resolved_dict(), ())}
    changes = []
    for key in dict.fromkeys([*before, *after]):
        if key not in after:
            changes.append(Change(key, "removed", before[key], None))
        elif key not in before:
            changes.append(Change(key, "added", None, after[key]))
        elif json.dumps(before[key]) != json.dumps(after[key]):
            changes.append(Change(key, "changed", before[key], after[key]))
    return changes


def profile_json_schema() -> dict[str, Any]:
    """JSON Schema (draft 2020-12) of a profile file: the Profile schema plus `inherits`; a file that
    inherits may leave out `name` (it inherits that too)."""
    schema = json_schema(Profile)
    schema.pop("required", None)
    properties = {"inherits": {"type": "string", "description": "a profile name or a path relative to this file"},
                  **schema.pop("properties")}
    return {"$schema": schema.pop("$schema"), "title": "quadcal robot profile", **schema, "properties": properties,
            "anyOf": [{"required": ["name"]}, {"required": ["inherits"]}]}


def _leaves(value: Any, parts: Key) -> list[tuple[Key, Any]]:
    if isinstance(value, dict) and value:
        return [leaf for k, v in value.items() for leaf in _leaves(v, parts + (k,))]
    if isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
        return [leaf for i, v in enumerate(value) for leaf in _leaves(v, parts + (i,))]
    return [(parts, value)]


def _dotted(parts: Key) -> str:
    text = ""
    for part in parts:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else part)
    return text


def _set_by(chain: list[tuple[Path, dict[str, Any]]], parts: Key) -> str:
    """The last file whose own mapping reaches this key (or a list or value that contains it)."""
    for i, (path, data) in reversed(list(enumerate(chain))):
        if parts[0] == "provenance" and i != len(chain) - 1:
            break  # provenance is never inherited
        node: Any = data
        for part in parts:
            if isinstance(part, int) or not isinstance(node, dict):
                return path.name
            if part not in node:
                break
            node = node[part]
        else:
            return path.name
    return DEFAULT
