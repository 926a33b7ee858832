"""Measure one design: the explorer's objectives and constraints, by running the model.

``evaluate(design, evaluation, constraints, models_dir)`` runs, for one design:

* the **tip-force benchmark** (:func:`sma_mujoco.studies.tipforce.run_benchmark`) over
  ``evaluation.tipforce_postures`` (default all four): ``tip_force_max_n`` and
  ``tip_force_safe_n`` are the distal phalanx's blocked and fatigue-safe (172 MPa)
  forces at the cylindrical grip; ``power_w`` is the benchmark's ``total_power_w``:
  each bundle's largest steady I²R at I_max plus the fans of its cooling assist;
* the **grip cycles** (:func:`sma_mujoco.studies.rollout.run_episodes`, all at once; the design's controller
  variant) for ``evaluation.postures`` at ``evaluation.pace`` (default: the four
  postures, fast): ``formation_fast_s`` and ``release_lag_s`` are the worst over the
  postures; a posture never formed (or never reopened within the release tail) counts
  as :data:`PENALTY_S` and makes the design infeasible.

Constraints, each a number that is ≤ 0 when met (Optuna's convention):
``power_budget_w`` (power − budget), ``stroke_deg`` (largest posture angle − the
bundle's full-stroke angle ε·L·G/r at 3.6 %), ``wire_temp_c`` (hottest wire of the grip
cycles − the wire's safe temperature), ``palm_space`` (wires − 52 and bundle length −
66 mm, the larger), ``never_formed`` and ``never_released`` (postures).

**Controller models.**  Each bundle's controller needs an identified model
(``artifacts.identify_bundle``, ≈ 20 s).  The finger bundles are identified on
``artifacts.bundle_rig``, whose bias preload and spring rate scale with the wire count,
so every wire of an N-wire bundle sees the same stress and the same per-wire spring
for any N, and the per-wire plant is the same: identified at 8 and 45 wires the
Everett tables agree to 4e-4 % strain, the local models' K and τ to 0.3 %, the heat-up
fit to 0.1 % (docs/model.md §15.3, ``scripts/check_identification_reuse.py``).  One
identification per (wire diameter, bundle length, cooling assist) is therefore made,
at :data:`REFERENCE_WIRES` wires, cached under ``OUT/identifications/`` and reused for every
wire count; natural cooling at 150 µm × 66 mm is the shipped 45-wire DIP artifact
itself (identical to a fresh identification).
"""
from __future__ import annotations

import contextlib
import fcntl
import math
import re
import time
import warnings
from pathlib import Path

import numpy as np

from sma_mujoco.constants import BUNDLE_LENGTH_M
from sma_mujoco.studies import artifacts
from sma_mujoco.studies.explore.config import (
    JOINTS,
    MAX_WIRES_PER_MODULE,
    PALM_MAX_BUNDLE_LENGTH_MM,
    VERDICT_POSTURE,
    Constraints,
    Evaluation,
    parse_cooling_label,
)
from sma_mujoco.studies.explore.design import Design
from sma_mujoco.wire.materials import FLEXINOL_150UM, WireMaterial

PENALTY_S = 20.0   # a posture never formed / never reopened: twice the default 10 s release tail
USABLE_STRAIN_PCT = 3.6  # sizing.SizingRules.max_strain_pct: the bundle's usable stroke
REFERENCE_WIRES = 45     # the wire count the explorer identifies its bundle models at
CONSTRAINTS = ("power_budget_w", "stroke_deg", "wire_temp_c", "palm_space", "never_formed", "never_released")
# The plant-fingerprint keys that differ between bundle_rig(N) for two wire counts, and only these:
# the wire count and the two rig terms that scale with it (preload N·70 MPa·A, spring N·100 N/m).
WIRE_COUNT_KEYS = ("wires", "rig.wires", "rig.bias_preload_n", "rig.bias_stiffness_n_m")


# ----------------------------------------------------------------------------- controller models
def model_path(models_dir: "str | Path", material: WireMaterial, bundle_length_mm: float, cooling: str,
               levels: int) -> Path:
    """Where the bundle model for (wire, length, cooling, FOD levels) is cached (``WireMaterial.key``).

    Natural cooling at 150 µm × 66 mm with the shipped levels is the shipped 45-wire DIP
    artifact (``sma_mujoco/data``), identified on the same rig at the same wire count."""
    from sma_mujoco.control import identify

    if (material, float(bundle_length_mm), cooling, levels) == (FLEXINOL_150UM, BUNDLE_LENGTH_M * 1e3, "none",
                                                                identify.DEFAULT_LEVELS):
        shipped = artifacts.shipped_identification_path("dip", REFERENCE_WIRES, material)
        if shipped.exists():
            return shipped
    tag = re.sub(r"[^A-Za-z0-9_.-]", "_", cooling.replace("/", "per"))
    return Path(models_dir) / f"bundle_{material.key}_{bundle_length_mm:g}mm_{tag}_{levels}lv.json"


