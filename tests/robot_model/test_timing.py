"""Delay lines at physics-step resolution, against hand-counted steps."""

from __future__ import annotations

import pytest

from quadcal.robot_model.timing import DelayLine, SampleHistory, delay_steps


@pytest.mark.parametrize("delay_s, steps", [(0.0, 0), (0.0005, 1), (0.0010, 2), (0.0011, 3), (0.003, 6),
                                            (3 * 0.0005 * (1 + 1e-12), 3)])
def test_delay_rounds_up_to_whole_physics_steps(delay_s: float, steps: int) -> None:
    assert delay_steps(delay_s, 0.0005) == steps


def test_a_command_arrives_after_its_delay_and_the_previous_holds_until_then() -> None:
    line = DelayLine("idle")
    line.send("a", step=10, n_delay_steps=6)
    assert [line.at(s) for s in range(10, 17)] == ["idle"] * 6 + ["a"]


def test_zero_delay_is_in_force_at_once() -> None:
    line = DelayLine("idle")
    line.send("a", step=3, n_delay_steps=0)
    assert line.at(3) == "a"


def test_a_later_command_never_overtakes_an_earlier_one() -> None:
    line = DelayLine("idle")
    line.send("slow", step=0, n_delay_steps=8)
    line.send("fast", step=2, n_delay_steps=1)  # would be due at 3, but waits behind "slow" (due at 8)
    assert [line.at(s) for s in (3, 7, 8)] == ["idle", "idle", "fast"]


def test_sample_history_returns_the_sample_n_steps_old() -> None:
    h = SampleHistory(2, first=0)
    seen = []
    for k in range(1, 6):
        h.push(k)
        seen.append(h.delayed())
    assert seen == [0, 0, 1, 2, 3]
