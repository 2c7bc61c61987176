"""The controller's compute time on the realistic simulator: a command computed in d reaches the motors d later
(rounded up to physics steps), a tick that starts while the controller is still busy sends nothing (the previous
command stays in force), and both are counted. Arrival is read from the physics: the joint torque the motors
deliver (with every sensor model zero, the torque a state reports is the one MuJoCo applied in the last physics
step before it)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from quadcal.backends.mujoco_sim import MujocoBackend
from quadcal.experiments.base import Experiment
from quadcal.experiments.runner import run_experiment
from quadcal.model.standing import standing_start
from quadcal.profile import ProfileFile
from quadcal.robot import Command

PHYSICS_DT_S, CONTROL_DT_S = 0.0005, 0.001
STEP_TICK = 5  # the tick whose command raises the feed-forward torque
TAU_STEP_NM = 2.0


@dataclass(frozen=True)
class Params:
    seed: int = 0


class TorqueStep(Experiment):
    """Stand on a PD hold; from STEP_TICK on, add TAU_STEP_NM feed-forward on the FR hip. The step at
    `slow_tick` first busy-waits `slow_s` of the thread's CPU time (the simulator's compute clock). Records the
    FR hip torque each state reports."""

    name = "torque-step"

    def __init__(self, n_ticks: int, slow_tick: int | None = None, slow_s: float = 0.0):
        self.max_duration_s = n_ticks * CONTROL_DT_S - 1e-9
        self.slow_tick, self.slow_s = slow_tick, slow_s
        self.tau_seen: list[float] = []
        self.slow_step_s = 0.0  # how long the slow step took, from its start to its return

    def setup(self, ctx: Any) -> None:
        self.q_stand = np.tile(ctx.profile.gains.stand_q_rad, 4)

    def step(self, ctx: Any, state: Any) -> Command:
        t0 = time.thread_time()
        tick = int(round(state.t_s / CONTROL_DT_S))
        self.tau_seen.append(float(state.tau_joint_nm[0]))
        if tick == self.slow_tick:
            while time.thread_time() < t0 + self.slow_s:
                pass
        cmd = Command.joint_pd(self.q_stand, 0.0, 0.0, 0)
        cmd.tau_joint_nm[0] = TAU_STEP_NM if tick >= STEP_TICK else 0.0
        if tick == self.slow_tick:
            self.slow_step_s = time.thread_time() - t0
        return cmd


def _run(profile_file: ProfileFile, exp: TorqueStep, tmp_path: Path, sim: str) -> dict[str, Any]:
    backend = MujocoBackend(profile_file.profile, start=standing_start(profile_file.profile), sim=sim, seed=0)
    out = run_experiment(exp, backend, profile_file, Params(), tmp_path / sim, command_line="test")
    return out.summary


def _first_tick_with_step(tau_seen: list[float]) -> int:
    return next(k for k, tau in enumerate(tau_seen) if abs(tau - TAU_STEP_NM) < 1e-9)


def test_ideal_applies_a_command_in_the_next_physics_step(zero_model_profile: Any, tmp_path: Path) -> None:
    exp = TorqueStep(12)
    summary = _run(zero_model_profile(), exp, tmp_path, "ideal")
    assert _first_tick_with_step(exp.tau_seen) == STEP_TICK + 1
    assert summary["sim"] == {"sim": "ideal"}


def test_fixed_compute_delays_the_command_and_drops_ticks_while_busy(zero_model_profile: Any, tmp_path: Path) -> None:
    """3 ms per step at 1 ms ticks: the tick-5 command is due 6 physics steps after step 10, i.e. in force from the
    advance of tick 8, so the state of tick 9 is the first to show it. The controller is busy 3 ms after each
    command it sends: ticks 0, 3, 6, … send, the two between are dropped."""
    profile = zero_model_profile(timing={"compute": "fixed_ms", "compute_fixed_ms": 3.0})
    n = 30
    exp = TorqueStep(n)
    exp_step_tick = 6  # tick 5 is dropped (busy since tick 3): the first command with the step leaves at tick 6
    summary = _run(profile, exp, tmp_path, "realistic")
    assert _first_tick_with_step(exp.tau_seen) == exp_step_tick + 3 + 1
    assert summary["timing"]["commands_dropped"] == n - n // 3
    assert summary["timing"]["deadline_misses"] == n // 3
    assert summary["sim"]["timing"]["compute_fixed_ms"] == 3.0


def test_measured_compute_delays_by_the_time_the_step_took(zero_model_profile: Any, tmp_path: Path) -> None:
    profile = zero_model_profile(timing={"compute": "measured"})
    exp = TorqueStep(20, slow_tick=STEP_TICK, slow_s=0.0032)
    summary = _run(profile, exp, tmp_path, "realistic")
    # The runner's time also covers the safety filter (tens of µs): the slow step's own time, rounded up to
    # physics steps, is the delay unless that filter time crosses the next step boundary.
    own_steps = exp.slow_step_s / PHYSICS_DT_S
    candidates = {int(np.ceil(own_steps))} | ({int(np.ceil(own_steps)) + 1} if np.ceil(own_steps) - own_steps < 0.2
                                              else set())
    # due at physics step 2·STEP_TICK + delay, in force from that step's tick; seen in the state after it
    assert _first_tick_with_step(exp.tau_seen) in {(2 * STEP_TICK + d) // 2 + 1 for d in candidates}
    assert summary["timing"]["deadline_misses"] >= 1
    assert summary["timing"]["commands_dropped"] >= 3  # ticks 6, 7, 8 start while the 3+ ms step is busy


@pytest.mark.parametrize("latency_s, extra_ticks", [(0.0005, 1), (0.002, 3)])
def test_command_latency_adds_to_the_arrival(zero_model_profile: Any, tmp_path: Path, latency_s: float,
                                             extra_ticks: int) -> None:
    """Sent at physics step 10 (tick 5 runs steps 10 and 11). 0.5 ms: due at step 11, still in tick 5's advance,
    so the state of tick 6 shows it, as without latency. 2 ms: due at step 14, tick 7's advance, seen at tick 8."""
    profile = zero_model_profile(timing={"command_latency_s": latency_s})
    exp = TorqueStep(14)
    _run(profile, exp, tmp_path, "realistic")
    assert _first_tick_with_step(exp.tau_seen) == STEP_TICK + extra_ticks


