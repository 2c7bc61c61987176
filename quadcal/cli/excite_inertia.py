"""`quadcal excite-inertia`: body inertia and damping per axis by sinusoidal excitation (thesis eq. 4.2–4.5);
writes a calibrated profile that inherits the input one."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from quadcal.cli.calibrate_com import (Payload4, echo_plan, echo_result, payload_adjuster, plan_option,
                                       run_calibration, sim_payload_option, write_profile_option)
from quadcal.cli.common import experiment_options
from quadcal.cli.params_options import params_from_options, params_options
from quadcal.experiments.excite_inertia import ExciteInertiaParams


@click.command("excite-inertia")
@experiment_options
@params_options(ExciteInertiaParams)
@sim_payload_option
@write_profile_option
@plan_option
def excite_inertia(profile_ref: str, backend: str, out: Path | None, as_json: bool, seed: int,
                   sim_payload: Payload4 | None, write_profile: Path | None, force: bool, show_plan: bool,
                   **options: Any) -> None:
    """Rock the body about each axis in turn and fit I and C of I ω̇ + C ω = τ; write a calibrated profile."""
    from quadcal.calibration.calibrated_profile import provenance, write_calibrated_profile
    from quadcal.cli.common import load_profile_for
    from quadcal.experiments.excite_inertia import ExciteInertia, plan

    params = params_from_options(ExciteInertiaParams, options, sim_payload=sim_payload, seed=seed)
    if show_plan:
        source = load_profile_for(profile_ref)
        echo_plan(plan(params, source.profile), source.profile.name, as_json)
        return
    run = run_calibration(ExciteInertia(params), params, profile_ref, backend, out, as_json, write_profile, force,
                          "inertia identification", adjust_profile=payload_adjuster(sim_payload, backend))
    metrics, source, path = run.metrics, run.source, run.path
    estimate, method = metrics["inertia_estimate_kgm2"], metrics["estimate_method"]
    inertia = [estimate.get(a, metrics["inertia_believed_kgm2"][a]) for a in "xyz"]  # axes not excited: kept
    r2 = metrics["fit_r2"][method]
    interval = metrics["inertia_interval95_kgm2"]
    written = write_calibrated_profile(
        path, source, {"inertia_kgm2": inertia},
        provenance("excite-inertia", run.outcome.out_dir, source, "mass_properties.inertia_kgm2",
                   f"{method} fit, R² " + ", ".join(f"{a} {v:.3f}" for a, v in r2.items())
                   + "; 95 % intervals (kg·m², bootstrap over periods): "
                   + ", ".join(f"{a} [{lo:.5g}, {hi:.5g}]" for a, (lo, hi) in interval.items()), path))
    echo_result(f"calibrated profile: {written.path}", as_json)
