"""`quadcal calibrate-feet`: offset and scale of each raw foot sensor from stances on four and three feet; writes a
calibrated profile (sensors.foot_force) that inherits the input one."""

from __future__ import annotations

from pathlib import Path

import click

from quadcal.cli.calibrate_com import echo_plan, echo_result, plan_option, run_calibration, write_profile_option
from quadcal.cli.common import experiment_options


@click.command("calibrate-feet")
@experiment_options
@click.option("--shift-mm", "shifts_mm", type=float, multiple=True,
              help="Body shift away from the lifted foot (mm); repeatable, each one a round of four lifts "
                   "(default 40).")
@click.option("--average-s", type=float, default=0.5, show_default=True,
              help="How long each still stance is averaged (s).")
@write_profile_option
@plan_option
def calibrate_feet(profile_ref: str, backend: str, out: Path | None, as_json: bool, seed: int,
                   shifts_mm: tuple[float, ...], average_s: float, write_profile: Path | None, force: bool,
                   show_plan: bool) -> None:
    """Stand on four feet, then on three with each foot lifted in turn; fit each foot sensor's line."""
    from quadcal.calibration.calibrated_profile import provenance, write_calibrated_profile
    from quadcal.cli.common import load_profile_for
    from quadcal.experiments.calibrate_feet import CalibrateFeet, CalibrateFeetParams, plan
    from quadcal.robot import LEG_NAMES

    params = CalibrateFeetParams(shifts_mm=shifts_mm or (40.0,), average_s=average_s, seed=seed)
    if show_plan:
        echo_plan(plan(params), load_profile_for(profile_ref).profile.name, as_json)
        return
    run = run_calibration(CalibrateFeet(params), params, profile_ref, backend, out, as_json, write_profile, force,
                          "foot calibration")
    metrics, source, path = run.metrics, run.source, run.path
    interval = metrics["foot_scale_interval95"]
    written = write_calibrated_profile(
        path, source, {},
        provenance("calibrate-feet", run.outcome.out_dir, source, "sensors.foot_force",
                   "scale 95 % intervals (raw/N): " + ", ".join(
                       f"{n} [{interval[n][0]:.4g}, {interval[n][1]:.4g}]" for n in LEG_NAMES)
                   + "; linearity (largest residual, % of full reading): " + ", ".join(
                       f"{n} {metrics['foot_linearity_percent'][n]:.2f}" for n in LEG_NAMES), path),
        foot_force={"scale_raw_per_n": [metrics["foot_scale_raw_per_n"][n] for n in LEG_NAMES],
                    "offset_raw": [metrics["foot_offset_raw"][n] for n in LEG_NAMES],
                    "valid_max_n": [metrics["foot_max_load_n"][n] for n in LEG_NAMES]})
    echo_result(f"calibrated profile: {written.path}", as_json)
