"""``sma-finger view``: MuJoCo's interactive viewer on a grip cycle with the closed loop live.

The grip task's environment and controller are those of a rollout
(:func:`sma_mujoco.studies.rollout.load_episode`), stepped by the one simulation loop
(:func:`sma_mujoco.studies.rollout.simulate`); the loop's hook hands the state to
``mujoco.viewer.launch_passive``'s window :data:`SYNC_HZ` times per simulated second
and waits for the wall clock, so the cycle plays in real time (slower only if the
machine cannot keep up).  In the window the user can drag a phalanx (double-click it,
then Ctrl + right-drag) and watch the controller pull the finger back onto its
reference; the grip objects are fixed to the hand and do not move.  The bundles and
their tendons are coloured by wire temperature (:class:`sma_mujoco.viz.render.Look`).

After the cycle (and its release, until the finger is open) the command prints the
cycle's formation time, release lag and hottest wire and exits 0; with ``--loop`` it
starts the cycle again until the window is closed.  Closing the window ends it at once
(exit 0).  Without a display it says, in one line, how to get the same picture headless
(``sma-finger rollout --video``), and exits 2.
"""
from __future__ import annotations

import os
import sys
import time
import warnings

SYNC_HZ = 60.0  # viewer updates per simulated second


def display_problem() -> str | None:
    """Why the viewer cannot open a window here (None: it can): no display, or GLFW cannot
    make an OpenGL window on it."""
    if sys.platform not in ("darwin", "win32") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return "no display (DISPLAY/WAYLAND_DISPLAY unset)"
    try:
        import glfw  # optional: a display library, only for the live viewer
    except ImportError as exc:
        return f"no GLFW ({exc})"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            if not glfw.init():
                why = caught[-1].message if caught else "glfw.init() failed"
                return f"GLFW cannot open the display {os.environ.get('DISPLAY', '')!r}: {why}"
            glfw.window_hint(glfw.VISIBLE, glfw.FALSE)
            window = glfw.create_window(16, 16, "sma-finger probe", None, None)
            if not window:
                why = caught[-1].message if caught else "glfw.create_window() failed"
                return f"GLFW cannot make an OpenGL window on the display: {why}"
            glfw.destroy_window(window)
            glfw.default_window_hints()
        except Exception as exc:  # glfw's ERROR_REPORTING='raise'
            return f"GLFW: {' '.join(str(exc).split())}"
    return None


class Live:
    """The loop's hook that plays a cycle in the viewer in real time (module docstring)."""

    def __init__(self, handle, look, clock=time.perf_counter, sleep=time.sleep):
        self.handle, self.look, self.clock, self.sleep = handle, look, clock, sleep
        self.syncs = 0

    def restart(self, data) -> None:
        self._t0 = float(data.time)
        self._wall0 = self.clock()
        self._next = 0.0

    def __call__(self, row: int, data) -> None:
        t = data.time - self._t0
        if t < self._next - 1e-9:
            return
        with self.handle.lock():
            self.look.paint(data)
        self.handle.sync()
        self.syncs += 1
        self._next = t + 1.0 / SYNC_HZ
        ahead = t - (self.clock() - self._wall0)
        if ahead > 0:
            self.sleep(ahead)

    def closed(self, row: int, trace) -> bool:
        return not self.handle.is_running()
