"""What Foxglove's 3D panel draws from a run: the robot's URDF, a transform per link, feet, forces, CoM, scene.

- `/robot_description` (std_msgs/String, JSON `{"data": urdf}`) once at the start, where the 3D panel's URDF
  layer loads it from a topic; the same text is the log's `robot.urdf` attachment.
- `/tf` (foxglove.FrameTransforms) every `TF_PERIOD_S` of run time: one FrameTransform per URDF joint
  (parent link → child link at the logged joint angle; wheels at their integrated speed), plus the base pose
  under its root: `world → trunk` from simulator truth; on a robot without truth `imu_world → trunk`, the IMU's
  attitude at the origin (the A1 has no position estimate); with both, the IMU attitude also goes under its own
  root as `imu_world → trunk_imu`.
- `/scene/robot` (foxglove.SceneUpdate) at the same rate: a sphere per foot (green in contact, grey not),
  the foot's vertical contact force in newtons (from the caller's function of the state: the runner's is
  quadcal.control.contact_force) as an arrow along world +z at the foot, the CoM (simulator truth) as a sphere;
  each foot's foothold (where it last touched down) as a disc; the support polygon (the convex hull of the feet
  in contact) as a line loop, with the CoM dropped onto it (green inside, red outside); the MPC's planned contact
  forces (the latest `forces_world_n` on /mpc, `observe`) as arrows from the feet; each wheel's angular momentum
  I·ω (I about its axis from the URDF) as an arrow along its axis at the wheel (right-hand rule).
- `/scene/world` (foxglove.SceneUpdate) once: the scene MJCF's world geoms (ground, beam, box, wall).
- `/attitude` at the same rate: the IMU's roll, pitch, yaw (rad, ZYX), i.e. the attitude error from level that
  the shipped layout (foxglove/quadcal_layout.json) plots.

Link poses come from the URDF text itself (the one the viewer draws), composed as
T_child = T_parent · Trans(origin_xyz) · Rot(origin_rpy) · Rot(axis, q) for revolute/continuous joints
(Trans(axis·q) for prismatic). Schemas follow Foxglove's published JSON schemas for these message types.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Protocol, Sequence

import numpy as np

from quadcal.jit import njit
from quadcal.model.builder import MJCF_JOINT_NAMES
from quadcal.robot import LEG_NAMES, GroundTruth, SensorState
from quadcal.rotations import quat_wxyz_to_matrix, quat_wxyz_to_rpy, rpy_to_quat_wxyz

if TYPE_CHECKING:
    import mujoco

TF_TOPIC, ROBOT_DESCRIPTION_TOPIC = "/tf", "/robot_description"
ROBOT_SCENE_TOPIC, WORLD_SCENE_TOPIC, ATTITUDE_TOPIC = "/scene/robot", "/scene/world", "/attitude"
URDF_ATTACHMENT = "robot.urdf"
TF_PERIOD_S = 0.02
_TIME_TOLERANCE_S = 1e-6  # run times are sums of float ticks: 0.02 may come as 0.019999999
WORLD_FRAME, IMU_WORLD_FRAME = "world", "imu_world"
CONTACT_FORCE_N = 10.0  # display only: a foot without simulator truth counts as in contact above this force
FORCE_ARROW_M_PER_N = 0.002  # 100 N draws as a 0.2 m arrow
MOMENTUM_ARROW_M_PER_NMS = 1.0  # a wheel at 0.2 N m s (about 1000 rpm) draws as a 0.2 m arrow
PLAN_TOPIC = "/mpc"  # where the MPC's plan (quadcal.mpc, forces_world_n) is recorded
LINE_LOOP = 1  # foxglove.LinePrimitive type
_FOOT_DIAMETER_M = 0.045
_COM_DIAMETER_M = 0.05
_GROUND_HALF_SIZE_M = 5.0  # a MuJoCo plane of size 0 is infinite; drawn as this square
_IN_CONTACT, _IN_AIR = (0.1, 0.8, 0.2, 1.0), (0.6, 0.6, 0.6, 0.6)
_FORCE_COLOUR, _COM_COLOUR = (0.9, 0.3, 0.1, 1.0), (0.9, 0.8, 0.1, 1.0)
_PLANNED_COLOUR, _MOMENTUM_COLOUR = (0.2, 0.4, 1.0, 0.8), (0.7, 0.2, 0.9, 1.0)
_FOOTHOLD_COLOUR, _POLYGON_COLOUR = (0.3, 0.3, 0.3, 0.8), (0.1, 0.7, 0.9, 1.0)
_INSIDE_COLOUR, _OUTSIDE_COLOUR = (0.1, 0.8, 0.2, 1.0), (0.9, 0.1, 0.1, 1.0)
_FOOTHOLD_SIZE_M = (0.06, 0.06, 0.002)
_POLYGON_LINE_M = 0.006


def _number(description: str) -> dict[str, Any]:
    return {"type": "number", "description": description}


def _object(description: str, **properties: dict[str, Any]) -> dict[str, Any]:
    return {"type": "object", "description": description, "properties": properties}


_TIME = _object("time since the Unix epoch", sec=_number("s"), nsec=_number("ns"))
_VECTOR3 = _object("vector", x=_number("x"), y=_number("y"), z=_number("z"))
_QUATERNION = _object("rotation quaternion", x=_number("x"), y=_number("y"), z=_number("z"), w=_number("w"))
_POSE = _object("pose in the entity's frame", position=_VECTOR3, orientation=_QUATERNION)
_COLOR = _object("RGBA colour, each in [0, 1]", r=_number("red"), g=_number("green"), b=_number("blue"),
                 a=_number("alpha"))


def _array(description: str, items: dict[str, Any]) -> dict[str, Any]:
    return {"type": "array", "description": description, "items": items}


FRAME_TRANSFORM_SCHEMA: dict[str, Any] = _object(
    "child frame's pose in the parent frame",
    timestamp=_TIME, parent_frame_id={"type": "string", "description": "parent frame"},
    child_frame_id={"type": "string", "description": "child frame"},
    translation=_object("child origin in the parent frame, m", x=_number("m"), y=_number("m"), z=_number("m")),
    rotation=_QUATERNION)
FRAME_TRANSFORMS_SCHEMA: dict[str, Any] = {
    "title": "foxglove.FrameTransforms", **_object("transforms of one instant",
                                                   transforms=_array("one per link", FRAME_TRANSFORM_SCHEMA))}

_SIZE = _object("extent along each axis, m", x=_number("m"), y=_number("m"), z=_number("m"))
_SHAPE = _object("a cube, sphere or cylinder", pose=_POSE, size=_SIZE, color=_COLOR)
_CYLINDER = _object("a cylinder along z", pose=_POSE, size=_SIZE, bottom_scale=_number("ratio"),
                    top_scale=_number("ratio"), color=_COLOR)
_ARROW = _object("an arrow along the pose's +x", pose=_POSE, shaft_length=_number("m"),
                 shaft_diameter=_number("m"), head_length=_number("m"), head_diameter=_number("m"), color=_COLOR)
_LINE = _object("a line strip, loop or list", type=_number("0 strip, 1 loop, 2 list"), pose=_POSE,
                thickness=_number("m, or px when scale_invariant"),
                scale_invariant={"type": "boolean", "description": "thickness in screen pixels"},
                points=_array("vertices in the pose's frame, m", _VECTOR3),
                color=_COLOR, colors=_array("per-vertex colours (empty: color)", _COLOR),
                indices=_array("vertex order (empty: all, in order)", {"type": "integer", "description": "index"}))
_ENTITY = _object(
    "a visual element", timestamp=_TIME, frame_id={"type": "string", "description": "frame of reference"},
    id={"type": "string", "description": "replaces the earlier entity of this id on the topic"},
    lifetime=_object("0: until replaced", sec=_number("s"), nsec=_number("ns")),
    frame_locked={"type": "boolean", "description": "follows frame_id as it moves"},
    metadata=_array("key/value pairs", _object("pair", key={"type": "string", "description": "key"},
                                               value={"type": "string", "description": "value"})),
    arrows=_array("arrows", _ARROW), cubes=_array("boxes", _SHAPE), spheres=_array("spheres", _SHAPE),
    cylinders=_array("cylinders", _CYLINDER), lines=_array("lines", _LINE))
SCENE_UPDATE_SCHEMA: dict[str, Any] = {"title": "foxglove.SceneUpdate", **_object(
    "entities to add or replace",
    deletions=_array("entities to delete", _object("deletion", timestamp=_TIME, type=_number("0 id, 1 all"),
                                                   id={"type": "string", "description": "entity id"})),
    entities=_array("entities to add or replace", _ENTITY))}
ATTITUDE_SCHEMA: dict[str, Any] = {"title": "quadcal.Attitude", **_object(
    "IMU attitude, ZYX Euler angles", roll_rad=_number("roll about x, rad"), pitch_rad=_number("pitch about y, rad"),
    yaw_rad=_number("yaw about z, rad"))}
STRING_SCHEMA: dict[str, Any] = {"title": "std_msgs/String",
                                 **_object("text", data={"type": "string", "description": "the URDF (XML)"})}


class _Sink(Protocol):
    def add_channel(self, topic: str, schema_name: str, json_schema: dict[str, Any]) -> None: ...
    def write(self, topic: str, t_ns: int, msg: dict[str, Any]) -> None: ...


def _stamp(t_ns: int) -> dict[str, int]:
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def _xyzw(q_wxyz: np.ndarray) -> dict[str, float]:
    return {"x": float(q_wxyz[1]), "y": float(q_wxyz[2]), "z": float(q_wxyz[3]), "w": float(q_wxyz[0])}


Vector3 = Sequence[float] | np.ndarray  # (3,): a tuple or list, or an array


def _xyz(v: Vector3) -> dict[str, float]:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def _transform(t_ns: int, parent: str, child: str, xyz: Vector3, q_wxyz: np.ndarray) -> dict[str, Any]:
    return {"timestamp": _stamp(t_ns), "parent_frame_id": parent, "child_frame_id": child,
            "translation": _xyz(xyz), "rotation": _xyzw(q_wxyz)}


@dataclass(frozen=True)
class UrdfJoint:
    """One URDF joint: the child link's origin in the parent link at q = 0, and how q moves it."""

    name: str
    kind: str  # revolute, continuous, prismatic or fixed
    parent: str
    child: str
    origin_xyz_m: np.ndarray
    origin_quat_wxyz: np.ndarray
    axis: np.ndarray


