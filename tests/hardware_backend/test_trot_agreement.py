"""The MPC trot over the emulator (UDP + CAN, lockstep, the hardware path's soft start during the stand) gives the
MuJoCo backend's metrics, the estimator's distance and speed error included. The profile waits for every
answer (the emulator takes about a control period to give one here): a tick acting on the answer to the
command before would put a tick's delay into the loop. The hardware run's summary and report carry the link's
counters at the end; the MuJoCo run's have none."""

from __future__ import annotations

import json

import pytest

REL_TOL = 0.05
TROT = ["run-mpc", "--duration", "2.5", "--json"]  # 1 s stand, 1 s ramp to 0.3 m/s, 0.5 s at speed
AGREE = ("peak_roll_error_rad", "peak_pitch_error_rad", "rms_attitude_error_rad", "wheel_speed_max_rpm",
         "wheel_torque_saturation_frac", "estimated_distance_m", "estimated_mean_speed_error_mps")


def test_trot_over_the_emulator_agrees_with_mujoco(cli, hw, hw_profile, emulator, tmp_path):
    path = hw_profile(reply_wait_ms=10.0)
    code, out, err = cli([*TROT, "--profile", str(path), "--sim", "ideal", "--out", str(tmp_path / "mujoco")])
    assert code == 0, err
    sim_summary = json.loads(out)
    sim = sim_summary["metrics"]
    em = emulator(path, "--start", "stand")
    code, out, err = cli([*TROT, *hw.hardware_args(path, em, tmp_path / "hardware")])
    em.stop()
    assert code == 0, err
    summary = json.loads(out)
    real, link = summary["metrics"], summary["link"]
    assert sim_summary["link"] is None and link == hw.messages(tmp_path / "hardware", "/link")[-1]
    report = (tmp_path / "hardware" / "report.md").read_text()
    assert "## Link" in report and f"| behind_ticks | {link['behind_ticks']} |" in report
    assert "## Link" not in (tmp_path / "mujoco" / "report.md").read_text()
    assert not sim["fell"] and not real["fell"]
    for key in AGREE:
        assert real[key] == pytest.approx(sim[key], rel=REL_TOL, abs=1e-9), (key, link)
