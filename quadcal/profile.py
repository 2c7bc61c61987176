"""Robot profiles: what a technician may change, as frozen dataclasses validated once at load.

A profile is YAML. `inherits: OTHER` (a profile name or a path relative to this file) starts from another
profile and deep-merges this file's keys over it; calibrated profiles use it. Model paths resolve against the
profile's folder first, then quadcal's data root.

The `simulation` section is ground truth that only the MuJoCo backend applies (payloads, physics step);
controllers and estimators never read it. `mass_properties` is the controller's belief about the robot
(calibration writes it); the simulated robot is the MJCF plus `simulation`, not `mass_properties`.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from quadcal import yaml_text
from quadcal.errors import ProfileError
from quadcal.resources import data_root, known_profiles
from quadcal.robot_model.config import RobotModelConfig
from quadcal.schema import SchemaError, load_dataclass, rng
from quadcal.units import RPM_TO_RAD_S

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class ModelSection:
    robot_mjcf: Path = Path("models/a1.xml")
    wheel_module_mjcf: Path | None = None
    scene_mjcf: Path = Path("models/scene_flat.xml")


@dataclass(frozen=True)
class MassProperties:
    """Controller-side corrections found by calibration.

    com_offset_in_base_m shifts the whole-robot CoM (applied as a trunk CoM shift of offset·m_total/m_trunk);
    inertia_kgm2, when set, replaces the model's composite inertia about the CoM (principal, base axes).
    """

    com_offset_in_base_m: Vec3 = field(default=(0.0, 0.0, 0.0), metadata=rng(-0.2, 0.2))
    inertia_kgm2: Vec3 | None = field(default=None, metadata=rng(1e-4, 10.0))


@dataclass(frozen=True)
class JointLimits:
    torque_nm: float = field(default=33.5, metadata=rng(0.0, 60.0))
    velocity_rad_s: float = field(default=21.0, metadata=rng(0.0, 50.0))
    hip_rad: tuple[float, float] = field(default=(-0.802851, 0.802851), metadata=rng(-3.2, 3.2))
    thigh_rad: tuple[float, float] = field(default=(-1.047198, 4.188790), metadata=rng(-6.3, 6.3))
    calf_rad: tuple[float, float] = field(default=(-2.696534, -0.916298), metadata=rng(-3.2, 3.2))
    position_margin_rad: float = field(default=0.1, metadata=rng(0.0, 0.5))


@dataclass(frozen=True)
class Gains:
    joint_kp_nm_per_rad: float = field(default=60.0, metadata=rng(0.0, 500.0))
    joint_kd_nm_s_per_rad: float = field(default=2.0, metadata=rng(0.0, 20.0))
    lock_kp_nm_per_rad: float = field(default=150.0, metadata=rng(0.0, 500.0))
    lock_kd_nm_s_per_rad: float = field(default=4.0, metadata=rng(0.0, 20.0))
    swing_kp_n_per_m: Vec3 = field(default=(700.0, 700.0, 700.0), metadata=rng(0.0, 5000.0))
    swing_kd_n_s_per_m: Vec3 = field(default=(20.0, 20.0, 20.0), metadata=rng(0.0, 500.0))
    stand_q_rad: Vec3 = field(default=(0.0, 0.9, -1.8), metadata=rng(-3.0, 3.0))


@dataclass(frozen=True)
class Wheel:
    name: str = field(metadata={"choices": ("roll", "pitch")})
    joint: str
    axis_in_base: Vec3 = field(metadata=rng(-1.0, 1.0))
    spin_inertia_kgm2: float = field(metadata=rng(1e-6, 0.1))
    torque_max_nm: float = field(default=5.0, metadata=rng(0.0, 20.0))
    speed_max_rpm: float = field(default=1900.0, metadata=rng(1.0, 6000.0))

    @property
    def speed_max_rad_s(self) -> float:
        return self.speed_max_rpm * RPM_TO_RAD_S

    @property
    def momentum_max_nms(self) -> float:
        """h = spin inertia × max speed."""
        return self.spin_inertia_kgm2 * self.speed_max_rad_s


@dataclass(frozen=True)
class Hardware:
    robot_host: str = "192.168.123.10"
    robot_port: int = field(default=8007, metadata=rng(1, 65535))
    local_port: int = field(default=8080, metadata=rng(0, 65535))
    can_interface: str = "socketcan"
    can_channel: str = "can0"
    can_bitrate: int = field(default=1_000_000, metadata=rng(10_000, 8_000_000))
    can_udp_hop_limit: int = field(default=0, metadata=rng(0, 255))  # udp_multicast: router hops; 0: this computer
    wheel_driver: str = field(default="odrive", metadata={"choices": ("odrive", "mit")})
    wheel_node_ids: tuple[int, ...] = field(default=(0, 1), metadata=rng(0, 63))
    watchdog_ms: float = field(default=20.0, metadata=rng(1.0, 1000.0))
    reply_wait_ms: float = field(default=0.5, metadata=rng(0.0, 100.0))  # wait for the answer to a command
    realtime_priority: int = field(default=40, metadata=rng(0, 99))  # SCHED_FIFO while the backend is open; 0: off
    mit_p_max_rad: float = field(default=12.5, metadata=rng(0.1, 1000.0))
    mit_v_max_rad_s: float = field(default=450.0, metadata=rng(1.0, 2000.0))
    mit_kp_max: float = field(default=500.0, metadata=rng(0.0, 5000.0))
    mit_kd_max: float = field(default=5.0, metadata=rng(0.0, 100.0))
    mit_t_max_nm: float = field(default=18.0, metadata=rng(0.1, 200.0))


@dataclass(frozen=True)
class Payload:
    mass_kg: float = field(metadata=rng(0.0, 20.0))
    pos_in_base_m: Vec3 = field(metadata=rng(-0.5, 0.5))


@dataclass(frozen=True)
class Simulation(RobotModelConfig):
    """Ground truth only MuJoCo applies; never read by controllers: the physics step, payloads, and the realistic
    robot model's sub-sections (imu, encoders, foot_sensors, joint_actuators, wheel_motors, timing, contact:
    quadcal.robot_model.config), applied under `--sim realistic`."""

    physics_dt_s: float = field(default=0.0005, metadata=rng(1e-5, 0.001))
    payloads: tuple[Payload, ...] = ()

    def robot_model(self) -> RobotModelConfig:
        """The realistic model's parameters as one value."""
        return RobotModelConfig(**{f.name: getattr(self, f.name) for f in dataclasses.fields(RobotModelConfig)})


