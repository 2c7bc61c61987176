"""The experiment registry: command name → (experiment class, Params class), and the click command that runs it.

Entries name their modules rather than import them, so listing the commands (`quadcal --help`, run-file
checks) costs no import of MuJoCo, Pinocchio or numba; `load()` imports one experiment when it is needed.
The CLI's command table, `quadcal run` / `quadcal sweep` (quadcal.runfile) and `quadcal log report`'s
recomputed targets all read this one table.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from importlib import import_module
from typing import TYPE_CHECKING, Any, cast

from quadcal.record.targets import Target

if TYPE_CHECKING:
    from quadcal.experiments.base import Experiment


@dataclass(frozen=True)
class ExperimentEntry:
    """One experiment command: where its classes and its click command live, and its one-line help."""

    name: str
    module: str          # quadcal.experiments.<module>, holding both classes
    experiment_class: str
    params_class: str
    cli: str             # "module:attribute" of the click command
    help: str

    def load(self) -> tuple[type[Experiment], type]:
        """(experiment class, Params class), imported now."""
        module = import_module(self.module)
        return getattr(module, self.experiment_class), getattr(module, self.params_class)


def _entry(name: str, stem: str, experiment_class: str, help_text: str) -> ExperimentEntry:
    return ExperimentEntry(name, f"quadcal.experiments.{stem}", experiment_class, f"{experiment_class}Params",
                           f"quadcal.cli.{stem}:{stem}", help_text)


EXPERIMENTS: dict[str, ExperimentEntry] = {e.name: e for e in (
    _entry("drop-test", "drop_test", "DropTest", "Reorient in mid-air with the reaction wheels alone."),
    _entry("run-mpc", "run_mpc", "RunMpc", "Trot under the convex MPC, with or without wheels; take impulses."),
    _entry("run-cimpc", "run_cimpc", "RunCimpc",
           "Contact-implicit MPC: trot, box climb, wall lean (eq. 3.32 force tracking)."),
    _entry("beam-walk", "beam_walk", "BeamWalk",
           "Walk a narrow beam, feet on its centre line, with wheel assistance."),
    _entry("calibrate-com", "calibrate_com", "CalibrateCom",
           "Find the CoM by bisection on two feet; write a calibrated profile."),
    _entry("calibrate-feet", "calibrate_feet", "CalibrateFeet",
           "Calibrate the raw foot sensors (offset, scale) on three and four feet; write a calibrated profile."),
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
        targets = make(params_class(**params)).targets(metrics)
    except Exception as exc:  # any experiment's constructor or targets: say why, keep the report
        return [], f"Targets not re-evaluated: {type(exc).__name__}: {exc}."
    return targets, "Targets re-evaluated from the log's parameters and metrics."
