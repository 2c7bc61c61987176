"""A calibration's plan: the sequence of poses and motions a run will make, with their durations, built from the
same parameters and step constants as the procedure itself (each experiment module's `plan()`), so that
`--plan` can show a technician what the robot will do before anything moves.

A step's `duration_s` is what it takes when nothing goes wrong; `max_s` (when set) is the longest it can take
(a probe tried again, a wait that runs to its limit). `repeat` counts a step that runs that many times in a row
(the durations are per time). What depends on measurements (which way a probe tips, so where the next one is)
is said in the step's text, not guessed.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PlanStep:
    what: str
    duration_s: float
    max_s: float | None = None
    repeat: int = 1

    @property
    def total_s(self) -> float:
        return self.repeat * self.duration_s

    @property
    def total_max_s(self) -> float:
        return self.repeat * (self.duration_s if self.max_s is None else self.max_s)


@dataclass(frozen=True)
class Plan:
    command: str
    steps: tuple[PlanStep, ...]
    notes: tuple[str, ...] = ()

    @property
    def duration_s(self) -> float:
        return sum(s.total_s for s in self.steps)

    @property
    def max_duration_s(self) -> float:
        return sum(s.total_max_s for s in self.steps)

    def to_json(self) -> dict:
        return {"command": self.command, "duration_s": self.duration_s, "max_duration_s": self.max_duration_s,
                "steps": [{"what": s.what, "duration_s": s.duration_s, "max_s": s.max_s, "repeat": s.repeat}
                          for s in self.steps],
                "notes": list(self.notes)}


def format_plan(plan: Plan, profile_name: str) -> str:
    """The plan as numbered lines: start time, duration (and its longest), repeats, what happens."""
    lines = [f"{plan.command} plan for profile {profile_name}: nothing moves and no backend is opened.",
             f"{'#':>3}  {'start s':>8}  {'each s':>11}  step"]
    t = 0.0
    for n, step in enumerate(plan.steps, 1):
        each = f"{step.duration_s:.2f}" + (f"–{step.max_s:.2f}" if step.max_s is not None else "")
        times = f" × {step.repeat}" if step.repeat > 1 else ""
        lines.append(f"{n:>3}  {t:8.2f}  {each:>11}  {step.what}{times}")
        t += step.total_s
    longest = (f" (at most {plan.max_duration_s:.1f} s)" if plan.max_duration_s > plan.duration_s + 1e-9 else "")
    lines.append(f"total {plan.duration_s:.1f} s of robot time{longest}, plus the start (soft start on hardware)")
    lines += [f"note: {note}" for note in plan.notes]
    return "\n".join(lines)