@dataclass(frozen=True)
class FootForceCalibration:
    """The controller's map from raw foot-sensor readings to newtons, per foot (FR, FL, RR, RL):
    F_z = (raw − offset_raw) / scale_raw_per_n. scale_raw_per_n None: not calibrated, so consumers estimate the
    contact force from joint torques instead (quadcal.control.contact_force). valid_max_n: the largest load each
    foot was calibrated at (quadcal calibrate-feet); above it the line is an extrapolation (None: not stated)."""

    scale_raw_per_n: tuple[float, ...] | None = field(default=None, metadata=rng(1e-6, 1000.0, length=4))
    offset_raw: tuple[float, ...] = field(default=(0.0, 0.0, 0.0, 0.0), metadata=rng(-32768.0, 32767.0, length=4))
    valid_max_n: tuple[float, ...] | None = field(default=None, metadata=rng(0.0, 1e5, length=4))


@dataclass(frozen=True)
class Sensors:
    """What the controller believes about its sensors (calibration writes it)."""

    foot_force: FootForceCalibration = FootForceCalibration()


@dataclass(frozen=True)
class Control:
    control_dt_s: float = field(default=0.001, metadata=rng(1e-4, 0.02))
    friction_mu: float = field(default=0.6, metadata=rng(0.05, 2.0))


@dataclass(frozen=True)
class FallThresholds:
    """A walking run has fallen when the trunk's height above the ground drops below `height_min_m` or its roll or
    pitch exceeds `attitude_max_rad` (quadcal.experiments.falls)."""

    height_min_m: float = field(default=0.12, metadata=rng(0.0, 1.0))
    attitude_max_rad: float = field(default=1.0, metadata=rng(0.1, 3.2))


