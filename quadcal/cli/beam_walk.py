"""`quadcal beam-walk`: a narrow trot along a beam with reaction-wheel assistance (thesis §2.7.3–2.7.4)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from quadcal.cli.common import experiment_options, run_and_report
from quadcal.cli.push_options import push_options, push_params


@click.command("beam-walk")
@experiment_options
@click.option("--speed", "speed_m_s", type=float, default=0.2, show_default=True, help="Forward speed (m/s).")
@click.option("--duration", "duration_s", type=float, default=None,
              help="Run length (s) (default: long enough to cross the beam at --speed).")
@click.option("--no-wheels", is_flag=True, help="Base MPC with the same narrow gait, wheels not used (baseline).")
@click.option("--beam-width", "beam_width_m", type=float, default=0.06, show_default=True, help="Beam width (m).")
@click.option("--beam-length", "beam_length_m", type=float, default=3.0, show_default=True, help="Beam length (m).")
@click.option("--beam-height", "beam_height_m", type=float, default=0.3, show_default=True,
              help="Height of the beam top above the ground (m).")
@push_options(duration_s=0.1, every_s=(1.0, 2.0))
@click.option("--com-error-mm", type=float, default=0.0, show_default=True,
              help="Lateral CoM error (mm) in the controller's model; the simulated robot is unchanged.")
def beam_walk(profile_ref: str, backend: str, out: Path | None, as_json: bool, seed: int, speed_m_s: float,
              duration_s: float | None, no_wheels: bool, beam_width_m: float, beam_length_m: float,
              beam_height_m: float, com_error_mm: float, **push: Any) -> None:
    """Walk the length of a narrow beam, all four feet on its centre line."""
    from quadcal.experiments.beam_walk import BeamWalk, BeamWalkParams

    params = BeamWalkParams(speed_m_s=speed_m_s, duration_s=duration_s, wheels=not no_wheels,
                            beam_width_m=beam_width_m, beam_length_m=beam_length_m, beam_height_m=beam_height_m,
                            com_error_mm=com_error_mm, seed=seed, **push_params(**push))
    run_and_report(BeamWalk(params), params, profile_ref, backend, out, as_json)
