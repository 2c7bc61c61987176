"""A still robot's log under --sim realistic shows the profile's sensor models: gyro and accelerometer white noise
(σ within 10 %), encoder, velocity and tauEst grids (exact), and the foot sensors' affine map
raw = scale·F_z + offset with the run's drawn scale and offset from the log's own metadata (residual σ within 10 %
of the noise). Read from run.mcap alone: /state (what the robot reported), /truth (the physics) and the "sim"
metadata. Deterministic: compute time charged as none, foot drift off (so the residual is the white noise)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from quadcal.backends.mujoco_sim import MujocoBackend
from quadcal.experiments.base import Experiment
from quadcal.experiments.runner import run_experiment
from quadcal.model.standing import standing_start
from quadcal.profile import load_profile
from quadcal.record.reader import topic_arrays
from quadcal.record.summarize import summarize
from quadcal.robot import Command

STAND_S, SKIP_S = 3.0, 1.0  # the first second settles the stance


@dataclass(frozen=True)
class Params:
    seed: int = 0


class StillStand(Experiment):
    name = "still-stand"
    max_duration_s = STAND_S

    def setup(self, ctx: Any) -> None:
        self.q = np.tile(ctx.profile.gains.stand_q_rad, 4)

    def step(self, ctx: Any, state: Any) -> Command:
        return Command.joint_pd(self.q, 60.0, 2.0, ctx.backend.n_wheels)


@pytest.fixture(scope="module")
def still_log(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Any]:
    tmp = tmp_path_factory.mktemp("still")
    path = tmp / "still.yaml"
    path.write_text("inherits: a1\nname: a1_still\nsimulation:\n  timing: {compute: none}\n"
                    "  foot_sensors: {drift_walk_raw_per_sqrt_s: 0}\n")
    pf = load_profile(str(path))
    backend = MujocoBackend(pf.profile, start=standing_start(pf.profile), sim="realistic", seed=11)
    run_experiment(StillStand(), backend, pf, Params(seed=11), tmp / "run", command_line="test")
    return tmp / "run" / "run.mcap", pf.profile


def _aligned(log: Path, state_fields: list[str], truth_fields: list[str]) -> tuple[dict, dict]:
    """/state and /truth rows of the same ticks after SKIP_S (the log's last /state, the safe stop's, has no
    /truth)."""
    state = topic_arrays(log, "/state", ["t_s", *state_fields])
    truth = topic_arrays(log, "/truth", ["t_s", *truth_fields])
    common = np.intersect1d(state["t_s"], truth["t_s"])
    common = common[common >= SKIP_S]
    pick = [np.searchsorted(a["t_s"], common) for a in (state, truth)]
    return ({k: v[pick[0]] for k, v in state.items()}, {k: v[pick[1]] for k, v in truth.items()})


def test_imu_white_noise_matches_the_profile(still_log) -> None:
    log, profile = still_log
    state, truth = _aligned(log, ["imu_gyro_rad_s", "imu_acc_m_s2"], ["base_ang_vel_base_rad_s"])
    gyro_err = state["imu_gyro_rad_s"] - truth["base_ang_vel_base_rad_s"]
    imu = profile.simulation.imu
    np.testing.assert_allclose(gyro_err.std(axis=0), imu.gyro_noise_std_rad_s, rtol=0.10)
    # standing still the true specific force is constant to far below the noise: the spread is the noise
    np.testing.assert_allclose(state["imu_acc_m_s2"].std(axis=0), imu.acc_noise_std_m_s2, rtol=0.10)


def test_encoder_velocity_and_torque_readings_lie_on_their_grids(still_log) -> None:
    log, profile = still_log
    state = topic_arrays(log, "/state", ["q_joint_rad", "dq_joint_rad_s", "tau_joint_nm"])
    enc = profile.simulation.encoders
    for key, quantum in (("q_joint_rad", enc.position_quantum_rad), ("dq_joint_rad_s", enc.velocity_quantum_rad_s),
                         ("tau_joint_nm", enc.torque_quantum_nm)):
        steps = state[key] / quantum
        assert np.abs(steps - np.round(steps)).max() < 1e-6, key
        assert len(np.unique(state[key][:, 2])) > 3, key  # not constant: the grid is tested on moving values


def test_foot_sensors_follow_the_drawn_affine_map(still_log) -> None:
    log, profile = still_log
    draw = json.loads(summarize(log).metadata["sim"]["draw"])
    scale, offset = np.array(draw["foot_scale_raw_per_n"]), np.array(draw["foot_offset_raw"])
    state, truth = _aligned(log, ["foot_force_raw"], ["foot_force_n"])
    raw, force = state["foot_force_raw"], truth["foot_force_n"]
    assert np.all(raw == np.round(raw)) and np.all(force > 15.0)  # integers, every foot loaded
    residual = raw - (scale * force + offset)
    sigma = profile.simulation.foot_sensors.noise_std_raw
    expected = np.sqrt(sigma ** 2 + 1.0 / 12.0)  # white noise plus rounding to whole units
    np.testing.assert_allclose(residual.std(axis=0), expected, rtol=0.10)
    assert np.all(np.abs(residual.mean(axis=0)) < 4 * expected / np.sqrt(len(raw)) + 0.05)