@dataclass(frozen=True)
class Gait:
    """A periodic gait: leg i is in stance while (t/period + offset_i) mod 1 < duty (legs FR, FL, RR, RL).

    foot_lateral_m: where feet land across the body, from the base's centre line (None: under the hips;
    0: on the centre line, the narrow gait of beam walking).
    foot_spread_m: the front feet land this far ahead of where the other terms put them and the rear feet as far
    behind (with foot_stagger_m equal to it, no front foot lands behind its hip nor a rear foot ahead of its hip:
    a narrow stance's thigh then swings alongside the trunk and rubs it).
    foot_stagger_m: the right feet land this far ahead of their hips and the left feet as far behind, so the
    two feet of one end do not meet on a narrow gait's line (quadcal.control.line_support).
    touchdown_depth_m: swings end this far below the estimated ground, so that a foot that lags its swing still
    lands by the time its stance starts instead of being swung down onto the surface by the stance forces.
    """

    period_s: float = field(default=0.3, metadata=rng(0.05, 5.0))
    duty: float = field(default=0.5, metadata=rng(0.05, 1.0))
    offsets: tuple[float, float, float, float] = field(default=(0.0, 0.5, 0.5, 0.0), metadata=rng(0.0, 1.0))
    swing_height_m: float = field(default=0.08, metadata=rng(0.0, 0.3))
    foot_lateral_m: float | None = field(default=None, metadata=rng(0.0, 0.3))
    foot_stagger_m: float = field(default=0.0, metadata=rng(0.0, 0.1))
    foot_spread_m: float = field(default=0.0, metadata=rng(0.0, 0.1))
    touchdown_depth_m: float = field(default=0.0, metadata=rng(0.0, 0.05))


def _default_gaits() -> dict[str, Gait]:
    return {"trot": Gait(), "stand": Gait(duty=1.0, offsets=(0.0, 0.0, 0.0, 0.0)),
            "narrow-trot": Gait(swing_height_m=0.05, foot_lateral_m=0.0, foot_stagger_m=0.05, foot_spread_m=0.1,
                                touchdown_depth_m=0.01)}


@dataclass(frozen=True)
class MpcSettings:
    """Convex-MPC weights and horizon (thesis §2.5). Q on [Θ, r, ω, v] (+ ρ), R on forces and wheel torques."""

    horizon: int = field(default=20, metadata=rng(2, 100))
    dt_s: float = field(default=0.025, metadata=rng(0.002, 0.2))
    # Solves per second; the leg controller runs every control tick on the newest plan. A plan of 25 ms steps
    # changes little in 2 ms, and solving every other tick leaves the 1 kHz loop its period on the robot.
    rate_hz: float = field(default=500.0, metadata=rng(1.0, 10000.0))
    q_rpy: Vec3 = field(default=(300.0, 300.0, 10.0), metadata=rng(0.0, 1e6))
    q_com_m: Vec3 = field(default=(5.0, 5.0, 200.0), metadata=rng(0.0, 1e6))
    q_ang_vel: Vec3 = field(default=(1.0, 1.0, 1.0), metadata=rng(0.0, 1e6))
    q_lin_vel: Vec3 = field(default=(5.0, 5.0, 5.0), metadata=rng(0.0, 1e6))
    q_wheel_momentum: float = field(default=0.1, metadata=rng(0.0, 1e6))
    r_force: float = field(default=1e-5, metadata=rng(0.0, 10.0))
    r_wheel_torque: float = field(default=1e-5, metadata=rng(0.0, 10.0))
    fz_min_n: float = field(default=5.0, metadata=rng(0.0, 500.0))
    fz_max_n: float = field(default=250.0, metadata=rng(1.0, 1000.0))
    k_phi_rad_per_nms: float = field(default=0.0, metadata=rng(-10.0, 10.0))
    body_height_m: float = field(default=0.27, metadata=rng(0.1, 0.5))
    # QP solver (convex_mpc): OSQP; "riccati_admm" the structured ADMM, OSQP then its fallback
    solver: str = field(default="osqp", metadata={"choices": ("osqp", "riccati_admm")})


@dataclass(frozen=True)
class Profile:
    name: str
    description: str = ""
    model: ModelSection = ModelSection()
    mass_properties: MassProperties = MassProperties()
    limits: JointLimits = JointLimits()
    gains: Gains = Gains()
    wheels: tuple[Wheel, ...] = ()
    hardware: Hardware = Hardware()
    control: Control = Control()
    simulation: Simulation = Simulation()
    sensors: Sensors = Sensors()
    gaits: dict[str, Gait] = field(default_factory=_default_gaits)
    mpc: MpcSettings = MpcSettings()
    falls: FallThresholds = FallThresholds()
    mpc_narrow: MpcSettings = MpcSettings(  # line supports (beam walking)
        q_rpy=(100.0, 100.0, 10.0), q_com_m=(5.0, 500.0, 200.0), q_lin_vel=(5.0, 50.0, 5.0),
        q_wheel_momentum=1.0, r_wheel_torque=1e-3, k_phi_rad_per_nms=-0.1)
    provenance: dict[str, str] | None = None

    @property
    def has_wheels(self) -> bool:
        return self.model.wheel_module_mjcf is not None


