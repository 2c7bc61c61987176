"""`quadcal excite-inertia`: body inertia and damping per axis by sinusoidal excitation (thesis eq. 4.2–4.5);
writes a calibrated profile that inherits the input one."""

from __future__ import annotations

from pathlib import Path

import click

from quadcal.cli.calibrate_com import (Payload4, check_write_profile, echo_result, payload_adjuster,
                                       sim_payload_option, write_profile_option)
from quadcal.cli.common import experiment_options, run_and_report
from quadcal.errors import QuadcalError


@click.command("excite-inertia")
@experiment_options
@click.option("--axis", "axes", type=click.Choice(["x", "y", "z"]), multiple=True,
              help="Body axis to excite; repeatable (default: x, y and z).")
@click.option("--amplitude-deg", type=float, default=5.0, show_default=True,
              help="Body rotation amplitude on the legs (deg).")
@click.option("--frequency-hz", "frequencies_hz", type=float, multiple=True,
              help="Excitation frequency; repeatable, each one a segment per axis (default 4 Hz: the feet's "
                   "twisting friction, which joint torques cannot see, matters less against a larger inertial torque).")
@click.option("--cycles", type=int, default=8, show_default=True, help="Periods per segment (the first two settle).")
@click.option("--actuator", type=click.Choice(["legs", "wheels"]), default="legs", show_default=True,
              help="Rotate the body with the legs, or drive the reaction wheels with known torques (x, y).")
@click.option("--wheel-torque-nm", type=float, default=2.0, show_default=True,
              help="Wheel torque amplitude for --actuator wheels (N·m).")
@sim_payload_option
@write_profile_option
def excite_inertia(profile_ref: str, backend: str, out: Path | None, as_json: bool, seed: int,
                   axes: tuple[str, ...], amplitude_deg: float, frequencies_hz: tuple[float, ...], cycles: int,
                   actuator: str, wheel_torque_nm: float, sim_payload: Payload4 | None,
                   write_profile: Path | None, force: bool) -> None:
    """Rock the body about each axis in turn and fit I and C of I ω̇ + C ω = τ; write a calibrated profile."""
    from quadcal.calibration.calibrated_profile import provenance, write_calibrated_profile
    from quadcal.experiments.excite_inertia import ExciteInertia, ExciteInertiaParams
    from quadcal.profile import load_profile

    params = ExciteInertiaParams(axes=axes or ("x", "y", "z"), amplitude_deg=amplitude_deg,
                                 frequencies_hz=frequencies_hz or (4.0,), cycles=cycles, actuator=actuator,
                                 wheel_torque_nm=wheel_torque_nm, sim_payload=sim_payload, seed=seed)
    check_write_profile(write_profile, profile_ref, force)
    outcome = run_and_report(ExciteInertia(params), params, profile_ref, backend, out, as_json,
                             adjust_profile=payload_adjuster(sim_payload, backend))
    metrics = outcome.summary["metrics"]
    if metrics["failure"]:
        raise QuadcalError(f"inertia identification failed: {metrics['failure']} (log kept in {outcome.out_dir})")
    source = load_profile(profile_ref)
    estimate, method = metrics["inertia_estimate_kgm2"], metrics["estimate_method"]
    inertia = [estimate.get(a, metrics["inertia_believed_kgm2"][a]) for a in "xyz"]  # axes not excited: kept
    r2 = metrics["fit_r2"][method]
    interval = metrics["inertia_interval95_kgm2"]
    path = write_profile or outcome.out_dir / "calibrated_profile.yaml"
    check_write_profile(write_profile, profile_ref, force)  # again: the file may have appeared during the run
    written = write_calibrated_profile(
        path, source, {"inertia_kgm2": inertia},
        provenance("excite-inertia", outcome.out_dir, source, "mass_properties.inertia_kgm2",
                   f"{method} fit, R² " + ", ".join(f"{a} {v:.3f}" for a, v in r2.items())
                   + "; 95 % intervals (kg·m², bootstrap over periods): "
                   + ", ".join(f"{a} [{lo:.5g}, {hi:.5g}]" for a, (lo, hi) in interval.items()), path))
    echo_result(f"calibrated profile: {written.path}", as_json)
