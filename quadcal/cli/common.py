"""Options and steps every experiment command shares: profile, backend, output folder, --json, and the
hardware options (--robot, --can, --dry-run, --yes), which the click context keeps for `run_and_report`
so that commands need not pass them on."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import shlex
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import click

from quadcal.backends import BACKENDS
from quadcal.errors import InputError, QuadcalError
from quadcal.profile import ProfileFile
from quadcal.record.progress import ProgressLine
from quadcal.runfile import LOG_EXTRAS_KEY, LogExtras
from quadcal.stop_signals import DeferredStop, StopSignal

HARDWARE_OPTIONS_KEY = "quadcal.hardware_options"
# Context meta key: present (a profile cache, ref -> ProfileFile) when the command is only to be checked.
CHECK_ONLY_KEY = "quadcal.check_only"
VIDEO_KEY = "quadcal.video"
OVERWRITE_KEY = "quadcal.overwrite"
QUIET_KEY = "quadcal.quiet"
LIVE_KEY = "quadcal.live"
VIEW_KEY = "quadcal.view"
SIM_KEY = "quadcal.sim"
SIM_BACKEND = "mujoco"  # the backend --sim applies to
CAN_INTERFACE_HINT = "socketcan, udp_multicast, virtual, pcan, …"


class CheckPassed(Exception):
    """Raised instead of running under `quadcal run --check` (context meta CHECK_ONLY_KEY), once the command's
    parameters have passed their own checks and the profile has loaded and passed theirs."""


def load_profile_for(profile_ref: str) -> ProfileFile:
    """load_profile, through the check's cache when only checking (a sweep checks many points on one profile)."""
    from quadcal.profile import load_profile

    ctx = click.get_current_context(silent=True)
    cache = None if ctx is None else ctx.meta.get(CHECK_ONLY_KEY)
    if cache is None:
        return load_profile(profile_ref)
    if profile_ref not in cache:
        cache[profile_ref] = load_profile(profile_ref)
    return cache[profile_ref]


def stop_if_checking() -> None:
    """End the command here, with CheckPassed, when it is only being checked."""
    ctx = click.get_current_context(silent=True)
    if ctx is not None and ctx.meta.get(CHECK_ONLY_KEY) is not None:
        raise CheckPassed


@dataclass(frozen=True)
class HardwareOptions:
    """--robot HOST:PORT and --can INTERFACE[:CHANNEL] (None: the profile's), --dry-run, --yes."""

    robot: tuple[str, int] | None = None
    can: tuple[str, str | None] | None = None
    dry_run: bool = False
    yes: bool = False


