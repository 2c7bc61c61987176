"""The one fixed-rate loop every experiment runs in, on every backend:

    read state → step → (joint hold) → safety → write → pushes → observe(truth) → record → advance

Each step is timed against the control period (StepTiming): deadline misses are counted on every backend, and a
TimedPlant (the realistic simulator) delays the command by that time, or drops it while the controller is busy.

The runner owns timing (the backend's `advance()` paces the loop at control_dt), the safety layer and the
recorder. Whatever ends the loop — done(), the time limit, a safety stop, a stop signal (Ctrl-C, SIGTERM,
SIGHUP) or an exception — the same safe stop is sent and recorded on /command (after the newest state, if that
was not recorded yet), the log is finished and, unless an exception escaped, summary.json is written.
Capabilities are asked with isinstance: a RobotLink backend gets its link health recorded on /link and checked
by the safety layer's watchdog every tick, and a soft start (joint gains ramped over SOFT_START_S); its counters
after the close go into the summary and the log's outcome as `link`. A Simulator's ground truth goes to the
experiment's `observe` (after the command is sent) and to /truth; pushes need a Simulator (else InputError).
A robot backend reads SensorState and takes Command (/state, /command); a model backend (the centroidal model)
reads and takes its own types, recorded together on their topic (`message()`); its input is checked finite
and the safe stop sends it nothing (a model has no motors to stop).
A stop signal takes effect at the start of a tick (a second one at once), never halfway through a send or a
record; one that arrives after the loop (while the summary and report are written) is kept in the outcome's
`stop_signal`, for the command to exit with, but does not make the finished run an interrupted one.
"""

from __future__ import annotations

import dataclasses
import json
import signal
import time
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from quadcal import __version__
from quadcal.backends.base import Backend, MujocoWorld, RobotLink, Simulator, TimedPlant
from quadcal.robot import Command, GroundTruth, SensorState
from quadcal.control.contact_force import ContactForces
from quadcal.errors import InputError, SafetyStop
from quadcal.experiments.base import Experiment, RunContext
from quadcal.profile import ProfileFile, profile_ref
from quadcal.provenance import provenance
from quadcal.model.urdf import robot_urdf
from quadcal.record.foxglove import URDF_ATTACHMENT, RobotView
from quadcal.record.live import LiveAddress
from quadcal.record.metadata import metadata_section
from quadcal.record.progress import RunStatus, RunTicker
from quadcal.record.schemas import COMMAND_SCHEMA, STATE_SCHEMA, TRUTH_SCHEMA, extra_topic_schema
from quadcal.record.writer import Recorder
from quadcal.safety import SOFT_START_S, SafetyLayer
from quadcal.stop_signals import DeferredStop, signal_of

STATE_TOPIC, COMMAND_TOPIC, TRUTH_TOPIC, LINK_TOPIC = "/state", "/command", "/truth", "/link"
NO_WHEELS = np.zeros(0)  # what a model backend (no robot) shows the progress line
LINK_PERIOD_S = 0.01


class StepTiming:
    """The controller's compute time per tick, against the control period.

    Each step is timed (the experiment's step and the safety filter) on the run's compute clock
    (`RunContext.compute_clock`: wall clock on a robot, the thread's CPU time on a simulator). The charged time is
    that, or what the plant's timing mode makes of it (TimedPlant: fixed, or none); a charged time over the period
    is a deadline miss. On a TimedPlant that delays commands, the controller is busy for the charged time: a tick
    that starts while it is still busy sends nothing (the previous command stays in force), counted as a dropped
    command.
    """

    def __init__(self, control_dt_s: float, plant: TimedPlant | None):
        self.control_dt_s = control_dt_s
        self.plant = plant
        self.compute_s: list[float] = []
        self.deadline_misses = 0
        self.commands_dropped = 0
        self._busy_until_s = -np.inf

    def charge(self, t_s: float, measured_s: float) -> bool:
        """Account one step computed at tick time t_s; returns whether its command is sent."""
        self.compute_s.append(measured_s)
        if t_s < self._busy_until_s - 1e-12:  # (only a plant that delays commands makes the controller busy)
            self.commands_dropped += 1
            return False
        # charged only for a command that is sent: a dropped tick's charge would delay the next command sent
        # without a charge of its own (the safe stop)
        charged = self.plant.charge_compute(measured_s) if self.plant is not None else None
        if (measured_s if charged is None else charged) > self.control_dt_s:
            self.deadline_misses += 1
        if charged is not None:
            self._busy_until_s = t_s + charged
        return True

    def summary(self) -> dict[str, Any]:
        ms = np.asarray(self.compute_s) * 1e3
        stats = {} if not len(ms) else {"compute_ms_median": float(np.median(ms)),
                                        "compute_ms_p99": float(np.percentile(ms, 99)),
                                        "compute_ms_max": float(ms.max())}
        return {"deadline_misses": self.deadline_misses, "commands_dropped": self.commands_dropped, **stats}


