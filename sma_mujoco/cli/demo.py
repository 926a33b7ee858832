"""``sma-finger demo``: the main job on built-in defaults (what ``make demo`` runs)."""
from __future__ import annotations

import argparse
import signal
import time
from pathlib import Path

from sma_mujoco import interrupts
from sma_mujoco.cli.args import add_material_argument, add_threads_arg
from sma_mujoco.cli.characterize import cmd_characterize
from sma_mujoco.cli.common import bundle_identifications, say
from sma_mujoco.io import check_output_dir, write_json_atomic


def add_cli(sub) -> None:
    p = sub.add_parser("demo", help="the main job on built-in defaults (what `make demo` runs)",
                       description="Run the main job on defaults: every grip posture x pace under the a-PID "
                                   "controller, the phalangeal tip-force benchmark and a rerun recording of one "
                                   "grip cycle; print both summary tables; write JSON, PNG and .rrd files under "
                                   "OUT/<timestamp>/.")
    p.add_argument("--out", default="runs", metavar="DIR", help="output root (default: runs)")
    p.add_argument("--characterize", action="store_true",
                   help="also run the test-bed characterisation (adds about a minute; the study's presets)")
    add_material_argument(p)
    add_threads_arg(p)
    p.set_defaults(func=cmd_demo)


def cmd_demo(args: argparse.Namespace) -> int:
    """The main job on built-in defaults; writes everything under OUT/<timestamp>/."""
    # heavy: MuJoCo/numba/scipy, deferred so --help is instant
    from sma_mujoco.finger import FingerParams, trajectories
    from sma_mujoco.studies import rollout, tipforce

    check_output_dir(args.out, "--out")
    params = FingerParams(material=args.material)
    t0 = time.perf_counter()
    out = Path(args.out) / time.strftime("%Y%m%d-%H%M%S")
    out.mkdir(parents=True, exist_ok=True)
    interrupts.set_hint(f"what finished is in {out}")
    say(f"grip cycles: all postures x paces under a-PID -> {out}")
    rrd = out / "grip_cylindrical_medium.rrd"
    identifications = bundle_identifications(params)
    result = rollout.run_many(trajectories.posture_names(), trajectories.pace_names(), "apid", params=params,
                              identifications=identifications, plots_dir=out / "plots", progress=say,
                              threads=args.threads)
    if result.get("interrupted"):
        signum = result.pop("signal", signal.SIGINT)
        write_json_atomic(out / "rollouts.json", result)
        interrupts.set_hint(f"the {len(result['rollouts'])} finished grip cycle(s) are in {out / 'rollouts.json'}")
        raise interrupts.Interrupted(signum)
    write_json_atomic(out / "rollouts.json", result)
    rollout.run_episode("cylindrical", "medium", "apid", params=params, identifications=identifications,
                        rrd_path=rrd)
    say("tip-force benchmark")
    tips = tipforce.run_benchmark(progress=say, base=params)
    write_json_atomic(out / "tipforce.json", tips)
    if args.characterize:
        ns = argparse.Namespace(json=str(out / "characterization.json"), plots=str(out / "plots"))
        cmd_characterize(ns)
    print("\nGrip cycles (a-PID; formation = every joint within 2 deg of the posture for good)")
    print(rollout.format_table(result))
    print("\nPhalangeal tip force (rigid load cell at the phalanx tip, bundles at max safe current)")
    print(tipforce.format_table(tips))
    print(f"\nresults in {out}/: rollouts.json, tipforce.json, plots/*.png")
    print(f"rerun recording of one grip cycle: {rrd}\n  open it with: sma-finger replay {rrd}")
    say(f"demo done in {time.perf_counter() - t0:.0f} s")
    return 0
