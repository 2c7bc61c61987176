"""`quadcal profile show | validate | diff | schema | urdf` on shipped and broken profiles; the JSON Schema
checked against the shipped files by a validator written here for the keywords it uses (and by the
`jsonschema` package, a test dependency)."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import jsonschema
import pytest

from quadcal import yaml_text
from quadcal.cli.main import main
from quadcal.profile_inspect import profile_json_schema
from quadcal.resources import data_root

SHIPPED = sorted((data_root() / "profiles").glob("*.yaml"))
A1_RW = data_root() / "profiles" / "a1_rw.yaml"


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    capsys.readouterr()
    with pytest.raises(SystemExit) as info:
        main(list(argv))
    out, err = capsys.readouterr()
    return int(info.value.code or 0), out, err


def test_show_names_the_file_that_set_each_key(capsys, write_yaml) -> None:
    code, out, _ = _run(capsys, "profile", "show", "a1_rw_3800", "--json")
    assert code == 0
    data = json.loads(out)
    assert [Path(p).name for p in data["chain"]] == ["a1.yaml", "a1_rw.yaml", "a1_rw_3800.yaml"]
    keys = {k["key"]: (k["value"], k["set_by"]) for k in data["keys"]}
    assert keys["name"] == ("a1_rw_3800", "a1_rw_3800.yaml")
    assert keys["wheels[1].speed_max_rpm"] == (3800.0, "a1_rw_3800.yaml")  # the child replaces the whole list
    assert keys["wheels[1].joint"] == ("pitch_wheel_joint", "a1_rw_3800.yaml")
    assert keys["mpc.k_phi_rad_per_nms"] == (-0.05, "a1_rw.yaml")
    assert keys["hardware.can_channel"] == ("can0", "a1_rw.yaml")
    assert keys["limits.hip_rad"] == ([-0.802851, 0.802851], "a1.yaml")
    assert keys["hardware.mit_kp_max"] == (500.0, "default")
    assert keys["gaits.narrow-trot.foot_lateral_m"] == (0.0, "default")
    write_yaml("child.yaml", f"""
        inherits: {A1_RW}
        name: child
        gaits:
          trot: {{period_s: 0.4}}
        provenance: {{command: calibrate-com}}
        """)
    grandchild = write_yaml("grandchild.yaml",
                            "inherits: child.yaml\nmass_properties: {com_offset_in_base_m: [0.01, 0, 0]}\n")
    code, out, _ = _run(capsys, "profile", "show", str(grandchild), "--json")
    keys = {k["key"]: (k["value"], k["set_by"]) for k in json.loads(out)["keys"]}
    assert keys["name"] == ("child", "child.yaml")  # a child without a name inherits it
    assert keys["gaits.trot.period_s"] == (0.4, "child.yaml") and keys["gaits.trot.duty"] == (0.5, "default")
    assert keys["mass_properties.com_offset_in_base_m"] == ([0.01, 0, 0], "grandchild.yaml")
    assert keys["provenance"] == (None, "default")  # provenance is not inherited
    code, out, _ = _run(capsys, "profile", "show", "a1")
    lines = out.splitlines()
    assert lines[1] == "chain: a1.yaml"
    assert lines[3].split() == ["name", "a1", "a1.yaml"]


def test_validate_shipped_profiles(capsys) -> None:
    code, out, err = _run(capsys, "profile", "validate", *map(str, SHIPPED))
    assert (code, err) == (0, "")
    assert out.splitlines() == [f"{p}: ok" for p in SHIPPED]


BROKEN = {
    "unknown_key": ("name: x\nlimits: {torque_nn: 3}\n", "limits.torque_nn: unknown key (did you mean 'torque_nm'?)"),
    "out_of_range": ("name: x\ncontrol: {friction_mu: 3}\n",
                     "control.friction_mu: expected a number in [0.05, 2], got 3"),
    "wheel_joint": (f"inherits: {A1_RW}\nname: x\nwheels:\n  - {{name: roll, joint: rol_wheel_joint, "
                    "axis_in_base: [1, 0, 0], spin_inertia_kgm2: 0.002}\n",
                    "wheels[0].joint: no joint 'rol_wheel_joint' in the robot model"),
    "cycle": ("inherits: broken_cycle.yaml\nname: x\n", "inherits: profile inherits from itself"),
    "simulation_key": ("name: x\nsimulation: {imu: {gyro_noise_std: 0.1}}\n",
                       "simulation.imu.gyro_noise_std: unknown key (did you mean 'gyro_noise_std_rad_s'?)"),
    "simulation_choice": ("name: x\nsimulation: {timing: {compute: fast}}\n",
                          "simulation.timing.compute: expected one of measured, fixed_ms, none, got 'fast'"),
    "simulation_range": ("name: x\nsimulation: {contact: {ground_friction_range: [0.6, 9]}}\n",
                         "simulation.contact.ground_friction_range[1]: expected a number in [0, 5], got 9"),
}


@pytest.mark.parametrize("case", sorted(BROKEN))
def test_validate_broken_profile_one_line_exit_2(capsys, write_yaml, case: str) -> None:
    text, message = BROKEN[case]
    path = write_yaml(f"broken_{case}.yaml", text)
    code, out, err = _run(capsys, "profile", "validate", "a1", str(path))
    assert code == 2 and out == f"{data_root() / 'profiles' / 'a1.yaml'}: ok\n"
    assert err.startswith(f"quadcal: error: {path}: ") and err.count("\n") == 1 and message in err, err


def test_validate_rejects_a_robot_mjcf_mujoco_cannot_build(capsys, write_yaml, tmp_path: Path) -> None:
    (tmp_path / "bad.xml").write_text((data_root() / "models" / "a1.xml").read_text().replace(
        '<motor name="FR_hip_motor" joint="FR_hip_joint"/>', '<motor name="FR_hip_motor" joint="FR_hip_jont"/>'))
    path = write_yaml("bad_model.yaml", "name: x\nmodel: {robot_mjcf: bad.xml}\n")
    code, _, err = _run(capsys, "profile", "validate", str(path))
    assert code == 2 and "MuJoCo rejected the model" in err and "FR_hip_jont" in err and err.count("\n") == 1


def test_diff_shows_what_a_calibration_changed(capsys, write_yaml) -> None:
    code, out, _ = _run(capsys, "profile", "diff", "a1_rw", "a1_rw_3800")
    assert code == 0
    assert out.splitlines()[2:] == ["~ wheels[0].speed_max_rpm: 1900.0 -> 3800.0",
                                    "~ wheels[1].speed_max_rpm: 1900.0 -> 3800.0"]
    calibrated = write_yaml("cal.yaml", f"""
        inherits: {A1_RW}
        name: a1_rw_calibrated
        mass_properties: {{com_offset_in_base_m: [0.012, -0.003, 0.0], inertia_kgm2: [0.1, 0.25, 0.3]}}
        provenance: {{command: calibrate-com}}
        """)
    code, out, _ = _run(capsys, "profile", "diff", str(A1_RW), str(calibrated), "--json")
    assert code == 0
    assert json.loads(out) == [
        {"key": "name", "change": "changed", "before": "a1_rw", "after": "a1_rw_calibrated"},
        {"key": "mass_properties.com_offset_in_base_m", "change": "changed", "before": [0.0, 0.0, 0.0],
         "after": [0.012, -0.003, 0.0]},
        {"key": "mass_properties.inertia_kgm2", "change": "changed", "before": None, "after": [0.1, 0.25, 0.3]},
        {"key": "provenance", "change": "removed", "before": None, "after": None},
        {"key": "provenance.command", "change": "added", "before": None, "after": "calibrate-com"},
    ]
    code, out, _ = _run(capsys, "profile", "diff", "a1", str(data_root() / "profiles" / "a1.yaml"))
    assert (code, out) == (0, "no differences\n")


def test_diff_of_a_broken_profile_is_exit_2(capsys, write_yaml) -> None:
    path = write_yaml("broken.yaml", BROKEN["out_of_range"][0])
    code, _, err = _run(capsys, "profile", "diff", "a1", str(path))
    assert code == 2 and "control.friction_mu" in err


# --- the JSON Schema ----------------------------------------------------------------------------------
ANNOTATIONS = {"$schema", "$defs", "title", "description", "default"}
TYPES = {"object": dict, "array": list, "string": str, "boolean": bool, "null": type(None)}


def _errors(schema: dict[str, Any], value: Any, root: dict[str, Any], where: str = "") -> list[str]:
    """Errors of `value` against `schema` for the draft 2020-12 keywords the profile schema uses (any other
    keyword fails the test, so this checker cannot silently ignore a constraint)."""
    unknown = set(schema) - ANNOTATIONS - {"$ref", "type", "properties", "additionalProperties", "required",
                                           "anyOf", "items", "prefixItems", "minItems", "maxItems", "minimum",
                                           "maximum", "enum"}
    assert not unknown, f"checker does not know {unknown}"
    if "$ref" in schema:
        assert schema["$ref"].startswith("#/$defs/")
        errors = _errors(root["$defs"][schema["$ref"][len("#/$defs/"):]], value, root, where)
        if errors:
            return errors
    if "anyOf" in schema and all(_errors(s, value, root, where) for s in schema["anyOf"]):
        return [f"{where}: matches none of anyOf"]
    kind = schema.get("type")
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    if kind == "number" and not number or kind == "integer" and not (number and float(value).is_integer()):
        return [f"{where}: not of type {kind}"]
    if kind in TYPES and not isinstance(value, TYPES[kind]):
        return [f"{where}: not of type {kind}"]
    errors = []
    if number and "minimum" in schema and value < schema["minimum"]:
        errors.append(f"{where}: below minimum")
    if number and "maximum" in schema and value > schema["maximum"]:
        errors.append(f"{where}: above maximum")
    if "enum" in schema and value not in schema["enum"]:
        errors.append(f"{where}: not in enum")
    if isinstance(value, dict):
        errors += [f"{where}.{k}: required" for k in schema.get("required", []) if k not in value]
        for k, v in value.items():
            sub = schema.get("properties", {}).get(k, schema.get("additionalProperties", True))
            errors += [f"{where}.{k}: not allowed"] if sub is False else (
                _errors(sub, v, root, f"{where}.{k}") if isinstance(sub, dict) else [])
    if isinstance(value, list):
        if len(value) < schema.get("minItems", 0) or len(value) > schema.get("maxItems", len(value)):
            errors.append(f"{where}: wrong length {len(value)}")
        prefix = schema.get("prefixItems", [])
        for i, v in enumerate(value):
            sub = prefix[i] if i < len(prefix) else schema.get("items", True)
            errors += [f"{where}[{i}]: not allowed"] if sub is False else (
                _errors(sub, v, root, f"{where}[{i}]") if isinstance(sub, dict) else [])
    return errors


def _document(path: Path) -> Any:
    return yaml_text.load(path.read_text(), str(path))


SCHEMA_BREAKERS = {  # a shipped file with one change -> the error path the schema must report
    "unknown_key": (lambda d: d["limits"].update(torque_nn=3.0), ".limits.torque_nn: not allowed"),
    "out_of_range": (lambda d: d["limits"].update(torque_nm=100.0), ".limits.torque_nm: above maximum"),
    "wrong_type": (lambda d: d["control"].update(control_dt_s="fast"), ".control.control_dt_s: not of type number"),
    "bool_for_number": (lambda d: d["control"].update(friction_mu=True), ".control.friction_mu: not of type number"),
    "wrong_length": (lambda d: d["gains"].update(stand_q_rad=[0.0, 0.9]), ".gains.stand_q_rad: wrong length 2"),
    "range_in_list": (lambda d: d["gains"].update(stand_q_rad=[0.0, 0.9, -4.0]),
                      ".gains.stand_q_rad[2]: below minimum"),
    "not_whole": (lambda d: d["hardware"].update(robot_port=80.5), ".hardware.robot_port: not of type integer"),
    "no_name": (lambda d: d.pop("name"), ": matches none of anyOf"),
}


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_schema_accepts_every_shipped_profile(path: Path) -> None:
    schema = profile_json_schema()
    assert _errors(schema, _document(path), schema) == []


@pytest.mark.parametrize("case", sorted(SCHEMA_BREAKERS))
def test_schema_rejects_what_the_loader_rejects(case: str) -> None:
    schema = profile_json_schema()
    document = _document(data_root() / "profiles" / "a1.yaml")
    change, error = SCHEMA_BREAKERS[case]
    change(document)
    assert _errors(schema, document, schema) == [error]


def test_schema_describes_units_ranges_and_choices(capsys, tmp_path: Path) -> None:
    code, out, _ = _run(capsys, "profile", "schema")
    assert code == 0
    schema = json.loads(out)
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    limits = schema["$defs"]["JointLimits"]["properties"]
    assert limits["torque_nm"] == {"type": "number", "minimum": 0.0, "maximum": 60.0,
                                   "description": "N·m; in [0, 60]", "default": 33.5}
    assert limits["hip_rad"]["prefixItems"][1] == {"type": "number", "minimum": -3.2, "maximum": 3.2}
    gains = schema["$defs"]["Gains"]["properties"]
    assert gains["joint_kd_nm_s_per_rad"]["description"] == "N·m·s/rad; in [0, 20]"
    wheel = schema["$defs"]["Wheel"]
    assert wheel["required"] == ["name", "joint", "axis_in_base", "spin_inertia_kgm2"]
    assert wheel["properties"]["name"]["enum"] == ["roll", "pitch"]
    assert wheel["properties"]["speed_max_rpm"]["description"] == "rpm; in [1, 6000]"
    assert "inherits" in schema["properties"] and schema["additionalProperties"] is False
    code, out, _ = _run(capsys, "profile", "schema", "--out", str(tmp_path / "profile.schema.json"))
    assert code == 0 and json.loads((tmp_path / "profile.schema.json").read_text()) == schema


def test_schema_with_the_jsonschema_package() -> None:
    schema = profile_json_schema()
    validator = jsonschema.Draft202012Validator(schema)
    jsonschema.Draft202012Validator.check_schema(schema)
    for path in SHIPPED:
        assert list(validator.iter_errors(_document(path))) == [], path
    for change, _ in SCHEMA_BREAKERS.values():
        document = _document(data_root() / "profiles" / "a1.yaml")
        change(document)
        assert len(list(validator.iter_errors(document))) == 1


def test_urdf_command(capsys, tmp_path: Path) -> None:
    code, out, _ = _run(capsys, "profile", "urdf", "a1_rw")
    assert code == 0
    root = ET.fromstring(out.split("\n", 1)[1])
    assert root.tag == "robot" and root.get("name") == "a1_rw"
    assert {"roll_wheel_joint", "pitch_wheel_joint", "FR_calf_joint"} <= {j.get("name") for j in root.iter("joint")}
    code, out, _ = _run(capsys, "profile", "urdf", "a1", "--belief", "--out", str(tmp_path / "a1.urdf"))
    assert (code, out) == (0, f"{tmp_path / 'a1.urdf'}: written\n")
    assert "roll_wheel_joint" not in (tmp_path / "a1.urdf").read_text()
