"""`quadcal identify-actuators`: per leg joint, Coulomb and viscous friction, motor strength and latency on a
stand; writes a calibrated profile whose `simulation:` section holds the fitted values. `--plan` prints the
plan (every phase and its robot-clock time) and opens no backend, as it does for the calibration commands."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from quadcal.cli.calibrate_com import echo_result, plan_option, run_calibration, write_profile_option
from quadcal.cli.common import experiment_options
from quadcal.cli.identify_sensors import fitted_simulation
from quadcal.cli.params_options import params_from_options, params_options
from quadcal.experiments.identify_actuators import IdentifyActuatorsParams

METHODS = {
    "coulomb_friction_nm": "velocity sweeps both ways and torque steps per joint, each window's momentum balance "
                           "one row of a least-squares fit of strength, Coulomb and viscous friction (jackknife t "
                           "intervals over the windows, widened by the fit's shifts under its analysis choices); the "
                           "mean over the joints, t interval from their spread widened by their mean systematic part",
    "viscous_friction_nm_s_per_rad": "as coulomb_friction_nm",
    "strength_scale_range": "the span of the joints' fitted strengths (the torque delivered per torque commanded); "
                            "the interval spans their 95 % intervals",
    "command_latency_s": "onset of the motion after each torque step (a quadratic fit, finer than a tick), mean "
                         "over the joints, less the profile's state_latency_s (the two links are not separable)",
    "bearing_friction_nm": "spin-down with the torque off: least-squares deceleration over 0.5 s windows against "
                           "speed, I ω̇ = −f − b ω with the profile's spin inertia (t intervals); the mean over the "
                           "wheels",
    "current_bandwidth_rad_s": "torque steps at every phase of the CAN feedback frames (equivalent-time sampling), "
                               "the speed readings' least-squares fit of a first-order lag and a latency, the lag "
                               "advanced once per physics step (jackknife t interval over the steps, widened by the "
                               "shift to a continuous lag); the mean over the wheels",
}


def _number(value: float | list[float]) -> str:
    return f"[{', '.join(f'{v:.6g}' for v in value)}]" if isinstance(value, list) else f"{value:.6g}"


@click.command("identify-actuators")
@experiment_options
@params_options(IdentifyActuatorsParams)
@write_profile_option
@plan_option
def identify_actuators(profile_ref: str, backend: str, out: Path | None, as_json: bool, seed: int,
                       write_profile: Path | None, force: bool, show_plan: bool, **options: Any) -> None:
    """On a stand, feet off the ground: sweep and step each joint; fit friction, strength and latency.
    With --plan, print the plan only."""
    from quadcal.calibration.calibrated_profile import provenance, write_calibrated_profile
    from quadcal.experiments.identify_actuators import IdentifyActuators, current_steps, plan
    from quadcal.profile import load_profile

    params = params_from_options(IdentifyActuatorsParams, options, seed=seed)
    if show_plan:
        profile = load_profile(profile_ref).profile
        params.validate(profile)
        rows = plan(params, tuple(profile.wheels[i].name for i in params.wheel_indices(profile)),
                    current_steps(profile), profile.control.control_dt_s)
        for joint, what, seconds in rows:
            click.echo(f"{joint:9s} {seconds:6.2f} s  {what}")
        click.echo(f"total {sum(s for _, _, s in rows):.1f} s of robot clock")
        return
    run = run_calibration(IdentifyActuators(params), params, profile_ref, backend, out, as_json, write_profile,
                          force, "actuator identification")
    metrics, source, path = run.metrics, run.source, run.path
    values = {s: keys for s, keys in metrics["profile"].items() if s != "measured_latency_s"}
    for key, why in metrics.get("profile_left_out", {}).items():
        click.echo(f"quadcal: warning: simulation.{key} not written: {why}", err=True)
    lines = {f"simulation.{s}.{k}": f"{_number(est['value'])} (95 % interval {est['lo']:.6g} to {est['hi']:.6g}); "
                                    f"{METHODS[k]}; {', '.join(metrics['joints'] + metrics['wheels'])}"
             for s, keys in values.items() for k, est in keys.items()}
    prov = provenance("identify-actuators", run.outcome.out_dir, source, ", ".join(lines),
                      "95 % intervals and methods: the simulation.* lines of this provenance", path)
    written = write_calibrated_profile(path, source, {}, {**prov, **lines}, simulation=fitted_simulation(values))
    echo_result(f"calibrated profile: {written.path}", as_json)
