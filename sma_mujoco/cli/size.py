"""``sma-finger size``: finger kinematics, inverse dynamics and bundle sizing (``docs/model.md`` §11.3)."""
from __future__ import annotations

import argparse

from sma_mujoco.io import check_output_file, write_json_atomic


def add_cli(subparsers) -> None:
    p = subparsers.add_parser(
        "size", help="size the finger's SMA bundles (docs/model.md §11.3)",
        description="Size the finger's three SMA bundles from the MuJoCo finger: peak joint torques and bundle "
                    "forces over every posture and pace, the wires for rotation and for the Table 3-1 tip "
                    "forces, the 45 W recommendation beside the study's 15/18/45 design, and the 8-wire "
                    "test-bed equivalent loads (pydoc sma_mujoco.finger.sizing).")
    p.add_argument("--json", metavar="PATH", help="also write the result as JSON (atomically)")
    p.set_defaults(func=cmd_size)


def cmd_size(args: argparse.Namespace) -> int:
    """Size the finger's SMA bundles (docs/model.md §11.3) and print the tables."""
    from sma_mujoco.finger import sizing  # heavy: MuJoCo, deferred so --help is instant

    check_output_file(args.json, "--json")
    result = sizing.run_sizing()
    print(sizing.format_table(result))
    if args.json:
        print(f"wrote {write_json_atomic(args.json, result)}")
    return 0