@contextlib.contextmanager
def _lock(path: Path):
    """An exclusive lock beside ``path``: two workers needing the same model identify it once."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path.with_name(f".{path.name}.lock"), "w") as fh:  # kept: removing a lock file others wait on breaks it
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


_loaded: dict[str, object] = {}


def _onset_current_a(material) -> float:
    """The current whose steady state (martensite, still air, 66 mm) sits at As (Eq. 5-2)."""
    from scipy.optimize import brentq

    from sma_mujoco.wire import heat

    return brentq(lambda i: heat.steady_state_temperature_c(material, i, austenite_fraction=0.0) - material.as_c,
                  0.05 * material.max_current_a, material.max_current_a)


def local_grids_ma(material: WireMaterial) -> dict:
    """The warm operating points of the local step tests for a wire other than 150 µm.

    ``identify`` writes them for a 400 mA wire and scales them by I_max/0.4 A; a 300 µm wire's
    transformation band does not scale with its I_max (1.75 A) but with its onset current
    (Joule heating ∝ I²/D², convection ∝ D·h): 0.544 A against 0.238 A, ×2.29 instead of ×4.38,
    so the default grid would put every operating point above the knee and leave no valid local
    model.  The grids are rescaled by that ratio (nothing changes for 150 µm)."""
    from sma_mujoco.control import identify

    mat, ref = material, FLEXINOL_150UM
    if mat.diameter_m == ref.diameter_m:
        return {}
    s = (_onset_current_a(mat) / _onset_current_a(ref)) / (mat.max_current_a / ref.max_current_a)
    return {"local_heating_ma": [m * s for m in identify.LOCAL_HEATING_MA],
            "local_cooling_ma": [m * s for m in identify.LOCAL_COOLING_MA]}


def bundle_model(models_dir, material: WireMaterial, bundle_length_mm: float, cooling: str, levels: int,
                 progress=None):
    """The identified model of a bundle of this wire, length and cooling (any wire count).

    Identified on first use (at :data:`REFERENCE_WIRES` wires on ``artifacts.bundle_rig`` with
    that length and cooling) and always *loaded from the file*, so that a run that identified
    it and a run that finds it cached control with the same numbers."""
    from sma_mujoco.control import identify
    from sma_mujoco.testbed import Testbed

    path = model_path(models_dir, material, bundle_length_mm, cooling, levels)
    if not path.exists():
        with _lock(path):
            if not path.exists():
                if progress:
                    progress(f"identifying the {material.key} x {bundle_length_mm:g} mm bundle with cooling {cooling} "
                             f"({levels} levels) into {path}")
                rig = artifacts.bundle_rig(REFERENCE_WIRES, material, bundle_length_m=bundle_length_mm / 1e3,
                                         cooling=parse_cooling_label(cooling))
                identify.identify(levels=levels, testbed=Testbed(rig), **local_grids_ma(material)).save(path)
    key = str(path)
    if key not in _loaded:
        _loaded[key] = identify.load_identification(path)
    return _loaded[key]


def design_models(design: Design, models_dir, levels: int, progress=None) -> list:
    """The three bundles' controller models (MCP, PIP, DIP) for a design, each checked against
    the rig its bundle would be identified on."""

    out = []
    for j, n, cooling in zip(JOINTS, design.wires, design.cooling):
        model = bundle_model(models_dir, design.material, design.bundle_length_mm, cooling, levels, progress)
        _check_reuse(j, model, artifacts.bundle_rig(n, design.material, bundle_length_m=design.bundle_length_mm / 1e3,
                                                  cooling=parse_cooling_label(cooling)))
        out.append(model)
    return out


def _check_reuse(joint: str, model, rig) -> None:
    """Warn if ``model`` was identified on another plant than ``rig``, the wire count aside."""
    from sma_mujoco.control import identify

    # The model was identified at REFERENCE_WIRES wires.  bundle_rig scales the preload and the
    # spring with the wire count, so the per-wire plant is the same for every N (module
    # docstring; docs/model.md §15.3): the mismatch warning about the wire count is expected and
    # silenced here, and any other difference (length, cooling, material) still warns.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", identify.PlantMismatchWarning)
        diffs = model.check_plant(identify.plant_fingerprint(rig))
    other = [d for d in diffs if d.split(":")[0] not in WIRE_COUNT_KEYS]
    if other:
        warnings.warn(f"{joint.upper()} bundle: controller model identified on a different plant: "
                      + "; ".join(other), identify.PlantMismatchWarning, stacklevel=3)


# ----------------------------------------------------------------------------- the measurement
def stroke_margins_deg(design: Design, postures) -> dict:
    """Per joint: the largest posture angle minus the bundle's full-stroke angle (≤ 0: reachable)."""
    from sma_mujoco.finger import kinematics, trajectories

    angles = np.array([trajectories.posture(p).angles_deg for p in postures])   # (postures, 3)
    full = np.array([kinematics.deg_per_stroke(USABLE_STRAIN_PCT, gear=g, pulley_radius_m=design.pulley_radius_mm / 1e3,
                                               bundle_length_m=design.bundle_length_mm / 1e3) for g in design.gears])
    return {j: float(angles[:, k].max() - full[k]) for k, j in enumerate(JOINTS)}


