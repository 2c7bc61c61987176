"""`quadcal calibrate-com`: planar CoM by bisection (thesis Algorithms 1–2), its height by tilting, and a
two-leg balance check; writes a calibrated profile that inherits the input one."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import click

from quadcal.cli.common import experiment_options, run_and_report
from quadcal.errors import InputError, QuadcalError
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


def payload_adjuster(payload: Payload4 | None, backend: str) -> Callable[[ProfileFile], ProfileFile] | None:
    """The profile adjustment for --sim-payload (checked), or None."""
    if payload is None:
        return None
    if backend != "mujoco":
        raise InputError("--sim-payload: only the MuJoCo backend simulates a payload")
    from quadcal.profile import Payload

    mass, *pos = payload
    if not 0.0 <= mass <= 20.0:
        raise InputError(f"--sim-payload: mass expected 0 to 20 kg, got {mass:g}")
    if not all(-0.5 <= v <= 0.5 for v in pos):
        raise InputError(f"--sim-payload: position expected within ±0.5 m of the base, got {pos}")
    return lambda pf: pf.with_payloads((Payload(mass_kg=mass, pos_in_base_m=tuple(pos)),))


def echo_result(line: str, as_json: bool) -> None:
    click.echo(line, err=as_json)


@click.command("calibrate-com")
@experiment_options
@click.option("--bounds-mm", type=float, nargs=2, default=(-25.0, 25.0), show_default=True, metavar="LOW HIGH",
              help="Search range of the support-line offset x_m along body x (mm), around the model's balance point.")
@click.option("--t-thres", "t_thres_s", type=float, default=0.4, show_default=True,
              help="Longest wait on two feet before reading the tilt (s).")
@click.option("--tolerance-mm", type=float, default=1.0, show_default=True, help="Stop when x_u − x_l ≤ this (mm).")
@click.option("--tilt-deg", type=float, default=10.0, show_default=True,
              help="Body tilt for the CoM height (deg); 0 skips the height.")
@sim_payload_option
@click.option("--verify", is_flag=True, help="Afterwards, balance on two diagonal feet using the CoM found.")
@click.option("--verify-com", type=click.Choice(["estimate", "nominal"]), default="estimate", show_default=True,
              help="Which CoM the --verify balance believes (nominal: the uncalibrated model).")
@click.option("--verify-s", type=float, default=10.0, show_default=True, help="How long --verify balances (s).")
@write_profile_option
def calibrate_com(profile_ref: str, backend: str, out: Path | None, as_json: bool, seed: int,
                  bounds_mm: tuple[float, float], t_thres_s: float, tolerance_mm: float, tilt_deg: float,
                  sim_payload: Payload4 | None, verify: bool, verify_com: str, verify_s: float,
                  write_profile: Path | None, force: bool) -> None:
    """Find the CoM by standing on diagonal feet (bisection), tilt for its height, write a calibrated profile."""
    from quadcal.calibration.calibrated_profile import provenance, write_calibrated_profile
    from quadcal.experiments.calibrate_com import CalibrateCom, CalibrateComParams
    from quadcal.profile import load_profile

    params = CalibrateComParams(bounds_mm=tuple(bounds_mm), t_thres_s=t_thres_s, tolerance_mm=tolerance_mm,
                                tilt_deg=tilt_deg, verify=verify, verify_com=verify_com, verify_s=verify_s,
                                sim_payload=sim_payload, seed=seed)
    experiment = CalibrateCom(params)
    check_write_profile(write_profile, profile_ref, force)
    outcome = run_and_report(experiment, params, profile_ref, backend, out, as_json,
                             adjust_profile=payload_adjuster(sim_payload, backend))
    metrics = outcome.summary["metrics"]
    if metrics["failure"]:
        raise QuadcalError(f"calibration failed: {metrics['failure']} (log kept in {outcome.out_dir})")
    source = load_profile(profile_ref)
    sigma = metrics["com_uncertainty_mm"]
    offset = [metrics["com_offset_in_base_m"][k] for k in "xyz"]
    if sigma["z"] is None:  # height not measured: keep what the input profile believes
        offset[2] = source.profile.mass_properties.com_offset_in_base_m[2]
    z_text = "not measured (--tilt-deg 0)" if sigma["z"] is None else f"±{sigma['z']:.2f} mm (1 σ)"
    path = write_profile or outcome.out_dir / "calibrated_profile.yaml"
    check_write_profile(write_profile, profile_ref, force)  # again: the file may have appeared during the run
    written = write_calibrated_profile(
        path, source, {"com_offset_in_base_m": offset},
        provenance("calibrate-com", outcome.out_dir, source,
                   "mass_properties.com_offset_in_base_m",
                   f"CoM planar ±{sigma['planar']:.2f} mm (worst case of the two lines' brackets), z {z_text}; "
                   "95 % intervals (m, base frame, standing pose): " + ", ".join(
                       f"{a} [{iv[0]:.5f}, {iv[1]:.5f}]" for a, iv in metrics["com_interval95_m"].items()
                       if iv is not None),
                   path))
    echo_result(f"calibrated profile: {written.path}", as_json)