@dataclass
class RunOutcome:
    out_dir: Path
    summary: dict[str, Any]
    safety_stop: str | None
    interrupted: bool
    report_error: str | None = None
    stop_signal: int | None = None  # the stop signal that arrived during the run, if any (ends the command)


def default_out_dir(command: str, profile_name: str, root: Path = Path("logs")) -> Path:
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%S_%fZ")
    return root / f"{stamp}_{command}_{profile_name}"


def plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value):
        return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    return value


def json_section(mapping: dict[str, Any]) -> dict[str, str]:
    return metadata_section(plain(mapping))


class _Recording:
    """The runner's view of the recorder: fixed topics, plus free-form ones experiments add; the Foxglove view
    draws the contact forces of `contact_forces` (its own instance: called at the view's rate, its estimate's
    accelerations are differences over that period)."""

    def __init__(self, recorder: Recorder, view: RobotView, contact_forces: ContactForces):
        self.recorder = recorder
        self.view = view
        self.contact_forces = contact_forces
        recorder.add_channel(STATE_TOPIC, "quadcal.SensorState", STATE_SCHEMA)
        recorder.add_channel(COMMAND_TOPIC, "quadcal.Command", COMMAND_SCHEMA)
        self._truth_added = False
        self._extra: set[str] = set()
        self._next_link_s = 0.0
        self.last_state: SensorState | None = None

    def link(self, t_s: float, status: dict[str, Any], force: bool = False) -> None:
        """Link health (packet counters, ages) from backends that talk to hardware, at 100 Hz."""
        if t_s >= self._next_link_s or force:
            self.extra(LINK_TOPIC, t_s, status)
            self._next_link_s = t_s + LINK_PERIOD_S

    def state(self, state: SensorState) -> None:
        self.last_state = state
        self.recorder.write(STATE_TOPIC, int(round(state.t_s * 1e9)), {
            "t_s": state.t_s, "q_joint_rad": state.q_joint_rad, "dq_joint_rad_s": state.dq_joint_rad_s,
            "tau_joint_nm": state.tau_joint_nm, "imu_quat_wxyz": state.imu_quat_wxyz,
            "imu_gyro_rad_s": state.imu_gyro_rad_s, "imu_acc_m_s2": state.imu_acc_m_s2,
            "wheel_speed_rad_s": state.wheel_speed_rad_s, "foot_force_raw": state.foot_force_raw})

    def command(self, t_s: float, cmd: Command) -> None:
        self.recorder.write(COMMAND_TOPIC, int(round(t_s * 1e9)), {
            "tau_joint_nm": cmd.tau_joint_nm, "q_des_rad": cmd.q_des_rad, "dq_des_rad_s": cmd.dq_des_rad_s,
            "kp_nm_per_rad": cmd.kp_nm_per_rad, "kd_nm_s_per_rad": cmd.kd_nm_s_per_rad,
            "tau_wheel_nm": cmd.tau_wheel_nm, "damping_only": int(cmd.damping_only)})

    def tick(self, state: Any, cmd: Any, truth: GroundTruth | None) -> None:
        """One tick's /state and /command (or a model's message), then /truth, then the 3D view drawn from them
        (so a viewer's scene follows the truth message of its own tick)."""
        if isinstance(state, SensorState):
            self.state(state)
            self.command(state.t_s, cmd)
        else:  # a model backend: its state and input, one message on the model's topic
            self.last_state = state
            self.extra(type(state).TOPIC, state.t_s, {**state.message(), **cmd.message()})
        if truth is not None:
            self.truth(int(round(state.t_s * 1e9)), truth)
        if isinstance(state, SensorState):
            self.view.tick(state, truth, self.contact_forces.vertical_n)

    def truth(self, t_ns: int, truth: GroundTruth) -> None:
        if not self._truth_added:
            self.recorder.add_channel(TRUTH_TOPIC, "quadcal.GroundTruth", TRUTH_SCHEMA)
            self._truth_added = True
        self.recorder.write(TRUTH_TOPIC, t_ns, {
            "t_s": truth.t_s, "base_pos_world_m": truth.base_pos_world_m, "base_quat_wxyz": truth.base_quat_wxyz,
            "base_lin_vel_world_m_s": truth.base_lin_vel_world_m_s,
            "base_ang_vel_base_rad_s": truth.base_ang_vel_base_rad_s, "com_world_m": truth.com_world_m,
            "foot_contact": truth.foot_contact.astype(int), "non_foot_contact": int(truth.non_foot_contact),
            "foot_force_n": truth.foot_force_n})

    def extra(self, topic: str, t_s: float, msg: dict[str, Any], schema: dict[str, Any] | None = None) -> None:
        """A message on a topic of the experiment's or backend's; `schema` (titled) declares a new topic's fields,
        else quadcal.record.schemas' for the topic."""
        if topic not in self._extra:
            self.recorder.add_channel(topic, *((schema["title"], schema) if schema else extra_topic_schema(topic)))
            self._extra.add(topic)
        self.recorder.write(topic, int(round(t_s * 1e9)), msg)
        self.view.observe(topic, msg)

    def flush_events(self, ctx: RunContext, level: int = 2) -> None:
        for t_s, message in ctx.events:
            self.recorder.log_event(int(round(t_s * 1e9)), message, level=level)
        ctx.events.clear()


