"""Calibrated profiles: written next to a run, they inherit the input profile, override only what was
identified, carry string provenance, load with load_profile like any other, chain, and never touch the input."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import yaml

from quadcal.calibration.calibrated_profile import provenance, write_calibrated_profile
from quadcal.errors import InputError
from quadcal.profile import load_profile
from quadcal.resources import data_root


def _write(tmp_path: Path, source, mass_properties, command="calibrate-com"):
    prov = provenance(command, tmp_path, source, "mass_properties", "±0.3 mm")
    return write_calibrated_profile(tmp_path / f"{command}.yaml", source, mass_properties, prov)


def test_round_trip_through_the_loader(tmp_path, a1_rw_profile_file):
    source = a1_rw_profile_file
    before = source.path.read_text()
    written = _write(tmp_path, source, {"com_offset_in_base_m": [0.0012, -0.0034, 0.002]})
    again = load_profile(written.path)
    p = again.profile
    assert p.mass_properties.com_offset_in_base_m == pytest.approx((0.0012, -0.0034, 0.002))
    assert p.mass_properties.inertia_kgm2 is None
    assert p.name == "a1_rw_calibrated"
    assert p.wheels == source.profile.wheels and p.model == source.profile.model and p.gains == source.profile.gains
    assert all(isinstance(k, str) and isinstance(v, str) for k, v in p.provenance.items())
    assert {"command", "command_line", "run_folder", "date_utc", "uncertainty"} <= set(p.provenance)
    assert Path(yaml.safe_load(written.path.read_text())["inherits"]).is_absolute()
    assert source.path.read_text() == before


def test_chained_calibrations_keep_the_earlier_one(tmp_path, a1_rw_profile_file):
    com = _write(tmp_path, a1_rw_profile_file, {"com_offset_in_base_m": [0.001, 0.002, -0.003]})
    both = _write(tmp_path, com, {"inertia_kgm2": [0.23, 0.47, 0.44]}, command="excite-inertia")
    p = load_profile(both.path).profile
    assert p.mass_properties.com_offset_in_base_m == pytest.approx((0.001, 0.002, -0.003))
    assert p.mass_properties.inertia_kgm2 == pytest.approx((0.23, 0.47, 0.44))
    assert p.provenance["command"] == "excite-inertia"


def test_relative_model_paths_of_a_profile_elsewhere_still_resolve(tmp_path):
    """A profile with its own models beside it: the calibrated copy, in another folder, pins them."""
    home = tmp_path / "robot"
    (home / "models").mkdir(parents=True)
    for name in ("a1.xml", "scene_flat.xml"):
        shutil.copy(data_root() / "models" / name, home / "models" / f"my_{name}")
    (home / "mine.yaml").write_text("name: mine\nmodel:\n  robot_mjcf: models/my_a1.xml\n"
                                    "  scene_mjcf: models/my_scene_flat.xml\n")
    source = load_profile(home / "mine.yaml")
    run = tmp_path / "run"
    run.mkdir()
    written = _write(run, source, {"com_offset_in_base_m": [0.0, 0.001, 0.0]})
    assert load_profile(written.path).profile.model == source.profile.model


def test_never_overwrites_the_input(tmp_path, write_yaml):
    path = write_yaml("p.yaml", "inherits: a1\nname: p\n")
    source = load_profile(path)
    prov = provenance("calibrate-com", tmp_path, source, "x", "y")
    with pytest.raises(InputError, match="refusing"):
        write_calibrated_profile(path, source, {"com_offset_in_base_m": [0.0, 0.0, 0.0]}, prov)
