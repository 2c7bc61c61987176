"""What the CI-MPC observer hands the tracking controller and the odometry: the legs' gravity torques (against
MuJoCo's own bias forces, a second dynamics library, and with no joint-damping term), and the loaded feet gated
by the plan in force."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from quadcal.cimpc.observer import CentroidalObserver
from quadcal.cimpc.reference_library import load_reference
from quadcal.model.kinematics import RobotKinematics
from quadcal.profile import load_profile
from quadcal.robot import SensorState
from quadcal.rotations import rpy_to_quat_wxyz

ROOT = Path(__file__).resolve().parents[2]
Q_JOINT_RAD = np.array([0.1, 0.8, -1.6, -0.05, 0.9, -1.8, 0.05, 1.0, -1.7, -0.1, 0.7, -1.5])
ROLL_PITCH_YAW_RAD = (0.1, -0.15, 0.3)


class FixedForces:
    """A contact-force source that reads the same vertical forces (N) at every tick."""

    def __init__(self, forces_n: np.ndarray):
        self.forces_n = forces_n

    def vertical_n(self, state: SensorState) -> np.ndarray:
        return self.forces_n.copy()


def _observer(forces_n: np.ndarray) -> CentroidalObserver:
    profile = load_profile(ROOT / "profiles" / "a1.yaml").profile
    return CentroidalObserver(RobotKinematics(profile), 0.001, load_reference("trot").env, 0.05,
                              FixedForces(forces_n))  # type: ignore[arg-type]


def _state(dq_joint_rad_s: np.ndarray) -> SensorState:
    return SensorState(t_s=0.0, q_joint_rad=Q_JOINT_RAD.copy(), dq_joint_rad_s=dq_joint_rad_s,
                       tau_joint_nm=np.zeros(12), imu_quat_wxyz=np.asarray(rpy_to_quat_wxyz(*ROLL_PITCH_YAW_RAD)),
                       imu_gyro_rad_s=np.zeros(3), imu_acc_m_s2=np.array([0.0, 0.0, 9.81]),
                       wheel_speed_rad_s=np.zeros(0), foot_force_raw=np.zeros(4))


def _mujoco_gravity_nm() -> np.ndarray:
    """The leg rows of MuJoCo's bias force at rest (gravity alone) for the same joints and orientation."""
    import mujoco

    model = mujoco.MjModel.from_xml_path(str(ROOT / "models" / "a1.xml"))
    data = mujoco.MjData(model)
    data.qpos[:7] = [0.0, 0.0, 0.5, *rpy_to_quat_wxyz(*ROLL_PITCH_YAW_RAD)]
    data.qpos[7:19] = Q_JOINT_RAD
    mujoco.mj_forward(model, data)
    return np.array(data.qfrc_bias[6:18])


def test_the_leg_torques_are_gravity_alone_whatever_the_joint_speeds() -> None:
    """The same g(q) as MuJoCo's, at rest and with the legs moving at 10 rad/s (a cancelled damping b q̇ would add
    b × 10 N·m: 10 with the MJCF's b = 1)."""
    observer = _observer(np.full(4, 50.0))
    reference_nm = _mujoco_gravity_nm()
    assert np.abs(reference_nm).max() > 0.5  # the legs' weight is felt at this pose (up to 0.8 N·m)
    for dq in (np.zeros(12), np.full(12, 10.0)):
        observer.reset(_state(dq), np.zeros(3))
        view = observer.update(_state(dq))
        np.testing.assert_allclose(view.leg_gravity_nm, reference_nm, atol=1e-6)


@pytest.mark.parametrize("planned, expected", [
    (None, [True, True, True, False]),  # no plan yet: the force estimate alone
    (np.array([True, False, True, True]), [True, False, True, False]),  # both must say so
])
def test_a_foot_is_loaded_only_if_the_plan_in_force_loads_it(planned, expected) -> None:
    observer = _observer(np.array([50.0, 50.0, 50.0, 2.0]))  # RL reads below the 5 N threshold
    state = _state(np.zeros(12))
    observer.reset(state, np.zeros(3))
    assert observer.update(state, planned).loaded.tolist() == expected