@dataclass(frozen=True)
class ProfileFile:
    """A loaded profile with where it came from (for logs: path, text, and the resolved mapping)."""

    path: Path
    text: str
    profile: Profile

    def resolved_dict(self) -> dict[str, Any]:
        """The validated profile as plain data, its model files named portably (see `portable_model_path`)."""
        data = _plain(dataclasses.asdict(self.profile))
        data["model"] = {key: None if value is None else portable_model_path(Path(value), self.path)
                         for key, value in data["model"].items()}
        return data

    def with_payloads(self, payloads: tuple[Payload, ...]) -> "ProfileFile":
        """The same profile with `simulation.payloads` replaced (ground truth for MuJoCo only)."""
        sim = dataclasses.replace(self.profile.simulation, payloads=payloads)
        return dataclasses.replace(self, profile=dataclasses.replace(self.profile, simulation=sim))


def find_profile(ref: str | Path) -> Path:
    """A profile name (`a1_rw`) or a path to a YAML file."""
    path = Path(ref)
    if path.suffix in (".yaml", ".yml") or path.exists():
        if not path.exists():
            raise ProfileError(f"{path}: profile file not found")
        return path  # a directory, FIFO or device is refused by the reader
    candidate = data_root() / "profiles" / f"{ref}.yaml"
    if candidate.is_file():
        return candidate
    raise ProfileError(f"profile '{ref}' not found: no such file and no profiles/{ref}.yaml "
                       f"(known: {', '.join(known_profiles())})")


def load_profile(ref: str | Path) -> ProfileFile:
    """Read, merge (`inherits`), validate and resolve a profile; raises ProfileError with the key path."""
    path = find_profile(ref)
    chain = _file_chain(path)
    text = chain[-1][1]  # the file as read for the merge: one read, so the log's copy is what was loaded
    data = _merged_mapping([mapping for _, _, mapping in chain])
    source = str(path)
    data.pop("inherits", None)
    try:
        profile = load_dataclass(Profile, data, source)
    except SchemaError as exc:
        raise ProfileError(str(exc)) from None
    profile = _resolve_paths(profile, path, source)
    profile = dataclasses.replace(profile, gaits={**_default_gaits(), **profile.gaits})  # named gaits override
    _check_consistency(profile, source)
    return ProfileFile(path=path, text=text, profile=profile)


def inheritance_chain(ref: str | Path) -> list[tuple[Path, dict[str, Any]]]:
    """The profile file and the files it inherits from, root first, each with its own mapping as written
    (model paths anchored; see _anchor_model_paths). Raises ProfileError on a cycle or an unreadable file."""
    return [(path, mapping) for path, _, mapping in _file_chain(find_profile(ref))]


def _file_chain(path: Path) -> list[tuple[Path, str, dict[str, Any]]]:
    """inheritance_chain with each file's text as read."""
    chain: list[tuple[Path, str, dict[str, Any]]] = []
    while True:
        if path.resolve() in [p.resolve() for p, _, _ in chain]:
            raise ProfileError(f"{chain[-1][0]}: inherits: profile inherits from itself")
        text, data = _read_mapping(path)
        chain.append((path, text, data))
        parent_ref = data.get("inherits")
        if parent_ref is None:
            return chain[::-1]
        if not isinstance(parent_ref, str):
            raise ProfileError(f"{path}: inherits: expected a profile name or path")
        path = _inherited_path(path, parent_ref)


def _read_mapping(path: Path) -> tuple[str, dict[str, Any]]:
    """The file's text and its mapping (model paths anchored)."""
    text = yaml_text.read_file(path, "profile", ProfileError)
    data = yaml_text.load(text, str(path), ProfileError)
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ProfileError(f"{path}: expected a mapping at the top, got {type(data).__name__}")
    _anchor_model_paths(data, path)
    return text, data


def _merged_mapping(mappings: list[dict[str, Any]]) -> dict[str, Any]:
    """A chain's mappings (root first) deep-merged, each file over its ancestors (without their `inherits` and
    `provenance`: provenance describes one file, not its descendants)."""
    merged: dict[str, Any] = {}
    for data in mappings:
        merged.pop("inherits", None)
        merged.pop("provenance", None)
        merged = _deep_merge(merged, data)
    return merged