class UrdfTree:
    """The link tree of a URDF text, and the link poses it gives for joint positions."""

    def __init__(self, urdf: str):
        root = ET.fromstring(urdf)
        self.links = [link.get("name", "") for link in root.findall("link")]
        self.joints: list[UrdfJoint] = []
        for joint in root.findall("joint"):
            origin = joint.find("origin")
            xyz = _floats(origin.get("xyz") if origin is not None else None)
            rpy = _floats(origin.get("rpy") if origin is not None else None)
            axis_element = joint.find("axis")
            axis = _floats(axis_element.get("xyz") if axis_element is not None else "1 0 0")
            parent, child = joint.find("parent"), joint.find("child")
            if parent is None or child is None:
                raise ValueError(f"URDF joint {joint.get('name')!r}: expected a <parent> and a <child> link")
            self.joints.append(UrdfJoint(joint.get("name", ""), joint.get("type", "fixed"), parent.get("link", ""),
                                         child.get("link", ""), xyz, rpy_to_quat_wxyz(*rpy),
                                         axis / np.linalg.norm(axis)))
        self.inertia_kg_m2: dict[str, np.ndarray] = {}  # per link: about its centre of mass, in the link's axes
        for link in root.findall("link"):
            inertia, origin = link.find("inertial/inertia"), link.find("inertial/origin")
            if inertia is None:
                continue
            xx, xy, xz, yy, yz, zz = (float(inertia.get(k, "0")) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"))
            rot = quat_wxyz_to_matrix(rpy_to_quat_wxyz(*_floats(origin.get("rpy") if origin is not None else None)))
            inertia_com = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
            self.inertia_kg_m2[link.get("name", "")] = rot @ inertia_com @ rot.T
        children = {j.child for j in self.joints}
        roots = [link for link in self.links if link not in children]
        if len(roots) != 1:
            raise ValueError(f"URDF: expected one root link, got {roots}")
        self.root = roots[0]
        self._order = self._parent_first()

    def _parent_first(self) -> list[UrdfJoint]:
        placed, ordered, pending = {self.root}, [], list(self.joints)
        while pending:
            ready = [j for j in pending if j.parent in placed]
            if not ready:
                raise ValueError(f"URDF: links {[j.child for j in pending]} are not connected to {self.root}")
            for joint in ready:
                ordered.append(joint)
                placed.add(joint.child)
                pending.remove(joint)
        return ordered

    def bind(self, joint_names: Sequence[str]) -> None:
        """Fix the order of the position vectors `kinematics` takes: `joint_names`
        (joints of the URDF not named there sit at 0). Precomputes the per-joint constants."""
        index = {name: i for i, name in enumerate(joint_names)}
        order = self._order
        self._source = np.array([index.get(j.name, -1) if j.kind != "fixed" else -1 for j in order], dtype=np.intp)
        self._revolute = np.array([j.kind in ("revolute", "continuous") for j in order], dtype=bool)
        self._prismatic = np.array([j.kind == "prismatic" for j in order], dtype=bool)
        self._origin_xyz = np.array([j.origin_xyz_m for j in order])
        self._origin_quat = np.array([j.origin_quat_wxyz for j in order])
        self._axis = np.array([j.axis for j in order])
        self._slide_dir = np.array([quat_wxyz_to_matrix(j.origin_quat_wxyz) @ j.axis for j in order])
        links = [self.root] + [j.child for j in order]
        self._parent_row = np.array([links.index(j.parent) for j in order], dtype=np.intp)  # row 0: the root

    @property
    def joints_in_order(self) -> list[UrdfJoint]:
        """The joints, parents before children (the rows of `kinematics`)."""
        return list(self._order)

    def kinematics(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """For positions `q` in the bound order: every joint's child origin in its parent (J, 3) m and rotation
        (J, 4) wxyz, origin · Rot(axis, q) (revolute) or origin + R_origin·axis·q (prismatic), rows in
        `joints_in_order`; and the link origins (J + 1, 3) m and rotations (J + 1, 3, 3) in the root link,
        T_child = T_parent · T_joint, row 0 the root and row j + 1 the child of joint row j."""
        n = len(self._order)
        xyz, quat = np.empty((n, 3)), np.empty((n, 4))
        p, r = np.empty((n + 1, 3)), np.empty((n + 1, 3, 3))
        _tree_kinematics(np.ascontiguousarray(q, dtype=float), self._source, self._revolute, self._prismatic,
                         self._origin_xyz, self._origin_quat, self._axis, self._slide_dir, self._parent_row,
                         xyz, quat, p, r)
        return xyz, quat, p, r


@njit
def _tree_kinematics(q: np.ndarray, source: np.ndarray, revolute: np.ndarray, prismatic: np.ndarray,
                     origin_xyz: np.ndarray, origin_quat: np.ndarray, axis: np.ndarray, slide_dir: np.ndarray,
                     parent_row: np.ndarray, xyz: np.ndarray, quat: np.ndarray, p: np.ndarray,
                     r: np.ndarray) -> None:
    """Fill the joint transforms (xyz, quat wxyz) and link poses (p, r; row 0 the root) of a URDF tree."""
    p[0, :] = 0.0
    r[0, :, :] = 0.0
    for k in range(3):
        r[0, k, k] = 1.0
    for j in range(xyz.shape[0]):
        qj = q[source[j]] if source[j] >= 0 else 0.0
        aw, ax, ay, az = origin_quat[j, 0], origin_quat[j, 1], origin_quat[j, 2], origin_quat[j, 3]
        bw, bx, by, bz = 1.0, 0.0, 0.0, 0.0
        if revolute[j]:
            s = np.sin(0.5 * qj)
            bw, bx, by, bz = np.cos(0.5 * qj), s * axis[j, 0], s * axis[j, 1], s * axis[j, 2]
        w = aw * bw - ax * bx - ay * by - az * bz
        x = aw * bx + ax * bw + ay * bz - az * by
        y = aw * by - ax * bz + ay * bw + az * bx
        z = aw * bz + ax * by - ay * bx + az * bw
        quat[j, 0], quat[j, 1], quat[j, 2], quat[j, 3] = w, x, y, z
        for k in range(3):
            xyz[j, k] = origin_xyz[j, k] + (slide_dir[j, k] * qj if prismatic[j] else 0.0)
        rj = np.empty((3, 3))
        rj[0, 0], rj[0, 1], rj[0, 2] = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
        rj[1, 0], rj[1, 1], rj[1, 2] = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
        rj[2, 0], rj[2, 1], rj[2, 2] = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
        parent, row = parent_row[j], j + 1
        for a in range(3):
            p[row, a] = p[parent, a]
            for b in range(3):
                p[row, a] += r[parent, a, b] * xyz[j, b]
                total = 0.0
                for c in range(3):
                    total += r[parent, a, c] * rj[c, b]
                r[row, a, b] = total


def _floats(text: str | None) -> np.ndarray:
    return np.array([float(v) for v in text.split()]) if text else np.zeros(3)


def _shape(xyz: Vector3, q_wxyz: np.ndarray, size_m: Vector3,
           rgba: Sequence[float]) -> dict[str, Any]:
    return {"pose": {"position": _xyz(xyz), "orientation": _xyzw(q_wxyz)}, "size": _xyz(size_m),
            "color": dict(zip("rgba", (float(c) for c in rgba)))}


def _entity(t_ns: int, frame: str, entity_id: str, *, frame_locked: bool = False, **primitives: list[Any]
            ) -> dict[str, Any]:
    entity = {"timestamp": _stamp(t_ns), "frame_id": frame, "id": entity_id, "lifetime": {"sec": 0, "nsec": 0},
              "frame_locked": frame_locked, "metadata": [], "arrows": [], "cubes": [], "spheres": [],
              "cylinders": [], "lines": []}
    entity.update(primitives)
    return entity


def world_entities(model: "mujoco.MjModel", t_ns: int) -> list[dict[str, Any]]:
    """The world geoms of a MuJoCo model (those welded to the world) as SceneEntities in
    `world`: planes as thin squares, boxes, spheres and cylinders as such, capsules as cylinders."""
    import mujoco

    model_data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, model_data)
    entities = []
    for geom in range(model.ngeom):
        if model.body_weldid[model.geom_bodyid[geom]] != 0:
            continue  # moves with a jointed body (the robot, which the URDF draws)
        kind, size = int(model.geom_type[geom]), model.geom_size[geom]
        pos = model_data.geom_xpos[geom]
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, model_data.geom_xmat[geom])
        rgba = model.mat_rgba[model.geom_matid[geom]] if model.geom_matid[geom] >= 0 else model.geom_rgba[geom]
        name = model.geom(geom).name or f"geom{geom}"
        primitives: dict[str, list[Any]] = {}
        if kind == mujoco.mjtGeom.mjGEOM_PLANE:
            half = [s if s > 0 else _GROUND_HALF_SIZE_M for s in size[:2]]
            primitives["cubes"] = [_shape(pos - quat_wxyz_to_matrix(quat)[:, 2] * 0.0005, quat,
                                          (2 * half[0], 2 * half[1], 0.001), rgba)]
        elif kind == mujoco.mjtGeom.mjGEOM_BOX:
            primitives["cubes"] = [_shape(pos, quat, 2.0 * size, rgba)]
        elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            primitives["spheres"] = [_shape(pos, quat, (2 * size[0],) * 3, rgba)]
        elif kind in (mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_CAPSULE):
            cylinder = _shape(pos, quat, (2 * size[0], 2 * size[0], 2 * size[1]), rgba)
            primitives["cylinders"] = [{**cylinder, "bottom_scale": 1.0, "top_scale": 1.0}]
        else:
            continue
        entity = _entity(t_ns, WORLD_FRAME, f"world/{name}")
        entity.update(primitives)
        entities.append(entity)
    return entities


