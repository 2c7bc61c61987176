"""Calibrated profiles: a new YAML file that `inherits:` the input profile and overrides what was identified.

    inherits: a1_rw                         # the input profile, never modified: a shipped one by its name,
                                            # any other by its path relative to this file
    name: <input>_calibrated
    mass_properties: {com_offset_in_base_m: [...], inertia_kgm2: [...]}   # only the identified keys
    sensors: {foot_force: {scale_raw_per_n: [...], offset_raw: [...], valid_max_n: [...]}}   # calibrate-feet
    simulation: {imu: {...}, encoders: {...}, joint_actuators: {...}}   # identify-sensors, identify-actuators
    provenance: {command, command_line, run_folder, date_utc, input_profile, identified, uncertainty, earlier}

Calibrations compose: calibrate-feet, then calibrate-com from its profile (the centre of pressure in newtons from
the calibrated pads), then excite-inertia from that one (about the calibrated CoM); each file inherits the last
and overrides only its own keys, so the last one carries all three. A child's provenance replaces its parent's;
`earlier` keeps the chain readable in the last file ("calibrate-feet 2026-… ← …", newest first).

The file names no absolute path of the machine (run_folder too is relative to it), so a folder holding the
run, or the input profile and its calibrated child, loads after it is moved or copied to another computer.
Profiles resolve relative model paths against the profile file that is loaded (the child), not the one that
named them; where the input's model files would not resolve the same way from the new file's folder, the new
file pins them by their path relative to it. The file is read back with `load_profile` before it is returned.
"""

from __future__ import annotations

import os
import shlex
import sys
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import yaml

from quadcal.errors import InputError, ProfileError
from quadcal.profile import ProfileFile, load_profile, shipped_profile_name


CALIBRATED = "_calibrated"  # a calibrated profile's name is its input's with this once


def provenance(command: str, run_folder: Path, source: ProfileFile, identified: str, uncertainty: str,
               profile_path: Path) -> dict[str, str]:
    """The provenance strings of the calibrated profile to be written at `profile_path` (the same keys for every
    command, so a child overrides all); run_folder and input_profile are named relative to that file."""
    return {"command": command, "command_line": shlex.join(["quadcal"] + sys.argv[1:]),
            "run_folder": _relative_to_file(run_folder, profile_path),
            "date_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "input_profile": inherits_ref(source.path, profile_path), "identified": identified,
            "uncertainty": uncertainty, "earlier": earlier_calibrations(source.profile.provenance or {})}


def earlier_calibrations(parent: dict[str, str]) -> str:
    """The calibrations a profile already carries, newest first ("" for an uncalibrated one)."""
    if "command" not in parent:
        return ""
    own = f"{parent['command']} {parent.get('date_utc', '?')} ({parent.get('identified', '?')})"
    return " ← ".join(x for x in (own, parent.get("earlier", "")) if x)


def inherits_ref(source_path: Path, profile_path: Path) -> str:
    """What a profile at `profile_path` writes to inherit the one at `source_path`: a shipped profile's name,
    else the path relative to the new file's folder (which the loader resolves `inherits:` against)."""
    return shipped_profile_name(source_path) or _relative_to_file(source_path, profile_path)


def write_calibrated_profile(path: Path, source: ProfileFile, mass_properties: dict[str, list[float]],
                             provenance_strings: dict[str, str],
                             foot_force: dict[str, list[float]] | None = None,
                             simulation: dict[str, dict[str, float | list[float]]] | None = None) -> ProfileFile:
    """Write the calibrated profile to `path` (refusing to overwrite the input) and load it back: the identified
    mass_properties keys, sensors.foot_force's keys and simulation's sub-section keys when given."""
    path = Path(path)
    if path.exists() and path.resolve() == source.path.resolve():
        raise InputError(f"--write-profile {path}: refusing to overwrite the input profile")
    doc: dict[str, Any] = {
        "inherits": inherits_ref(source.path, path),
        "name": name if (name := source.profile.name).endswith(CALIBRATED) else name + CALIBRATED,
        "description": f"{source.profile.name} with "
                       f"{'foot sensors' if foot_force else 'a fitted simulator' if simulation else 'mass properties'} "
                       f"from quadcal {provenance_strings['command']}",
    }
    if mass_properties:
        doc["mass_properties"] = {k: _rounded(v) for k, v in mass_properties.items()}
    if foot_force:
        doc["sensors"] = {"foot_force": {k: _rounded(v) for k, v in foot_force.items()}}
    if simulation:
        doc["simulation"] = {section: {k: _rounded(v) if isinstance(v, list) else _rounded([v])[0]
                                       for k, v in keys.items()}
                             for section, keys in simulation.items()}
    doc["provenance"] = dict(provenance_strings)
    _dump(path, doc, provenance_strings)
    try:
        written: ProfileFile | None = load_profile(path)
    except ProfileError:  # the input's relative model paths do not resolve from here
        written = None
    if written is None or written.profile.model != source.profile.model:
        m = source.profile.model
        doc["model"] = {"robot_mjcf": _relative_to_file(m.robot_mjcf, path),
                        "scene_mjcf": _relative_to_file(m.scene_mjcf, path)}
        if m.wheel_module_mjcf is not None:
            doc["model"]["wheel_module_mjcf"] = _relative_to_file(m.wheel_module_mjcf, path)
        _dump(path, doc, provenance_strings)
        written = load_profile(path)
    return written


def _rounded(values: list[float]) -> list[float]:
    """Nine significant digits: exact enough for any calibration, short enough to read."""
    return [float(f"{x:.9g}") for x in values]


def _relative_to_file(target: Path, file: Path) -> str:
    """`target` as a path relative to the folder of `file` (both resolved, so the link is exact)."""
    return os.path.relpath(Path(target).resolve(), Path(file).resolve().parent)


def _dump(path: Path, doc: dict[str, Any], prov: dict[str, str]) -> None:
    header = (f"# Calibrated profile written by `{prov['command_line']}` on {prov['date_utc']}.\n"
              f"# It inherits the input profile, which is unchanged; only the keys below override it.\n")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(header + yaml.safe_dump(doc, sort_keys=False, allow_unicode=True))
