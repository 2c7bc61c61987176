"""`quadcal run-cimpc`: contact-implicit MPC (thesis ch. 3) on the A1 in MuJoCo, on the centroidal model,
or on the robot; `--make-reference` makes and stores a policy's reference instead of running.

BLAS threads: the policy's small dense solves get slower, not faster, with several OpenBLAS threads on a
busy 2-core machine (about 2× in median here, more under load). OpenBLAS reads OPENBLAS_NUM_THREADS
once, when numpy loads, so this module sets it to 1 (unless the environment already sets it) before it
imports anything that imports numpy. The `quadcal` group imports a command's module before running it and
loads numpy only through command modules, so this holds for `quadcal run-cimpc` and `quadcal run FILE`;
an embedding program that loaded numpy first keeps its own setting (summary: metrics.blas_threads).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import json  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import click  # noqa: E402

from quadcal.cli.common import experiment_options, load_profile_for, run_and_report, stop_if_checking  # noqa: E402
from quadcal.cli.params_options import params_from_options, params_options  # noqa: E402
from quadcal.errors import InputError  # noqa: E402
from quadcal.cimpc.reference_library import POLICIES  # noqa: E402
from quadcal.experiments.walking_params import RunCimpcParams  # noqa: E402


@click.command("run-cimpc")
@experiment_options(default_profile="a1", backends=("centroidal", "hardware", "mujoco"))
@params_options(RunCimpcParams)
@click.option("--make-reference", "make_policy", type=click.Choice(POLICIES), default=None,
              help="Make and store this policy's reference for --profile (and --speed); do not run.")
@click.option("--out-reference", type=click.Path(path_type=Path, dir_okay=False), default=None,
              help="Where --make-reference writes (.npz + .json); default models/references/<name>.")
def run_cimpc(profile_ref: str, backend: str, out: Path | None, as_json: bool, seed: int, make_policy: str | None,
              out_reference: Path | None, **options: Any) -> None:
    """Contact-implicit MPC: trot, box climb, wall lean or stand, with the eq. 3.32 force tracking."""
    if make_policy is not None:
        speed_m_s = params_from_options(RunCimpcParams, {"speed_m_s": options["speed_m_s"]}).speed_m_s
        _make_reference(make_policy, speed_m_s, profile_ref, out_reference, as_json)
        return
    if out_reference is not None:
        raise InputError("--out-reference goes with --make-reference")
    from quadcal.experiments.run_cimpc import RunCimpc

    params = params_from_options(RunCimpcParams, options, seed=seed)
    run_and_report(RunCimpc(params), params, profile_ref, backend, out, as_json)


def _make_reference(policy: str, speed_m_s: float, profile_ref: str, out_reference: Path | None,
                    as_json: bool) -> None:
    from quadcal.cimpc.reference_library import make_reference, references_dir

    profile = load_profile_for(profile_ref).profile
    stop_if_checking()
    click.echo(f"optimizing the {policy} reference for {profile.name} …", err=True)
    ref = make_reference(policy, speed_m_s, profile)
    base = (out_reference or references_dir() / ref.name).with_suffix("")
    base.parent.mkdir(parents=True, exist_ok=True)
    ref.save(base)
    result = {"reference": ref.name, "knots": ref.n_knots, "dt_s": ref.dt_s, "periodic": ref.periodic,
              "npz": str(base.with_suffix(".npz")), "json": str(base.with_suffix(".json")),
              "body_mass_kg": ref.params.body_mass_kg, "feasibility": ref.settings["feasibility"]}
    if as_json:
        click.echo(json.dumps(result, indent=2))
        return
    feas = result["feasibility"]
    click.echo(f"{ref.name}: {ref.n_knots} knots of {ref.dt_s:g} s for a {ref.params.body_mass_kg:.3f} kg body\n"
               f"  complementarity residual {feas['max_complementarity']:.2e}, equality residual "
               f"{feas['max_equality_residual']:.2e}, min slack {feas['min_slack']:.2e}, "
               f"hard re-solve error {feas['max_resolve_error_m']:.2e} m\n"
               f"  written: {result['npz']}, {result['json']}")
