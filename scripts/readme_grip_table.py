"""Print the README's grip-cycle table (Markdown) from a rollout JSON.

    .venv/bin/sma-finger rollout --json runs/rollouts.json     # or a demo's rollouts.json
    .venv/bin/python scripts/readme_grip_table.py runs/rollouts.json

The table is regenerated from the model's output, never edited by hand.
"""
from __future__ import annotations

import argparse
import json
import math
import sys

HEADER = ("| posture | pace | form [s] | (min) | RMSE form MCP/PIP/DIP [°] | RMSE hold [°] | overshoot hold [°] "
          "| rel lag [s] | (min) | energy [J] | Thold [°C] |")


def _s(v) -> str:
    return "never" if v is None or not math.isfinite(v) else f"{v:.2f}"


def rows(result: dict) -> list[str]:
    out = [HEADER, "|" + "---|" * 11]
    for r in result["rollouts"]:
        form = " / ".join(f"{r['rmse_form_deg'][j]:.1f}" for j in ("mcp", "pip", "dip"))
        hold = " / ".join(f"{r['rmse_hold_deg'][j]:.1f}" for j in ("mcp", "pip", "dip"))
        out.append(f"| {r['posture']} | {r['pace']} | {_s(r['formation_time_s'])} | {_s(r.get('formation_min_s'))} "
                   f"| {form} | {hold} | {r['overshoot_hold_deg']:.2f} | {_s(r['release_lag_s'])} "
                   f"| {_s(r.get('release_shortfall_s'))} | {r['energy_j']:.0f} "
                   f"| {r['max_wire_temp_hold_c']:.0f} |")
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("json", help="a rollout JSON (sma-finger rollout --json, or a demo's rollouts.json)")
    args = p.parse_args(argv)
    try:
        with open(args.json, encoding="utf-8") as f:
            result = json.load(f)
        print("\n".join(rows(result)))
    except (OSError, ValueError, KeyError) as exc:
        print(f"readme_grip_table: {args.json}: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
