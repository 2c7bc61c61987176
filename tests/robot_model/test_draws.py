"""A run's drawn constants: reproducible from the seed, inside their ranges, one parameter changing only its own."""

from __future__ import annotations

import dataclasses

import numpy as np

from quadcal.robot_model.config import RobotModelConfig
from quadcal.robot_model.draws import draw_model, model_streams


def _draw(cfg: RobotModelConfig, seed: int):
    return draw_model(cfg, model_streams(seed)["draws"])


def test_same_seed_same_draw_other_seed_other_draw() -> None:
    cfg = RobotModelConfig()
    a, b, c = _draw(cfg, 7), _draw(cfg, 7), _draw(cfg, 8)
    assert a.as_dict() == b.as_dict()
    assert not np.array_equal(a.joint_strength_scale, c.joint_strength_scale)


def test_draws_lie_in_their_ranges() -> None:
    cfg = RobotModelConfig()
    for seed in range(20):
        d = _draw(cfg, seed)
        assert np.all((0.9 <= d.joint_strength_scale) & (d.joint_strength_scale <= 1.1))
        assert np.all((-22 <= d.foot_offset_raw) & (d.foot_offset_raw <= -1))
        assert np.array_equal(d.foot_offset_raw, np.round(d.foot_offset_raw))
        assert d.ground_friction is not None and 0.6 <= d.ground_friction <= 0.85


def test_changing_one_parameter_changes_only_its_own_values() -> None:
    cfg = RobotModelConfig()
    quiet = dataclasses.replace(cfg, imu=dataclasses.replace(cfg.imu, gyro_bias_std_rad_s=0.0))
    a, b = _draw(cfg, 3), _draw(quiet, 3)
    assert np.all(b.gyro_bias_rad_s == 0.0)
    assert np.array_equal(a.acc_bias_m_s2, b.acc_bias_m_s2)
    assert np.array_equal(a.joint_strength_scale, b.joint_strength_scale)
    assert a.ground_friction == b.ground_friction


def test_the_zero_model_draws_nothing_to_add() -> None:
    d = _draw(RobotModelConfig.zero(), 5)
    assert np.all(d.gyro_bias_rad_s == 0) and np.all(d.acc_bias_m_s2 == 0)
    assert np.all(d.joint_strength_scale == 1.0) and np.all(d.joint_torque_constant_error == 0.0)
    assert np.all(d.foot_scale_raw_per_n == 1.0) and np.all(d.foot_offset_raw == 0.0)
    assert d.ground_friction is None


def test_streams_are_independent_of_each_other() -> None:
    s = model_streams(11)
    assert s["imu"].random() != s["encoders"].random()
