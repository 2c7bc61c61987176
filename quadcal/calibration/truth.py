"""Simulation ground truth for calibration metrics: the MuJoCo robot (MJCF + simulation.payloads).

With the base at the identity pose and the joints at q, for the robot's bodies (mass m_b, CoM x_b, principal
inertia D_b with axes R_b):
    c = Σ m_b x_b / Σ m_b,
    I_c = Σ [R_b D_b R_bᵀ + m_b (|r_b|² E − r_b r_bᵀ)],  r_b = x_b − c     (parallel-axis theorem),
the whole-robot CoM and its composite inertia about the CoM with the joints locked, in base axes. Never used
by a controller or an estimator; only `metrics()` calls it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadcal.model.builder import MJCF_JOINT_NAMES, load_mujoco
from quadcal.profile import Profile


@dataclass(frozen=True)
class MassTruth:
    mass_kg: float
    com_base_m: np.ndarray
    inertia_about_com_kgm2: np.ndarray


def mass_truth(profile: Profile, q_joint_rad: np.ndarray) -> MassTruth:
    """CoM and composite inertia of the simulated robot (payloads included) at joint angles q."""
    import mujoco

    model = load_mujoco(profile)
    data = mujoco.MjData(model)
    trunk = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "trunk")
    free = model.body_jntadr[trunk]
    adr = model.jnt_qposadr[free]
    data.qpos[adr:adr + 7] = [0, 0, 0, 1, 0, 0, 0]
    for name, q in zip(MJCF_JOINT_NAMES, q_joint_rad):
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        data.qpos[model.jnt_qposadr[j]] = q
    mujoco.mj_kinematics(model, data)
    bodies = [b for b in range(1, model.nbody) if _in_subtree(model, b, trunk)]
    m = model.body_mass[bodies]
    x = data.xipos[bodies]
    com = m @ x / m.sum()
    inertia = np.zeros((3, 3))
    for b, mb, xb in zip(bodies, m, x):
        rot = data.ximat[b].reshape(3, 3)
        r = xb - com
        inertia += rot @ np.diag(model.body_inertia[b]) @ rot.T + mb * (r @ r * np.eye(3) - np.outer(r, r))
    return MassTruth(float(m.sum()), com, inertia)


def _in_subtree(model, body: int, root: int) -> bool:
    while body > 0:
        if body == root:
            return True
        body = int(model.body_parentid[body])
    return False
