"""What a study found: its trials, the Pareto front, the baseline, the files.

The **front** is the set of completed, feasible trials (every constraint ≤ 0) that no
other feasible trial dominates on the study's objectives (Optuna's directions); a
design that several trials measured (a retried trial, a repeated proposal) appears
once, as its first trial.  Output files (all written atomically):

* ``front.json`` — the ``explore --json`` contract: ``{"study": {"name", "storage",
  "trials_completed"}, "baseline": {"design", "objectives"}, "front": [{"design",
  "objectives"}, ...]}``, the front ordered by fatigue-safe tip force;
* ``front.csv`` / ``trials.csv`` — the front / every completed trial, one row each:
  trial number, controller, design variables, the five objectives, the constraint
  values, feasibility, hottest wire, grip energy;
* ``front.png`` — fatigue-safe tip force against power, the front coloured by
  formation time, every other trial grey (infeasible ones as crosses), the study's
  15/18/45 design marked, the power budget dashed;
* ``summary.json`` — the comparison with the baseline (:func:`against_baseline`);
* ``design_<rank>.toml`` — each front member as a design file (rank 1 = first in
  ``front.json``), which every finger command runs with ``--design FILE``
  (:mod:`sma_mujoco.finger.design`);
* ``top/`` — the top front designs' grip cycles: ``trial_<n>.json`` / ``.txt`` (the
  rollout table over every posture × pace, judged against the design's physical
  limits) and one recording ``trial_<n>_cylindrical_<pace>.rrd`` of the first.
"""
from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass, replace
from pathlib import Path

import optuna

from sma_mujoco.finger import trajectories
from sma_mujoco.io import atomic_path, write_json_atomic
from sma_mujoco.studies.explore.config import JOINTS, OBJECTIVES, ExploreConfig
from sma_mujoco.studies.explore.design import Design

OBJECTIVE_KEYS = ("tip_force_safe_n", "tip_force_max_n", "power_w", "formation_fast_s", "release_lag_s")  # the contract's
EXTRA_OBJECTIVES = tuple(k for k in OBJECTIVES if k not in OBJECTIVE_KEYS)  # measured too, in the CSVs


@dataclass(frozen=True)
class Row:
    """One completed trial, as the objective stored it."""

    number: int
    design: dict          # Design.to_json()
    controller: str
    objectives: dict
    constraints: dict
    feasible: bool
    baseline: bool
    measured: dict

    def as_design(self) -> Design:
        d = self.design
        return Design(tuple(d["wires"]), tuple(d["gears"]), d["pulley_radius_mm"], d["bundle_length_mm"],
                      d["diameter_um"], tuple(d["cooling"]), self.controller)

    def entry(self) -> dict:
        """The contract's ``{"design", "objectives"}`` (keys exactly)."""
        return {"design": self.design, "objectives": {k: self.objectives[k] for k in OBJECTIVE_KEYS}}


def rows(study) -> list[Row]:
    """The completed trials (in trial order)."""
    out = []
    for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,)):
        a = t.user_attrs
        if "objectives" not in a:
            continue
        out.append(Row(t.number, a["design"], a.get("controller", "apid"), a["objectives"], a["constraints"],
                       bool(a["feasible"]), bool(a.get("baseline", False)), a.get("measured", {})))
    return out


def _key(r: Row, objectives) -> tuple:
    return tuple(-r.objectives[k] if OBJECTIVES[k] == "maximize" else r.objectives[k] for k in objectives)


def dominates(a: Row, b: Row, objectives) -> bool:
    ka, kb = _key(a, objectives), _key(b, objectives)
    return all(x <= y for x, y in zip(ka, kb)) and any(x < y for x, y in zip(ka, kb))


def front(all_rows: list[Row], objectives) -> list[Row]:
    """Feasible, non-dominated, one per design; ordered by fatigue-safe tip force (highest first)."""
    seen, feasible = set(), []
    for r in all_rows:
        ident = (repr(r.design), r.controller)
        if r.feasible and ident not in seen:
            seen.add(ident)
            feasible.append(r)
    out = [r for r in feasible if not any(dominates(o, r, objectives) for o in feasible if o is not r)]
    return sorted(out, key=lambda r: (-r.objectives["tip_force_safe_n"], r.number))


