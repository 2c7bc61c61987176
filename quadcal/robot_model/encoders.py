"""Joint encoders and the motor board's torque estimate, as the Unitree MotorState reports them (q, dq, tauEst).

Per joint i, with n ~ N(0, 1) drawn fresh each call and Q_h(x) = h·rint(x/h) the grid of step h (Q_0(x) = x):

    q       = Q_hq(q_true)
    dq      = Q_hv(dq_true + σ_v n)
    tau_est = Q_hτ((1 + e_i) τ + σ_τ n')

e_i is the motor's torque-constant error drawn per run (draws.py), σ the config's noise standard deviations and
h its quanta (REALISM §1, §2). rint rounds half to even. A zero σ adds nothing (no draw, no `+ 0.0` that would
turn −0.0 into +0.0); with every parameter zero the outputs equal the inputs bit for bit.
"""

from __future__ import annotations

import numpy as np

from quadcal.jit import njit
from quadcal.robot_model.config import EncoderConfig

N_JOINTS = 12


@njit
def _quantized(x: float, quantum: float) -> float:
    """x on the grid of step quantum (nearest multiple, half to even); quantum 0 leaves x as it is."""
    if quantum == 0.0:
        return x
    return np.rint(x / quantum) * quantum


# params: (σ_v, σ_τ, h_q, h_v, h_τ); one array rather than five arguments, as numba's dispatch costs per argument
_SIGMA_V, _SIGMA_TAU, _H_Q, _H_V, _H_TAU = range(5)


@njit
def _measure(q_rad: np.ndarray, dq_rad_s: np.ndarray, tau_nm: np.ndarray, gain: np.ndarray, noise: np.ndarray,
             params: np.ndarray) -> np.ndarray:
    """Rows q, dq, tau_est (3, n) for (n,) inputs; noise holds 2n standard normals (dq's, then tau's), read only
    where a σ is non-zero."""
    n = q_rad.shape[0]
    sigma_v, sigma_tau = params[_SIGMA_V], params[_SIGMA_TAU]
    out = np.empty((3, n))
    for i in range(n):
        out[0, i] = _quantized(q_rad[i], params[_H_Q])
        dq = dq_rad_s[i]
        if sigma_v != 0.0:
            dq = dq + sigma_v * noise[i]
        out[1, i] = _quantized(dq, params[_H_V])
        tau = gain[i] * tau_nm[i]
        if sigma_tau != 0.0:
            tau = tau + sigma_tau * noise[n + i]
        out[2, i] = _quantized(tau, params[_H_TAU])
    return out


class EncoderModel:
    """The motor boards' q, dq and tauEst for the 12 leg joints (Unitree motor order), deterministic given rng."""

    def __init__(self, cfg: EncoderConfig, torque_constant_error: np.ndarray, rng: np.random.Generator) -> None:
        """torque_constant_error: e_i per motor (12,), the fraction by which tauEst over-reads the true torque."""
        error = np.array(torque_constant_error, dtype=np.float64)
        if error.shape != (N_JOINTS,):
            raise ValueError(f"torque_constant_error: expected shape ({N_JOINTS},), got {error.shape}")
        self._params = np.array([cfg.velocity_noise_std_rad_s, cfg.torque_noise_std_nm, cfg.position_quantum_rad,
                                 cfg.velocity_quantum_rad_s, cfg.torque_quantum_nm], dtype=np.float64)
        self._gain = 1.0 + error  # 1 + 0 is exactly 1, so a zero error multiplies τ by 1.0: bit-exact
        self._rng = rng
        self._noisy = cfg.velocity_noise_std_rad_s != 0.0 or cfg.torque_noise_std_nm != 0.0
        # one buffer refilled in place: a fresh 24-element draw per tick would allocate for nothing
        self._noise = np.zeros(2 * N_JOINTS)

    def measure(self, q_rad: np.ndarray, dq_rad_s: np.ndarray, tau_nm: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q rad, dq rad/s, tau_est N·m) as the motor boards report them, from the true joint angles, velocities
        and output torques (float64 (12,) each). The results are (12,) rows of one fresh block: nothing is shared
        with the inputs or with an earlier call."""
        if self._noisy:
            self._rng.standard_normal(out=self._noise)
        out = _measure(q_rad, dq_rad_s, tau_nm, self._gain, self._noise, self._params)
        return out[0], out[1], out[2]
