"""`quadcal excite-inertia` graded against a wrong model on the realistic robot: a payload only MuJoCo knows moves
the composite inertia away from the profile's belief by more than 10 % on an axis, and the estimate must land
closer to the simulated truth than the belief on every axis. The truth is MuJoCo's bodies summed by
quadcal.calibration.truth, which the identification never sees; the payload and seed are not the Monte
Carlo's (benchmarks/excite_inertia_montecarlo.py draws from seed 100 on). The controller's compute time is a
fixed 0.5 ms a tick, as in that benchmark: measured, it follows this machine's load, and a loaded machine drops
most of the excitation's commands."""

from __future__ import annotations

import json

import pytest

from quadcal.cli.main import main

PAYLOAD = ("3", "0.12", "0.08", "0.05")  # kg, x y z in the base frame: I_z believed about 12 % low


def test_estimate_beats_the_belief_on_every_axis(capsys, tmp_path):
    profile = tmp_path / "robot.yaml"
    profile.write_text("inherits: a1_rw\nname: robot\n"
                       "simulation:\n  timing: {compute: fixed_ms, compute_fixed_ms: 0.5}\n")
    with pytest.raises(SystemExit) as info:
        main(["excite-inertia", "--profile", str(profile), "--sim", "realistic", "--seed", "7",
              "--sim-payload", *PAYLOAD, "--out", str(tmp_path / "run"), "--json", "--quiet"])
    captured = capsys.readouterr()
    assert info.value.code == 0, captured.err
    m = json.loads(captured.out)["metrics"]
    true, believed, estimate = m["inertia_true_kgm2"], m["inertia_believed_kgm2"], m["inertia_estimate_kgm2"]
    assert max(abs(believed[a] / true[a] - 1.0) for a in "xyz") >= 0.10  # the belief really is wrong
    for a in "xyz":
        est_err, bel_err = abs(estimate[a] / true[a] - 1.0), abs(believed[a] / true[a] - 1.0)
        assert est_err < bel_err, (a, est_err, bel_err)
        assert m["inertia_gain_over_belief_frac"][a] == pytest.approx(bel_err - est_err, rel=1e-9)
        low, high = m["inertia_interval95_kgm2"][a]
        parts = m["inertia_interval95_parts_kgm2"][a]
        assert parts["model_half"] > 0.0  # the friction and torque-scale beliefs are part of the interval
        assert high - low == pytest.approx(2 * (parts["noise_half"] ** 2 + parts["model_half"] ** 2) ** 0.5,
                                           rel=1e-9)