class FakeClock:
    """The runner's compute clock on a simulator (thread_time): time moves only when a step says it worked."""

    def __init__(self) -> None:
        self.now_s = 0.0

    def __call__(self) -> float:
        return self.now_s


class BesideLoopStep(TorqueStep):
    """At STEP_TICK the step works 6 ms on the fake clock, said (or not) to run beside the control loop."""

    def __init__(self, clock: FakeClock, beside_loop: bool):
        super().__init__(12)
        self.clock, self.beside = clock, beside_loop

    def step(self, ctx: Any, state: Any) -> Command:
        if int(round(state.t_s / CONTROL_DT_S)) == STEP_TICK:
            self.clock.now_s += 0.006
            if self.beside:
                ctx.ran_beside_loop(0.006)
        return super().step(ctx, state)


@pytest.mark.parametrize("beside_loop, charged_ms, misses, dropped", [(True, 0.0, 0, 0), (False, 6.0, 1, 5)])
def test_work_beside_the_loop_is_not_charged_to_the_step(zero_model_profile: Any, tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch, beside_loop: bool,
                                                         charged_ms: float, misses: int, dropped: int) -> None:
    """A 6 ms step whose work runs beside the control loop (a planner thread on a robot) is charged nothing;
    charged, it misses its deadline and the five ticks after it send nothing."""
    from quadcal.experiments import runner

    clock = FakeClock()
    monkeypatch.setattr(runner.time, "thread_time", clock)
    summary = _run(zero_model_profile(timing={"compute": "measured"}), BesideLoopStep(clock, beside_loop), tmp_path,
                   "realistic")
    timing = summary["timing"]
    assert timing["compute_ms_max"] == pytest.approx(charged_ms)
    assert (timing["deadline_misses"], timing["commands_dropped"]) == (misses, dropped)


class SleepingStep(TorqueStep):
    """At STEP_TICK the step sleeps `sleep_s`: wall-clock time in which its thread does no work, as when the host
    runs another process."""

    def __init__(self, sleep_s: float):
        super().__init__(12)
        self.sleep_s = sleep_s

    def step(self, ctx: Any, state: Any) -> Command:
        if int(round(state.t_s / CONTROL_DT_S)) == STEP_TICK:
            time.sleep(self.sleep_s)
        return super().step(ctx, state)


def test_a_simulated_step_is_charged_its_cpu_time_not_the_wall_clock(zero_model_profile: Any,
                                                                       tmp_path: Path) -> None:
    """5 ms asleep (tens of µs of CPU) is no overrun on a simulator: the command of the tick goes out in the next
    physics step, as without the sleep, and no tick is dropped."""
    exp = SleepingStep(0.005)
    summary = _run(zero_model_profile(timing={"compute": "measured"}), exp, tmp_path, "realistic")
    assert (summary["timing"]["deadline_misses"], summary["timing"]["commands_dropped"]) == (0, 0)
    assert summary["timing"]["compute_ms_max"] < 1.0
