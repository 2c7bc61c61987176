"""`--view`: a MuJoCo run watched in MuJoCo's passive viewer, which draws from the simulation's own data.

The viewer renders in its own thread; the loop hands it the newest state with `tick()`, which syncs at most
`SYNC_HZ` times a second (a sync copies the state under the viewer's lock, tens of µs) and is a clock read
otherwise. Closing the window leaves the run going. `close()` waits for the viewer's thread to end: MuJoCo's
close only asks it to, and a process that exits meanwhile has its atexit glfw.terminate destroy the window under
a buffer swap (Xlib's GLXBadDrawable, then a crash or a hang at exit). Where no window can open — no DISPLAY or
WAYLAND_DISPLAY, or GLFW cannot reach the display — `require_display()` says so in one line (InputError, exit 2)
before anything opens: MuJoCo's viewer itself would end the process when GLFW fails.
"""

from __future__ import annotations

import os
import threading
import time
import warnings
from typing import Any

from quadcal.errors import InputError

SYNC_HZ = 30.0
CLOSE_TIMEOUT_S = 5.0


def require_display(option: str = "--view") -> None:
    """An InputError unless a GLFW window could open here (a display is set and GLFW initialises on it)."""
    if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        raise InputError(f"{option}: no display for MuJoCo's viewer (DISPLAY and WAYLAND_DISPLAY are unset); "
                         "--live or --video show a run without one")
    import glfw

    errors: list[str] = []

    def collect(code: int, text: str | bytes) -> None:  # the glfw package passes GLFW's bytes
        errors.append(text.decode(errors="replace") if isinstance(text, bytes) else text)

    previous = glfw.set_error_callback(collect)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the glfw package also warns what the callback collects
        ok = glfw.init()
    if previous is not None:
        glfw.set_error_callback(previous)
    if not ok:
        raise InputError(f"{option}: MuJoCo's viewer cannot open a window (GLFW: "
                         f"{'; '.join(errors) or 'initialisation failed'})")
    glfw.terminate()


class MujocoView:
    """MuJoCo's passive viewer on a model and its live data, synced from the loop (see the module docstring)."""

    def __init__(self, model: Any, data: Any):
        import mujoco.viewer

        before = set(threading.enumerate())
        self._viewer = mujoco.viewer.launch_passive(model, data, show_left_ui=False, show_right_ui=False)
        self._threads = [t for t in threading.enumerate() if t not in before]  # the viewer's render thread
        self._period_s = 1.0 / SYNC_HZ
        self._next_s = time.perf_counter()

    def tick(self) -> None:
        """Show the current state, if a sync is due and the window is open."""
        now_s = time.perf_counter()
        if now_s < self._next_s:
            return
        self._next_s = now_s + self._period_s
        if self._viewer.is_running():
            self._viewer.sync()

    def close(self) -> None:
        """Close the window and wait (up to CLOSE_TIMEOUT_S) for the viewer's thread to end."""
        self._viewer.close()
        for thread in self._threads:
            thread.join(CLOSE_TIMEOUT_S)