def _inherited_path(path: Path, ref: str) -> Path:
    """`inherits: REF` in the profile at `path`: a YAML path (relative to that file's folder, or absolute), else
    the name of a shipped profile. Never relative to the working directory, so a folder of profiles can move."""
    if Path(ref).suffix in (".yaml", ".yml") or "/" in ref:
        parent = path.parent / ref
        if not parent.is_file():
            raise ProfileError(f"{path}: inherits: profile file not found: {parent}")
        return parent
    shipped = data_root() / "profiles" / f"{ref}.yaml"
    if not shipped.is_file():
        raise ProfileError(f"{path}: inherits: no shipped profile '{ref}' (known: {', '.join(known_profiles())}; "
                           "a file needs its .yaml path, relative to this one)")
    return shipped


def shipped_profile_name(path: Path) -> str | None:
    """The name of the shipped profile at `path` (what --profile and `inherits:` take), or None for any other."""
    shipped = data_root() / "profiles"
    path = Path(path).resolve()
    return path.stem if path.parent == shipped.resolve() and path.suffix == ".yaml" else None


def profile_ref(path: Path) -> str:
    """How to name the profile at `path` without this machine's folders: a shipped profile by its name, any
    other by the path it was loaded from (the one the user gave)."""
    return shipped_profile_name(path) or str(path)


def portable_model_path(model_path: Path, profile_path: Path) -> str:
    """A resolved model file named as a profile would name it: relative to quadcal's data root for a shipped
    model (which every profile finds there), else relative to the profile's folder (where it was found)."""
    root = data_root().resolve()
    model_path = Path(model_path).resolve()
    if model_path.is_relative_to(root):
        return str(model_path.relative_to(root))
    return os.path.relpath(model_path, Path(profile_path).resolve().parent)


def _anchor_model_paths(data: dict[str, Any], path: Path) -> None:
    """Model paths that exist relative to the file that names them become absolute, so a profile that
    inherits this one (from another folder) still finds them; others resolve later against the data root."""
    model = data.get("model")
    if not isinstance(model, dict):
        return
    for key, value in model.items():
        if isinstance(value, str) and not Path(value).is_absolute() and (path.parent / value).is_file():
            model[key] = str((path.parent / value).resolve())


def _deep_merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def _resolve(p: Path, profile_path: Path, source: str, key: str) -> Path:
    for candidate in (p,) if p.is_absolute() else (profile_path.parent / p, data_root() / p):
        if candidate.is_file():
            return candidate.resolve()
    raise ProfileError(f"{source}: {key}: file not found: {p}")


def _resolve_paths(profile: Profile, path: Path, source: str) -> Profile:
    m = profile.model
    model = ModelSection(
        robot_mjcf=_resolve(m.robot_mjcf, path, source, "model.robot_mjcf"),
        wheel_module_mjcf=(None if m.wheel_module_mjcf is None else
                           _resolve(m.wheel_module_mjcf, path, source, "model.wheel_module_mjcf")),
        scene_mjcf=_resolve(m.scene_mjcf, path, source, "model.scene_mjcf"),
    )
    return dataclasses.replace(profile, model=model)


def _check_consistency(profile: Profile, source: str) -> None:
    if profile.has_wheels != bool(profile.wheels):
        raise ProfileError(f"{source}: wheels: a wheel module needs its wheels listed and wheels need "
                           "model.wheel_module_mjcf")
    names = [w.name for w in profile.wheels]
    if len(set(names)) != len(names):
        raise ProfileError(f"{source}: wheels: each wheel name may appear once, got {names}")
    for i, w in enumerate(profile.wheels):
        if abs(sum(a * a for a in w.axis_in_base) - 1.0) > 1e-6:
            raise ProfileError(f"{source}: wheels[{i}].axis_in_base: expected a unit vector, got {w.axis_in_base}")
    if len(profile.hardware.wheel_node_ids) < len(profile.wheels):
        raise ProfileError(f"{source}: hardware.wheel_node_ids: need one id per wheel ({len(profile.wheels)})")
    for key in ("hip_rad", "thigh_rad", "calf_rad"):
        lo, hi = getattr(profile.limits, key)
        if lo >= hi:
            raise ProfileError(f"{source}: limits.{key}: expected [low, high] with low < high, got [{lo}, {hi}]")


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    return value