def parse_host_port(text: str, option: str, min_port: int = 1) -> tuple[str, int]:
    """'HOST:PORT' -> (host, port); anything else is an InputError naming the option."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or any(c.isspace() or c == ":" for c in host) or not port.isdigit() \
            or not min_port <= int(port) <= 65535:
        raise InputError(f"{option}: expected HOST:PORT with a port {min_port}-65535 "
                         f"(e.g. 192.168.123.10:8007), got {text!r}")
    return host, int(port)


def parse_can(text: str, option: str = "--can") -> tuple[str, str | None]:
    """'INTERFACE[:CHANNEL]' -> (interface, channel or None for the interface's default), checked against the
    interfaces python-can knows."""
    from can.interfaces import VALID_INTERFACES

    interface, sep, channel = text.partition(":")
    if interface not in VALID_INTERFACES or (sep and not channel):
        raise InputError(f"{option}: expected INTERFACE[:CHANNEL] with a python-can interface "
                         f"({CAN_INTERFACE_HINT}), got {text!r}")
    return interface, channel or None


def _keep(ctx: click.Context, param: click.Parameter, value: Any) -> None:
    """Store a hardware option, parsed, in the context (shared with sub-contexts) instead of passing it on."""
    if param.name == "robot" and value is not None:
        value = parse_host_port(value, "--robot")
    elif param.name == "can" and value is not None:
        value = parse_can(value)
    options = ctx.meta.get(HARDWARE_OPTIONS_KEY, HardwareOptions())
    ctx.meta[HARDWARE_OPTIONS_KEY] = dataclasses.replace(options, **{param.name: value})


def hardware_options() -> HardwareOptions:
    """The hardware options of the command being run (defaults outside a click command)."""
    ctx = click.get_current_context(silent=True)
    return HardwareOptions() if ctx is None else ctx.meta.get(HARDWARE_OPTIONS_KEY, HardwareOptions())


def _keep_video(ctx: click.Context, param: click.Parameter, value: Path | None) -> None:
    """Remember --video PATH and pick offscreen GL now, before the backend imports mujoco."""
    if value is not None:
        from quadcal.record.video import prepare_offscreen_gl

        prepare_offscreen_gl()
        ctx.meta[VIDEO_KEY] = value


def _keep_overwrite(ctx: click.Context, param: click.Parameter, value: bool) -> None:
    ctx.meta[OVERWRITE_KEY] = value


def _keep_quiet(ctx: click.Context, param: click.Parameter, value: bool) -> None:
    ctx.meta[QUIET_KEY] = value


def _keep_live(ctx: click.Context, param: click.Parameter, value: str | None) -> None:
    """Remember --live [HOST:]PORT, parsed, once foxglove-sdk is known to import."""
    if value is not None:
        from quadcal.record.live import foxglove_sdk, parse_live_address

        ctx.meta[LIVE_KEY] = parse_live_address(value)
        foxglove_sdk()


def _keep_view(ctx: click.Context, param: click.Parameter, value: bool) -> None:
    ctx.meta[VIEW_KEY] = value


def _keep_sim(ctx: click.Context, param: click.Parameter, value: str | None) -> None:
    if value is not None:
        ctx.meta[SIM_KEY] = value


def sim_options(backend_name: str, seed: int) -> dict[str, Any]:
    """What opening the backend takes from --sim: the MuJoCo backend the realism (default realistic) and the seed
    its robot model draws from; --sim with another backend is an InputError."""
    sim = click.get_current_context().meta.get(SIM_KEY)
    if backend_name == SIM_BACKEND:
        return {"sim": sim or "realistic", "seed": seed}
    if sim is not None:
        raise InputError(f"--sim: only --backend {SIM_BACKEND} simulates the robot (got --backend {backend_name})")
    return {}


ROBOT_BACKENDS = ("hardware", "mujoco")
BACKEND_HELP = {"mujoco": "the MuJoCo simulation", "hardware": "the real robot",
                "centroidal": "the centroidal model of the reference"}
MODEL_BACKENDS = ("centroidal",)  # no robot: nothing to render, no hardware options


def experiment_options(f: Callable[..., Any] | None = None, *, default_profile: str = "a1_rw",
                       backends: tuple[str, ...] = ROBOT_BACKENDS) -> Any:
    """--profile, --backend, --sim, --out, --overwrite, --json, --seed, --video, --quiet, --live, --view, and the
    hardware options (kept
    in the context). Bare (`@experiment_options`) for the robot commands; called with the command's default profile
    and backends otherwise (`@experiment_options(default_profile="a1", backends=(...))`)."""
    if f is None:
        return lambda g: experiment_options(g, default_profile=default_profile, backends=backends)
    unknown = set(backends) - set(BACKENDS)
    if unknown:
        raise ValueError(f"experiment_options: unknown backends {sorted(unknown)}")
    names = sorted(backends)
    what = ", ".join(BACKEND_HELP[n] for n in names[:-1]) + f" or {BACKEND_HELP[names[-1]]}"
    f = click.option("--view", is_flag=True, expose_value=False, callback=_keep_view,
                     help="MuJoCo: watch the run in MuJoCo's viewer (needs a display).")(f)
    f = click.option("--live", metavar="[HOST:]PORT", expose_value=False, callback=_keep_live,
                     help="Serve the log's channels live over the Foxglove WebSocket protocol (host default "
                          "127.0.0.1; quadcal[live]).")(f)
    f = click.option("--quiet", is_flag=True, expose_value=False, callback=_keep_quiet,
                     help="No progress line on stderr.")(f)
    f = click.option("--video", type=click.Path(path_type=Path, dir_okay=False), expose_value=False,
                     callback=_keep_video, help="Also render the run as an MP4 (MuJoCo; quadcal[video]).")(f)
    f = click.option("--yes", is_flag=True, expose_value=False, callback=_keep,
                     help="Drive the real robot without asking first.")(f)
    f = click.option("--dry-run", is_flag=True, expose_value=False, callback=_keep,
                     help="Hardware: run the loop on a null robot at rest and log the commands; no packet is sent.")(f)
    f = click.option("--can", metavar="INTERFACE[:CHANNEL]", expose_value=False, callback=_keep,
                     help="Hardware: the wheels' CAN bus instead of the profile's (no channel: the interface's "
                          "default, e.g. udp_multicast's default group).")(f)
    f = click.option("--robot", metavar="HOST:PORT", expose_value=False, callback=_keep,
                     help="Hardware: the robot's UDP address instead of the profile's.")(f)
    f = click.option("--seed", type=int, default=0, show_default=True, help="Seed for every random choice.")(f)
    f = click.option("--json", "as_json", is_flag=True, help="Print summary.json to stdout (progress to stderr).")(f)
    f = click.option("--overwrite", is_flag=True, expose_value=False, callback=_keep_overwrite,
                     help="Replace the run already in --out (its log, summary, report and plots are deleted "
                          "first; other files stay).")(f)
    f = click.option("--out", type=click.Path(path_type=Path, file_okay=False), default=None,
                     help="Run folder (default logs/<utc>_<command>_<profile>/).")(f)
    if SIM_BACKEND in names:
        f = click.option("--sim", type=click.Choice(["realistic", "ideal"]), default=None, expose_value=False,
                         callback=_keep_sim,
                         help="MuJoCo: the realistic robot (sensor, actuator, timing and contact models from the "
                              "profile's simulation section; the default) or the ideal plant, for comparison.")(f)
    f = click.option("--backend", type=click.Choice(names), default="mujoco", show_default=True,
                     help=f"What to drive: {what}.")(f)
    f = click.option("--profile", "profile_ref", default=default_profile, show_default=True,
                     help="Robot profile: a name in profiles/ or a YAML path.")(f)
    return f


def run_and_report(experiment: Any, params: Any, profile_ref: str, backend_name: str, out: Path | None,
                   as_json: bool, adjust_profile: Callable[[ProfileFile], ProfileFile] | None = None) -> Any:
    """Load the profile (then `adjust_profile` it, e.g. a --sim-payload), claim the run folder, open the
    backend, run, print the summary; a safety stop exits 1, a stop signal 128 + its number. Returns the
    RunOutcome."""
    from quadcal.backends import is_simulator, open_backend
    from quadcal.experiments.runner import default_out_dir, run_experiment

    hardware = hardware_options()
    meta = click.get_current_context().meta
    if backend_name != "hardware" and (hardware.robot or hardware.can or hardware.dry_run):
        raise InputError("--robot, --can and --dry-run need --backend hardware")
    if backend_name in MODEL_BACKENDS and meta.get(VIDEO_KEY) is not None:
        raise InputError(f"--video needs a robot to render (the {backend_name} backend has none)")
    disturbances = experiment.disturbances()
    if disturbances is not None:  # before any backend exists: a robot is never opened for a run it cannot do
        disturbances.check_backend(backend_name, is_simulator(backend_name))
    profile_file = load_profile_for(profile_ref)
    if adjust_profile is not None:
        profile_file = adjust_profile(profile_file)
    if backend_name == "hardware":
        profile_file = with_hardware_addresses(profile_file, hardware)
    if hasattr(params, "validate"):
        params.validate(profile_file.profile)
    sim = sim_options(backend_name, getattr(params, "seed", 0))
    stop_if_checking()
    if backend_name == "hardware" and not hardware.dry_run and not hardware.yes:
        confirm_hardware_run(profile_file)
    if meta.get(VIEW_KEY):
        if backend_name != SIM_BACKEND:
            raise InputError(f"--view: only --backend {SIM_BACKEND} has a simulation to watch "
                             f"(got --backend {backend_name}; --live serves any run)")
        from quadcal.record.mujoco_view import require_display

        require_display()
    live = meta.get(LIVE_KEY)
    if live is not None:
        from quadcal.record.live import check_listenable

        check_listenable(live)  # before the backend opens: a taken port is a usage error, the robot untouched
        click.echo(f"live: {live.url} (in Foxglove: Open connection, Foxglove WebSocket)", err=True)
    out_dir = out or default_out_dir(experiment.name, profile_file.profile.name)
    progress = None if meta.get(QUIET_KEY) else ProgressLine(sys.stderr)
    with claimed_run_folder(out_dir, profile_file), stdout_for_json(as_json):
        options: dict[str, Any] = {"dry_run": True} if hardware.dry_run else {}
        options.update(experiment.backend_options(backend_name))
        options.update(sim)
        command_line = shlex.join(["quadcal"] + sys.argv[1:])
        extras = meta.get(LOG_EXTRAS_KEY, LogExtras())
        with DeferredStop() as signals:  # a signal while the backend opens stops the run at its first tick
            try:  # the progress line is ended before anything else is written, an error included
                if progress is not None:
                    progress.phase(f"{experiment.name}: opening the {backend_name} backend")
                backend = open_backend(backend_name, profile_file, experiment.start_pose(profile_file), **options)
                view = _open_view(backend) if meta.get(VIEW_KEY) else None
                try:
                    outcome = run_experiment(experiment, backend, profile_file, params, out_dir,
                                             command_line=command_line, extra_metadata=extras.metadata,
                                             extra_attachments=extras.attachments, progress=progress,
                                             live=live, watch=view.tick if view is not None else None)
                finally:
                    if view is not None:
                        view.close()
            finally:
                if progress is not None:
                    progress.close()
        if outcome.report_error:
            click.echo(f"quadcal: warning: report.md not written: {outcome.report_error}", err=True)
        if meta.get(VIDEO_KEY) is not None and signals.signum is None:
            from quadcal.record.video import render_log_video

            try:
                video = render_log_video(outcome.out_dir / "run.mcap", meta[VIDEO_KEY])
                click.echo(f"video: {video.path} ({video.frames} frames)", err=True)
            except QuadcalError as exc:  # the run and its log are kept; only the video is missing
                click.echo(f"quadcal: warning: video not written: {exc}", err=True)
    if as_json:
        click.echo(json.dumps(outcome.summary, indent=2))
    else:
        click.echo(format_metrics(outcome.summary))
        click.echo(f"run folder: {outcome.out_dir}")
    end_of_run(signals.signum)
    if outcome.safety_stop:
        raise QuadcalError(f"safety stop: {outcome.safety_stop} (log kept in {outcome.out_dir})")
    return outcome


def _open_view(backend: Any) -> Any:
    """MuJoCo's viewer on the backend's simulation (the MuJoCo backend, checked by run_and_report)."""
    from quadcal.backends.base import MujocoWorld
    from quadcal.record.mujoco_view import MujocoView

    assert isinstance(backend, MujocoWorld)
    return MujocoView(backend.model, backend.data)


def claimed_run_folder(out_dir: Path, profile_file: ProfileFile) -> contextlib.AbstractContextManager[Path]:
    """The run folder held for this run (`quadcal.run_folder`), cleared first with --overwrite; the input
    profile and its parents are never deleted."""
    from quadcal.output_paths import inherits_chain
    from quadcal.run_folder import claim_run_folder

    overwrite = click.get_current_context().meta.get(OVERWRITE_KEY, False)
    return claim_run_folder(out_dir, overwrite=overwrite, protected=inherits_chain(profile_file))


def stdout_for_json(as_json: bool) -> contextlib.AbstractContextManager[Any]:
    """With --json, what the run's libraries print to stdout goes to stderr (OSQP prints "Solver interrupted"
    through Python's stdout), so that stdout holds the JSON alone."""
    return contextlib.redirect_stdout(sys.stderr) if as_json else contextlib.nullcontext()


def end_of_run(stop_signal: int | None) -> None:
    """Exit the way the run was stopped: a stop signal during it ends the command with that signal's code."""
    if stop_signal is not None:
        raise StopSignal(stop_signal)


def with_hardware_addresses(profile_file: ProfileFile, options: HardwareOptions) -> ProfileFile:
    """The profile with --robot / --can in its hardware section (so the log shows what was driven)."""
    hw = profile_file.profile.hardware
    if options.robot is not None:
        hw = dataclasses.replace(hw, robot_host=options.robot[0], robot_port=options.robot[1])
    if options.can is not None:
        hw = dataclasses.replace(hw, can_interface=options.can[0], can_channel=options.can[1] or "")
    return dataclasses.replace(profile_file, profile=dataclasses.replace(profile_file.profile, hardware=hw))


def confirm_hardware_run(profile_file: ProfileFile) -> None:
    """Ask on the terminal before the robot moves; with no terminal to ask on, refuse (use --yes)."""
    from quadcal.backends.hardware.backend import can_address

    hw = profile_file.profile.hardware
    where = f"the robot at {hw.robot_host}:{hw.robot_port}" + (
        f" with wheels on CAN {can_address(hw)}" if profile_file.profile.wheels else "")
    if not sys.stdin.isatty():
        raise InputError(f"a hardware run moves {where}: confirm with --yes (no terminal to ask on)")
    if not click.confirm(f"Drive {where}?", default=False, err=True):
        raise QuadcalError("hardware run not confirmed")


def format_metrics(summary: dict[str, Any]) -> str:
    """Human text: one line per metric, nested keys joined with dots."""
    from quadcal.record.report import flatten, format_value

    lines = [f"{summary['command']} on {summary['profile']} ({summary['backend']}): "
             f"{summary['duration_s']:.3f} s in {summary['wall_time_s']:.2f} s wall"]
    width = max((len(k) for k, _ in flatten("", summary["metrics"])), default=0)
    lines += [f"  {k:<{width}}  {format_value(v)}" for k, v in flatten("", summary["metrics"])]
    return "\n".join(lines)
