"""`quadcal run-mpc`: trot under the convex MPC, with or without the reaction wheels (thesis ch. 2)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from quadcal.cli.common import experiment_options, run_and_report
from quadcal.cli.push_options import push_options, push_params


@click.command("run-mpc")
@experiment_options
@click.option("--gait", default="trot", show_default=True, help="A gait of the profile: trot, stand, narrow-trot.")
@click.option("--speed", nargs=3, type=float, default=None, metavar="VX VY WZ",
              help="Commanded velocity in the yaw frame (m/s, m/s, rad/s).  [default: 0.3 0 0; 0 0 0 with "
                   "--gait stand, which takes no other]")
@click.option("--duration", "duration_s", type=float, default=10.0, show_default=True, help="Run length (s).")
@click.option("--no-wheels", is_flag=True, help="Same robot and module mass, wheels not used (the base MPC).")
@click.option("--mpc-rate", "mpc_rate_hz", type=float, default=None,
              help="MPC solves per second (default: every control tick).")
@push_options(duration_s=0.05, at_s=3.6)
def run_mpc(profile_ref: str, backend: str, out: Path | None, as_json: bool, seed: int, gait: str,
            speed: tuple[float, float, float] | None, duration_s: float, no_wheels: bool, mpc_rate_hz: float | None,
            **push: Any) -> None:
    """Trot under the convex MPC and, optionally, take a push."""
    from quadcal.experiments.run_mpc import RunMpc, RunMpcParams

    params = RunMpcParams(gait=gait, speed=speed, duration_s=duration_s, wheels=not no_wheels,
                          mpc_rate_hz=mpc_rate_hz, seed=seed, **push_params(**push))
    run_and_report(RunMpc(params), params, profile_ref, backend, out, as_json)
