"""`quadcal identify-sensors`: IMU, encoder and tauEst noise and biases from a still record on a stand; writes a
calibrated profile whose `simulation:` section holds the fitted values."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from quadcal.cli.calibrate_com import echo_result, run_calibration, write_profile_option
from quadcal.cli.common import experiment_options
from quadcal.cli.params_options import params_from_options, params_options
from quadcal.experiments.identify_sensors import IdentifySensorsParams

ALLAN = "overlapping Allan deviation per axis, the three axes' curves pooled"
METHODS = {  # by the key's ending
    "_noise_std_rad_s": f"{ALLAN}: N at the τ where it is best determined, σ = N/√(control period); chi-square "
                        "interval from the Allan variance's degrees of freedom",
    "_noise_std_m_s2": f"{ALLAN}: N at the τ where it is best determined, σ = N/√(control period); chi-square "
                       "interval from the Allan variance's degrees of freedom",
    "_walk_rad_s_per_sqrt_s": f"{ALLAN}: K at the τ where it is best determined; chi-square interval",
    "_walk_m_s2_per_sqrt_s": f"{ALLAN}: K at the τ where it is best determined; chi-square interval",
    "_bias_std_rad_s": "RMS of the three axes' biases at the run's start (one turn-on: chi-square, 3 degrees of "
                       "freedom)",
    "_bias_std_m_s2": "RMS of the three axes' biases at the run's start, less gravity on a level stand (one "
                      "turn-on: chi-square, 3 degrees of freedom)",
    "velocity_noise_std_rad_s": "first differences of the still readings, 12 joints pooled, the reading grid's "
                                "rounding variance subtracted (chi-square, 2n/3 degrees of freedom per joint)",
    "torque_noise_std_nm": "first differences of the still tauEst readings, 12 joints pooled, the reading grid's "
                           "rounding variance subtracted (chi-square, 2n/3 degrees of freedom per joint)",
}


def method_of(key: str) -> str:
    """The METHODS line whose ending `key` has."""
    return next(text for ending, text in METHODS.items() if key.endswith(ending))


def fitted_simulation(values: dict[str, dict[str, dict[str, float]]]
                      ) -> dict[str, dict[str, float | list[float]]]:
    """The `simulation:` sub-sections to write: each key's point estimate."""
    return {section: {key: est["value"] for key, est in keys.items()} for section, keys in values.items()}


def interval_provenance(values: dict[str, dict[str, dict[str, float]]]) -> dict[str, str]:
    """One provenance line per written key: its value, 95 % interval and method."""
    return {f"simulation.{section}.{key}": f"{est['value']:.6g} (95 % interval {est['lo']:.6g} to {est['hi']:.6g}); "
                                           f"{method_of(key)}"
            for section, keys in values.items() for key, est in keys.items()}


@click.command("identify-sensors")
@experiment_options
@params_options(IdentifySensorsParams)
@write_profile_option
def identify_sensors(profile_ref: str, backend: str, out: Path | None, as_json: bool, seed: int,
                     write_profile: Path | None, force: bool, **options: Any) -> None:
    """Hold the robot still on a stand and record every sensor; fit noise densities, bias walks, biases, drift."""
    from quadcal.calibration.calibrated_profile import provenance, write_calibrated_profile
    from quadcal.experiments.identify_sensors import IdentifySensors

    params = params_from_options(IdentifySensorsParams, options, seed=seed)
    run = run_calibration(IdentifySensors(params), params, profile_ref, backend, out, as_json, write_profile, force,
                          "sensor identification")
    source, path = run.source, run.path
    values = run.metrics["profile"]
    prov = provenance("identify-sensors", run.outcome.out_dir, source,
                      ", ".join(f"simulation.{s}.{k}" for s, keys in values.items() for k in keys),
                      "95 % intervals and methods: the simulation.* lines of this provenance", path)
    written = write_calibrated_profile(path, source, {}, {**prov, **interval_provenance(values)},
                                       simulation=fitted_simulation(values))
    echo_result(f"calibrated profile: {written.path}", as_json)
