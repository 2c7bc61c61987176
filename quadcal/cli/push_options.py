"""The push options of the walking commands (run-mpc, beam-walk, run-cimpc): one vocabulary, units in the help,
each command's defaults. quadcal.experiments.disturbances has the model and checks the values; this module
imports no numpy (command modules load before run-cimpc sets its BLAS threads)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import click

AXES = ("x", "y", "z")
FRAMES = ("body", "world")


def push_options(*, frame: str = "body", duration_s: float, at_s: float | None = None,
                 every_s: tuple[float, float] | None = None) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """--push-n, --push-axis, --push-frame, --push-point, --push-duration-s, --push-at-s, --push-every-s, with
    the command's defaults; the command receives them as push_n, push_axis, … push_every_s and passes them on
    through `push_params`. The schedule defaults to `at_s` or `every_s` when neither option is given."""
    default_schedule = (f"default: one push at {at_s:g} s" if at_s is not None
                        else f"default: every {every_s[0]:g} to {every_s[1]:g} s" if every_s is not None else "")
    def decorate(f: Callable[..., Any]) -> Callable[..., Any]:
        options = [
            click.option("--push-n", type=float, default=0.0, show_default=True,
                         help="Push force (N) on the trunk; 0: no push. Simulators only."),
            click.option("--push-axis", type=click.Choice(AXES), default="y", show_default=True,
                         help="Axis the push acts along (a negative --push-n pushes the other way)."),
            click.option("--push-frame", type=click.Choice(FRAMES), default=frame, show_default=True,
                         help="Frame of --push-axis: the trunk's at the push's start, or the world's."),
            click.option("--push-point", "push_point_m", type=(float, float, float), default=(0.0, 0.0, 0.0),
                         show_default=True, metavar="X Y Z", help="Where on the trunk (m, trunk frame)."),
            click.option("--push-duration-s", type=float, default=duration_s, show_default=True,
                         help="How long each push lasts (s)."),
            click.option("--push-at-s", type=float, default=None,
                         help=f"One push, starting at this run time (s) ({default_schedule})."),
            click.option("--push-every-s", type=(float, float), default=None, metavar="MIN MAX",
                         help=f"Random pushes instead, each of random sign, MIN to MAX s apart (s) "
                              f"({default_schedule})."),
        ]
        for option in reversed(options):
            f = option(f)
        return f
    return decorate


def push_params(push_n: float, push_axis: str, push_frame: str, push_point_m: tuple[float, float, float],
                push_duration_s: float, push_at_s: float | None,
                push_every_s: tuple[float, float] | None) -> dict[str, Any]:
    """The push options as Params fields; without --push-at-s or --push-every-s the Params' own schedule."""
    out: dict[str, Any] = {"push_n": push_n, "push_axis": push_axis, "push_frame": push_frame,
                           "push_point_m": tuple(push_point_m), "push_duration_s": push_duration_s}
    if push_at_s is not None or push_every_s is not None:
        out.update(push_at_s=push_at_s, push_every_s=push_every_s)
    return out
