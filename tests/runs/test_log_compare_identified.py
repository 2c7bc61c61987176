"""`quadcal log compare` of two identification runs: each {value, lo, hi} estimate of their metrics (any depth)
is one estimate row with both intervals and whether they overlap, and its parts are not repeated as metrics."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

ROBOT = {"coulomb_friction_nm": {"RL_calf": {"value": 0.100, "lo": 0.098, "hi": 0.102}},
         "profile": {"imu": {"gyro_noise_std_rad_s": {"value": 2.0e-3, "lo": 1.9e-3, "hi": 2.1e-3}},
                     "joint_actuators": {"strength_scale_range": {"value": [0.95, 0.99], "lo": 0.94, "hi": 1.0}}},
         "joint_position_noise_rad": {"RL_calf": {"noise_std": {"value": 1e-5, "lo": 0.9e-5, "hi": 1.1e-5},
                                                  "quantum": 1e-4}}}
SIMULATOR = {"coulomb_friction_nm": {"RL_calf": {"value": 0.101, "lo": 0.099, "hi": 0.103}},  # overlaps
             "profile": {"imu": {"gyro_noise_std_rad_s": {"value": 2.3e-3, "lo": 2.2e-3, "hi": 2.4e-3}},  # disjoint
                         "joint_actuators": {"strength_scale_range": {"value": [0.95, 0.99], "lo": 0.94, "hi": 1.0}}},
             "joint_position_noise_rad": {"RL_calf": {"noise_std": {"value": 1e-5, "lo": 0.9e-5, "hi": 1.1e-5},
                                                      "quantum": 1e-4}},
             "coulomb_friction_nm_true": {"RL_calf": 0.1}}


def test_identification_estimates_side_by_side(tmp_path: Path, run_log: Callable[..., Path],
                                               quadcal: Callable[..., tuple[int, str, str]]) -> None:
    a = run_log(tmp_path / "robot" / "run.mcap", params={}, metrics=ROBOT, pitch0_rad=0.0,
                command="identify-actuators")
    b = run_log(tmp_path / "sim" / "run.mcap", params={}, metrics=SIMULATOR, pitch0_rad=0.0,
                command="identify-actuators")
    code, out, err = quadcal("log", "compare", str(a.parent), str(b.parent), "--json")
    assert code == 0, err
    rows = {(r["section"], r["key"]): r for r in json.loads(out)["rows"]}
    coulomb = rows[("estimate", "coulomb_friction_nm.RL_calf")]
    assert coulomb["values"] == [{"estimate": 0.100, "interval95": [0.098, 0.102]},
                                 {"estimate": 0.101, "interval95": [0.099, 0.103]}]
    assert coulomb["overlaps_first"] == [None, True]
    assert rows[("estimate", "profile.imu.gyro_noise_std_rad_s")]["overlaps_first"] == [None, False]
    noise = rows[("estimate", "joint_position_noise_rad.RL_calf.noise_std")]  # equal, and shown all the same
    assert noise["overlaps_first"] == [None, True]
    # a range is no point estimate: it stays a metric (equal here, so not shown); an estimate's parts are not metrics
    assert ("estimate", "profile.joint_actuators.strength_scale_range") not in rows
    assert not any(section == "metrics" and key.startswith("coulomb_friction_nm.RL_calf.")
                   for section, key in rows)
    assert rows[("metrics", "coulomb_friction_nm_true.RL_calf")]["values"] == [None, 0.1]
    code, text, _ = quadcal("log", "compare", str(a.parent), str(b.parent))
    line = next(s for s in text.splitlines() if s.startswith("estimate.profile.imu.gyro_noise_std_rad_s"))
    assert line.endswith("intervals disjoint)")