def against_baseline(all_rows: list[Row], base: dict, objectives) -> dict:
    """Which feasible trials beat the study's design, and how.

    ``more_safe_force``: more fatigue-safe tip force (within the power budget: every
    feasible trial is); ``faster_release_no_less_force``: a shorter worst release lag at
    no less fatigue-safe force; ``dominating``: at least as good on every objective of
    the study and better on one."""
    b = base["objectives"]
    feas = [r for r in all_rows if r.feasible]
    b_row = Row(-1, base["design"], "apid", b, {}, True, True, {})

    def brief(r: Row) -> dict:
        return {"trial": r.number, "design": r.design, "controller": r.controller, "objectives": r.objectives}

    more = sorted((r for r in feas if r.objectives["tip_force_safe_n"] > b["tip_force_safe_n"]),
                  key=lambda r: -r.objectives["tip_force_safe_n"])
    faster = sorted((r for r in feas if r.objectives["release_lag_s"] < b["release_lag_s"]
                     and r.objectives["tip_force_safe_n"] >= b["tip_force_safe_n"]),
                    key=lambda r: r.objectives["release_lag_s"])
    dom = sorted((r for r in feas if dominates(r, b_row, objectives)), key=lambda r: -r.objectives["tip_force_safe_n"])
    return {"baseline": base, "feasible_trials": len(feas), "more_safe_force": [brief(r) for r in more],
            "faster_release_no_less_force": [brief(r) for r in faster], "dominating": [brief(r) for r in dom]}


# ----------------------------------------------------------------------------- files
def contract(name: str, storage: str, n_completed: int, base: dict, front_rows: list[Row]) -> dict:
    return {"study": {"name": name, "storage": storage, "trials_completed": n_completed},
            "baseline": {"design": base["design"], "objectives": {k: base["objectives"][k] for k in OBJECTIVE_KEYS}},
            "front": [r.entry() for r in front_rows]}


CONSTRAINT_COLUMNS = ("power_budget_w", "stroke_deg", "wire_temp_c", "palm_space", "never_formed", "never_released",
                      "peak_power_w", "hold_temp_c")


def _csv_row(r: Row) -> dict:
    d = r.design
    row = {"trial": r.number, "baseline": r.baseline, "feasible": r.feasible, "controller": r.controller}
    row.update({f"wires_{j}": w for j, w in zip(JOINTS, d["wires"])})
    row.update({f"gear_{j}": g for j, g in zip(JOINTS, d["gears"])})
    row.update({"pulley_radius_mm": d["pulley_radius_mm"], "bundle_length_mm": d["bundle_length_mm"],
                "diameter_um": d["diameter_um"]})
    row.update({f"cooling_{j}": c for j, c in zip(JOINTS, d["cooling"])})
    row.update({k: r.objectives[k] for k in OBJECTIVE_KEYS})
    row.update({k: r.objectives.get(k) for k in EXTRA_OBJECTIVES})
    row.update({f"constraint_{k}": r.constraints.get(k) for k in CONSTRAINT_COLUMNS})
    row.update({"max_wire_temp_c": r.measured.get("max_wire_temp_c"), "grip_energy_j": r.measured.get("grip_energy_j")})
    return row


def write_csv(path: Path, table: list[Row]) -> Path:
    with atomic_path(path, suffix=".csv.part") as tmp:
        with open(tmp, "w", newline="") as fh:
            rows_ = [_csv_row(r) for r in table]
            empty = Row(0, {"wires": [0] * 3, "gears": [0] * 3, "pulley_radius_mm": 0, "bundle_length_mm": 0,
                            "diameter_um": 0, "cooling": [""] * 3}, "", dict.fromkeys(OBJECTIVE_KEYS, 0), {},
                        False, False, {})
            w = csv.DictWriter(fh, fieldnames=list(_csv_row(empty)))
            w.writeheader()
            for row in rows_:
                w.writerow({k: ("" if isinstance(v, float) and not math.isfinite(v) else v) for k, v in row.items()})
    return path


