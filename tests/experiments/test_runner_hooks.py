"""The runner's order of work in a tick: the command goes out before any ground truth is read, `observe` gets the
truth (None without a Simulator) and the command as sent; pushes start after the command, on a Simulator."""

from __future__ import annotations

import numpy as np

from quadcal.backends.fake import FakeBackend
from quadcal.experiments.base import Experiment
from quadcal.experiments.disturbances import Disturbances, Push
from quadcal.experiments.runner import run_experiment
from quadcal.profile import load_profile
from quadcal.robot import Command, GroundTruth


class _FakeSim(FakeBackend):
    """The FakeBackend with a Simulator's methods, logging every call in order."""

    def __init__(self, profile, calls):
        super().__init__(profile)
        self.calls = calls

    def write_command(self, cmd):
        self.calls.append("write")
        super().write_command(cmd)

    def truth(self):
        self.calls.append("truth")
        return GroundTruth(t_s=self.read_state().t_s, base_pos_world_m=np.zeros(3),
                           base_quat_wxyz=np.array([1.0, 0.0, 0.0, 0.0]), base_lin_vel_world_m_s=np.zeros(3),
                           base_ang_vel_base_rad_s=np.zeros(3), com_world_m=np.zeros(3),
                           foot_contact=np.ones(4, dtype=bool), non_foot_contact=False,
                           foot_pos_world_m=np.zeros((4, 3)))

    def apply_wrench(self, body, force_world_n, torque_world_nm, point_in_body_m=None):
        self.calls.append(f"push {force_world_n[1]:g}")

    def lock_joints(self, q_joint_rad):
        self.calls.append("lock")


class _Probe(Experiment):
    name = "probe"
    max_duration_s = 0.003

    def __init__(self, calls, push: Push | None = None):
        self.calls, self.push, self.seen = calls, push, []

    def disturbances(self):
        return None if self.push is None else Disturbances(self.push, seed=0)

    def step(self, ctx, state):
        self.calls.append("step")
        cmd = Command.zero(ctx.backend.n_wheels)
        cmd.tau_joint_nm[:] = 1e6  # beyond every limit: the safety layer clamps it
        return cmd

    def observe(self, ctx, state, cmd, truth):
        self.calls.append("observe")
        self.seen.append((state.t_s, float(cmd.tau_joint_nm.max()), truth))


def test_observe_follows_the_command_and_sees_what_was_sent(tmp_path):
    pf = load_profile("a1")
    calls: list[str] = []
    probe = _Probe(calls)
    run_experiment(probe, FakeBackend(pf.profile), pf, {"seed": 0}, tmp_path / "run", command_line="test")
    assert calls == ["step", "observe"] * 3
    assert [truth for _, _, truth in probe.seen] == [None] * 3
    assert {tau for _, tau, _ in probe.seen} == {pf.profile.limits.torque_nm}  # the clamped command


def test_truth_and_pushes_come_after_the_command_on_a_simulator(tmp_path):
    pf = load_profile("a1")
    calls: list[str] = []
    probe = _Probe(calls, Push(force_n=5.0, axis="y", frame="world", duration_s=0.001, at_s=0.001))
    run_experiment(probe, _FakeSim(pf.profile, calls), pf, {"seed": 0}, tmp_path / "run", command_line="test")
    tick = ["step", "write", "truth", "observe"]
    assert calls[:4] == tick and calls[4:9] == ["step", "write", "truth", "push 5", "observe"]
    assert calls[9:13] == ["step", "write", "truth", "push 0"] and calls[-1] == "write"  # the safe stop
    assert all(isinstance(truth, GroundTruth) for _, _, truth in probe.seen)