def x_onto(direction: np.ndarray) -> np.ndarray:
    """The quaternion (wxyz) of the shortest rotation taking +x onto the unit vector `direction`
    (for -x: a half turn about z): w = 1 + d·x, (x, y, z) = x × d, normalised."""
    d = np.asarray(direction, dtype=float)
    q = np.array([1.0 + d[0], 0.0, -d[2], d[1]])
    norm = np.linalg.norm(q)
    return q / norm if norm > 1e-9 else np.array([0.0, 0.0, 0.0, 1.0])


def convex_hull_xy(points: np.ndarray) -> list[int]:
    """Indices of the convex hull of `points` (N, ≥2) in the xy plane, counter-clockwise (Andrew's monotone
    chain; collinear points dropped); one or two indices for fewer than three distinct corners."""
    order = sorted(range(len(points)), key=lambda i: (points[i][0], points[i][1]))
    if len(order) < 3:
        return order

    def half(indices: list[int]) -> list[int]:
        chain: list[int] = []
        for i in indices:
            while len(chain) >= 2 and _cross(points[chain[-2]], points[chain[-1]], points[i]) <= 0:
                chain.pop()
            chain.append(i)
        return chain[:-1]

    return half(order) + half(order[::-1])


def _cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """z of (a - o) × (b - o): > 0 when o → a → b turns counter-clockwise."""
    return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))


