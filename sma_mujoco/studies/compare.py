"""Two (or more) finger designs side by side: the grip table's key columns and the tip force.

``side_by_side(fingers)`` takes, per design, its name, its rollout result
(``rollout.run_many``, judged against its limits) and its tip-force result
(``tipforce.run_benchmark`` with one config, the design) and prints one row per
posture × pace with each design's formation time (beside its bang-bang limit), release
lag, hottest wire in the hold and peak power, then the distal tip force (blocked /
fatigue-safe) per posture and each finger's power at I_max.  ``sma-finger demo`` prints it
for the study's finger and the recommended one.
"""
from __future__ import annotations

import math


def _s(v, never: str = "never") -> str:
    return never if v is None or not math.isfinite(v) else f"{v:.2f}"


def grip_rows(result: dict) -> dict:
    """The rollout rows of a result by (posture, pace)."""
    return {(r["posture"], r["pace"]): r for r in result["rollouts"]}


def distal_forces(tips: dict) -> dict:
    """Per posture: (blocked, fatigue-safe) distal tip force of the benchmark's first config."""
    cfg = tips["configs"][0]
    return {r["posture"]: (r["force_n"], r["force_safe_n"]) for r in cfg["results"] if r["phalanx"] == "distal"}


def side_by_side(fingers: list[tuple[str, dict, dict]]) -> str:
    """The comparison table (module docstring); ``fingers``: ``(name, rollout result, tip-force result)``."""
    names = [n for n, _, _ in fingers]
    rows = [grip_rows(r) for _, r, _ in fingers]
    cases = list(rows[0])
    w = max(12, *(len(n) for n in names))
    head = " | ".join(f"{n:^{w + 22}}" for n in names)
    lines = [f"{'':<13} {'':<6}   {head}",
             f"{'posture':<13} {'pace':<6}   " + " | ".join(
                 f"{'form':>6} {'(min)':>5} {'rel':>5} {'Thold':>5} {'Ppk':>{w - 6 + 4}}" for _ in names)]
    for case in cases:
        cells = []
        for rr in rows:
            r = rr.get(case)
            if r is None:
                cells.append(f"{'-':>{w + 22}}")
                continue
            cells.append(f"{_s(r['formation_time_s']):>6} {_s(r.get('formation_min_s'), '-'):>5} "
                         f"{_s(r['release_lag_s'], '>tail'):>5} {r['max_wire_temp_hold_c']:>5.0f} "
                         f"{r['peak_power_w']:>{w - 6 + 4}.1f}")
        lines.append(f"{case[0]:<13} {case[1]:<6}   " + " | ".join(cells))
    lines.append("form / (min) [s]: formation and its bang-bang limit; rel [s]: release lag; Thold [C]: hottest "
                 "wire in the hold; Ppk [W]: peak power")
    lines.append("")
    forces = [distal_forces(t) for _, _, t in fingers]
    lines.append(f"{'distal tip force [N]':<22} " + " | ".join(f"{n + ' blocked / safe':>{w + 16}}" for n in names))
    for p in forces[0]:
        lines.append(f"{p:<22} " + " | ".join(f"{f[p][0]:>{w + 5}.2f} / {f[p][1]:>8.2f}" if p in f else f"{'-':>{w + 16}}"
                                              for f in forces))
    lines.append(f"{'power at I_max [W]':<22} " + " | ".join(f"{t['configs'][0]['total_power_w']:>{w + 16}.1f}"
                                                             for _, _, t in fingers))
    return "\n".join(lines)
