"""The Foxglove 3D channels of real runs, read back two ways: Foxglove's TypeScript MCAP reader (@mcap/core,
through tests/record/foxglove_check.mjs) and the Python mcap reader, against MuJoCo's own kinematics.

@mcap/core, fzstd and @xmldom/xmldom are installed with npm into .cache/node/ (gitignored) when missing; the
Node tests skip, naming the reason, only when npm cannot reach the registry.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import mujoco
import numpy as np
import pytest
from mcap.reader import make_reader

from quadcal.model.builder import load_mujoco
from quadcal.profile import load_profile
from quadcal.record.foxglove import TF_PERIOD_S, WORLD_FRAME
from quadcal.record.reader import read_log

REPO = Path(__file__).resolve().parents[2]
NODE_DIR = REPO / ".cache" / "node"
NODE_PACKAGES = ("@mcap/core@2", "fzstd@0.1", "@xmldom/xmldom@0.9")
CHECK_SCRIPT = Path(__file__).with_name("foxglove_check.mjs")
DURATION_S = 1.5
# /tf is composed from float64 angles in the loop, the check from the logged float32 ones: each of the 3 joints
# and the base attitude above a link is off by at most 2.5 rad * 2**-24 = 1.5e-7 rad, each over a lever under
# 0.5 m, so a link is off by under 4 * 1.5e-7 * 0.5 = 3e-7 m (and its rotation entries by under 6e-7).
TF_ATOL = 1e-6


def _run(tmp: Path, *args: str) -> tuple[Path, int, int]:
    """A run's folder and the wall clock (ns) just before and after it."""
    before_ns = time.time_ns()
    result = subprocess.run([sys.executable, "-m", "quadcal", *args, "--out", str(tmp)], capture_output=True,
                            text=True)
    assert result.returncode == 0, result.stderr
    return tmp, before_ns, time.time_ns()


@pytest.fixture(scope="module")
def sim_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int, int]:
    return _run(tmp_path_factory.mktemp("sim") / "run", "run-mpc", "--duration", str(DURATION_S))


@pytest.fixture(scope="module")
def dry_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int, int]:
    return _run(tmp_path_factory.mktemp("hw") / "run", "drop-test", "--no-wheels", "--profile", "a1", "--backend",
                "hardware", "--dry-run", "--height", "0.05")


@pytest.fixture(scope="module")
def node_modules() -> Path:
    modules = NODE_DIR / "node_modules"
    if all((modules / name.rsplit("@", 1)[0]).is_dir() for name in NODE_PACKAGES):
        return modules
    if shutil.which("node") is None or shutil.which("npm") is None:
        pytest.skip("node and npm are not installed")
    NODE_DIR.mkdir(parents=True, exist_ok=True)
    try:
        result = subprocess.run(["npm", "install", "--no-audit", "--no-fund", "--prefix", str(NODE_DIR),
                                 *NODE_PACKAGES], capture_output=True, text=True, timeout=120)
    except subprocess.TimeoutExpired:
        pytest.skip(f"npm did not install {', '.join(NODE_PACKAGES)} within 120 s (no registry reachable?)")
    if result.returncode != 0:
        pytest.skip(f"npm cannot install {', '.join(NODE_PACKAGES)}: {result.stderr.strip().splitlines()[-1:]}")
    return modules


def _foxglove_view(modules: Path, log: Path) -> dict:
    result = subprocess.run(["node", str(CHECK_SCRIPT), str(modules), str(log)], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout)


def _mjcf_joints() -> tuple[set[str], set[str]]:
    """The robot's bodies and moving joints as MuJoCo compiles the profile's MJCF (the root's free joint out)."""
    model = load_mujoco(load_profile("a1_rw").profile)
    bodies = {model.body(b).name for b in range(1, model.nbody) if model.body_weldid[b] != 0}
    joints = {model.joint(j).name for j in range(model.njnt) if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_FREE}
    return bodies, joints


