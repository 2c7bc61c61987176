"""What calibrate-com and excite-inertia log of their procedures so that `quadcal log report` computes their
metrics again: typed traces (quadcal.experiments.trace) on topics the log keeps at float64, and the conversions
between a row and the calibration's own objects.

calibrate-com: one row per probe (the line's index in DIAGONALS order and every field of the Probe, its capture
state flattened), one per pose sample (PoseSample), and one per step of the script's progress (the weight it
carries, the IMU's tilt correction, whether the robot toppled, whether the estimate was made, whether the script
finished), each progress row holding the state so far. excite-inertia: one row per decimated excitation sample (the
window's index in the procedure's order and the SensorState fields the identification reads, with the commanded
wheel torques), and an end row when the script finished.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from quadcal.calibration.com_height import PoseSample
from quadcal.calibration.com_search import Probe
from quadcal.calibration.leveling import TiltCorrection
from quadcal.calibration.probe import ProbeState
from quadcal.experiments.trace import Trace
from quadcal.robot import SensorState

PROBE_TOPIC = "/calibrate_com/trace/probe"
POSE_TOPIC = "/calibrate_com/trace/pose"
PROGRESS_TOPIC = "/calibrate_com/trace/progress"
SAMPLE_TOPIC = "/excite_inertia/trace/sample"
END_TOPIC = "/excite_inertia/trace/end"
LEGS = "legs FR, FL, RR, RL × hip, thigh, calf"


@dataclass(kw_only=True)
class ProbeTraceRows(Trace):
    """One row per probe of the CoM search (quadcal.calibration.com_search.Probe)."""

    line: np.ndarray
    x_m: np.ndarray
    com_positive: np.ndarray
    rate_rad_s: np.ndarray
    waited_s: np.ndarray
    caught: np.ndarray
    t_lift_s: np.ndarray
    q_joint_rad: np.ndarray
    dq_joint_rad_s: np.ndarray
    quat_wxyz: np.ndarray
    gyro_rad_s: np.ndarray
    tilt_rad: np.ndarray
    tilt_sigma_rad: np.ndarray
    tries: np.ndarray
    ambiguous: np.ndarray
    DTYPES = {"line": np.int64, "com_positive": bool, "caught": bool, "tries": np.int64, "ambiguous": bool}
    SHAPES: ClassVar[dict[str, tuple[int, ...]]] = {
        "line": (), "x_m": (), "com_positive": (), "rate_rad_s": (), "waited_s": (), "caught": (), "t_lift_s": (),
        "q_joint_rad": (12,), "dq_joint_rad_s": (12,), "quat_wxyz": (4,), "gyro_rad_s": (3,), "tilt_rad": (),
        "tilt_sigma_rad": (), "tries": (), "ambiguous": ()}
    DESCRIPTIONS = {
        "line": "the support line's index (FR-RL 0, FL-RR 1)", "x_m": "probed support-line offset, m",
        "com_positive": "the CoM lies on the positive side", "rate_rad_s": "tipping rate at the read, rad/s",
        "waited_s": "time waited on two feet, s", "caught": "the probe tipped past the catch threshold",
        "t_lift_s": "backend time of the lift, s", "q_joint_rad": f"capture state: joint angles, rad; {LEGS}",
        "dq_joint_rad_s": f"capture state: joint velocities, rad/s; {LEGS}",
        "quat_wxyz": "capture state: levelled IMU quaternion (w, x, y, z)",
        "gyro_rad_s": "capture state: gyro less its bias, rad/s, base frame", "tilt_rad": "tilt evidence, rad",
        "tilt_sigma_rad": "its standard deviation, rad", "tries": "lifts at this x_m",
        "ambiguous": "the side stayed within the noise"}

    def add(self, line: int, probe: Probe) -> None:
        s = probe.at_liftoff
        self.append(line=line, x_m=probe.x_m, com_positive=probe.com_positive, rate_rad_s=probe.rate_rad_s,
                    waited_s=probe.waited_s, caught=probe.caught, t_lift_s=probe.t_lift_s, q_joint_rad=s.q_joint_rad,
                    dq_joint_rad_s=s.dq_joint_rad_s, quat_wxyz=s.quat_wxyz, gyro_rad_s=s.gyro_rad_s,
                    tilt_rad=probe.tilt_rad, tilt_sigma_rad=probe.tilt_sigma_rad, tries=probe.tries,
                    ambiguous=probe.ambiguous)

    def probes(self) -> list[tuple[int, Probe]]:
        """(line index, Probe) per row, as `add` took them."""
        return [(int(self.line[i]), Probe(
            x_m=float(self.x_m[i]), com_positive=bool(self.com_positive[i]), rate_rad_s=float(self.rate_rad_s[i]),
            waited_s=float(self.waited_s[i]), caught=bool(self.caught[i]), t_lift_s=float(self.t_lift_s[i]),
            at_liftoff=ProbeState(self.q_joint_rad[i].copy(), self.dq_joint_rad_s[i].copy(),
                                  self.quat_wxyz[i].copy(), self.gyro_rad_s[i].copy()),
            tilt_rad=float(self.tilt_rad[i]), tilt_sigma_rad=float(self.tilt_sigma_rad[i]),
            tries=int(self.tries[i]), ambiguous=bool(self.ambiguous[i]))) for i in range(self.n)]


@dataclass(kw_only=True)
class PoseTraceRows(Trace):
    """One row per pose sample of the CoM height (quadcal.calibration.com_height.PoseSample)."""

    rpy_rad: np.ndarray
    cop_m: np.ndarray
    com_nominal_m: np.ndarray
    r_tilt: np.ndarray
    from_beyond: np.ndarray
    imu_tilt: np.ndarray
    DTYPES = {"from_beyond": bool, "imu_tilt": bool}
    SHAPES: ClassVar[dict[str, tuple[int, ...]]] = {
        "rpy_rad": (2,), "cop_m": (2,), "com_nominal_m": (2,), "r_tilt": (3, 3), "from_beyond": (), "imu_tilt": ()}
    DESCRIPTIONS = {
        "rpy_rad": "commanded roll, pitch, rad", "cop_m": "mean centre of pressure, m, heading frame (x, y)",
        "com_nominal_m": "mean R_t c_nom, m, heading frame (x, y)", "r_tilt": "mean tilt rotation R_t, rows",
        "from_beyond": "arrived moving toward level", "imu_tilt": "R_t from the IMU (else from the feet's plane)"}

    def add(self, pose: PoseSample) -> None:
        self.append(rpy_rad=pose.rpy_rad, cop_m=pose.cop_m, com_nominal_m=pose.com_nominal_m, r_tilt=pose.r_tilt,
                    from_beyond=pose.from_beyond, imu_tilt=pose.imu_tilt)

    def poses(self) -> list[PoseSample]:
        return [PoseSample((float(self.rpy_rad[i, 0]), float(self.rpy_rad[i, 1])), self.cop_m[i].copy(),
                           self.com_nominal_m[i].copy(), self.r_tilt[i].copy(), bool(self.from_beyond[i]),
                           bool(self.imu_tilt[i]))
                for i in range(self.n)]


@dataclass(kw_only=True)
class ProgressTraceRows(Trace):
    """One row per step of the CoM script's progress, each holding the state so far."""

    t_s: np.ndarray
    weight_n: np.ndarray
    tilt_correction_wxyz: np.ndarray
    tilt_correction_rad: np.ndarray
    toppled: np.ndarray
    estimated: np.ndarray
    finished: np.ndarray
    DTYPES = {"toppled": bool, "estimated": bool, "finished": bool}
    SHAPES: ClassVar[dict[str, tuple[int, ...]]] = {
        "t_s": (), "weight_n": (), "tilt_correction_wxyz": (4,), "tilt_correction_rad": (), "toppled": (),
        "estimated": (), "finished": ()}
    DESCRIPTIONS = {
        "t_s": "backend time, s", "weight_n": "the weight the stance carries, N",
        "tilt_correction_wxyz": "the IMU's tilt correction, quaternion (w, x, y, z)",
        "tilt_correction_rad": "its angle, rad", "toppled": "the robot fell over and the search stopped",
        "estimated": "the estimate was made from the probes and poses", "finished": "the script finished"}

    def add(self, t_s: float, weight_n: float, leveling: TiltCorrection, toppled: bool, estimated: bool,
            finished: bool) -> None:
        self.append(t_s=t_s, weight_n=weight_n, tilt_correction_wxyz=leveling.quat_wxyz,
                    tilt_correction_rad=leveling.angle_rad, toppled=toppled, estimated=estimated, finished=finished)

    def leveling(self) -> TiltCorrection:
        """The newest row's tilt correction."""
        return TiltCorrection(self.tilt_correction_wxyz[-1].copy(), float(self.tilt_correction_rad[-1]))