def _finite_or(v: float, penalty: float) -> float:
    return float(v) if v is not None and math.isfinite(v) else penalty


def evaluate(design: Design, evaluation: Evaluation, constraints: Constraints, models_dir,
             progress=None) -> dict:
    """Objectives, constraints and the measured figures behind them (module docstring)."""
    from sma_mujoco.control.controller import ControllerOptions
    from sma_mujoco.finger import trajectories
    from sma_mujoco.studies import rollout, tipforce, tipforce_rig

    t0 = time.perf_counter()
    params = design.finger_params()
    identifications = design_models(design, models_dir, evaluation.identify_levels, progress)
    t_models = time.perf_counter()

    # one thread: the explorer's parallelism is its workers
    tips = tipforce.run_benchmark([tipforce.Config("design", params.wires)], postures=evaluation.tipforce_postures,
                                  base=params, threads=1)["configs"][0]
    rows = tips["results"]
    distal = {r["posture"]: r for r in rows if r["phalanx"] == "distal"}
    verdict = distal[VERDICT_POSTURE]

    cycles = {}
    postures = list(evaluation.postures)
    # every posture's grip cycle at once on the batch engine (identical to one at a time); one
    # thread: the explorer's parallelism is its workers
    done = rollout.run_episodes([(p, evaluation.pace) for p in postures], design.controller, params=params,
                                identifications=identifications, options=ControllerOptions(seed=0), threads=1,
                                settle_s=evaluation.settle_s, hold_s=evaluation.hold_s,
                                release_tail_s=evaluation.release_tail_s)
    for p, (trace, cycle) in zip(postures, done):
        row = rollout.summarize(trace, cycle, p, evaluation.pace, design.controller)
        cycles[p] = {"formation_time_s": row["formation_time_s"], "release_lag_s": row["release_lag_s"],
                     "max_wire_temp_c": row["max_wire_temp_c"], "energy_j": row["energy_j"],
                     "peak_power_w": row["peak_power_w"], "tracking_delay_s": row["tracking_delay_s"]}
    never_formed = [p for p, c in cycles.items() if not math.isfinite(c["formation_time_s"])]
    never_released = [p for p, c in cycles.items() if not math.isfinite(c["release_lag_s"])]
    formation = max(_finite_or(c["formation_time_s"], PENALTY_S) for c in cycles.values())
    release = max(_finite_or(c["release_lag_s"], PENALTY_S) for c in cycles.values())
    hottest = max(c["max_wire_temp_c"] for c in cycles.values())

    objectives = {"tip_force_safe_n": float(verdict["force_safe_n"]), "tip_force_max_n": float(verdict["force_n"]),
                  "power_w": float(tips["total_power_w"]), "formation_fast_s": float(formation),
                  "release_lag_s": float(release)}
    stroke = stroke_margins_deg(design, trajectories.posture_names())
    t_safe = design.material.safe_temp_c
    cons = {"power_budget_w": objectives["power_w"] - constraints.power_budget_w,
            "stroke_deg": max(stroke.values()),
            "wire_temp_c": hottest - t_safe,
            "palm_space": float(max(max(design.wires) - MAX_WIRES_PER_MODULE,
                                    design.bundle_length_mm - PALM_MAX_BUNDLE_LENGTH_MM)),
            "never_formed": float(len(never_formed)),
            "never_released": float(len(never_released))}
    bundle_power = {j: max(r["power_w"] for r in rows if tipforce_rig.PHALANX_JOINT[r["phalanx"]] == j) for j in JOINTS}
    measured = {
        "distal_force_n": {p: r["force_n"] for p, r in distal.items()},
        "distal_force_safe_n": {p: r["force_safe_n"] for p, r in distal.items()},
        "bundle_power_w": bundle_power, "fan_power_w": params.cooling_power_w(),
        "tipforce_max_wire_temp_c": max(r["wire_temp_c"] for r in rows),
        "cycles": cycles, "never_formed": never_formed, "never_released": never_released,
        "max_wire_temp_c": hottest, "safe_temp_c": t_safe,
        "grip_energy_j": float(sum(c["energy_j"] for c in cycles.values())),
        "stroke_margin_deg": stroke, "pace": evaluation.pace,
        "identify_wall_s": t_models - t0, "wall_s": time.perf_counter() - t0}
    return {"objectives": objectives, "constraints": cons, "feasible": all(v <= 0 for v in cons.values()),
            "measured": measured}
