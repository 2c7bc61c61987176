"""Calibrated profiles: written next to a run, they inherit the input profile, override only what was
identified, carry string provenance, load with load_profile like any other, chain, and never touch the input."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import yaml

from quadcal.calibration.calibrated_profile import provenance, write_calibrated_profile
from quadcal.errors import InputError, ProfileError
from quadcal.profile import load_profile
from quadcal.resources import data_root


def _write(tmp_path: Path, source, mass_properties, command="calibrate-com"):
    path = tmp_path / f"{command}.yaml"
    prov = provenance(command, tmp_path, source, "mass_properties", "±0.3 mm", path)
    return write_calibrated_profile(path, source, mass_properties, prov)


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
    assert yaml.safe_load(written.path.read_text())["inherits"] == "a1_rw"  # shipped: by name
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
    prov = provenance("calibrate-com", tmp_path, source, "x", "y", path)
    with pytest.raises(InputError, match="refusing"):
        write_calibrated_profile(path, source, {"com_offset_in_base_m": [0.0, 0.0, 0.0]}, prov)


def test_a_folder_of_profiles_loads_after_it_moves(tmp_path):
    """A profile of one's own with models beside it, a calibrated child in a run folder next to it and a
    grandchild: every link is relative, so the whole tree loads from where it is moved to."""
    home = tmp_path / "lab"
    (home / "robot" / "models").mkdir(parents=True)
    shutil.copy(data_root() / "models" / "a1.xml", home / "robot" / "models" / "my_a1.xml")
    (home / "robot" / "mine.yaml").write_text("inherits: a1\nname: mine\nmodel:\n  robot_mjcf: models/my_a1.xml\n")
    run = home / "runs" / "r1"
    run.mkdir(parents=True)
    com = _write(run, load_profile(home / "robot" / "mine.yaml"), {"com_offset_in_base_m": [0.0, 0.002, 0.0]})
    both = _write(run, com, {"inertia_kgm2": [0.2, 0.4, 0.4]}, command="excite-inertia")
    texts = [p.read_text() for p in (com.path, both.path)]
    assert all(str(tmp_path) not in text for text in texts)
    assert yaml.safe_load(texts[0])["inherits"] == "../../robot/mine.yaml"
    assert yaml.safe_load(texts[1])["inherits"] == "calibrate-com.yaml"
    moved = Path(shutil.move(home, tmp_path / "laptop" / "lab"))
    p = load_profile(moved / "runs" / "r1" / "excite-inertia.yaml").profile
    assert p.model.robot_mjcf == (moved / "robot" / "models" / "my_a1.xml").resolve()
    assert p.mass_properties.com_offset_in_base_m == pytest.approx((0.0, 0.002, 0.0))
    assert p.mass_properties.inertia_kgm2 == pytest.approx((0.2, 0.4, 0.4))


def test_inherits_resolves_against_the_including_file_not_the_working_directory(tmp_path, monkeypatch):
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "child.yaml").write_text("inherits: base.yaml\nname: child\n")
    (tmp_path / "base.yaml").write_text("inherits: a1\nname: base_in_cwd\n")  # not the child's base
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ProfileError, match=r"a/child.yaml: inherits: profile file not found: a/base.yaml"):
        load_profile(Path("a") / "child.yaml")
    (tmp_path / "a" / "base.yaml").write_text("inherits: a1_rw\nname: base_beside\n")
    assert load_profile(Path("a") / "child.yaml").profile.has_wheels  # the one beside it (a1_rw), not ./base.yaml