@dataclass(kw_only=True)
class ExcitationRows(Trace):
    """One row per decimated excitation sample: the window's index and what the identification reads."""

    window: np.ndarray
    t_s: np.ndarray
    q_joint_rad: np.ndarray
    dq_joint_rad_s: np.ndarray
    tau_joint_nm: np.ndarray
    imu_quat_wxyz: np.ndarray
    imu_gyro_rad_s: np.ndarray
    imu_acc_m_s2: np.ndarray
    tau_wheel_nm: np.ndarray
    DTYPES = {"window": np.int64}
    DESCRIPTIONS = {
        "window": "the excitation window's index, in the procedure's order (axes, then frequencies)",
        "t_s": "backend time, s", "q_joint_rad": f"joint angles, rad; {LEGS}",
        "dq_joint_rad_s": f"joint velocities, rad/s; {LEGS}", "tau_joint_nm": f"measured joint torques, N m; {LEGS}",
        "imu_quat_wxyz": "IMU attitude, quaternion (w, x, y, z)", "imu_gyro_rad_s": "IMU rates, rad/s, base frame",
        "imu_acc_m_s2": "IMU specific force, m/s², base frame",
        "tau_wheel_nm": "commanded wheel torques, N m; one per profile wheel"}

    @staticmethod
    def shapes(n_wheels: int) -> dict[str, tuple[int, ...]]:
        return {"window": (), "t_s": (), "q_joint_rad": (12,), "dq_joint_rad_s": (12,), "tau_joint_nm": (12,),
                "imu_quat_wxyz": (4,), "imu_gyro_rad_s": (3,), "imu_acc_m_s2": (3,), "tau_wheel_nm": (n_wheels,)}

    def add(self, window: int, state: SensorState, tau_wheel_nm: np.ndarray) -> None:
        self.append(window=window, t_s=state.t_s, q_joint_rad=state.q_joint_rad, dq_joint_rad_s=state.dq_joint_rad_s,
                    tau_joint_nm=state.tau_joint_nm, imu_quat_wxyz=state.imu_quat_wxyz,
                    imu_gyro_rad_s=state.imu_gyro_rad_s, imu_acc_m_s2=state.imu_acc_m_s2, tau_wheel_nm=tau_wheel_nm)

    def samples(self, window: int) -> list[tuple[SensorState, np.ndarray]]:
        """The window's (state, commanded wheel torques) in order; the states hold what `add` kept."""
        return [(SensorState(float(self.t_s[i]), self.q_joint_rad[i].copy(), self.dq_joint_rad_s[i].copy(),
                             self.tau_joint_nm[i].copy(), self.imu_quat_wxyz[i].copy(), self.imu_gyro_rad_s[i].copy(),
                             self.imu_acc_m_s2[i].copy()), self.tau_wheel_nm[i].copy())
                for i in np.flatnonzero(self.window == window)]


@dataclass(kw_only=True)
class EndRows(Trace):
    """One row when a script finished."""

    t_s: np.ndarray
    SHAPES: ClassVar[dict[str, tuple[int, ...]]] = {"t_s": ()}
    DESCRIPTIONS = {"t_s": "backend time the script finished, s"}
