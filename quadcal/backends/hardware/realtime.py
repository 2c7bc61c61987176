"""Real-time scheduling for the hardware control loop.

While the hardware backend is open, the process runs under SCHED_FIFO at the profile's
`hardware.realtime_priority` (1–99; 0 leaves the scheduling alone), as a robot's own control loop does: a
waking tick then preempts every ordinary process instead of queueing behind it. Linux's real-time throttling
(by default 5 % of each second left to ordinary processes) still bounds a loop that never sleeps. Without the
privilege (not root, no CAP_SYS_NICE, a container that withholds it) the loop runs as it is and says so in the
granted priority of 0. Forked children (the recorder's writer process) set their own policy.
"""

from __future__ import annotations

import os
from dataclasses import dataclass


@dataclass
class Scheduling:
    """The policy to restore and the real-time priority obtained (0: none)."""

    granted_priority: int
    refused: str
    _previous: tuple[int, int] | None

    def restore(self) -> None:
        """Back to the policy and priority the process had before; a second call does nothing."""
        if self._previous is not None:
            policy, priority = self._previous
            self._previous = None
            os.sched_setscheduler(0, policy, os.sched_param(priority))


def enter_realtime(priority: int) -> Scheduling:
    """SCHED_FIFO at `priority` for this process, if allowed; `refused` says why not (empty when granted or
    not asked for)."""
    if priority <= 0:
        return Scheduling(0, "", None)
    previous = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as exc:  # PermissionError without the privilege
        return Scheduling(0, exc.strerror or str(exc), None)
    return Scheduling(priority, "", previous)
