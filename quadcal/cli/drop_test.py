"""`quadcal drop-test`: mid-air reorientation with the reaction wheels (thesis §2.7.2)."""

from __future__ import annotations

from pathlib import Path

import click

from quadcal.cli.common import experiment_options, run_and_report


@click.command("drop-test")
@experiment_options
@click.option("--height", "height_m", type=float, default=0.5, show_default=True, help="Fall height (m).")
@click.option("--roll", "roll_rad", type=float, default=0.0, show_default=True, help="Initial roll offset (rad).")
@click.option("--pitch", "pitch_rad", type=float, default=0.6, show_default=True, help="Initial pitch offset (rad).")
@click.option("--no-wheels", is_flag=True, help="Hold the wheels still: the baseline.")
def drop_test(profile_ref: str, backend: str, out: Path | None, as_json: bool, seed: int, height_m: float,
              roll_rad: float, pitch_rad: float, no_wheels: bool) -> None:
    """Drop the robot, joints locked, and turn it upright in mid-air with the wheels alone."""
    from quadcal.experiments.drop_test import DropTest, DropTestParams

    params = DropTestParams(height_m=height_m, roll_rad=roll_rad, pitch_rad=pitch_rad, wheels=not no_wheels,
                            seed=seed)
    run_and_report(DropTest(params), params, profile_ref, backend, out, as_json)
