"""The IMU as the controller reads it: gyro and accelerometer with bias, bias random walk and white noise, and
the onboard 6-axis attitude filter that turns those readings into the reported quaternion (REALISM.md §3).

Readings, per call k (base frame):
    gyro_k = ω_k + b_g,k + σ_g n_k        acc_k = a_k + b_a,k + σ_a m_k        (n, m ~ N(0, I₃))
    b_·,k+1 = b_·,k + w_· √dt ν_k        (b_·,0 = the run's drawn bias; reading k uses b_·,k, then it walks)
a is specific force (+g up at rest, 0 in free fall).

Filter (a complementary filter; Unitree's is unpublished), on the readings only:
    1. propagate with the measured rate, exact exponential map: q ← q ⊗ (cos(|ω|dt/2), sin(|ω|dt/2) ω/|ω|);
    2. when | |acc| − g | < filter_acc_window_m_s2, tilt toward the accelerometer's up direction: with
       u = R(q) acc/|acc| (where the filter thinks the measured up points, world frame) and α = ∠(u, e_z),
       q ← Rot(u × e_z, f α) ⊗ q with f = 1 − exp(−filter_gain_per_s · dt), so a tilt error decays as
       exp(−gain·t). The correction axis is horizontal: yaw is never pulled toward anything and drifts with the
       gyro bias; outside the window (free fall, hard acceleration) roll and pitch follow the gyro alone.
The quaternion (w, x, y, z, base → world) is normalized each call and continues from the reset quaternion's
sign (no w ≥ 0 flip).
"""

from __future__ import annotations

import math

import numpy as np

from quadcal.constants import GRAVITY_M_S2
from quadcal.jit import njit
from quadcal.robot_model.config import ImuConfig

# Normals are drawn in blocks (one Generator call per block, not four per tick); the block size is fixed, so
# a run's readings depend only on the Generator's seed.
_TICKS_PER_BLOCK = 256
_NORMALS_PER_TICK = 12  # gyro noise, acc noise, gyro walk, acc walk (3 each)


@njit
def _imu_step(state: np.ndarray, normals: np.ndarray, row: int, gyro_true: np.ndarray, acc_true: np.ndarray,
              dt: float, params: np.ndarray, quat_out: np.ndarray, gyro_out: np.ndarray,
              acc_out: np.ndarray) -> None:
    """One call of the module docstring's maths. state (10,): filter quaternion, gyro bias, acc bias (updated in
    place); params: σ_g, σ_a, w_g, w_a, gain, acc window, g."""
    gyro_std, acc_std, gyro_walk, acc_walk = params[0], params[1], params[2], params[3]
    gain, window, g = params[4], params[5], params[6]
    noise = normals[row]
    sqrt_dt = math.sqrt(dt)
    for i in range(3):
        gyro_out[i] = gyro_true[i] + state[4 + i] + gyro_std * noise[i]
        acc_out[i] = acc_true[i] + state[7 + i] + acc_std * noise[3 + i]
        state[4 + i] += gyro_walk * sqrt_dt * noise[6 + i]
        state[7 + i] += acc_walk * sqrt_dt * noise[9 + i]

    w, x, y, z = state[0], state[1], state[2], state[3]
    ox, oy, oz = gyro_out[0], gyro_out[1], gyro_out[2]
    rate = math.sqrt(ox * ox + oy * oy + oz * oz)
    if rate > 0.0:  # q ⊗ δq, δq = (c, s ω)
        c = math.cos(0.5 * rate * dt)
        s = math.sin(0.5 * rate * dt) / rate
        dx, dy, dz = s * ox, s * oy, s * oz
        w, x, y, z = (w * c - x * dx - y * dy - z * dz, w * dx + x * c + y * dz - z * dy,
                      w * dy - x * dz + y * c + z * dx, w * dz + x * dy - y * dx + z * c)

    ax, ay, az = acc_out[0], acc_out[1], acc_out[2]
    acc_norm = math.sqrt(ax * ax + ay * ay + az * az)
    if gain > 0.0 and abs(acc_norm - g) < window:
        ax, ay, az = ax / acc_norm, ay / acc_norm, az / acc_norm
        # u = R(q) a = a + 2w (r × a) + 2 r × (r × a), r = (x, y, z)
        tx, ty, tz = 2.0 * (y * az - z * ay), 2.0 * (z * ax - x * az), 2.0 * (x * ay - y * ax)
        ux = ax + w * tx + (y * tz - z * ty)
        uy = ay + w * ty + (z * tx - x * tz)
        uz = az + w * tz + (x * ty - y * tx)
        horizontal = math.sqrt(ux * ux + uy * uy)
        if horizontal > 0.0:
            nx, ny = uy / horizontal, -ux / horizontal  # (u × e_z)/|u × e_z|
        else:  # u = ±e_z: nothing to correct, or upside down (any horizontal axis)
            nx, ny = 1.0, 0.0
        half = 0.5 * (1.0 - math.exp(-gain * dt)) * math.atan2(horizontal, uz)
        cw, sw = math.cos(half), math.sin(half)
        px, py = sw * nx, sw * ny  # Δq = (cw, px, py, 0); q ← Δq ⊗ q
        w, x, y, z = (cw * w - px * x - py * y, cw * x + px * w + py * z,
                      cw * y + py * w - px * z, cw * z + px * y - py * x)

    norm = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    state[0], state[1], state[2], state[3] = w, x, y, z
    quat_out[0], quat_out[1], quat_out[2], quat_out[3] = w, x, y, z


