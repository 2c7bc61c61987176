"""`quadcal run-mpc`: trot under the convex MPC, with or without the reaction wheels (thesis ch. 2)."""

from __future__ import annotations

from pathlib import Path

import click

from quadcal.cli.common import experiment_options, run_and_report


@click.command("run-mpc")
@experiment_options
@click.option("--gait", default="trot", show_default=True, help="A gait of the profile: trot, stand, narrow-trot.")
@click.option("--speed", nargs=3, type=float, default=(0.3, 0.0, 0.0), show_default=True,
              metavar="VX VY WZ", help="Commanded velocity in the yaw frame (m/s, m/s, rad/s).")
@click.option("--duration", "duration_s", type=float, default=10.0, show_default=True, help="Run length (s).")
@click.option("--no-wheels", is_flag=True, help="Same robot and module mass, wheels not used (the base MPC).")
@click.option("--mpc-rate", "mpc_rate_hz", type=float, default=None,
              help="MPC solves per second (default: every control tick).")
@click.option("--impulse", "impulse_n", type=float, default=0.0, show_default=True,
              help="Impulse force (N) along a body axis.")
@click.option("--impulse-axis", type=click.Choice(["x", "y", "z"]), default="y", show_default=True)
@click.option("--impulse-time", "impulse_time_s", type=float, default=3.6, show_default=True, help="Start (s).")
@click.option("--impulse-duration", "impulse_duration_s", type=float, default=0.05, show_default=True,
              help="Length (s).")
@click.option("--impulse-point", "impulse_point_m", nargs=3, type=float, default=(0.0, 0.0, 0.0),
              show_default=True, metavar="X Y Z", help="Where on the trunk (m, trunk frame).")
def run_mpc(profile_ref: str, backend: str, out: Path | None, as_json: bool, seed: int, gait: str,
            speed: tuple[float, float, float], duration_s: float, no_wheels: bool, mpc_rate_hz: float | None,
            impulse_n: float, impulse_axis: str, impulse_time_s: float, impulse_duration_s: float,
            impulse_point_m: tuple[float, float, float]) -> None:
    """Trot under the convex MPC and, optionally, take an impulse."""
    from quadcal.experiments.run_mpc import RunMpc, RunMpcParams

    params = RunMpcParams(gait=gait, speed=tuple(speed), duration_s=duration_s, wheels=not no_wheels,
                          mpc_rate_hz=mpc_rate_hz, impulse_n=impulse_n, impulse_axis=impulse_axis,
                          impulse_time_s=impulse_time_s, impulse_duration_s=impulse_duration_s,
                          impulse_point_m=tuple(impulse_point_m), seed=seed)
    run_and_report(RunMpc(params), params, profile_ref, backend, out, as_json)