def plot_front(path: Path, all_rows: list[Row], front_rows: list[Row], base: dict, budget_w: float) -> Path:
    import matplotlib  # heavy: only to plot the front

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # after choosing the headless backend

    fig, ax = plt.subplots(figsize=(8, 5.5))
    on_front = {r.number for r in front_rows}
    feas = [r for r in all_rows if r.feasible and r.number not in on_front]
    infeas = [r for r in all_rows if not r.feasible]
    P = lambda rs: [r.objectives["power_w"] for r in rs]  # noqa: E731
    F = lambda rs: [r.objectives["tip_force_safe_n"] for r in rs]  # noqa: E731
    if infeas:
        ax.scatter(P(infeas), F(infeas), marker="x", s=18, color="0.75", label=f"infeasible ({len(infeas)})")
    if feas:
        ax.scatter(P(feas), F(feas), s=14, color="0.55", label=f"feasible, dominated ({len(feas)})")
    if front_rows:
        sc = ax.scatter(P(front_rows), F(front_rows), c=[r.objectives["formation_fast_s"] for r in front_rows],
                        cmap="viridis", s=46, edgecolors="k", linewidths=0.5, zorder=3,
                        label=f"Pareto front ({len(front_rows)})")
        fig.colorbar(sc, ax=ax, label="formation time, fast pace, worst posture [s]")
    b = base["objectives"]
    ax.scatter([b["power_w"]], [b["tip_force_safe_n"]], marker="*", s=260, color="crimson", edgecolors="k",
               zorder=4, label="study's 15/18/45 design")
    ax.annotate(f"study 15/18/45\n{b['tip_force_safe_n']:.1f} N, {b['power_w']:.1f} W, release {b['release_lag_s']:.1f} s",
                (b["power_w"], b["tip_force_safe_n"]), textcoords="offset points", xytext=(8, -26), fontsize=8)
    ax.axvline(budget_w, color="crimson", ls="--", lw=1)
    lo, hi = ax.get_xlim()
    ax.set_xlim(lo, max(hi, budget_w + 0.05 * (hi - lo)))
    ax.text(budget_w, ax.get_ylim()[1], f"{budget_w:g} W budget ", va="top", ha="right", fontsize=8, color="crimson")
    ax.set_xlabel("power: three bundles at I_max + fans [W]")
    ax.set_ylabel("distal tip force at 172 MPa, cylindrical grip [N]")
    ax.set_title("Design exploration: fatigue-safe tip force vs power")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    try:
        with atomic_path(path, suffix=".png") as tmp:
            fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
    finally:
        plt.close(fig)
    return path


def design_of(r: Row, cfg: ExploreConfig, study: str = "") -> Design:
    """The front member's :class:`Design`, on the study's wire of its diameter, named after its trial."""
    name = re.sub(r"[^A-Za-z0-9_+.-]", "-", f"{study}-trial{r.number}" if study else f"trial{r.number}").lstrip("-._+")
    return replace(r.as_design(), material=cfg.space.materials[r.design["diameter_um"]], name=name[:64] or "design")


def write_designs(out: Path, front_rows: list[Row], cfg: ExploreConfig, study: str = "") -> list[Path]:
    """One design file per front member, ``design_<rank>.toml`` (rank 1 first, the front's order), each
    written atomically; design files of an earlier, longer front are removed."""
    out = Path(out)
    for old in out.glob("design_*.toml"):
        if re.fullmatch(r"design_\d+\.toml", old.name):
            old.unlink(missing_ok=True)
    paths = []
    for rank, r in enumerate(front_rows, start=1):
        d = design_of(r, cfg, study)
        o = r.objectives
        header = (f"Front member {rank} of the explorer study {study!r} ({cfg.source}), trial {r.number}:\n"
                  + ", ".join(f"{k} {v:.4g}" for k, v in o.items()) + "\n"
                  f"Run it: sma-finger rollout --design {out / f'design_{rank}.toml'}")
        path = out / f"design_{rank}.toml"
        with atomic_path(path, suffix=".toml.part") as tmp:
            Path(tmp).write_text(d.to_toml(header), encoding="utf-8")
        paths.append(path)
    return paths