def _safe_stop(backend: Backend, safety: SafetyLayer, rec: _Recording, unrecorded: Any, t_s: float) -> None:
    """Send the safe command and record it, after the newest state if that one was not recorded yet
    (a robot's; a model backend gets nothing)."""
    newest = unrecorded if unrecorded is not None else rec.last_state
    if newest is not None and not isinstance(newest, SensorState):
        return
    cmd = safety.safe_command()
    backend.write_command(cmd)
    if unrecorded is not None:
        if unrecorded is not rec.last_state:  # (a Ctrl-C may land between a tick's state and its command)
            rec.state(unrecorded)
        t_s = unrecorded.t_s
    rec.command(t_s, cmd)


def _leaves_legs_free(cmd: Command) -> bool:
    """No gain and no torque on any leg joint."""
    return not (cmd.kp_nm_per_rad.any() or cmd.kd_nm_s_per_rad.any() or cmd.tau_joint_nm.any())


def _filtered(cmd: Any, state: Any, hold: Command | None, safety: SafetyLayer) -> Any:
    """The command the backend gets: a robot's through the joint hold (legs left free get it) and the safety
    layer; a model's input checked finite."""
    if not isinstance(cmd, Command):
        values = cmd.message()
        bad = next((k for k, v in values.items() if not np.isfinite(v).all()), None)
        if bad is not None:
            raise SafetyStop(f"non-finite command value in {bad} at t={state.t_s:.3f} s")
        return cmd
    if hold is not None and not cmd.damping_only and _leaves_legs_free(cmd):
        cmd = Command(hold.tau_joint_nm.copy(), hold.q_des_rad, hold.dq_des_rad_s, hold.kp_nm_per_rad,
                      hold.kd_nm_s_per_rad, cmd.tau_wheel_nm)
    return safety.filter(cmd, state)


