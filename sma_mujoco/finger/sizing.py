"""Bundle sizing of the finger (docs/model.md §11.3): torque, bundle force, strain, wires, power.

Inputs the study estimated rather than measured are :class:`SizingRules` fields
(≈ 4 N per 150 µm wire, ≈ 0.5 W per wire at 400 mA, 45 W per finger, 52 wires per
module, ≥ 10 N distal tip force); everything else is computed from the MuJoCo finger.

The 45 W rule (:func:`recommend`) — our reading of docs/model.md §11.3 criteria i–iii:

1. (i) every bundle gets at least the wires for rotation at the fastest pace;
2. (ii) the wires each bundle would need for its Table 3-1 tip force
   (Eq. 8-7/8-8, ``n = F_bundle/4 N`` with ``F_bundle = τ·G/r``, so the gear ratio
   multiplies the wire count) are the demand;
3. (iii) if the demand costs more than the 45 W finger budget (0.5 W per wire), all
   three phalanges get the **same fraction of their human tip force**, the largest
   fraction whose wire counts (rounded down, ≤ 52 per module) fit the budget.  The
   15 W per joint is read as the budget's average (45 W / 3), not a cap per joint:
   the study's own design puts 22.5 W into the distal bundle;
4. the distal design goal (≥ 10 N tip force, docs/model.md §11.2) is checked; if the shared
   fraction misses it, the distal bundle gets the wires for 10 N first and the other
   two share what is left.

For the default finger it recommends 26/31/33 wires (MCP/PIP/DIP, 45 W, 44 % of every
human tip force, distal 12.3 N) where the study chose 15/18/45 (39 W, distal 16.8 N).
The study's MCP:PIP ratio 15:18 is the ratio of their tip-force demands (60:73, as in
our rule), but its distal share (58 % of the human force, against ≈ 25 % for MCP and
PIP) reflects the priority of the
distal tip force in its design goal, which the sizing numbers (docs/model.md §11.3) alone do not fix; both
designs meet ≥ 10 N distal at ≤ 45 W.  ``run_sizing`` reports both.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sma_mujoco.constants import FINGER_POWER_BUDGET_W, JOINTS, RIG_WIRES
from sma_mujoco.finger import dynamics, kinematics, trajectories
from sma_mujoco.finger import model as finger

PHALANX = {"mcp": "proximal", "pip": "intermediate", "dip": "distal"}
# Table 3-1: max phalangeal tip forces (cylindrical grip), N; sized at the cylindrical posture.
TIP_FORCE_N = {"dip": 28.8, "pip": 16.1, "mcp": 12.9}
LINK_M = dict(zip(JOINTS, kinematics.DH_A_M))


@dataclass(frozen=True)
class SizingRules:
    force_per_wire_n: float = 4.0      # docs/model.md §11.3 estimate (blocked force, 150 µm at 400 mA)
    power_per_wire_w: float = 0.5      # docs/model.md §11.3 (150 µm at 400 mA)
    budget_w: float = FINGER_POWER_BUDGET_W  # per finger (docs/model.md §11.2, §11.3)
    max_wires_per_module: int = finger.MAX_WIRES_PER_MODULE
    max_strain_pct: float = 3.6        # usable bundle strain (docs/model.md §1)
    distal_tip_goal_n: float = 10.0    # design goal (docs/model.md §11.2)
    testbed_wires: int = RIG_WIRES     # scaled test bed (study §8.3.2)
    dt_s: float = 0.005                # trajectory sampling


def bundle_force_n(torque_nm, gear, pulley_radius_m):
    """Eq. 8-2: ``F = τ·G / r`` (the gearbox divides the bundle force by G)."""
    return np.asarray(torque_nm) * gear / pulley_radius_m


def wires_for(force_n: float, rules: SizingRules) -> int:
    return max(1, int(math.ceil(force_n / rules.force_per_wire_n - 1e-9)))


def _gravity_torque_nm(model, q_rad) -> np.ndarray:
    """G(q): the static joint torques of Eq. 8-8 (τ = G(q) + Jᵀ F)."""
    return dynamics.inverse_dynamics(model, q_rad, np.zeros(3), np.zeros(3))[0]


def run_sizing(params: finger.FingerParams = finger.FingerParams(), rules: SizingRules = SizingRules()) -> dict:
    """The sizing of docs/model.md §11.3 as the JSON structure of ``sma-finger size``."""
    model = dynamics.inverse_dynamics_model(params)
    gear = params.gear
    r, rp, L = params.pulley_radius_m, params.passive_radius_m, params.bundle_length_m
    kin_kw = dict(gear=tuple(gear[j] for j in JOINTS), pulley_radius_m=r, passive_radius_m=rp, bundle_length_m=L)

    ua_mcp = kinematics.underactuation_deg(27.3, 0.0, rp, r)
    ua_pip = kinematics.underactuation_deg(0.0, 90.0, rp, r)
    kin = {
        "deg_per_full_stroke": {j: kinematics.deg_per_stroke(rules.max_strain_pct, gear=gear[j],
                                                             pulley_radius_m=r, bundle_length_m=L) for j in JOINTS},
        "underactuation_deg": {"pip_from_mcp_27_3": ua_mcp["pip_from_mcp"],
                               "dip_from_mcp_27_3": ua_mcp["dip_from_mcp"],
                               "dip_from_pip_90": ua_pip["dip_from_pip"]},
        # what the MuJoCo finger's tendon geometry induces (guides on the axes: none)
        "underactuation_mujoco_deg": finger.measured_underactuation_deg(
            finger.build_model(params, scene=False, actuation="none")),
    }

    requirements, testbed = [], []
    peak_rotation_wires = {j: 1 for j in JOINTS}
    for pname in trajectories.posture_names():
        strain = kinematics.strain_for_posture(*trajectories.posture(pname).angles_deg, **kin_kw)
        for pace_name in trajectories.pace_names():
            _, q, qd, qdd = trajectories.trajectory(pname, pace_name, dt=rules.dt_s)
            tau = dynamics.inverse_dynamics(model, q, qd, qdd)
            work = dynamics.joint_work_j(q, tau)
            row_tb = {"posture": pname, "pace": pace_name}
            for k, j in enumerate(JOINTS):
                peak_tau = float(np.max(np.abs(tau[:, k])))
                force = float(bundle_force_n(peak_tau, gear[j], r))
                wires = wires_for(force, rules)
                peak_rotation_wires[j] = max(peak_rotation_wires[j], wires)
                requirements.append({"posture": pname, "pace": pace_name, "joint": j,
                                     "peak_torque_nmm": peak_tau * 1e3, "peak_bundle_force_n": force,
                                     "max_strain_pct": float(strain[k]), "wires_for_rotation": wires})
                # Eq. 8-5/8-6: load whose lift through the bundle stroke does the joint's
                # work, per wire, scaled to the 8-wire test bed.
                stroke_m = strain[k] / 100.0 * L
                load = work[k] / stroke_m if stroke_m > 0 else 0.0
                row_tb[j] = float(load / params.wires[j] * rules.testbed_wires)
            testbed.append(row_tb)

    # Tip forces (Eq. 8-7/8-8): τ = G(q) + F_tip·l at the cylindrical posture (Table 3-1).
    q_cyl = np.radians(trajectories.posture("cylindrical").angles_deg)
    g_cyl = _gravity_torque_nm(model, q_cyl)
    tip_rows, tip_force_bundle = [], {}
    for j in ("dip", "pip", "mcp"):
        k = JOINTS.index(j)
        tau = TIP_FORCE_N[j] * LINK_M[j] + max(g_cyl[k], 0.0)
        force = float(bundle_force_n(tau, gear[j], r))
        n = wires_for(force, rules)
        tip_force_bundle[j] = force
        tip_rows.append({"joint": j, "tip_force_n": TIP_FORCE_N[j], "torque_nmm": float(tau * 1e3),
                         "bundle_force_n": force, "wires": n, "power_w": n * rules.power_per_wire_w})

    def tip_forces(wires):
        """Tip force each bundle holds at the cylindrical posture (Eq. 8-7/8-8 inverted)."""
        return {j: float((wires[j] * rules.force_per_wire_n / gear[j] * r - max(g_cyl[JOINTS.index(j)], 0.0))
                         / LINK_M[j]) for j in JOINTS}

    recommended, fraction = recommend(tip_force_bundle, peak_rotation_wires, rules, gear, r)
    study = dict(finger.FingerParams().wires)
    return {
        "config": params.to_dict(),
        "kinematics": kin,
        "requirements": requirements,
        "tip_force_sizing": tip_rows,
        "recommended": {"wires": recommended,
                        "power_w": sum(recommended.values()) * rules.power_per_wire_w,
                        "rule": "equal fraction of the Table 3-1 tip forces within 45 W, <= 52 per module, "
                                ">= wires for rotation, distal >= 10 N (sizing.recommend)",
                        "tip_force_fraction": fraction,
                        "tip_force_n": tip_forces(recommended),
                        "study_design": {"wires": study, "power_w": sum(study.values()) * rules.power_per_wire_w,
                                         "tip_force_n": tip_forces(study)}},
        "testbed_equivalent_load_n": testbed,
    }


def recommend(tip_bundle_force_n: dict, rotation_wires: dict, rules: SizingRules,
              gear: dict, pulley_radius_m: float) -> tuple[dict, float]:
    """The 45 W budget rule (module docstring, steps 1–4).  Returns (wires, tip-force fraction).

    ``tip_bundle_force_n``: bundle force for each joint's Table 3-1 tip force (Eq. 8-2/8-7).
    """
    max_total = int(rules.budget_w // rules.power_per_wire_w + 1e-9)
    cap = rules.max_wires_per_module

    def wires_at(fraction, joints):
        return {j: max(rotation_wires[j],
                       min(cap, int(math.floor(fraction * tip_bundle_force_n[j] / rules.force_per_wire_n + 1e-9))))
                for j in joints}

    def largest_fraction(joints, budget):
        # the total is monotone in the fraction: bisect for the largest one within budget
        if sum(wires_at(1.0, joints).values()) <= budget:
            return 1.0
        lo, hi = 0.0, 1.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if sum(wires_at(mid, joints).values()) <= budget else (lo, mid)
        return lo

    fraction = largest_fraction(JOINTS, max_total)
    out = wires_at(fraction, JOINTS)
    # step 4: the distal tip-force goal (Eq. 8-7: F_tip = n·4 N/G·r / l3, gravity ignored)
    goal = wires_for(rules.distal_tip_goal_n * LINK_M["dip"] * gear["dip"] / pulley_radius_m, rules)
    if out["dip"] < goal:
        rest = ("mcp", "pip")
        fraction = largest_fraction(rest, max_total - goal)
        out = {**wires_at(fraction, rest), "dip": min(goal, cap)}
    return out, float(fraction)


def format_table(result: dict) -> str:
    """Human-readable summary of :func:`run_sizing`."""
    lines = []
    cfg = result["config"]
    lines.append(f"finger: wires {cfg['wires']}, gear {cfg['gear']}, r = {cfg['pulley_radius_mm']:.2f} mm, "
                 f"L = {cfg['bundle_length_mm']:.1f} mm")
    kin = result["kinematics"]
    lines.append("deg per full stroke: " + ", ".join(f"{j} {v:.2f}°" for j, v in kin["deg_per_full_stroke"].items()))
    lines.append("underactuation, Eq. 7-5…7-9: " + ", ".join(f"{k} {v:.3f}°" for k, v in kin["underactuation_deg"].items()))
    lines.append("underactuation, MuJoCo:      " + ", ".join(f"{k} {v:.3f}°" for k, v in
                                                        kin["underactuation_mujoco_deg"].items()))
    lines.append("")
    lines.append(f"{'posture':<13}{'pace':<8}{'joint':<6}{'τ peak N·mm':>12}{'F bundle N':>12}{'strain %':>10}{'wires':>7}")
    for row in result["requirements"]:
        lines.append(f"{row['posture']:<13}{row['pace']:<8}{row['joint']:<6}{row['peak_torque_nmm']:>12.2f}"
                     f"{row['peak_bundle_force_n']:>12.2f}{row['max_strain_pct']:>10.2f}{row['wires_for_rotation']:>7d}")
    lines.append("")
    lines.append(f"{'tip force':<10}{'F_tip N':>8}{'τ N·mm':>10}{'F bundle N':>12}{'wires':>7}{'power W':>9}")
    for row in result["tip_force_sizing"]:
        lines.append(f"{row['joint']:<10}{row['tip_force_n']:>8.1f}{row['torque_nmm']:>10.1f}"
                     f"{row['bundle_force_n']:>12.1f}{row['wires']:>7d}{row['power_w']:>9.1f}")
    rec = result["recommended"]
    lines.append("")
    lines.append(f"recommended (45 W rule: {rec['rule']}):")
    lines.append(f"  {rec['wires']}  → {rec['power_w']:.1f} W, {100 * rec['tip_force_fraction']:.0f} % of the human "
                 "tip forces: " + ", ".join(f"{j} {v:.1f} N" for j, v in rec["tip_force_n"].items()))
    st = rec["study_design"]
    lines.append(f"study's energy-efficient design: {st['wires']}  → {st['power_w']:.1f} W, tip forces: "
                 + ", ".join(f"{j} {v:.1f} N" for j, v in st["tip_force_n"].items()))
    lines.append("")
    lines.append("8-wire test-bed equivalent loads [N]:")
    for row in result["testbed_equivalent_load_n"]:
        lines.append(f"  {row['posture']:<13}{row['pace']:<8}" + "  ".join(f"{j} {row[j]:.3f}" for j in JOINTS))
    return "\n".join(lines)

