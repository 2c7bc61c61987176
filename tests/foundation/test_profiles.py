"""Robot profiles: the shipped ones load, `inherits` deep-merges, and every bad input ends in a ProfileError
whose one-line message names the file, the dotted key path and what was expected (also through the CLI)."""

from __future__ import annotations

import dataclasses

import math
import subprocess
import sys

import pytest

from quadcal.errors import InputError, ProfileError
from quadcal.profile import JointLimits, load_profile
from quadcal.resources import data_root

WHEELS_OK = """
wheels:
  - name: roll
    joint: roll_wheel_joint
    axis_in_base: [1.0, 0.0, 0.0]
    spin_inertia_kgm2: 1.89e-3
  - name: pitch
    joint: pitch_wheel_joint
    axis_in_base: [0.0, 1.0, 0.0]
    spin_inertia_kgm2: 5.28e-3
"""


# --- the shipped profiles ----------------------------------------------------------------------------
def test_shipped_profiles_load(a1_profile_file, a1_rw_profile_file):
    a1, rw = a1_profile_file.profile, a1_rw_profile_file.profile
    assert (a1.name, rw.name) == ("a1", "a1_rw")
    assert not a1.has_wheels and a1.wheels == ()
    assert rw.has_wheels and [w.name for w in rw.wheels] == ["roll", "pitch"]
    for p in (a1, rw):
        assert p.model.robot_mjcf.is_absolute() and p.model.robot_mjcf.is_file()
        assert p.model.scene_mjcf.is_file()
    assert rw.model.wheel_module_mjcf.is_file()
    assert rw.model.wheel_module_mjcf.name == "wheel_module.xml"
    # h = J * speed_max: 5.28e-3 kg m^2 * 1900 rpm * 2 pi / 60
    pitch = rw.wheels[1]
    assert pitch.momentum_max_nms == pytest.approx(5.28e-3 * 1900 * 2 * math.pi / 60, rel=1e-12)
    assert pitch.axis_in_base == (0.0, 1.0, 0.0)


def test_a1_rw_inherits_a1_sections(a1_profile_file, a1_rw_profile_file):
    a1, rw = a1_profile_file.profile, a1_rw_profile_file.profile
    assert rw.limits == a1.limits
    assert rw.limits.torque_nm == 33.5 and rw.limits.calf_rad == (-2.696534, -0.916298)
    assert rw.gains == a1.gains and rw.control == a1.control
    # a1_rw sets only its wheel drivers' feedback period in `simulation`; the rest is a1's, deep-merged
    assert rw.simulation == dataclasses.replace(
        a1.simulation, wheel_motors=dataclasses.replace(a1.simulation.wheel_motors, feedback_period_s=0.002))
    assert rw.model.robot_mjcf == a1.model.robot_mjcf
    assert rw.hardware.robot_host == a1.hardware.robot_host  # a1's key kept under a1_rw's own hardware keys
    assert rw.hardware.wheel_driver == "odrive"


def test_inherits_deep_merges_over_parent(write_yaml):
    path = write_yaml("child.yaml", """
        inherits: a1_rw
        name: child
        limits:
          torque_nm: 20.0
        """)
    p = load_profile(path).profile
    assert p.name == "child"
    assert p.limits.torque_nm == 20.0
    assert p.limits.velocity_rad_s == 21.0          # sibling key from the grandparent a1 survives
    assert p.limits.hip_rad == (-0.802851, 0.802851)
    assert [w.name for w in p.wheels] == ["roll", "pitch"]   # from a1_rw
    assert p.model.wheel_module_mjcf == (data_root() / "models/wheel_module.xml").resolve()


def test_exponent_without_a_dot_is_a_number(write_yaml):
    """PyYAML (YAML 1.1) reads 1e-5 as a string; a profile reads it as the number a technician means."""
    path = write_yaml("exp.yaml", """
        inherits: a1_rw
        name: exp
        mpc:
          r_wheel_torque: 1e-5
          q_wheel_momentum: 2E-1
        """)
    mpc = load_profile(path).profile.mpc
    assert mpc.r_wheel_torque == 1e-5 and mpc.q_wheel_momentum == 0.2


def test_inherits_relative_path(write_yaml):
    write_yaml("base.yaml", """
        name: base
        limits:
          torque_nm: 10.0
          velocity_rad_s: 5.0
        """)
    path = write_yaml("derived.yaml", """
        inherits: base.yaml
        name: derived
        limits:
          velocity_rad_s: 7.0
        """)
    p = load_profile(path).profile
    assert (p.name, p.limits.torque_nm, p.limits.velocity_rad_s) == ("derived", 10.0, 7.0)
    assert p.limits.position_margin_rad == JointLimits().position_margin_rad


