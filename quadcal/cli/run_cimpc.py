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
import shlex  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import TYPE_CHECKING  # noqa: E402

import click  # noqa: E402

from quadcal.backends import BACKENDS  # noqa: E402
from quadcal.cli.common import (VIDEO_KEY, claimed_run_folder, end_of_run, experiment_options,  # noqa: E402
                                format_metrics, hardware_options, load_profile_for, run_and_report,
                                stdout_for_json, stop_if_checking)
from quadcal.errors import InputError  # noqa: E402
from quadcal.cimpc.reference_library import POLICIES  # noqa: E402
from quadcal.runfile import LOG_EXTRAS_KEY, LogExtras  # noqa: E402

if TYPE_CHECKING:
    from quadcal.experiments.run_cimpc import RunCimpc, RunCimpcParams

CENTROIDAL = "centroidal"


@click.command("run-cimpc")
@experiment_options
@click.option("--policy", type=click.Choice(POLICIES), default="trot", show_default=True,
              help="The reference to track.")
@click.option("--speed", "speed_m_s", type=float, default=0.0, show_default=True,
              help="Trot speed (m/s); a reference for it must exist (shipped: 0 and 0.2).")
@click.option("--horizon", type=int, default=2, show_default=True, help="Policy horizon (knots of 0.05 s).")
@click.option("--duration", "duration_s", type=float, default=None,
              help="Run length (s); default 10 s for trot, 5 s for stand, the reference + 2 s otherwise.")
@click.option("--push-newtons", type=float, default=0.0, show_default=True,
              help="Lateral push (N, world +y) on the trunk for 0.1 s; simulators only.")
@click.option("--push-time", "push_time_s", type=float, default=2.0, show_default=True, help="When to push (s).")
@click.option("--reference", default=None, metavar="NAME|PATH",
              help="A stored reference (models/references) or a path to .npz + .json; default: the policy's.")
@click.option("--time-budget-ms", type=float, default=10.0, show_default=True,
              help="Policy time budget; enforced on a robot, counted (budget_overruns) in simulation.")
@click.option("--make-reference", "make_policy", type=click.Choice(POLICIES), default=None,
              help="Make and store this policy's reference for --profile (and --speed); do not run.")
@click.option("--out-reference", type=click.Path(path_type=Path, dir_okay=False), default=None,
              help="Where --make-reference writes (.npz + .json); default models/references/<name>.")
def run_cimpc(profile_ref: str, backend: str, out: Path | None, as_json: bool, seed: int, policy: str,
              speed_m_s: float, horizon: int, duration_s: float | None, push_newtons: float, push_time_s: float,
              reference: str | None, time_budget_ms: float, make_policy: str | None,
              out_reference: Path | None) -> None:
    """Contact-implicit MPC: trot, box climb, wall lean or stand, with the eq. 3.32 force tracking."""
    if make_policy is not None:
        _make_reference(make_policy, speed_m_s, profile_ref, out_reference, as_json)
        return
    if out_reference is not None:
        raise InputError("--out-reference goes with --make-reference")
    from quadcal.experiments.run_cimpc import RunCimpc, RunCimpcParams

    params = RunCimpcParams(policy=policy, speed_m_s=speed_m_s, horizon=horizon, duration_s=duration_s,
                            push_newtons=push_newtons, push_time_s=push_time_s, reference=reference,
                            time_budget_ms=time_budget_ms, seed=seed)
    experiment = RunCimpc(params)
    if backend == CENTROIDAL:
        _run_centroidal(experiment, params, profile_ref, out, as_json)
    else:
        run_and_report(experiment, params, profile_ref, backend, out, as_json)


# experiment_options serves the robot commands: here the default robot is the bare A1 and the centroidal
# model is one more backend.
for _param in run_cimpc.params:
    if _param.name == "profile_ref":
        _param.default = "a1"
    elif _param.name == "backend":
        _param.type = click.Choice(sorted(BACKENDS) + [CENTROIDAL])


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


def _run_centroidal(experiment: RunCimpc, params: RunCimpcParams, profile_ref: str, out: Path | None,
                    as_json: bool) -> None:
    """run_and_report's steps for the centroidal model (no robot: no hardware options, no video)."""
    from quadcal.experiments.centroidal_runner import run_centroidal
    from quadcal.experiments.runner import default_out_dir

    hardware = hardware_options()
    ctx = click.get_current_context()
    if hardware.robot or hardware.can or hardware.dry_run:
        raise InputError("--robot, --can and --dry-run need --backend hardware")
    if ctx.meta.get(VIDEO_KEY) is not None:
        raise InputError("--video needs a MuJoCo run (the centroidal model has no robot to render)")
    profile_file = load_profile_for(profile_ref)
    params.validate(profile_file.profile)
    stop_if_checking()
    out_dir = out or default_out_dir(experiment.name, profile_file.profile.name)
    extras = ctx.meta.get(LOG_EXTRAS_KEY, LogExtras())
    with claimed_run_folder(out_dir, profile_file), stdout_for_json(as_json):
        outcome = run_centroidal(experiment, profile_file, params, out_dir,
                                 command_line=shlex.join(["quadcal"] + sys.argv[1:]),
                                 extra_metadata=extras.metadata, extra_attachments=extras.attachments)
    if outcome.report_error:
        click.echo(f"quadcal: warning: report.md not written: {outcome.report_error}", err=True)
    click.echo(json.dumps(outcome.summary, indent=2) if as_json else format_metrics(outcome.summary))
    if not as_json:
        click.echo(f"run folder: {outcome.out_dir}")
    end_of_run(outcome.stop_signal)
