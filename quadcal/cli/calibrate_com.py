"""`quadcal calibrate-com`: planar CoM by bisection (thesis Algorithms 1–2), its height by tilting, and a
two-leg balance check; writes a calibrated profile that inherits the input one."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import click

from quadcal.cli.common import experiment_options, run_and_report
from quadcal.cli.params_options import params_from_options, params_options
from quadcal.errors import InputError, QuadcalError
from quadcal.experiments.calibrate_com import CalibrateComParams
from quadcal.profile import ProfileFile

Payload4 = tuple[float, float, float, float]


def sim_payload_option(f: Callable) -> Callable:
    return click.option("--sim-payload", type=float, nargs=4, default=None, metavar="KG X Y Z",
                        help="Ground-truth payload only MuJoCo knows: mass (kg) at (x, y, z) m in the base frame; "
                             "replaces the profile's simulation.payloads.")(f)


def write_profile_option(f: Callable) -> Callable:
    """--write-profile PATH and --force (replace an existing file; never the input profile or its parents)."""
    f = click.option("--force", is_flag=True,
                     help="Let --write-profile replace an existing file (never the input profile or a parent).")(f)
    return click.option("--write-profile", type=click.Path(path_type=Path, dir_okay=False), default=None,
                        help="Where to write the calibrated profile (default RUN/calibrated_profile.yaml); "
                             "an existing file needs --force.")(f)


def check_write_profile(write_profile: Path | None, profile_ref: str, force: bool) -> None:
    """Refuse a --write-profile target before the run rather than after it (quadcal.output_paths rules)."""
    if write_profile is not None:
        from quadcal.output_paths import check_profile_target
        from quadcal.profile import load_profile

        check_profile_target(write_profile, load_profile(profile_ref), force=force)


@dataclass(frozen=True)
class CalibrationRun:
    """A calibration that ran to its end: the run's outcome and metrics, the input profile, and where the
    calibrated profile goes."""

    outcome: Any
    metrics: dict[str, Any]
    source: ProfileFile
    path: Path


def run_calibration(experiment: Any, params: Any, profile_ref: str, backend: str, out: Path | None, as_json: bool,
                    write_profile: Path | None, force: bool, what: str,
                    adjust_profile: Callable[[ProfileFile], ProfileFile] | None = None) -> CalibrationRun:
    """Refuse a bad --write-profile target, run, raise "<what> failed: …" if the experiment reports a failure,
    and check the target again (the file may have appeared during the run)."""
    from quadcal.profile import load_profile

    check_write_profile(write_profile, profile_ref, force)
    outcome = run_and_report(experiment, params, profile_ref, backend, out, as_json, adjust_profile=adjust_profile)
    metrics = outcome.summary["metrics"]
    if metrics["failure"]:
        raise QuadcalError(f"{what} failed: {metrics['failure']} (log kept in {outcome.out_dir})")
    path = write_profile or outcome.out_dir / "calibrated_profile.yaml"
    check_write_profile(write_profile, profile_ref, force)
    return CalibrationRun(outcome, metrics, load_profile(profile_ref), path)


def payload_adjuster(payload: Payload4 | None, backend: str) -> Callable[[ProfileFile], ProfileFile] | None:
    """The profile adjustment for --sim-payload (checked), or None."""
    if payload is None:
        return None
    if backend != "mujoco":
        raise InputError("--sim-payload: only the MuJoCo backend simulates a payload")
    from quadcal.profile import Payload

    mass, x, y, z = payload
    pos = (x, y, z)
    if not 0.0 <= mass <= 20.0:
        raise InputError(f"--sim-payload: mass expected 0 to 20 kg, got {mass:g}")
    if not all(-0.5 <= v <= 0.5 for v in pos):
        raise InputError(f"--sim-payload: position expected within ±0.5 m of the base, got {list(pos)}")
    return lambda pf: pf.with_payloads((Payload(mass_kg=mass, pos_in_base_m=pos),))


def echo_result(line: str, as_json: bool) -> None:
    click.echo(line, err=as_json)


def plan_option(f: Callable) -> Callable:
    """--plan: print the run's poses and motions with their durations and exit; not --dry-run, which on
    hardware already means "run the loop against a null robot" for every command."""
    return click.option("--plan", "show_plan", is_flag=True,
                        help="Print the sequence of poses and motions with their durations, then exit 0: nothing "
                             "moves and no backend is opened (with --json, as JSON).")(f)


def echo_plan(plan: Any, profile_name: str, as_json: bool) -> None:
    """The plan on stdout, as text or JSON (quadcal.calibration.plan)."""
    import json

    from quadcal.calibration.plan import format_plan

    click.echo(json.dumps(plan.to_json(), indent=2) if as_json else format_plan(plan, profile_name))


@click.command("calibrate-com")
@experiment_options
@params_options(CalibrateComParams)
@sim_payload_option
@write_profile_option
@plan_option
def calibrate_com(profile_ref: str, backend: str, out: Path | None, as_json: bool, seed: int,
                  sim_payload: Payload4 | None, write_profile: Path | None, force: bool, show_plan: bool,
                  **options: Any) -> None:
    """Find the CoM by standing on diagonal feet (bisection), tilt for its height, write a calibrated profile."""
    from quadcal.calibration.calibrated_profile import provenance, write_calibrated_profile
    from quadcal.cli.common import load_profile_for
    from quadcal.experiments.calibrate_com import CalibrateCom, plan

    params = params_from_options(CalibrateComParams, options, sim_payload=sim_payload, seed=seed)
    if show_plan:
        source = load_profile_for(profile_ref)
        echo_plan(plan(params, source.profile), source.profile.name, as_json)
        return
    run = run_calibration(CalibrateCom(params), params, profile_ref, backend, out, as_json, write_profile, force,
                          "calibration", adjust_profile=payload_adjuster(sim_payload, backend))
    metrics, source, path = run.metrics, run.source, run.path
    sigma = metrics["com_uncertainty_mm"]
    offset = [metrics["com_offset_in_base_m"][k] for k in "xyz"]
    if sigma["z"] is None:  # height not measured: keep what the input profile believes
        offset[2] = source.profile.mass_properties.com_offset_in_base_m[2]
    z_text = "not measured (--tilt-deg 0)" if sigma["z"] is None else f"±{sigma['z']:.2f} mm (1 σ)"
    written = write_calibrated_profile(
        path, source, {"com_offset_in_base_m": offset},
        provenance("calibrate-com", run.outcome.out_dir, source,
                   "mass_properties.com_offset_in_base_m",
                   f"CoM planar ±{sigma['planar']:.2f} mm (worst case of the two lines' brackets), z {z_text}; "
                   "95 % intervals (m, base frame, standing pose): " + ", ".join(
                       f"{a} [{iv[0]:.5f}, {iv[1]:.5f}]" for a, iv in metrics["com_interval95_m"].items()
                       if iv is not None),
                   path))
    echo_result(f"calibrated profile: {written.path}", as_json)