def run_experiment(experiment: Experiment, backend: Backend, profile_file: ProfileFile, params: Any,
                   out_dir: Path, *, command_line: str, extra_attachments: tuple[tuple[str, bytes, str], ...] = (),
                   extra_metadata: Mapping[str, Mapping[str, str]] | None = None,
                   progress: Callable[[RunStatus], None] | None = None,
                   live: LiveAddress | None = None, watch: Callable[[], None] | None = None) -> RunOutcome:
    """Run the loop to completion and write run.mcap, summary.json, report.md and plots into out_dir.
    `extra_metadata` sections (e.g. "runfile") and `extra_attachments` go into the log beside the run's own;
    `progress` receives a RunStatus a few times a second; with `live` the log's channels are also served there
    while the run goes (the summary's `live` has the counts); `watch` is called every tick, after the advance
    (a viewer's sync)."""
    sim = backend if isinstance(backend, Simulator) else None
    disturbances = experiment.disturbances()
    if disturbances is not None:  # (the CLI refuses before it opens the backend; this guards other callers)
        try:
            disturbances.check_backend(backend.name, sim is not None)
        except InputError:
            backend.close()
            raise
    out_dir.mkdir(parents=True, exist_ok=True)
    profile = profile_file.profile
    run_meta = {"command": experiment.name, "command_line": command_line, "version": __version__,
                "backend": backend.name, "profile": profile.name, "profile_ref": profile_ref(profile_file.path),
                "started_utc": datetime.now(timezone.utc).isoformat(), "seed": getattr(params, "seed", None),
                "provenance": provenance()}
    metadata = {"run": json_section(run_meta), "params": json_section(plain(params)),
                "profile": {"resolved": json.dumps(profile_file.resolved_dict())}, **(extra_metadata or {})}
    urdf = robot_urdf(profile)
    attachments = ((profile_file.path.name, profile_file.text.encode(), "application/yaml"),
                   (URDF_ATTACHMENT, urdf.encode(), "application/xml")) + extra_attachments
    link = backend if isinstance(backend, RobotLink) else None
    timed = backend if isinstance(backend, TimedPlant) else None
    sim_summary = timed.sim_summary() if timed is not None else None
    if sim_summary is not None:
        metadata["sim"] = json_section(sim_summary)
    timing = StepTiming(backend.control_dt_s, timed)
    sent: Any = None  # the newest command that left the controller (what is in force on a dropped tick)
    link_final: dict[str, Any] | None = None  # the link's counters after the close, for the summary
    safety = SafetyLayer(profile, soft_start_s=SOFT_START_S if link is not None else 0.0)
    ctx = RunContext(profile_file=profile_file, backend=backend, params=params,
                     compute_clock=time.perf_counter if sim is None else time.thread_time)
    safety_stop: str | None = None
    interrupted = False
    stop_signal: int | None = None
    ticks = 0
    wall0 = time.perf_counter()
    t_first = t_last = 0.0
    unrecorded: Any = None  # the newest state read, until it is recorded
    with DeferredStop() as signals:
        with Recorder(out_dir / "run.mcap", metadata=metadata, attachments=attachments, live=live) as recorder:
            ticker = RunTicker(experiment.name, experiment.max_duration_s, progress) if progress else None
            rec = _Recording(recorder, RobotView(urdf, [w.joint for w in profile.wheels], recorder,
                                                 recorder.time_origin_ns), ContactForces(profile))
            ctx.recorder_hook = rec.extra
            try:
                experiment.setup(ctx)
                state = unrecorded = backend.read_state()
                t_first = state.t_s
                rec.view.start(state.t_s, backend.model if isinstance(backend, MujocoWorld) else None)
                while state.t_s - t_first < experiment.max_duration_s and not experiment.done(ctx, state):
                    signals.check()
                    if link is not None:
                        status = link.link_status()
                        rec.link(state.t_s, status)
                        safety.check_link(status)
                    t0 = ctx.compute_clock()
                    cmd = _filtered(experiment.step(ctx, state), state, ctx.joint_hold, safety)
                    step_s = ctx.compute_clock() - t0 - ctx.take_beside_loop_s()
                    if timing.charge(state.t_s, step_s) or sent is None:
                        backend.write_command(cmd)
                        sent = cmd
                    else:
                        cmd = sent
                    truth = sim.truth() if sim is not None else None
                    if disturbances is not None and sim is not None and truth is not None:
                        pushed = disturbances.update(sim, state.t_s - t_first, truth)
                        if pushed is not None:
                            ctx.event(state.t_s, pushed)
                    experiment.observe(ctx, state, cmd, truth)
                    rec.tick(state, cmd, truth)
                    unrecorded = None
                    if ticker is not None:
                        wheels = state.wheel_speed_rad_s if isinstance(state, SensorState) else NO_WHEELS
                        ticker.tick(state.t_s, wheels, ctx.events)
                    rec.flush_events(ctx)
                    backend.advance()
                    if watch is not None:
                        watch()
                    ticks += 1
                    t_last = state.t_s
                    state = unrecorded = backend.read_state()
            except SafetyStop as stop:
                safety_stop = ctx.safety_stop = str(stop)
                ctx.event(t_last, f"safety stop: {stop}")
                rec.flush_events(ctx, level=4)
            except KeyboardInterrupt as exc:
                interrupted, stop_signal = True, signal_of(exc)
                ctx.event(t_last, f"interrupted ({signal_name(stop_signal)}): safe stop sent")
                rec.flush_events(ctx, level=3)
            except BaseException as exc:
                ctx.event(t_last, f"run aborted by {type(exc).__name__}: {exc}; safe stop sent")
                rec.flush_events(ctx, level=5)
                raise
            finally:
                try:
                    _safe_stop(backend, safety, rec, unrecorded, t_last)
                finally:
                    backend.close()
                    if link is not None:
                        link_final = link.link_status()
                        rec.link(t_last, link_final, force=True)
            wall_s = time.perf_counter() - wall0
            sim_s = t_last - t_first + (backend.control_dt_s if ticks else 0.0)
            metrics = experiment.metrics(ctx)
            summary = {
                "command": experiment.name, "profile": profile.name, "backend": backend.name,
                "params": plain(params), "metrics": plain(metrics), "safety_stop": safety_stop,
                "interrupted": interrupted, "stop_signal": signal_name(stop_signal), "ticks": ticks,
                "duration_s": sim_s, "wall_time_s": wall_s,
                "realtime_factor": (sim_s / wall_s) if wall_s > 0 else None,
                "timing": timing.summary(), "sim": plain(sim_summary),
                "safety_counters": plain(safety.counters), "link": plain(link_final), "version": __version__,
                "provenance": provenance(), "log": "run.mcap",
            }
            record_outcome(recorder, summary)
        if recorder.live_stats is not None:
            summary["live"] = dataclasses.asdict(recorder.live_stats)
        report_error = write_summary_and_report(out_dir, summary, experiment, ctx)
    return RunOutcome(out_dir, summary, safety_stop, interrupted, report_error,
                      stop_signal=stop_signal if stop_signal is not None else signals.signum)


def signal_name(signum: int | None) -> str | None:
    """'SIGTERM' for a signal number; None stays None."""
    return None if signum is None else signal.Signals(signum).name


def record_outcome(recorder: Recorder, summary: dict[str, Any]) -> None:
    """The run's metrics and outcome as the log's closing metadata."""
    recorder.add_metadata("metrics", json_section(summary["metrics"]))
    outcome = {k: summary[k] for k in ("safety_stop", "interrupted", "stop_signal", "ticks", "duration_s",
                                        "wall_time_s", "realtime_factor", "timing")}
    if summary.get("link") is not None:  # a hardware run: its link health at the end
        outcome["link"] = summary["link"]
    recorder.add_metadata("outcome", json_section(outcome))


def write_summary_and_report(out_dir: Path, summary: dict[str, Any], experiment: Experiment,
                             ctx: Any) -> str | None:
    """summary.json, then report.md with the experiment's targets and plots; returns a report error, if any.

    A report problem must not lose the run: the log and summary are already written."""
    from quadcal.record.report import write_report

    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    try:
        write_report(out_dir, summary, experiment.targets(summary["metrics"]), experiment.plot(ctx, out_dir))
    except Exception as exc:
        return f"{type(exc).__name__}: {exc}"
    return None
