"""`quadcal run-mpc`: trot under the convex MPC, with or without the reaction wheels (thesis ch. 2)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from quadcal.cli.common import experiment_options, run_and_report
from quadcal.cli.params_options import params_from_options, params_options
from quadcal.experiments.walking_params import RunMpcParams


@click.command("run-mpc")
@experiment_options
@params_options(RunMpcParams)
def run_mpc(profile_ref: str, backend: str, out: Path | None, as_json: bool, seed: int, **options: Any) -> None:
    """Trot under the convex MPC and, optionally, take a push."""
    from quadcal.experiments.run_mpc import RunMpc

    params = params_from_options(RunMpcParams, options, seed=seed)
    run_and_report(RunMpc(params), params, profile_ref, backend, out, as_json)
