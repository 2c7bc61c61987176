"""Backends by name. Opening one imports its heavy dependencies only then."""

from __future__ import annotations

from importlib import import_module
from typing import Any

from quadcal.backends.base import Backend, Simulator
from quadcal.robot import StartPose
from quadcal.errors import InputError
from quadcal.profile import ProfileFile

BACKENDS = {
    "mujoco": "quadcal.backends.mujoco_sim:MujocoBackend",
    "hardware": "quadcal.backends.hardware.backend:HardwareBackend",
    "centroidal": "quadcal.cimpc.centroidal_backend:CentroidalBackend",
}


def backend_class(name: str) -> type:
    """The named backend's class, imported now (nothing is opened)."""
    if name not in BACKENDS:
        raise InputError(f"unknown backend '{name}' (known: {', '.join(BACKENDS)})")
    module, cls = BACKENDS[name].split(":")
    return getattr(import_module(module), cls)


def is_simulator(name: str) -> bool:
    """Whether the named backend is a Simulator, asked of its class before one is opened."""
    return issubclass(backend_class(name), Simulator)


def open_backend(name: str, profile_file: ProfileFile, start: StartPose, **options: Any) -> Backend:
    """Construct the named backend for a profile; a simulator starts at `start` (a real robot ignores it).
    `options` go to the backend's constructor (hardware: dry_run)."""
    return backend_class(name)(profile_file.profile, start=start, **options)
