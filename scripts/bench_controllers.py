"""Per-control-instant cost of the finger's three bundle controllers.

Compares, in one run, on the finger's own identified models
(``load_bundle_identifications(FingerParams())``), for every controller kind:

* ``per_bundle_us``: three single-bundle controllers
  (``Controller.for_bundle``), one Python call per bundle per control instant;
* ``batched_us``: one :class:`sma_mujoco.control.Controller` call for all three
  (what the rollouts do).

Every timed call is a control instant (t advances by one period), so both do
the full update.  Reported: median over repeats of the mean per-instant cost.

    MUJOCO_GL=disable .venv/bin/python scripts/bench_controllers.py [--json PATH]
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np

from sma_mujoco import finger
from sma_mujoco.control import KINDS, Controller, ControllerOptions
from sma_mujoco.studies.artifacts import load_bundle_identifications


def _inputs(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A plausible closed-loop input sequence: slow reference ramps, measurement lagging it."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.01
    ref = 0.02 + 0.015 * np.sin(2 * np.pi * 0.2 * t[:, None] + np.array([0.0, 1.0, 2.0]))
    meas = ref - 0.002 + rng.normal(0, 5e-4, ref.shape)
    return np.ascontiguousarray(ref), np.ascontiguousarray(meas)


def _time_per_bundle(ctrls, ref, meas, dt) -> float:
    action = np.zeros(len(ctrls))
    t0 = time.perf_counter()
    for k in range(ref.shape[0]):
        t = k * dt
        r, m = ref[k], meas[k]
        for b, c in enumerate(ctrls):
            action[b] = c(t, r[b], m[b])[0]
    return (time.perf_counter() - t0) / ref.shape[0]


def _time_batched(ctrl, ref, meas, dt) -> float:
    t0 = time.perf_counter()
    for k in range(ref.shape[0]):
        ctrl(k * dt, ref[k], meas[k])
    return (time.perf_counter() - t0) / ref.shape[0]


def bench(calls: int = 2000, repeats: int = 7) -> dict:
    identifications = load_bundle_identifications(finger.FingerParams())
    ref, meas = _inputs(calls)
    variants = {"plain": ControllerOptions(), "noise+filter": ControllerOptions(noise_std=1e-4, filter_cutoff_hz=10.0)}
    result = {}
    for kind in KINDS:
        for name, opts in variants.items():
            dt = 1.0 / opts.rate_hz
            singles = [Controller.for_bundle(m, kind, opts) for m in identifications]
            batched = Controller(identifications, kind, opts)
            per, bat = [], []
            for _ in range(repeats + 1):  # first round warms up (numba dispatch, caches)
                for c in singles:
                    c.reset()
                batched.reset()
                per.append(_time_per_bundle(singles, ref, meas, dt))
                bat.append(_time_batched(batched, ref, meas, dt))
            p, b = float(np.median(per[1:])) * 1e6, float(np.median(bat[1:])) * 1e6
            result[f"{kind}/{name}"] = {"per_bundle_us": round(p, 2), "batched_us": round(b, 2),
                                        "speedup": round(p / b, 1)}
    return result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=2000, help="control instants per repeat (default 2000)")
    ap.add_argument("--repeats", type=int, default=7, help="repeats; the median is reported (default 7)")
    ap.add_argument("--json", help="also write the figures to this JSON file")
    args = ap.parse_args()
    res = bench(args.calls, args.repeats)
    print(f"{'controller':<20} {'3 x per-bundle [us]':>20} {'batched [us]':>13} {'speedup':>8}")
    for k, v in res.items():
        print(f"{k:<20} {v['per_bundle_us']:>20.2f} {v['batched_us']:>13.2f} {v['speedup']:>8.1f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=2)


if __name__ == "__main__":
    main()
