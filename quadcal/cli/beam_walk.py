"""`quadcal beam-walk`: a narrow trot along a beam with reaction-wheel assistance (thesis §2.7.3–2.7.4)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from quadcal.cli.common import experiment_options, run_and_report
from quadcal.cli.params_options import params_from_options, params_options
from quadcal.experiments.walking_params import BeamWalkParams


@click.command("beam-walk")
@experiment_options
@params_options(BeamWalkParams)
def beam_walk(profile_ref: str, backend: str, out: Path | None, as_json: bool, seed: int, **options: Any) -> None:
    """Walk the length of a narrow beam, all four feet on its centre line."""
    from quadcal.experiments.beam_walk import BeamWalk

    params = params_from_options(BeamWalkParams, options, seed=seed)
    run_and_report(BeamWalk(params), params, profile_ref, backend, out, as_json)
