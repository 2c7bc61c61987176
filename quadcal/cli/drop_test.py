"""`quadcal drop-test`: mid-air reorientation with the reaction wheels (thesis §2.7.2)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from quadcal.cli.common import experiment_options, run_and_report
from quadcal.cli.params_options import params_from_options, params_options
from quadcal.experiments.drop_test import DropTestParams


@click.command("drop-test")
@experiment_options
@params_options(DropTestParams)
def drop_test(profile_ref: str, backend: str, out: Path | None, as_json: bool, seed: int, **options: Any) -> None:
    """Drop the robot, joints locked, and turn it upright in mid-air with the wheels alone."""
    from quadcal.experiments.drop_test import DropTest

    params = params_from_options(DropTestParams, options, seed=seed)
    run_and_report(DropTest(params), params, profile_ref, backend, out, as_json)
