"""Time `quadcal log summarize` on a 60 s 1 kHz log and `quadcal log compare` (tables + overlay plot) on two; JSON.

The logs are synthetic but laid out as the runner writes them: /state, /command and /truth at 1 kHz,
/tf at 50 Hz, a "free fall detected" event, and the run/params/profile/metrics/outcome metadata.
Targets: summarize < 1 s, compare of two logs < 2 s, timed in-process (best of N) and as whole
`quadcal` processes (import time included).
"""

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from quadcal.record.schemas import COMMAND_SCHEMA, STATE_SCHEMA, TRUTH_SCHEMA
from quadcal.record.writer import Recorder

RATE_HZ = 1000


def write_log(path: Path, duration_s: float, pitch_rad: float) -> Path:
    """A runner-shaped log whose pitch decays from `pitch_rad` after a free fall at 1 s."""
    params = {"height_m": 0.5, "pitch_rad": pitch_rad, "wheels": True, "seed": 0}
    metadata = {"run": {"command": json.dumps("drop-test"), "profile": json.dumps("a1_rw"),
                        "backend": json.dumps("mujoco")},
                "params": {k: json.dumps(v) for k, v in params.items()},
                "profile": {"resolved": json.dumps({"name": "a1_rw"})}}
    with Recorder(path, metadata=metadata) as rec:
        rec.add_channel("/state", "quadcal.SensorState", STATE_SCHEMA)
        rec.add_channel("/command", "quadcal.Command", COMMAND_SCHEMA)
        rec.add_channel("/truth", "quadcal.GroundTruth", TRUTH_SCHEMA)
        zeros12, zeros4 = np.zeros(12), np.zeros(4)
        for i in range(int(duration_s * RATE_HZ)):
            t_s = i / RATE_HZ
            t_ns = i * 1_000_000
            pitch = pitch_rad * np.exp(-max(t_s - 1.0, 0.0) * 3.0)
            quat = np.array([np.cos(pitch / 2), 0.0, np.sin(pitch / 2), 0.0])
            rec.write("/state", t_ns, {"t_s": t_s, "q_joint_rad": zeros12, "dq_joint_rad_s": zeros12,
                                       "tau_joint_nm": zeros12, "imu_quat_wxyz": quat, "imu_gyro_rad_s": np.zeros(3),
                                       "imu_acc_m_s2": np.array([0, 0, 9.81]), "wheel_speed_rad_s": np.zeros(2),
                                       "foot_force_raw": zeros4})
            rec.write("/command", t_ns, {"tau_joint_nm": zeros12, "q_des_rad": zeros12, "dq_des_rad_s": zeros12,
                                         "kp_nm_per_rad": zeros12, "kd_nm_s_per_rad": zeros12,
                                         "tau_wheel_nm": np.array([0.0, -pitch]), "damping_only": 0})
            rec.write("/truth", t_ns, {"t_s": t_s, "base_pos_world_m": np.array([0, 0, 0.5]), "base_quat_wxyz": quat,
                                       "base_lin_vel_world_m_s": np.zeros(3), "base_ang_vel_base_rad_s": np.zeros(3),
                                       "com_world_m": np.zeros(3), "foot_contact": [0, 0, 0, 0],
                                       "non_foot_contact": 0})
            if i % 20 == 0:
                rec.log_event(t_ns, f"pitch {pitch:.3f} rad")
            if i == RATE_HZ:
                rec.log_event(t_ns, f"free fall detected: roll 0.000 rad, pitch {pitch_rad:.3f} rad")
        metrics = {"fraction_of_limit": {"pitch": 1.0 - pitch_rad}, "touchdown_attitude_error_rad": {"norm": 0.1}}
        rec.add_metadata("metrics", {k: json.dumps(v) for k, v in metrics.items()})
        rec.add_metadata("outcome", {"duration_s": json.dumps(duration_s), "ticks": json.dumps(i + 1)})
    return path


def timed(fn) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--duration", type=float, default=60.0, help="log length (s)")
    parser.add_argument("--repeat", type=int, default=3, help="best of N")
    args = parser.parse_args()
    from quadcal.record.compare import compare_logs, to_markdown
    from quadcal.record.signals import load_signals, plot_signals
    from quadcal.record.summarize import summarize

    with tempfile.TemporaryDirectory() as tmp:
        a = write_log(Path(tmp) / "a.mcap", args.duration, 0.6)
        b = write_log(Path(tmp) / "b.mcap", args.duration, 0.4)

        def compare() -> None:
            to_markdown(compare_logs([a, b]))
            plot_signals([load_signals(a), load_signals(b)], Path(tmp) / "compare.png")

        summarize_s = min(timed(lambda: summarize(a)) for _ in range(args.repeat))
        compare_s = min(timed(compare) for _ in range(args.repeat))
        cli = [sys.executable, "-m", "quadcal", "log"]
        summarize_cli_s = min(timed(lambda: subprocess.run([*cli, "summarize", str(a)], check=True,
                                                           capture_output=True)) for _ in range(args.repeat))
        compare_cli_s = min(timed(lambda: subprocess.run(
            [*cli, "compare", str(a), str(b), "--md", "--plot", str(Path(tmp) / "cli.png")], check=True,
            capture_output=True)) for _ in range(args.repeat))
        print(json.dumps({
            "log_duration_s": args.duration, "rate_hz": RATE_HZ, "log_size_mb": round(a.stat().st_size / 1e6, 1),
            "summarize_s": round(summarize_s, 3), "summarize_target_s": 1.0,
            "compare_two_s": round(compare_s, 3), "compare_target_s": 2.0,
            "summarize_cli_process_s": round(summarize_cli_s, 3), "compare_cli_process_s": round(compare_cli_s, 3),
        }, indent=2))


if __name__ == "__main__":
    main()
