"""Real-time scheduling of the hardware loop: granted and restored, or refused with a reason and no change."""

import os

from quadcal.backends.hardware.realtime import enter_realtime


def _policy() -> tuple[int, int]:
    return os.sched_getscheduler(0), os.sched_getparam(0).sched_priority


def test_priority_zero_changes_nothing() -> None:
    before = _policy()
    scheduling = enter_realtime(0)
    assert (scheduling.granted_priority, scheduling.refused) == (0, "")
    scheduling.restore()
    assert _policy() == before


def test_fifo_is_granted_and_restored_or_refused_with_a_reason() -> None:
    before = _policy()
    scheduling = enter_realtime(10)
    try:
        if scheduling.granted_priority:
            assert _policy() == (os.SCHED_FIFO, 10) and scheduling.refused == ""
        else:
            assert scheduling.refused and _policy() == before
    finally:
        scheduling.restore()
        scheduling.restore()  # a second call does nothing
    assert _policy() == before