# --- bad input: each class gives a ProfileError naming file, key and expectation ---------------------
BAD_PROFILES = {
    "unknown_key": ("""
        name: bad
        limits:
          torque_nn: 3.0
        """, ["limits.torque_nn", "unknown key", "did you mean 'torque_nm'"]),
    "wrong_type": ("""
        name: bad
        limits:
          torque_nm: lots
        """, ["limits.torque_nm", "expected a number", "lots"]),
    "bool_for_number": ("""
        name: bad
        control:
          control_dt_s: true
        """, ["control.control_dt_s", "expected a number"]),
    "out_of_range": ("""
        name: bad
        limits:
          torque_nm: 100
        """, ["limits.torque_nm", "[0, 60]", "100"]),
    "section_not_mapping": ("""
        name: bad
        gains: 5
        """, ["gains", "expected a mapping"]),
    "wrong_length": ("""
        name: bad
        gains:
          stand_q_rad: [0.0, 0.9]
        """, ["gains.stand_q_rad", "3 values"]),
    "bad_choice": ("""
        name: bad
        hardware:
          wheel_driver: odrve
        """, ["hardware.wheel_driver", "odrive", "did you mean"]),
    "missing_key_in_wheel": ("""
        inherits: a1_rw
        name: bad
        wheels:
          - name: roll
            joint: roll_wheel_joint
            axis_in_base: [1.0, 0.0, 0.0]
          - name: pitch
            joint: pitch_wheel_joint
            axis_in_base: [0.0, 1.0, 0.0]
            spin_inertia_kgm2: 5.28e-3
        """, ["wheels[0].spin_inertia_kgm2", "missing"]),
    "unknown_key_in_payload": ("""
        name: bad
        simulation:
          payloads:
            - mass_kg: 1.0
              pos_in_base: [0.0, 0.0, 0.0]
        """, ["simulation.payloads[0].pos_in_base", "did you mean 'pos_in_base_m'"]),
    "missing_name": ("""
        description: no name
        """, ["name", "missing"]),
    "model_not_found": ("""
        name: bad
        model:
          robot_mjcf: models/no_such_robot.xml
        """, ["model.robot_mjcf", "not found", "no_such_robot.xml"]),
    "non_unit_axis": ("""
        inherits: a1_rw
        name: bad
        wheels:
          - name: roll
            joint: roll_wheel_joint
            axis_in_base: [1.0, 1.0, 0.0]
            spin_inertia_kgm2: 1.89e-3
          - name: pitch
            joint: pitch_wheel_joint
            axis_in_base: [0.0, 1.0, 0.0]
            spin_inertia_kgm2: 5.28e-3
        """, ["wheels[0].axis_in_base", "unit vector"]),
    "wheels_without_module": ("name: bad\n" + WHEELS_OK, ["wheels", "wheel_module_mjcf"]),
}


@pytest.mark.parametrize("case", sorted(BAD_PROFILES))
def test_bad_profile_raises_profile_error_with_key_path(case, write_yaml):
    text, expected = BAD_PROFILES[case]
    path = write_yaml(f"{case}.yaml", text)
    with pytest.raises(ProfileError) as info:
        load_profile(path)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(str(path)), message
    for fragment in expected:
        assert fragment in message, f"{fragment!r} not in {message!r}"


def test_malformed_yaml_names_the_line(write_yaml):
    path = write_yaml("broken.yaml", """
        name: broken
        limits:
          torque_nm: 30.0
          hip_rad: [-0.8, 0.8
          thigh_rad: [-1.0, 4.0]
        """)
    with pytest.raises(ProfileError) as info:
        load_profile(path)
    message = str(info.value)
    assert message.startswith(str(path))
    assert "YAML" in message and "line 5" in message, message


def test_inherits_cycle(write_yaml):
    write_yaml("ping.yaml", "inherits: pong.yaml\nname: ping\n")
    pong = write_yaml("pong.yaml", "inherits: ping.yaml\nname: pong\n")
    with pytest.raises(ProfileError) as info:
        load_profile(pong)
    message = str(info.value)
    assert "inherits" in message and ("ping.yaml" in message or "pong.yaml" in message), message


def test_self_inherit(write_yaml):
    path = write_yaml("me.yaml", "inherits: me.yaml\nname: me\n")
    with pytest.raises(ProfileError, match="inherits"):
        load_profile(path)


def test_unknown_profile_name_lists_known():
    with pytest.raises(ProfileError) as info:
        load_profile("no_such_profile_xyz")
    assert "a1_rw" in str(info.value)


def test_profile_errors_are_input_errors():
    assert issubclass(ProfileError, InputError) and ProfileError.exit_code == 2


# --- through the CLI: exit 2, one line on stderr, no traceback ---------------------------------------
@pytest.mark.parametrize("case", ["unknown_key", "out_of_range", "model_not_found", "missing_key_in_wheel"])
def test_cli_bad_profile_one_line_exit_2(case, write_yaml, tmp_path):
    text, expected = BAD_PROFILES[case]
    path = write_yaml(f"{case}.yaml", text)
    proc = subprocess.run([sys.executable, "-m", "quadcal", "drop-test", "--profile", str(path),
                           "--out", str(tmp_path / "out")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert str(path) in lines[0] and expected[0] in lines[0]


def test_cli_malformed_yaml_one_line_exit_2(write_yaml, tmp_path):
    path = write_yaml("broken.yaml", "name: x\nlimits: {torque_nm: [1, 2\n")
    proc = subprocess.run([sys.executable, "-m", "quadcal", "drop-test", "--profile", str(path),
                           "--out", str(tmp_path / "out")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "line" in lines[0] and str(path) in lines[0], proc.stderr