def test_foxglove_reader_sees_the_urdf_every_link_and_the_scene(sim_run, node_modules):
    log, before_ns, after_ns = sim_run
    view = _foxglove_view(node_modules, log / "run.mcap")
    bodies, joints = _mjcf_joints()
    urdf = view["urdf"]
    assert urdf["errors"] == [] and urdf["robot"] == "a1_rw"
    assert set(urdf["links"]) == bodies
    assert joints <= set(urdf["joints"]) and len(urdf["joints"]) == len(bodies) - 1
    assert view["urdf_topic_matches_attachment"]
    assert view["topics"]["/robot_description"] == {"schema": "std_msgs/String", "count": 1}
    # a FrameTransform for every link but the root in every /tf message, and the root under world
    children = bodies - {"trunk"}
    for transforms in view["tf"]:
        assert {child for _, child, _ in transforms} >= children
        assert [WORLD_FRAME, "trunk"] in [[parent, child] for parent, child, _ in transforms]
    assert len(view["tf"]) == int(DURATION_S / TF_PERIOD_S) + 1  # t = 0, 0.02, ..., 1.5 s
    assert view["topics"]["/scene/robot"]["schema"] == "foxglove.SceneUpdate"
    legs = ("FR", "FL", "RR", "RL")
    assert view["scene_ids"]["/scene/robot"] == sorted(
        ["com", "com_support", "support_polygon", "wheel_momentum/pitch_wheel", "wheel_momentum/roll_wheel"]
        + [f"{kind}/{leg}" for kind in ("foot", "force", "foothold", "planned_force") for leg in legs])
    kinds = view["scene_kinds"]["/scene/robot"]
    assert kinds["support_polygon"] == ["lines"] and kinds["com_support"] == ["spheres"]
    assert all(kinds[f"foothold/{leg}"] == ["cylinders"] and kinds[f"planned_force/{leg}"] == ["arrows"]
               for leg in legs)
    assert kinds["wheel_momentum/pitch_wheel"] == kinds["wheel_momentum/roll_wheel"] == ["arrows"]
    assert view["scene_ids"]["/scene/world"] == ["world/floor"]
    assert read_log(log / "run.mcap").metadata["run"]["command"] == "run-mpc"  # a plain string
    # log times are wall-clock: the run's first message lies within the run's wall-clock span
    assert before_ns <= int(view["first_log_time_ns"]) <= after_ns
    assert before_ns // 10**9 <= view["tf"][0][0][2] <= after_ns // 10**9


def test_foxglove_reader_sees_tf_on_a_hardware_dry_run(dry_run, node_modules):
    log, _, _ = dry_run
    view = _foxglove_view(node_modules, log / "run.mcap")
    links = set(view["urdf"]["links"])
    assert view["tf"] and all({c for _, c, _ in t} == links and ["imu_world", "trunk"] in [[p, c] for p, c, _ in t]
                              for t in view["tf"])
    assert "/scene/world" not in view["scene_ids"]  # a real robot's world is not modelled


def _compose(transforms: list[dict], frame: str) -> tuple[np.ndarray, np.ndarray]:
    """`frame`'s origin and rotation matrix in its tree's root, by walking the parent links of one /tf message."""
    by_child = {t["child_frame_id"]: t for t in transforms}
    p, r = np.zeros(3), np.eye(3)
    while frame in by_child:
        t = by_child[frame]
        q = t["rotation"]
        rt = np.empty(9)
        mujoco.mju_quat2Mat(rt, np.array([q["w"], q["x"], q["y"], q["z"]]))
        xyz = np.array([t["translation"][a] for a in "xyz"])
        p, r = rt.reshape(3, 3) @ p + xyz, rt.reshape(3, 3) @ r
        frame = t["parent_frame_id"]
    return p, r