def format_front(front_rows: list[Row], base: dict, limit: int = 15) -> str:
    lines = [f"{'trial':>5} {'safe N':>7} {'max N':>6} {'P [W]':>6} {'form s':>6} {'rel s':>6}  design"]
    b = base["objectives"]
    lines.append(f"{'study':>5} {b['tip_force_safe_n']:>7.2f} {b['tip_force_max_n']:>6.2f} {b['power_w']:>6.1f} "
                 f"{b['formation_fast_s']:>6.2f} {b['release_lag_s']:>6.2f}  "
                 f"{Row(-1, base['design'], 'apid', b, {}, True, True, {}).as_design().label()}")
    for r in front_rows[:limit]:
        o = r.objectives
        lines.append(f"{r.number:>5} {o['tip_force_safe_n']:>7.2f} {o['tip_force_max_n']:>6.2f} {o['power_w']:>6.1f} "
                     f"{o['formation_fast_s']:>6.2f} {o['release_lag_s']:>6.2f}  {r.as_design().label()}")
    if len(front_rows) > limit:
        lines.append(f"... {len(front_rows) - limit} more in front.csv")
    return "\n".join(lines)


def format_comparison(cmp: dict, limit: int = 3) -> str:
    b = cmp["baseline"]["objectives"]
    lines = [f"against the study's 15/18/45 ({b['tip_force_safe_n']:.2f} N fatigue-safe, {b['power_w']:.1f} W, "
             f"formation {b['formation_fast_s']:.2f} s, release {b['release_lag_s']:.2f} s), "
             f"{cmp['feasible_trials']} feasible trials:"]
    for key, what in (("more_safe_force", "more fatigue-safe tip force within the budget"),
                      ("faster_release_no_less_force", "faster release at no less fatigue-safe force"),
                      ("dominating", "at least as good on every objective, better on one")):
        items = cmp[key]
        lines.append(f"  {what}: {len(items)}")
        for it in items[:limit]:
            o = it["objectives"]
            lines.append(f"    trial {it['trial']}: {o['tip_force_safe_n']:.2f} N safe / {o['tip_force_max_n']:.2f} N max, "
                         f"{o['power_w']:.1f} W, formation {o['formation_fast_s']:.2f} s, release "
                         f"{o['release_lag_s']:.2f} s  ({Row(0, it['design'], it['controller'], o, {}, True, False, {}).as_design().label()})")
    return "\n".join(lines)


def champions(front_rows: list[Row], objectives, k: int) -> list[Row]:
    """Up to ``k`` front designs: the best on each study objective in turn, then by safe force."""
    picked: list[Row] = []
    for name in objectives:
        best = sorted(front_rows, key=lambda r: (_key(r, (name,)), r.number))
        if best and best[0] not in picked:
            picked.append(best[0])
    for r in front_rows:
        if r not in picked:
            picked.append(r)
    return picked[:k]


def top_designs(out: Path, picked: list[Row], cfg: ExploreConfig, progress=None) -> list[dict]:
    """Each picked design's grip cycles over every posture × pace (limits included) and one .rrd."""
    # heavy: the model (MuJoCo/numba); the report's tables and front need none of it
    from sma_mujoco.studies import rollout
    from sma_mujoco.studies.identifications import design_models

    out.mkdir(parents=True, exist_ok=True)
    written = []
    for rank, r in enumerate(picked):
        d = design_of(r, cfg)
        params = d.finger_params()
        identifications = design_models(d, out.parent / "identifications", cfg.evaluation.identify_levels)
        if progress:
            progress(f"top design {rank + 1}/{len(picked)} (trial {r.number}): grip cycles, every posture x pace")
        result = rollout.run_many(trajectories.posture_names(), trajectories.pace_names(), d.controller,
                                  params=params, identifications=identifications, with_limits=True)
        result["design"], result["trial"] = r.design, r.number
        json_path = write_json_atomic(out / f"trial_{r.number}.json", result)
        txt = out / f"trial_{r.number}.txt"
        with atomic_path(txt, suffix=".txt.part") as tmp:
            tmp.write_text(f"trial {r.number}: {d.label()}\n\n{rollout.format_table(result)}\n")
        entry = {"trial": r.number, "json": str(json_path), "table": str(txt)}
        if rank == 0:
            rrd = out / f"trial_{r.number}_cylindrical_{cfg.evaluation.pace}.rrd"
            rollout.run_many(["cylindrical"], [cfg.evaluation.pace], d.controller, params=params, identifications=identifications,
                             rrd=rrd, with_limits=False)
            entry["rrd"] = str(rrd)
        written.append(entry)
    return written
