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

import argparse
import math
import os
import sys
import threading
import time
import warnings

SYNC_HZ = 60.0  # viewer updates per simulated second


def display_problem() -> str | None:
    """Why the viewer cannot open a window here (None: it can): no display, or GLFW cannot
    make an OpenGL window on it."""
    if sys.platform not in ("darwin", "win32") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return "no display (DISPLAY/WAYLAND_DISPLAY unset)"
    try:
        import glfw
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


def cmd_view(args: argparse.Namespace) -> int:
    from sma_mujoco import progress
    from sma_mujoco.finger import trajectories
    from sma_mujoco.studies import rollout

    trajectories.posture(args.posture), trajectories.pace(args.pace)  # names checked (the error lists them)
    problem = display_problem()
    if problem is not None:
        raise ValueError(f"{problem}: the viewer needs one; the same picture headless: sma-finger rollout "
                         f"--posture {args.posture} --pace {args.pace} --controller {args.controller} "
                         f"--video grip.mp4")
    import mujoco.viewer  # (needs GLFW: loaded only here)

    from sma_mujoco.viz.render import Look

    env, policy = rollout.load_episode(args.posture, args.pace, args.controller)
    physics = env.physics
    model, data = physics.model.ptr, physics.data.ptr
    look = Look(model)
    before = set(threading.enumerate())
    handle = mujoco.viewer.launch_passive(model, data)
    window_threads = [t for t in threading.enumerate() if t not in before]
    live = Live(handle, look)
    try:
        cycles = 0
        while True:
            start_s = float(data.time)
            live.restart(data)
            trace = rollout.simulate(env, policy, hook=live, stop=live.closed)
            cycles += 1
            if not handle.is_running():
                progress.write(f"viewer closed at t = {data.time - start_s:.2f} s of cycle {cycles}")
                break
            row = rollout.summarize(rollout.grip_trace(env, trace, start_s), env.task.cycle, args.posture, args.pace,
                                    args.controller)
            form = row["formation_time_s"]
            lag = row["release_lag_s"]
            print(f"cycle {cycles}: {args.posture} {args.pace} {args.controller}: formation "
                  f"{'never' if not math.isfinite(form) else f'{form:.2f} s'}, release lag "
                  f"{'never' if not math.isfinite(lag) else f'{lag:.2f} s'}, hottest wire "
                  f"{row['max_wire_temp_c']:.0f} C, {live.syncs} viewer updates", flush=True)
            if not args.loop:
                break
            env.reset()
            if hasattr(policy, "reset"):
                policy.reset()
    finally:
        handle.close()
        for t in window_threads:  # the window's thread frees its GL state before the interpreter exits
            t.join(timeout=30)
    return 0


def add_cli(sub) -> None:
    from sma_mujoco.control.kinds import KINDS
    from sma_mujoco.finger import trajectories

    p = sub.add_parser("view", help="MuJoCo's interactive viewer on a grip cycle with the closed loop live",
                       description="Open MuJoCo's viewer on the finger and run one grip cycle in real time under "
                                   "the controller: drag a phalanx (double-click, then Ctrl + right-drag) and watch "
                                   "the controller respond; the bundles and tendons are coloured by wire "
                                   "temperature.  Exits 0 after the cycle (or when the window is closed) unless "
                                   "--loop.  Needs a display; headless, use `rollout --video`.")
    p.add_argument("--posture", default="cylindrical", choices=list(trajectories.posture_names()),
                   help="the grip posture (default cylindrical)")
    p.add_argument("--pace", default="medium", choices=list(trajectories.pace_names()), help="the pace (default medium)")
    p.add_argument("--controller", default="apid", choices=KINDS, help="the controller (default apid)")
    p.add_argument("--loop", action="store_true", help="repeat the cycle until the window is closed")
    p.set_defaults(func=cmd_view)