class ImuModel:
    """One run's IMU: readings and the onboard filter's quaternion, deterministic given `rng`.

    With every parameter zero (no noise, no walk, filter gain 0) and zero drawn biases the model is the ideal IMU:
    `measure` then returns copies of its inputs, the quaternion being the true one it is handed. That pass-through
    is the only use of the true orientation; otherwise the quaternion comes from the readings alone.
    """

    def __init__(self, cfg: ImuConfig, gyro_bias_rad_s: np.ndarray, acc_bias_m_s2: np.ndarray,
                 rng: np.random.Generator) -> None:
        self._gyro_bias_rad_s = np.array(gyro_bias_rad_s, dtype=float)
        self._acc_bias_m_s2 = np.array(acc_bias_m_s2, dtype=float)
        if self._gyro_bias_rad_s.shape != (3,) or self._acc_bias_m_s2.shape != (3,):
            raise ValueError("ImuModel: gyro_bias_rad_s and acc_bias_m_s2 must each have 3 elements")
        self._params = np.array([cfg.gyro_noise_std_rad_s, cfg.acc_noise_std_m_s2,
                                 cfg.gyro_bias_walk_rad_s_per_sqrt_s, cfg.acc_bias_walk_m_s2_per_sqrt_s,
                                 cfg.filter_gain_per_s, cfg.filter_acc_window_m_s2, GRAVITY_M_S2])
        self.ideal = not (self._params[:5].any() or self._gyro_bias_rad_s.any() or self._acc_bias_m_s2.any())
        self._rng = rng
        self._normals = np.empty((_TICKS_PER_BLOCK, _NORMALS_PER_TICK))
        self._row = _TICKS_PER_BLOCK  # the first measure draws the first block
        self._state = np.empty(10)
        self.reset(np.array([1.0, 0.0, 0.0, 0.0]))

    def reset(self, quat_wxyz: np.ndarray) -> None:
        """Start the filter converged at `quat_wxyz` (normalized) and the biases at their drawn values."""
        q = np.asarray(quat_wxyz, dtype=float)
        self._state[0:4] = q / np.linalg.norm(q)
        self._state[4:7] = self._gyro_bias_rad_s
        self._state[7:10] = self._acc_bias_m_s2

    def measure(self, gyro_true_rad_s: np.ndarray, acc_true_m_s2: np.ndarray, dt_s: float,
                quat_true_wxyz: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(quat_wxyz from the onboard filter, gyro rad/s, acc m/s²) as read, after `dt_s` since the last call.

        gyro_true, acc_true: the true rate and specific force at the IMU, base frame, float64 (3,) arrays (the
        compiled step takes no other type). quat_true_wxyz: the true base orientation, returned (copied) only by
        the ideal model, never used otherwise.
        """
        if self.ideal:
            return (np.array(quat_true_wxyz, dtype=float), np.array(gyro_true_rad_s, dtype=float),
                    np.array(acc_true_m_s2, dtype=float))
        if self._row == _TICKS_PER_BLOCK:
            self._normals = self._rng.standard_normal((_TICKS_PER_BLOCK, _NORMALS_PER_TICK))
            self._row = 0
        quat, gyro, acc = np.empty(4), np.empty(3), np.empty(3)
        _imu_step(self._state, self._normals, self._row, gyro_true_rad_s, acc_true_m_s2, dt_s, self._params,
                  quat, gyro, acc)
        self._row += 1
        return quat, gyro, acc
