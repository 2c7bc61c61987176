"""An offscreen MP4 of a simulated run: the MuJoCo model posed from the log (base pose from /truth, joint
angles from /state, wheel angles integrated from the wheel speeds), filmed by a camera following the trunk.

Rendering is offscreen through MuJoCo's EGL backend (MUJOCO_GL=egl; on Debian: libegl1, libegl-mesa0 and
libgl1-mesa-dri for the software renderer), or OSMesa with MUJOCO_GL=osmesa (libosmesa6). MUJOCO_GL is
read when mujoco is imported, so call `prepare_offscreen_gl()` first. Frames go to ffmpeg through
imageio-ffmpeg (the `quadcal[video]` extra), which ships its own ffmpeg binary.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from quadcal.errors import BackendError, InputError, LogError
from quadcal.profile import Profile
from quadcal.record.metadata import metadata_value
from quadcal.record.reader import iter_messages, read_log

STATE, TRUTH = "/state", "/truth"
FPS = 30
WIDTH_PX, HEIGHT_PX = 640, 480  # multiples of 16, as H.264 wants
CAMERA_DISTANCE_M, CAMERA_AZIMUTH_DEG, CAMERA_ELEVATION_DEG = 1.8, 135.0, -15.0
OFFSCREEN_BACKENDS = ("egl", "osmesa")


def prepare_offscreen_gl() -> None:
    """Use EGL unless MUJOCO_GL is set; effective only before mujoco is first imported."""
    if "mujoco" not in sys.modules:
        os.environ.setdefault("MUJOCO_GL", "egl")


@dataclass(frozen=True)
class VideoInfo:
    path: Path
    frames: int
    fps: int
    duration_s: float
    lost: str | None = None  # how the log was lossy (truncated, damaged, unusable messages), if it was


class TrunkVideo:
    """Frames of a MuJoCo model, filmed by a camera tracking its trunk, streamed into an MP4.

    Call `frame(data)` whenever the picture should advance (from a log replay, or once every
    1/fps s of simulated time from a running loop); use as a context manager so the file is finished.
    """

    def __init__(self, model: Any, out_path: Path, fps: int = FPS, width_px: int = WIDTH_PX,
                 height_px: int = HEIGHT_PX) -> None:
        import mujoco

        try:
            import imageio_ffmpeg
        except ImportError:
            raise InputError("video needs imageio-ffmpeg: pip install 'quadcal[video]'") from None
        self._mj = mujoco
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, width_px)
        model.vis.global_.offheight = max(model.vis.global_.offheight, height_px)
        try:
            self._renderer = mujoco.Renderer(model, height_px, width_px)
        except Exception as exc:  # GL context creation: a missing library or display, whatever the backend says
            gl = os.environ.get("MUJOCO_GL", "unset")
            raise BackendError(f"offscreen rendering failed (MUJOCO_GL={gl}): {exc}; set MUJOCO_GL=egl before "
                               "mujoco is imported, with libegl1 libegl-mesa0 libgl1-mesa-dri installed") from None
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        self.camera.trackbodyid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "trunk")
        self.camera.distance, self.camera.azimuth = CAMERA_DISTANCE_M, CAMERA_AZIMUTH_DEG
        self.camera.elevation = CAMERA_ELEVATION_DEG
        self.path = Path(out_path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.fps = fps
        self.frames = 0
        self._writer = imageio_ffmpeg.write_frames(str(self.path), (width_px, height_px), fps=fps,
                                                   codec="libx264", pix_fmt_out="yuv420p", quality=7)
        self._writer.send(None)

    def frame(self, data: Any) -> None:
        """Render the model in the pose `data` holds (kinematics are recomputed here) and append it."""
        self._mj.mj_kinematics(self._renderer.model, data)
        self._mj.mj_comPos(self._renderer.model, data)  # the tracking camera aims at the trunk's subtree CoM
        self._renderer.update_scene(data, camera=self.camera)
        self._writer.send(np.ascontiguousarray(self._renderer.render()).tobytes())
        self.frames += 1

    def close(self) -> None:
        self._writer.close()
        self._renderer.close()

    def __enter__(self) -> TrunkVideo:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


def render_log_video(log_path: Path, out_path: Path, fps: int = FPS, width_px: int = WIDTH_PX,
                     height_px: int = HEIGHT_PX) -> VideoInfo:
    """Replay a simulated run's log as an MP4 at `fps` frames per second of logged time."""
    import mujoco

    from quadcal.model.builder import MJCF_JOINT_NAMES, load_mujoco

    contents = read_log(Path(log_path))
    truth = contents.channels.get(TRUTH)
    if truth is None or truth.message_count == 0:
        raise LogError(f"{log_path}: no {TRUTH} poses: a video needs a simulated run's log")
    profile = _logged_profile(log_path, contents.metadata.get("profile", {}), contents.metadata.get("run", {}))
    model = load_mujoco(profile)
    data = mujoco.MjData(model)
    legs = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name) for name in MJCF_JOINT_NAMES]
    wheels = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, w.joint) for w in profile.wheels]
    leg_adr, wheel_adr = model.jnt_qposadr[legs], model.jnt_qposadr[wheels]
    wheel_angle_rad = np.zeros(len(wheels))
    q_joint_rad: np.ndarray | None = None
    t_state_ns = next_frame_ns = None
    skipped: Counter[str] = Counter()
    with TrunkVideo(model, out_path, fps, width_px, height_px) as video:
        for topic, t_ns, msg in iter_messages(log_path, {STATE, TRUTH}, skipped):
            if topic == STATE:
                q = _vector(msg, "q_joint_rad", len(legs))
                wheel_speed = _vector(msg, "wheel_speed_rad_s", len(wheels)) if wheels else np.zeros(0)
                if q is None or wheel_speed is None:
                    skipped[topic] += 1
                    continue
                if t_state_ns is not None:
                    wheel_angle_rad += wheel_speed * (t_ns - t_state_ns) * 1e-9
                q_joint_rad, t_state_ns = q, t_ns
                continue
            pos, quat = _vector(msg, "base_pos_world_m", 3), _vector(msg, "base_quat_wxyz", 4)
            if pos is None or quat is None:
                skipped[topic] += 1
                continue
            if next_frame_ns is None:
                next_frame_ns = t_ns
            if t_ns < next_frame_ns:
                continue
            data.qpos[0:3], data.qpos[3:7] = pos, quat
            if q_joint_rad is not None:
                data.qpos[leg_adr] = q_joint_rad
                data.qpos[wheel_adr] = wheel_angle_rad
            video.frame(data)
            next_frame_ns += int(1e9 / fps)
    unusable = (f"{sum(skipped.values())} messages were not JSON objects with finite poses and were skipped"
                if skipped else None)
    lost = "; ".join(filter(None, [contents.loss_line if contents.lossy else None, unusable])) or None
    return VideoInfo(path=video.path, frames=video.frames, fps=fps, duration_s=video.frames / fps, lost=lost)


