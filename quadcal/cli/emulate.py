"""`quadcal emulate`: the MuJoCo robot behind the real robot's UDP and CAN protocols, for `--backend hardware`."""

from __future__ import annotations

import dataclasses
import json
import signal
import threading
from typing import TYPE_CHECKING, Literal

import click

from quadcal.cli.common import parse_can, parse_host_port
from quadcal.stop_signals import STOP_SIGNALS

if TYPE_CHECKING:
    from quadcal.backends.emulator import WorldSetup
    from quadcal.profile import Profile


def _bind(ctx: click.Context, param: click.Parameter, value: str) -> tuple[str, int]:
    return parse_host_port(value, "--bind", min_port=0)


def _can(ctx: click.Context, param: click.Parameter, value: str) -> tuple[str, str | None]:
    return parse_can(value)


@click.command("emulate")
@click.option("--profile", "profile_ref", default="a1_rw", show_default=True,
              help="Robot profile: a name in profiles/ or a YAML path.")
@click.option("--bind", default="127.0.0.1:8007", show_default=True, callback=_bind, metavar="HOST:PORT",
              help="Where the robot answers on UDP (port 0: any free port, printed when ready).")
@click.option("--can", "can_address", default="udp_multicast", show_default=True, callback=_can,
              metavar="INTERFACE[:CHANNEL]",
              help="The wheels' CAN bus (udp_multicast: IPv4 group 239.74.163.2 on this computer only, unless "
                   "the profile's hardware.can_udp_hop_limit is above 0).")
@click.option("--start", type=click.Choice(["stand", "drop"]), default="stand", show_default=True,
              help="Standing on the ground, or held in the air and let go.")
@click.option("--height", "height_m", type=float, default=0.5, show_default=True, help="Drop: height of the feet (m).")
@click.option("--roll", "roll_rad", type=float, default=0.0, show_default=True, help="Drop: roll (rad).")
@click.option("--pitch", "pitch_rad", type=float, default=0.6, show_default=True, help="Drop: pitch (rad).")
@click.option("--release-after", "release_after_s", type=float, default=1.2, show_default=True,
              help="Drop: robot time (s) held still before it is let go.")
@click.option("--scene", default=None, help="Scene MJCF instead of the profile's: a path, or a file in models/.")
@click.option("--drop-rate", type=float, default=0.0, show_default=True, help="Fraction of replies lost.")
@click.option("--delay-ms", type=float, default=0.0, show_default=True, help="Reply delay (ms).")
@click.option("--corrupt-rate", type=float, default=0.0, show_default=True,
              help="Fraction of replies with a flipped byte (bad CRC).")
@click.option("--stop-after", "stop_after_s", type=float, default=None,
              help="Stop answering after this much robot time (s).")
@click.option("--sim", type=click.Choice(["realistic", "ideal"]), default="realistic", show_default=True,
              help="The robot behind the wire: the profile's realistic robot model, or the ideal plant.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the fault injection and the robot model.")
def emulate(profile_ref: str, bind: tuple[str, int], can_address: tuple[str, str | None],
            start: Literal["stand", "drop"],  # click.Choice keeps it to these
            height_m: float, roll_rad: float, pitch_rad: float, release_after_s: float, scene: str | None,
            drop_rate: float, delay_ms: float, corrupt_rate: float, stop_after_s: float | None, sim: str,
            seed: int) -> None:
    """Run the simulated robot behind the robot's protocols until SIGINT or SIGTERM; prints one line when ready
    and one with what it saw when it stops."""
    from quadcal.robot import SceneSpec
    from quadcal.backends.emulator import Emulator, Faults, WorldSetup
    from quadcal.profile import load_profile

    profile = load_profile(profile_ref).profile
    world = WorldSetup(start=start, height_m=height_m, roll_rad=roll_rad, pitch_rad=pitch_rad,
                       release_after_s=release_after_s,
                       scene=None if scene is None else SceneSpec(scene))
    faults = Faults(drop_rate=drop_rate, corrupt_rate=corrupt_rate, delay_ms=delay_ms, stop_after_s=stop_after_s,
                    seed=seed)
    stop = threading.Event()
    for signum in STOP_SIGNALS:
        signal.signal(signum, lambda *_: stop.set())
    emulator = Emulator(profile, bind=bind, can_address=can_address, world=world, faults=faults, sim=sim, seed=seed)
    try:
        host, port = emulator.local_address
        click.echo(f"emulator ready: {profile.name} on udp {host}:{port}, {_describe(profile, can_address, world)}")
        stats = emulator.serve(stop.is_set)
    finally:
        emulator.close()
    click.echo(f"emulator stopped: {json.dumps(dataclasses.asdict(stats))}")


def _describe(profile: Profile, can_address: tuple[str, str | None], world: WorldSetup) -> str:
    """The set-up in a few words, for the ready line."""
    interface, channel = can_address
    can = "no wheels" if not profile.wheels else f"CAN {interface}:{channel or 'default'}"
    if world.start == "stand":
        return f"{can}, standing"
    return (f"{can}, held {world.height_m:g} m up at roll {world.roll_rad:g}, pitch {world.pitch_rad:g} rad, "
            f"let go after {world.release_after_s:g} s")