def test_tf_places_every_body_where_mujoco_puts_it(sim_run):
    """Each link of a logged /tf, composed up to world, against MuJoCo's mj_kinematics at the logged joint
    angles and base pose (a URDF link sits at its body's joint anchor)."""
    log, _, _ = sim_run
    model = load_mujoco(load_profile("a1_rw").profile)
    data = mujoco.MjData(model)
    with open(log / "run.mcap", "rb") as f:
        messages = {}
        for _, channel, message in make_reader(f).iter_messages(topics=["/tf", "/state", "/truth"]):
            messages.setdefault(message.log_time, {})[channel.topic] = json.loads(message.data)
    checked = 0
    for at in sorted(t for t, m in messages.items() if {"/tf", "/state", "/truth"} <= m.keys())[5::10]:
        state, truth, tf = messages[at]["/state"], messages[at]["/truth"], messages[at]["/tf"]["transforms"]
        data.qpos[:3], data.qpos[3:7] = truth["base_pos_world_m"], truth["base_quat_wxyz"]
        for name, q in zip([model.joint(j).name for j in range(1, 13)], state["q_joint_rad"]):
            data.qpos[model.joint(name).qposadr[0]] = q
        mujoco.mj_kinematics(model, data)
        for body in range(1, model.nbody):
            if model.body_weldid[body] == 0 or model.body_jntnum[body] and model.jnt_type[
                    model.body_jntadr[body]] == mujoco.mjtJoint.mjJNT_HINGE and "wheel" in model.body(body).name:
                continue  # static scene geoms; wheels spin with their integrated speed, not a logged angle
            anchor = model.jnt_pos[model.body_jntadr[body]] if model.body_jntnum[body] else np.zeros(3)
            p, r = _compose(tf, model.body(body).name)
            expected = data.xpos[body] + data.xmat[body].reshape(3, 3) @ anchor
            np.testing.assert_allclose(p, expected, atol=TF_ATOL)
            np.testing.assert_allclose(r, data.xmat[body].reshape(3, 3), atol=TF_ATOL)
            checked += 1
    assert checked > 50


def test_shipped_layout_plots_topics_a_run_has(sim_run):
    """Every message path of foxglove/quadcal_layout.json names a topic of a run-mpc log."""
    log, _, _ = sim_run
    layout = json.loads((REPO / "foxglove" / "quadcal_layout.json").read_text())
    with open(log / "run.mcap", "rb") as f:
        topics = {channel.topic for channel in make_reader(f).get_summary().channels.values()}
    paths = [p["value"] for config in layout["configById"].values() for p in config.get("paths", [])]
    assert paths and {path.split(".")[0] for path in paths} <= topics
    panel = layout["configById"]["3D!quadcal"]
    assert panel["layers"]["robot"]["topic"] in topics
    assert set(panel["topics"]) <= topics and layout["configById"]["RosOut!events"]["topicToRender"] in topics