def inside_xy(point: np.ndarray, polygon: np.ndarray) -> bool:
    """Whether `point` lies in the counter-clockwise convex `polygon` (K ≥ 3, 2), xy only (edges inside)."""
    return len(polygon) >= 3 and all(_cross(polygon[k - 1], polygon[k], point) >= 0 for k in range(len(polygon)))


class RobotView:
    """Writes the Foxglove 3D channels of one run into a recorder (see the module docstring)."""

    def __init__(self, urdf: str, wheel_joints: Sequence[str], sink: _Sink, time_origin_ns: int = 0):
        self.tree = UrdfTree(urdf)
        self._wheel_joints = list(wheel_joints)
        self._wheel_angle_rad = np.zeros(len(self._wheel_joints))
        self._sink = sink
        self._urdf = urdf
        self._origin_ns = time_origin_ns
        self._next_s: float | None = None
        self._last_t_s: float | None = None
        self._feet = [f"{leg}_foot" for leg in LEG_NAMES]
        self._footholds_m: list[np.ndarray | None] = [None] * len(self._feet)
        self._was_in_contact = np.zeros(len(self._feet), dtype=bool)
        self._planned_forces_world_n: Any = None  # the latest /mpc forces_world_n, as recorded
        wheel_joints_by_name = {j.name: j for j in self.tree.joints}
        self._wheel_links = [wheel_joints_by_name[name].child for name in self._wheel_joints]
        self._wheel_axes = [wheel_joints_by_name[name].axis for name in self._wheel_joints]
        self._wheel_inertia_kg_m2 = np.array([axis @ self.tree.inertia_kg_m2[link] @ axis
                                              for link, axis in zip(self._wheel_links, self._wheel_axes)])
        self.tree.bind(list(MJCF_JOINT_NAMES) + self._wheel_joints)
        self._edges = [(j.parent, j.child) for j in self.tree.joints_in_order]
        rows = {j.child: row for row, j in enumerate(self.tree.joints_in_order, start=1)}
        self._foot_rows = np.array([rows[foot] for foot in self._feet], dtype=np.intp)
        self.tree.kinematics(np.zeros(len(MJCF_JOINT_NAMES) + len(self._wheel_joints)))  # load the kernel now
        sink.add_channel(ROBOT_DESCRIPTION_TOPIC, STRING_SCHEMA["title"], STRING_SCHEMA)
        sink.add_channel(TF_TOPIC, FRAME_TRANSFORMS_SCHEMA["title"], FRAME_TRANSFORMS_SCHEMA)
        sink.add_channel(ROBOT_SCENE_TOPIC, SCENE_UPDATE_SCHEMA["title"], SCENE_UPDATE_SCHEMA)
        sink.add_channel(ATTITUDE_TOPIC, ATTITUDE_SCHEMA["title"], ATTITUDE_SCHEMA)

    def start(self, t_s: float, world_model: "mujoco.MjModel | None" = None) -> None:
        """The URDF and (given the simulator's model) the world geoms, at run time `t_s`."""
        t_ns = int(round(t_s * 1e9))
        self._sink.write(ROBOT_DESCRIPTION_TOPIC, t_ns, {"data": self._urdf})
        if world_model is not None:
            self._sink.add_channel(WORLD_SCENE_TOPIC, SCENE_UPDATE_SCHEMA["title"], SCENE_UPDATE_SCHEMA)
            self._sink.write(WORLD_SCENE_TOPIC, t_ns, {
                "deletions": [], "entities": world_entities(world_model, self._origin_ns + t_ns)})

    def observe(self, topic: str, msg: dict[str, Any]) -> None:
        """Keep the planned contact forces (`forces_world_n`, 4 × (x, y, z) N, world) of a /mpc message for the
        next drawn frame (read then: a 1 kHz plan costs the loop one dict lookup); other topics are not drawn."""
        if topic == PLAN_TOPIC:
            self._planned_forces_world_n = msg.get("forces_world_n")

    def tick(self, state: SensorState, truth: GroundTruth | None,
             foot_force_n: Callable[[SensorState], np.ndarray]) -> None:
        """Integrate the wheel angles; every TF_PERIOD_S write /tf, /attitude and /scene/robot for this state,
        with the feet's vertical contact forces (4,) in N that `foot_force_n` gives for it."""
        if self._last_t_s is not None and self._wheel_joints:
            self._wheel_angle_rad += state.wheel_speed_rad_s[:len(self._wheel_joints)] * (state.t_s - self._last_t_s)
        self._last_t_s = state.t_s
        if self._next_s is not None and state.t_s < self._next_s - _TIME_TOLERANCE_S:
            return
        self._next_s = state.t_s + TF_PERIOD_S
        t_ns = int(round(state.t_s * 1e9))
        stamp_ns = self._origin_ns + t_ns
        xyz, quat, p, r = self.tree.kinematics(np.concatenate((state.q_joint_rad, self._wheel_angle_rad)))
        stamp = _stamp(stamp_ns)
        transforms = [{"timestamp": stamp, "parent_frame_id": parent, "child_frame_id": child,
                       "translation": {"x": p[0], "y": p[1], "z": p[2]},
                       "rotation": {"x": r[1], "y": r[2], "z": r[3], "w": r[0]}}
                      for (parent, child), p, r in zip(self._edges, xyz.tolist(), quat.tolist())]
        imu_quat = np.asarray(state.imu_quat_wxyz, dtype=float)
        if truth is not None:
            base_xyz, base_quat = truth.base_pos_world_m, np.asarray(truth.base_quat_wxyz, dtype=float)
            transforms.append(_transform(stamp_ns, WORLD_FRAME, self.tree.root, base_xyz, base_quat))
            transforms.append(_transform(stamp_ns, IMU_WORLD_FRAME, f"{self.tree.root}_imu", (0, 0, 0), imu_quat))
        else:
            base_xyz, base_quat = np.zeros(3), imu_quat
            transforms.append(_transform(stamp_ns, IMU_WORLD_FRAME, self.tree.root, base_xyz, base_quat))
        self._sink.write(TF_TOPIC, t_ns, {"transforms": transforms})
        roll, pitch, yaw = (float(a) for a in quat_wxyz_to_rpy(imu_quat))
        self._sink.write(ATTITUDE_TOPIC, t_ns, {"roll_rad": roll, "pitch_rad": pitch, "yaw_rad": yaw})
        self._sink.write(ROBOT_SCENE_TOPIC, t_ns, {
            "deletions": [], "entities": self._robot_entities(stamp_ns, foot_force_n(state), truth,
                                                              p[self._foot_rows], base_xyz, base_quat,
                                                              state.wheel_speed_rad_s[:len(self._wheel_joints)])})

    def _robot_entities(self, stamp_ns: int, foot_force_n: np.ndarray, truth: GroundTruth | None,
                        feet_m: np.ndarray, base_xyz: np.ndarray, base_quat: np.ndarray,
                        wheel_speed_rad_s: np.ndarray) -> list[dict[str, Any]]:
        """Feet (coloured by contact), force arrows (`foot_force_n`, (4,) N), CoM, footholds, support polygon,
        planned forces, wheel momenta; `feet_m` the (4, 3) foot origins in the root link."""
        world = WORLD_FRAME if truth is not None else IMU_WORLD_FRAME
        r_base = quat_wxyz_to_matrix(base_quat)
        identity = np.array([1.0, 0.0, 0.0, 0.0])
        up = np.array([math.cos(-math.pi / 4), 0.0, math.sin(-math.pi / 4), 0.0])  # +x turned onto +z
        forces = np.asarray(foot_force_n, dtype=float)
        contact = truth.foot_contact if truth is not None else forces > CONTACT_FORCE_N
        feet_world = base_xyz + feet_m @ r_base.T
        entities = []
        for i, foot in enumerate(self._feet):
            colour = _IN_CONTACT if contact[i] else _IN_AIR
            entities.append(_entity(stamp_ns, foot, f"foot/{LEG_NAMES[i]}", frame_locked=True,
                                    spheres=[_shape((0, 0, 0), identity, (_FOOT_DIAMETER_M,) * 3, colour)]))
            length_m = max(float(forces[i]), 0.0) * FORCE_ARROW_M_PER_N
            arrow = {"pose": {"position": _xyz(feet_world[i]), "orientation": _xyzw(up)}, "shaft_length": length_m,
                     "shaft_diameter": 0.01, "head_length": 0.03 if length_m > 0 else 0.0, "head_diameter": 0.025,
                     "color": dict(zip("rgba", _FORCE_COLOUR))}
            entities.append(_entity(stamp_ns, world, f"force/{LEG_NAMES[i]}", arrows=[arrow]))
        if truth is not None:
            entities.append(_entity(stamp_ns, WORLD_FRAME, "com", spheres=[
                _shape(truth.com_world_m, identity, (_COM_DIAMETER_M,) * 3, _COM_COLOUR)]))
        entities += self._footholds(stamp_ns, world, feet_world, np.asarray(contact, dtype=bool))
        entities += self._support(stamp_ns, world, feet_world[np.asarray(contact, dtype=bool)], truth)
        if self._planned_forces_world_n is not None:
            planned = np.asarray(self._planned_forces_world_n, dtype=float).reshape(len(self._feet), 3)
            entities += [self._arrow(stamp_ns, world, f"planned_force/{leg}", foot, force, FORCE_ARROW_M_PER_N,
                                     _PLANNED_COLOUR)
                         for leg, foot, force in zip(LEG_NAMES, feet_world, planned)]
        for link, axis, inertia, speed in zip(self._wheel_links, self._wheel_axes, self._wheel_inertia_kg_m2,
                                              wheel_speed_rad_s):
            entities.append(self._arrow(stamp_ns, link, f"wheel_momentum/{link}", np.zeros(3),
                                        inertia * float(speed) * axis, MOMENTUM_ARROW_M_PER_NMS, _MOMENTUM_COLOUR,
                                        frame_locked=True))
        return entities

    def _footholds(self, stamp_ns: int, world: str, feet_world: np.ndarray, contact: np.ndarray
                   ) -> list[dict[str, Any]]:
        """A disc where each foot last touched down (latched on the first drawn frame of each contact)."""
        identity = np.array([1.0, 0.0, 0.0, 0.0])
        for i in np.flatnonzero(contact & ~self._was_in_contact):
            self._footholds_m[i] = feet_world[i].copy()
        self._was_in_contact = contact.copy()
        return [_entity(stamp_ns, world, f"foothold/{leg}", cylinders=[
                    {**_shape(hold, identity, _FOOTHOLD_SIZE_M, _FOOTHOLD_COLOUR), "bottom_scale": 1.0,
                     "top_scale": 1.0}])
                for leg, hold in zip(LEG_NAMES, self._footholds_m) if hold is not None]

    def _support(self, stamp_ns: int, world: str, stance_world: np.ndarray, truth: GroundTruth | None
                 ) -> list[dict[str, Any]]:
        """The support polygon (hull of the feet in contact, at their heights) and, with the CoM known, the CoM
        dropped vertically to the stance feet's mean height, green when inside the polygon."""
        identity = np.array([1.0, 0.0, 0.0, 0.0])
        hull = stance_world[convex_hull_xy(stance_world)] if len(stance_world) else stance_world
        line = {"type": LINE_LOOP, "pose": {"position": _xyz((0, 0, 0)), "orientation": _xyzw(identity)},
                "thickness": _POLYGON_LINE_M, "scale_invariant": False, "points": [_xyz(v) for v in hull],
                "color": dict(zip("rgba", _POLYGON_COLOUR)), "colors": [], "indices": []}
        entities = [_entity(stamp_ns, world, "support_polygon", lines=[line])]
        if truth is not None and len(stance_world):
            com = np.array([truth.com_world_m[0], truth.com_world_m[1], float(stance_world[:, 2].mean())])
            colour = _INSIDE_COLOUR if inside_xy(com, hull) else _OUTSIDE_COLOUR
            entities.append(_entity(stamp_ns, world, "com_support", spheres=[
                _shape(com, identity, (_COM_DIAMETER_M / 2,) * 3, colour)]))
        return entities

    @staticmethod
    def _arrow(stamp_ns: int, frame: str, entity_id: str, origin: np.ndarray, vector: np.ndarray,
               m_per_unit: float, rgba: Sequence[float], frame_locked: bool = False) -> dict[str, Any]:
        """An arrow from `origin` along `vector`, |vector| · m_per_unit long (none for a zero vector)."""
        length = float(np.linalg.norm(vector))
        direction = vector / length if length > 0 else np.array([1.0, 0.0, 0.0])
        arrow = {"pose": {"position": _xyz(origin), "orientation": _xyzw(x_onto(direction))},
                 "shaft_length": length * m_per_unit, "shaft_diameter": 0.008,
                 "head_length": 0.025 if length > 0 else 0.0, "head_diameter": 0.02,
                 "color": dict(zip("rgba", rgba))}
        return _entity(stamp_ns, frame, entity_id, frame_locked=frame_locked, arrows=[arrow])