def _vector(msg: dict[str, Any], key: str, size: int) -> np.ndarray | None:
    """msg[key] as a finite vector of `size` numbers, or None."""
    try:
        value = np.asarray(msg.get(key), dtype=float)
    except (TypeError, ValueError):
        return None
    return value if value.shape == (size,) and np.all(np.isfinite(value)) else None


def _logged_profile(log_path: Path, section: dict[str, str], run: dict[str, str]) -> Profile:
    """The resolved profile the run used, from the log's "profile" metadata. A relative model path is looked
    up as the loader would (the run's profile folder, then quadcal's data root); model files that have moved
    since are looked up by name in this installation's models/."""
    from quadcal.resources import data_root
    from quadcal.schema import load_dataclass

    if "resolved" not in section:
        raise LogError(f"{log_path}: no resolved profile in the log's metadata: not a quadcal run")
    try:
        resolved = json.loads(section["resolved"])
    except (ValueError, RecursionError):
        raise LogError(f"{log_path}: the profile in the log's metadata is not JSON") from None
    ref = metadata_value(run.get("profile_ref", "null"))
    profile = load_dataclass(Profile, resolved, f"{log_path}: profile")
    folders = ([Path(ref).parent] if isinstance(ref, str) and ref.endswith((".yaml", ".yml")) else []) + [data_root()]
    found = {}
    for f in dataclasses.fields(profile.model):
        path = getattr(profile.model, f.name)
        if path is None:
            continue
        candidates = [Path(path)] if Path(path).is_absolute() else [folder / path for folder in folders]
        found[f.name] = next((c for c in candidates if c.is_file()), data_root() / "models" / Path(path).name)
    return dataclasses.replace(profile, model=dataclasses.replace(profile.model, **found))
