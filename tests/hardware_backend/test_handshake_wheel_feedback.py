"""The first read repeats the opening handshake after the experiment's set-up: it must bring wheel feedback of
its own, not the opening's frames, which are as old as the set-up (the emulator sends encoder frames only as it
steps; the watchdog would stop the run on them)."""

from __future__ import annotations

import time

from quadcal.backends.hardware.backend import HardwareBackend
from quadcal.cli.common import HardwareOptions, with_hardware_addresses
from quadcal.profile import load_profile

SET_UP_S = 0.3  # an experiment's set-up between the open and the first read
FRAME_PERIOD_S = 0.05  # encoder frames every 50 robot periods: an answer rarely comes with one


def test_the_first_read_brings_wheel_feedback_newer_than_the_set_up(hw_profile, emulator, write_yaml):
    path = write_yaml("slow_frames.yaml", f"""
        inherits: {hw_profile()}
        name: slow_frames
        simulation:
          wheel_motors:
            feedback_period_s: {FRAME_PERIOD_S}
        """)
    em = emulator(path, "--sim", "realistic", "--start", "stand")
    pf = with_hardware_addresses(load_profile(path), HardwareOptions(robot=("127.0.0.1", em.port),
                                                                     can=("udp_multicast", None)))
    backend = HardwareBackend(pf.profile)
    try:
        time.sleep(SET_UP_S)
        backend.read_state()
        age_ms = float(backend.link_status()["wheel_feedback_age_ms"])
    finally:
        backend.close()
    assert age_ms < 1e3 * SET_UP_S
