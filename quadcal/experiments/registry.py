"""The experiment registry: command name → (experiment class, Params class), and the click command that runs it.

Entries name their modules rather than import them, so listing the commands (`quadcal --help`, run-file
checks) costs no import of MuJoCo, Pinocchio or numba; `load()` imports one experiment when it is needed.
The CLI's command table, `quadcal run` / `quadcal sweep` (quadcal.runfile) and `quadcal log report`'s
recomputed targets all read this one table.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from importlib import import_module
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

from quadcal.errors import QuadcalError
from quadcal.profile import ModelSection, Profile
from quadcal.resources import data_root
from quadcal.schema import load_dataclass

from quadcal.record.report import MetricsCheck
from quadcal.record.targets import Target

if TYPE_CHECKING:
    from quadcal.experiments.base import Experiment


@dataclass(frozen=True)
class ExperimentEntry:
    """One experiment command: where its classes and its click command live, and its one-line help."""

    name: str
    module: str          # quadcal.experiments.<module>, holding the experiment class
    experiment_class: str
    params_module: str   # the module of the Params class (its fields make the command's options)
    params_class: str
    cli: str             # "module:attribute" of the click command
    help: str

    def load(self) -> tuple[type[Experiment], type]:
        """(experiment class, Params class), imported now."""
        return (getattr(import_module(self.module), self.experiment_class),
                getattr(import_module(self.params_module), self.params_class))


WALKING_PARAMS = "quadcal.experiments.walking_params"  # imports no solver: the walking commands' --help stays light


def _entry(name: str, stem: str, experiment_class: str, help_text: str,
           params_module: str | None = None) -> ExperimentEntry:
    module = f"quadcal.experiments.{stem}"
    return ExperimentEntry(name, module, experiment_class, params_module or module, f"{experiment_class}Params",
                           f"quadcal.cli.{stem}:{stem}", help_text)


EXPERIMENTS: dict[str, ExperimentEntry] = {e.name: e for e in (
    _entry("drop-test", "drop_test", "DropTest", "Reorient in mid-air with the reaction wheels alone."),
    _entry("run-mpc", "run_mpc", "RunMpc", "Trot under the convex MPC, with or without wheels; take impulses.",
           WALKING_PARAMS),
    _entry("run-cimpc", "run_cimpc", "RunCimpc",
           "Contact-implicit MPC: trot, box climb, wall lean (eq. 3.32 force tracking).", WALKING_PARAMS),
    _entry("beam-walk", "beam_walk", "BeamWalk",
           "Walk a narrow beam, feet on its centre line, with wheel assistance.", WALKING_PARAMS),
    _entry("calibrate-com", "calibrate_com", "CalibrateCom",
           "Find the CoM by bisection on two feet; write a calibrated profile."),
    _entry("calibrate-feet", "calibrate_feet", "CalibrateFeet",
           "Calibrate the raw foot sensors (offset, scale) on three and four feet; write a calibrated profile."),
    _entry("identify-actuators", "identify_actuators", "IdentifyActuators",
           "Measure leg joint friction, motor strength and latency on a stand; write a fitted simulator profile."),
    _entry("identify-sensors", "identify_sensors", "IdentifySensors",
           "Measure IMU and joint-sensor noise and biases on a stand; write a fitted simulator profile."),
    _entry("excite-inertia", "excite_inertia", "ExciteInertia",
           "Identify body inertia by sinusoidal excitation; write a calibrated profile."),
)}


def recompute_targets(command: str, params: dict[str, Any], metrics: dict[str, Any]) -> tuple[list[Target], str]:
    """The experiment's targets for logged parameters and metrics, or none and the reason why not."""
    from quadcal.experiments.base import Experiment

    entry = EXPERIMENTS.get(command)
    if entry is None:
        return [], f"Targets not re-evaluated: '{command}' is not an experiment command."
    experiment_class, params_class = entry.load()
    if experiment_class.targets is Experiment.targets:
        return [], f"Targets not re-evaluated: {entry.module} offers no targets for '{command}'."
    try:
        make = cast(Callable[[Any], Experiment], experiment_class)  # every experiment takes its Params
        targets = make(load_dataclass(params_class, params, "the log's params")).targets(metrics)
    except Exception as exc:  # any experiment's constructor or targets: say why, keep the report
        return [], f"Targets not re-evaluated: {type(exc).__name__}: {exc}."
    return targets, "Targets re-evaluated from the log's parameters and metrics."


def logged_profile(resolved: dict[str, Any]) -> Profile:
    """The profile a log's `resolved` section holds, its shipped model files found in quadcal's data root (the
    section names them relative to it, quadcal.profile.portable_model_path), whatever the working directory."""
    profile = load_dataclass(Profile, resolved, "the log's profile")

    def found(path: Path) -> Path:
        shipped = data_root() / path
        return shipped if not path.is_absolute() and shipped.is_file() else path

    m = profile.model
    model = ModelSection(found(m.robot_mjcf), None if m.wheel_module_mjcf is None else found(m.wheel_module_mjcf),
                         found(m.scene_mjcf))
    return dataclasses.replace(profile, model=model)


def recompute_metrics(command: str, log_path: Path, params: dict[str, Any], profile: dict[str, Any]) -> MetricsCheck:
    """The experiment's metrics computed again from its log's trace topics, with the logged parameters and
    resolved profile (`Experiment.metrics_from_log`), or none and the reason why not."""
    entry = EXPERIMENTS.get(command)
    if entry is None:
        return MetricsCheck(None, {}, f"Metrics not recomputed: '{command}' is not an experiment command.")
    experiment_class, params_class = entry.load()
    try:
        run_params: Any = load_dataclass(params_class, params, "the log's params")
        recomputed = experiment_class.metrics_from_log(log_path, run_params, logged_profile(profile))
    except QuadcalError as exc:  # a log without the trace topics, or parameters this version refuses
        return MetricsCheck(None, {}, f"Metrics not recomputed: {exc}.")
    except Exception as exc:  # metrics on a trace they cannot take (one too short to fit): say why, keep the report
        return MetricsCheck(None, {}, f"Metrics not recomputed: {type(exc).__name__}: {exc}.")
    if recomputed is None:
        return MetricsCheck(None, {}, f"Metrics not recomputed: {entry.module} does not rebuild its trace from a log.")
    return MetricsCheck(recomputed.metrics, recomputed.not_recomputed,
                        f"Metrics recomputed from the log's trace topics by {entry.module}.")