def _undeclared(log: Path) -> dict[str, set[str]]:
    """Per topic, the message fields (nested ones as a.b) its schema does not declare with a description."""
    with open(log, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        schemas = {cid: json.loads(summary.schemas[ch.schema_id].data) for cid, ch in summary.channels.items()}
        bad: dict[str, set[str]] = {}

        def walk(topic: str, prefix: str, msg: dict, schema: dict) -> None:
            properties = schema.get("properties", {})
            for key, value in msg.items():
                declared = properties.get(key)
                description = (declared or {}).get("description", "")
                if not description or description == "[]":
                    bad.setdefault(topic, set()).add(prefix + key)
                elif isinstance(value, dict):
                    walk(topic, f"{prefix}{key}.", value, declared)
                elif isinstance(value, list) and value and isinstance(value[0], dict):
                    walk(topic, f"{prefix}{key}[].", value[0], declared.get("items", {}))

        seen: set[int] = set()
        for _, channel, message in reader.iter_messages():
            if channel.id not in seen:  # the first message of each topic
                seen.add(channel.id)
                walk(channel.topic, "", json.loads(message.data), schemas[channel.id])
    return bad


def test_every_field_of_every_channel_is_declared_with_a_description(sim_run, dry_run):
    assert _undeclared(sim_run[0] / "run.mcap") == {}
    assert _undeclared(dry_run[0] / "run.mcap") == {}
    with open(dry_run[0] / "run.mcap", "rb") as f:
        topics = {ch.topic for ch in make_reader(f).get_summary().channels.values()}
    assert "/link" in topics


def _quat_matrix(q: dict) -> np.ndarray:
    """A Foxglove quaternion {x, y, z, w} as a rotation matrix (MuJoCo's conversion)."""
    mat = np.empty(9)
    mujoco.mju_quat2Mat(mat, np.array([q["w"], q["x"], q["y"], q["z"]]))
    return mat.reshape(3, 3)


def _scene_frames(log: Path) -> list[tuple[dict, dict, dict, dict, dict]]:
    """Per /scene/robot message: its entities by id, and the latest /tf, /truth, /state and /mpc written before
    it (file order, the order the runner wrote them in)."""
    latest: dict[str, dict] = {}
    frames = []
    with open(log, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(log_time_order=False):
            msg = json.loads(message.data)
            if channel.topic == "/scene/robot" and {"/tf", "/truth", "/state", "/mpc"} <= latest.keys():
                entities = {e["id"]: e for e in msg["entities"]}
                frames.append((entities, latest["/tf"], latest["/truth"], latest["/state"], latest["/mpc"]))
            latest[channel.topic] = msg
    return frames


def test_scene_draws_the_plan_the_support_polygon_and_the_wheel_momenta(sim_run):
    """/scene/robot against the values logged beside it: planned-force arrows from the feet along /mpc's
    forces_world_n, the support polygon through the feet /truth has in contact with the CoM marked inside or
    outside it (matplotlib's point-in-polygon), footholds where each foot's contact began, and wheel momenta
    I·ω along the wheel axes (I from MuJoCo's compiled model)."""
    from matplotlib.path import Path as PolygonPath

    from quadcal.record.foxglove import FORCE_ARROW_M_PER_N, MOMENTUM_ARROW_M_PER_NMS

    log, _, _ = sim_run
    profile = load_profile("a1_rw").profile
    model = load_mujoco(profile)
    wheel_joints = [w.joint for w in profile.wheels]
    legs = ("FR", "FL", "RR", "RL")
    frames = _scene_frames(log / "run.mcap")
    assert len(frames) > 50
    footholds: dict[str, np.ndarray] = {}
    in_contact_before = dict.fromkeys(legs, False)
    inside_seen = set()
    for entities, tf, truth, state, mpc in frames:
        feet = {leg: _compose(tf["transforms"], f"{leg}_foot")[0] for leg in legs}
        forces = np.reshape(mpc["forces_world_n"], (4, 3))
        for leg, force in zip(legs, forces):
            (arrow,) = entities[f"planned_force/{leg}"]["arrows"]
            assert arrow["shaft_length"] == pytest.approx(np.linalg.norm(force) * FORCE_ARROW_M_PER_N, rel=1e-6)
            np.testing.assert_allclose([arrow["pose"]["position"][a] for a in "xyz"], feet[leg], atol=1e-9)
            if np.linalg.norm(force) > 1.0:
                np.testing.assert_allclose(_quat_matrix(arrow["pose"]["orientation"])[:, 0],
                                           force / np.linalg.norm(force), atol=1e-6)
        stance = [leg for leg, c in zip(legs, truth["foot_contact"]) if c]
        (line,) = entities["support_polygon"]["lines"]
        corners = np.array([[p[a] for a in "xyz"] for p in line["points"]])
        assert line["type"] == 1 and len(corners) == len(stance)  # a loop; A1 stance feet are never collinear
        for leg in stance:
            assert np.min(np.linalg.norm(corners - feet[leg], axis=1)) < 1e-9
            if not in_contact_before[leg]:
                footholds[leg] = feet[leg]
        in_contact_before = {leg: leg in stance for leg in legs}
        for leg, hold in footholds.items():
            (disc,) = entities[f"foothold/{leg}"]["cylinders"]
            np.testing.assert_allclose([disc["pose"]["position"][a] for a in "xyz"], hold, atol=1e-9)
        if len(stance) >= 3:
            inside = PolygonPath(corners[:, :2]).contains_point(truth["com_world_m"][:2])
            (marker,) = entities["com_support"]["spheres"]
            green = marker["color"]["g"] > marker["color"]["r"]
            assert green == inside
            inside_seen.add(bool(inside))
        for wheel_joint, speed in zip(wheel_joints, state["wheel_speed_rad_s"]):
            joint = model.joint(wheel_joint).id
            body = model.jnt_bodyid[joint]
            wheel = model.body(body).name
            inertia_frame = np.empty(9)
            mujoco.mju_quat2Mat(inertia_frame, model.body_iquat[body])
            r = inertia_frame.reshape(3, 3)
            axis = model.jnt_axis[joint]
            inertia = axis @ r @ np.diag(model.body_inertia[body]) @ r.T @ axis
            (arrow,) = entities[f"wheel_momentum/{wheel}"]["arrows"]
            assert entities[f"wheel_momentum/{wheel}"]["frame_id"] == wheel
            assert arrow["shaft_length"] == pytest.approx(inertia * abs(speed) * MOMENTUM_ARROW_M_PER_NMS,
                                                          rel=1e-6, abs=1e-12)
            if abs(speed) > 1.0:
                np.testing.assert_allclose(_quat_matrix(arrow["pose"]["orientation"])[:, 0],
                                           np.sign(speed) * axis, atol=1e-12)
    assert True in inside_seen
