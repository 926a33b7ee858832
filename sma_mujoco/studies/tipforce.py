"""Phalangeal tip-force benchmark (docs/model.md §11.3 criterion ii, §11.2 design goal).

"How strong is this design?"  For each grip posture and each phalanx, a rigid
load cell is placed at the phalanx's tip on the flexion (volar) side, that
phalanx's bundle is driven at the maximum safe current until the wire reaches
steady state, and the contact normal force is read from MuJoCo's contact
solver (a ``touch`` sensor on the load cell, declared in the spec).  Nothing
here computes a force from the ≈ 4 N-per-wire cap: the force is what the SMA
bundle model, the bias spring, the return spring and gravity leave over at the
contact.

The rig (one MuJoCo model per posture × phalanx, built by :func:`build_rig`):

* **load cell** — a body fixed to the palm carrying a 3 mm sphere ("button")
  that touches the phalanx's volar face 1 mm short of its distal end (lever arm
  = phalanx length − 1 mm from its joint, so ``F ≈ τ / l``, Eq. 8-7).  It
  collides with the tested phalanx only (an explicit contact ``<pair>``), so a
  neighbouring phalanx that overlaps it in a closed posture does not load it.
  Contact and fixture use stiff constraints (``solref`` 2 ms, ``solimp`` up to
  0.999) so the rig deflects by well under a degree.
* **fixture** — the other two joints are held at the posture by joint equality
  constraints (the test rig clamps them).  Only the tested phalanx's bundle is
  driven, the others get 0 A: the study measured each phalanx's force separately,
  and with the proximal joints clamped a proximal bundle would add nothing at the
  load cell but heat.  ``power_w`` is that one bundle's power; a config's
  ``total_power_w`` is the finger with all three bundles at the maximum current
  (the sum over joints of each bundle's steady power, the largest over postures).
* **protocol** — the finger starts in the posture with cold (ambient, virgin)
  wires and settles 1 s at 0 A, so the tested phalanx drops back onto its cold
  rest (its bias spring extends it); then the current steps to the maximum safe
  value (``I_max`` of the wire, 0.4 A for 150 µm) at ``t = 0``.  The run stops
  when the force and the wire temperature have been steady for 2 s (at least 5 s,
  at most 40 s of heating).  ``time_to_90pct_s`` is the first time the contact
  force reaches 90 % of its final value (closing the gap to the load cell
  included).
* **fatigue-safe force** — ``force_safe_n`` is the contact force at the moment the
  tested bundle's wire stress rises through Flexinol's long-life limit
  (``materials.FATIGUE_SAFE_STRESS_PA``, 172 MPa), read on the same heating
  transient: the phalanx rests on the cell, so that force is the steady force of a
  bundle held at that stress (:func:`force_at_stress`).  Not the blocked force
  scaled by 172/σ: the bias spring, the return spring and gravity take a fixed share,
  so the force is affine, not proportional, in the stress (docs/model.md §11.5).

Configs: the study's energy-efficient design 15/18/45 (docs/model.md §11.3), the
full-human-force sizing of :func:`sma_mujoco.finger.sizing.run_sizing` capped at 52
wires per module, and any wire counts given on the command line.  The reference
numbers printed beside the results (design target, previous best SMA finger,
human maxima) live in ``sma_mujoco/data/tip_force_references.toml``.
"""
from __future__ import annotations

import functools
import math
import tomllib
from dataclasses import dataclass, field, replace
from typing import Callable, Iterable

import mujoco
import numpy as np

from sma_mujoco import finger, resources
from sma_mujoco.bundle.readout import BundleReadout, bundles
from sma_mujoco.finger import trajectories
from sma_mujoco.finger.constants import JOINTS, PHALANGES
from sma_mujoco.sim.loop import Constant, Plant
from sma_mujoco.sim.loop import run as sim_run
from sma_mujoco.sim.trace import Trace
from sma_mujoco.testbed.characterize import crossing_time
from sma_mujoco.wire.materials import FATIGUE_SAFE_STRESS_PA

PHALANX_JOINT = {"proximal": "mcp", "intermediate": "pip", "distal": "dip"}  # the joint that drives it

BUTTON_RADIUS_M = 0.003        # load-cell button (sphere)
TIP_INSET_M = 0.001            # contact 1 mm short of the phalanx end: stays on the flat face
# Stiff contact and fixture: finger.xml's default class "load_cell" (solref 2 ms as the joint
# stops; solimp 0.99 → 0.999, derived there).
RIG_CLASS = "load_cell"
SETTLE_S = 1.0
SAMPLE_DT_S = 0.01
MIN_HEAT_S = 5.0
MAX_HEAT_S = 40.0
STEADY_WINDOW_S = 2.0
STEADY_TEMP_K = 0.05           # wire temperature range over the window
STEADY_FORCE_REL = 1e-3        # force range over the window, relative to max(F, 1 N)
VERDICT_POSTURE = "cylindrical"  # the design target is judged at the grip of Table 3-1


# ----------------------------------------------------------------------------- configs
@dataclass(frozen=True)
class Config:
    """A named set of wire counts per bundle (the rest of the finger at its defaults)."""

    name: str
    wires: dict

    def params(self, base: finger.FingerParams = finger.FingerParams()) -> finger.FingerParams:
        return replace(base, wires=dict(self.wires))


def energy_efficient() -> Config:
    """The study's energy-efficient design (docs/model.md §11.3), the default finger."""
    return Config("energy_efficient", dict(finger.FingerParams().wires))


def full_human_force_capped() -> Config:
    """Wires for the Table 3-1 tip forces (``sizing.run_sizing`` tip_force_sizing), ≤ 52 per module."""
    from sma_mujoco.finger import sizing

    rows = sizing.run_sizing()["tip_force_sizing"]
    wires = {row["joint"]: min(int(row["wires"]), finger.MAX_WIRES_PER_MODULE) for row in rows}
    return Config("full_human_force_capped", {j: wires[j] for j in JOINTS})


def config_from_wires(text: str) -> Config:
    """``"a,b,c"`` (MCP, PIP, DIP wire counts) → ``Config("wires_a_b_c", ...)``."""
    parts = [p.strip() for p in str(text).split(",")]
    # ASCII digits only: str.isdigit() also accepts '²', which int() refuses
    if len(parts) != 3 or not all(p.isascii() and p.isdigit() for p in parts):
        raise ValueError(f"--wires expects three positive integers 'mcp,pip,dip', got {text!r}")
    counts = [int(p) for p in parts]
    cfg = Config("wires_" + "_".join(parts), dict(zip(JOINTS, counts)))
    finger.FingerParams(wires=cfg.wires)  # validates (≥ 1, ≤ 52 per module)
    return cfg


def default_configs() -> list[Config]:
    return [energy_efficient(), full_human_force_capped()]


def _as_config(c) -> Config:
    if isinstance(c, Config):
        return c
    if isinstance(c, dict):
        return Config(str(c["name"]), {j: int(c["wires"][j]) for j in JOINTS})
    if isinstance(c, str):
        return config_from_wires(c)
    raise TypeError(f"config must be a Config, a dict with 'name'/'wires', or 'a,b,c'; got {c!r}")


@functools.lru_cache(maxsize=None)
def references() -> dict:
    """The printed reference numbers (``data/tip_force_references.toml``, sources named there)."""
    with open(resources.data_dir() / "tip_force_references.toml", "rb") as fh:
        return tomllib.load(fh)


# ----------------------------------------------------------------------------- the rig
@dataclass(frozen=True)
class Rig:
    model: mujoco.MjModel
    posture: str
    phalanx: str
    joint: str
    q_posture_rad: np.ndarray
    lever_arm_m: float          # joint axis → contact point, along the phalanx
    bundle: int                 # index of the tested bundle in BundleReadout order
    touch_adr: int              # sensordata address of the load cell's touch sensor


def _load_cell_pose(spec: mujoco.MjSpec, q: np.ndarray, phalanx: str) -> tuple[np.ndarray, float]:
    """Button centre in the palm frame, and the lever arm, for the phalanx at posture ``q``."""
    probe = spec.compile()
    data = mujoco.MjData(probe)
    data.qpos[:3] = q
    mujoco.mj_kinematics(probe, data)
    g = probe.geom(phalanx)
    if g.type[0] != mujoco.mjtGeom.mjGEOM_BOX:
        raise ValueError(f"phalanx geom {phalanx!r} is not a box; the load-cell placement assumes one")
    # phalanx frame: x along the phalanx from its joint, +z volar (the flexion side, finger.xml)
    x_tip = float(g.pos[0] + g.size[0]) - TIP_INSET_M
    z_face = float(g.pos[2] + g.size[2])
    b = probe.body(phalanx).id
    p = probe.body("palm").id
    centre_world = data.xpos[b] + data.xmat[b].reshape(3, 3) @ np.array([x_tip, g.pos[1], z_face + BUTTON_RADIUS_M])
    centre_palm = data.xmat[p].reshape(3, 3).T @ (centre_world - data.xpos[p])
    return centre_palm, x_tip


def add_load_cell(spec: mujoco.MjSpec, posture: str, phalanx: str) -> float:
    """Declare the load cell and the fixture for ``phalanx`` in ``posture`` in ``spec``.

    Adds body ``load_cell`` (fixed to the palm) with geom ``load_cell_button``, sites
    ``load_cell_pad`` (touch volume) and ``load_cell_frame``, sensors
    ``load_cell_touch`` (normal force, N) and ``load_cell_force`` (3-axis force on
    the cell, palm axes), a contact pair button ↔ phalanx, and joint equalities
    ``fixture_<joint>`` holding the other joints at the posture.  Returns the lever arm.
    """
    if phalanx not in PHALANX_JOINT:
        raise ValueError(f"unknown phalanx {phalanx!r}; valid: {list(PHALANGES)}")
    q = np.radians(trajectories.posture(posture).angles_deg)
    centre, lever = _load_cell_pose(spec, q, phalanx)
    cell = spec.body("palm").add_body(name="load_cell", pos=centre)
    cell.add_geom(name="load_cell_button", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[BUTTON_RADIUS_M, 0, 0],
                  contype=0, conaffinity=0, group=0, rgba=[0.2, 0.75, 0.3, 1.0])
    cell.add_site(name="load_cell_pad", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[1.5 * BUTTON_RADIUS_M, 0, 0],
                  group=4, rgba=[0.2, 0.75, 0.3, 0.2])
    cell.add_site(name="load_cell_frame", size=[0.0005, 0, 0], group=4)
    stiff = spec.find_default(RIG_CLASS)
    spec.add_pair(default=stiff, name="load_cell_contact", geomname1="load_cell_button", geomname2=phalanx,
                  condim=3, friction=[0.8, 0.8, 0.005, 0.0001, 0.0001])
    spec.add_sensor(name="load_cell_touch", type=mujoco.mjtSensor.mjSENS_TOUCH,
                    objtype=mujoco.mjtObj.mjOBJ_SITE, objname="load_cell_pad")
    spec.add_sensor(name="load_cell_force", type=mujoco.mjtSensor.mjSENS_FORCE,
                    objtype=mujoco.mjtObj.mjOBJ_SITE, objname="load_cell_frame")
    tested = PHALANX_JOINT[phalanx]
    for j, qj in zip(JOINTS, q):
        if j != tested:
            spec.add_equality(default=stiff, name=f"fixture_{j}", type=mujoco.mjtEq.mjEQ_JOINT, name1=j,
                              data=[float(qj)] + [0.0] * 11)
    return lever


def build_rig(params: finger.FingerParams, posture: str, phalanx: str) -> Rig:
    """The finger (no scene: the load cell is its only contact partner) with the load cell.

    ``finger.build_model`` with :func:`add_load_cell` as its ``edit_spec`` (the load
    cell is declared before the bundles and their bias springs are added).
    """
    levers = []
    model = finger.build_model(params, scene=False, actuation="sma",
                               edit_spec=lambda spec: levers.append(add_load_cell(spec, posture, phalanx)))
    lever = levers[0]
    joint = PHALANX_JOINT[phalanx]
    names = [b.name for b in bundles(model)]
    return Rig(model=model, posture=posture, phalanx=phalanx, joint=joint,
               q_posture_rad=np.radians(trajectories.posture(posture).angles_deg), lever_arm_m=lever,
               bundle=names.index(f"{joint}_bundle"),
               touch_adr=int(model.sensor_adr[model.sensor("load_cell_touch").id]))


# ----------------------------------------------------------------------------- one measurement
@dataclass(frozen=True)
class Measurement:
    """One load-cell run: what is read off the loop's :class:`~sma_mujoco.sim.Trace` of the
    heating (row 0: the settled rig as the current steps on; the time series are views of it)."""

    posture: str
    phalanx: str
    joint: str
    wires: int
    current_a: float             # requested
    force_n: float               # final contact normal force on the load cell
    power_w: float               # electrical power of the driven bundle (I²R)
    wire_temp_c: float
    time_to_90pct_s: float       # nan when no force builds up
    steady: bool                 # steady-state criterion met before MAX_HEAT_S
    heat_s: float                # heating time simulated
    lever_arm_m: float
    bundle_force_n: float
    joint_angle_deg: float       # tested joint at the end
    fixture_deflection_deg: float  # largest |q − q_posture| of the clamped joints
    clamp_steps: int             # steps whose requested current was clamped by the actuator
    force_safe_n: float = math.nan   # contact force when the wire stress reaches the long-life limit
    wire_stress_pa: float = math.nan  # the tested bundle's wire stress at the end
    trace: Trace = field(repr=False, default=None)
    bundle: int = field(repr=False, default=0)   # the tested bundle's column in the trace
    wire_area_m2: float = field(repr=False, default=math.nan)  # the tested bundle's wires' cross-section

    @property
    def t_s(self) -> np.ndarray:
        """Time since the current stepped on [s]."""
        return self.trace.t - self.trace.t[0]

    @property
    def force_trace_n(self) -> np.ndarray:
        return self.trace.contact_n[:, 0]

    @property
    def temp_trace_c(self) -> np.ndarray:
        return self.trace.temp_c[:, self.bundle]

    @property
    def stress_trace_pa(self) -> np.ndarray:
        """The tested bundle's wire stress: its tension over the wires' cross-section."""
        return self.trace.force_n[:, self.bundle] / self.wire_area_m2

    def row(self) -> dict:
        """The issue's JSON row."""
        t90 = self.time_to_90pct_s
        return {"posture": self.posture, "phalanx": self.phalanx, "force_n": self.force_n,
                "force_safe_n": self.force_safe_n, "power_w": self.power_w, "wire_temp_c": self.wire_temp_c,
                "time_to_90pct_s": None if not math.isfinite(t90) else t90}


def _steady(trace: Trace, row: int, k: int, window: int) -> bool:
    """The run's stop: at least MIN_HEAT_S heated, and the contact force and the tested wire's
    temperature steady over the last STEADY_WINDOW_S."""
    if not (trace.t[row] - trace.t[0] >= MIN_HEAT_S - 1e-9 and row > window):
        return False
    f_win, T_win = trace.contact_n[row - window:row + 1, 0], trace.temp_c[row - window:row + 1, k]
    return bool(np.ptp(T_win) < STEADY_TEMP_K and np.ptp(f_win) < STEADY_FORCE_REL * max(abs(f_win[-1]), 1.0))


def measure(params: finger.FingerParams, posture: str, phalanx: str, *, current_a: float | None = None,
            max_heat_s: float = MAX_HEAT_S) -> Measurement:
    """Drive ``phalanx``'s bundle at ``current_a`` (default: the wire's I_max) against the load cell.

    A current outside [0, I_max] is passed on as requested: the actuator clamps it
    (and counts the clamped steps) and the loop's current check warns.
    """
    rig = build_rig(params, posture, phalanx)
    model = rig.model
    data = mujoco.MjData(model)
    readout = BundleReadout(model)
    k = rig.bundle
    amps = float(readout.i_max[k]) if current_a is None else float(current_a)
    plant = Plant(model, data, readout, joints=JOINTS, contacts=("load_cell_touch",))

    data.qpos[:3] = rig.q_posture_rad
    mujoco.mj_forward(model, data)
    dt = model.opt.timestep
    off = np.zeros(len(readout.ids))
    sim_run(plant, Constant(off), 1, substeps=int(round(SETTLE_S / dt)))  # settle at 0 A

    currents = off.copy()
    currents[k] = amps
    nsub = max(1, int(round(SAMPLE_DT_S / dt)))
    window = int(round(STEADY_WINDOW_S / (nsub * dt)))
    n_max = int(round(max_heat_s / (nsub * dt)))
    trace = sim_run(plant, Constant(currents), n_max, substeps=nsub,
                    stop=lambda row, tr: _steady(tr, row, k, window))
    t = trace.t - trace.t[0]
    force = trace.contact_n[:, 0]
    wire_area = readout.wires[k] * readout.area[k]
    stress = trace.force_n[:, k] / wire_area   # bundle tension / the wires' cross-section
    final = float(force[-1])
    t90 = crossing_time(t, force, 0.9 * final) if final > 1e-3 else math.nan
    q = trace.q_rad[-1]
    clamped = [i for i, j in enumerate(JOINTS) if j != rig.joint]
    return Measurement(
        posture=posture, phalanx=phalanx, joint=rig.joint, wires=int(readout.wires[k]), current_a=amps,
        force_n=final, power_w=float(trace.power_w[-1, k]), wire_temp_c=float(trace.temp_c[-1, k]),
        time_to_90pct_s=t90, steady=trace.stopped, heat_s=float(t[-1]), lever_arm_m=rig.lever_arm_m,
        bundle_force_n=float(trace.force_n[-1, k]),
        joint_angle_deg=float(np.degrees(q[JOINTS.index(rig.joint)])),
        fixture_deflection_deg=float(np.degrees(np.max(np.abs(q[clamped] - rig.q_posture_rad[clamped])))),
        clamp_steps=int(readout.clamp_counts(data)[k]),
        force_safe_n=force_at_stress(t, force, stress, FATIGUE_SAFE_STRESS_PA), wire_stress_pa=float(stress[-1]),
        trace=trace, bundle=k, wire_area_m2=float(wire_area))


def force_at_stress(t: np.ndarray, force: np.ndarray, stress: np.ndarray, limit_pa: float) -> float:
    """The contact force when the wire stress last rises through ``limit_pa`` (linear between samples).

    On the heating transient against the load cell the phalanx is at rest on the cell
    (speeds ≲ µm/s), so the contact force is the static force for the bundle tension of the
    moment: what a bundle held at that stress gives at steady state (docs/model.md §11.5).
    If the stress never exceeds the limit, the final force already is the safe one."""
    above = stress >= limit_pa
    if not above[-1]:
        return float(force[-1])
    below = np.nonzero(~above)[0]
    if below.size == 0:
        return float(force[0])
    k = int(below[-1]) + 1                       # first sample of the last rise above the limit
    s0, s1 = stress[k - 1], stress[k]
    frac = (limit_pa - s0) / (s1 - s0)
    return float(force[k - 1] + frac * (force[k] - force[k - 1]))


# ----------------------------------------------------------------------------- the benchmark
def run_benchmark(configs: Iterable | None = None, postures: Iterable[str] | None = None,
                  phalanges: Iterable[str] = PHALANGES,
                  progress: Callable[[str], None] | None = None,
                  base: finger.FingerParams | None = None) -> dict:
    """Every config × posture × phalanx; returns the issue's JSON structure.

    ``configs``: :class:`Config` objects, ``{"name", "wires"}`` dicts or ``"a,b,c"``
    strings (default: :func:`default_configs`); ``postures`` default to all of
    ``tasks/postures.toml``; ``base``: the rest of the finger (default: the study's,
    natural cooling), each config's wire counts applied to it.
    """
    configs = default_configs() if configs is None else [_as_config(c) for c in configs]
    valid = trajectories.posture_names()
    postures = valid if postures is None else list(postures)
    for p in postures:
        trajectories.posture(p)  # raises with the valid names
    out = []
    for cfg in configs:
        params = cfg.params() if base is None else cfg.params(base)
        rows, bundle_power = [], {j: 0.0 for j in JOINTS}
        for posture in postures:
            for phalanx in phalanges:
                m = measure(params, posture, phalanx)
                rows.append(m.row())
                bundle_power[m.joint] = max(bundle_power[m.joint], m.power_w)
                if progress:
                    progress(f"{cfg.name} {posture} {phalanx}: {m.force_n:.2f} N, {m.power_w:.1f} W, "
                             f"{m.wire_temp_c:.0f} °C" + ("" if m.steady else " (not steady)"))
        # the finger's budget: each bundle's largest steady I²R plus the cooling assist's fans
        hottest = max((r["wire_temp_c"] for r in rows), default=float("nan"))
        safe = params.material.safe_temp_c
        out.append({"name": cfg.name, "wires": dict(params.wires),
                    "total_power_w": float(sum(bundle_power.values()) + params.cooling_power_w()),
                    "results": rows,
                    "max_wire_temp_c": hottest, "safe_wire_temp_c": safe, "over_safe_temp": bool(hottest > safe)})
    return {"configs": out}


def _fmt(v, spec: str, width: int) -> str:
    return f"{'—':>{width}}" if v is None else f"{v:>{width}{spec}}"


def format_table(result: dict) -> str:
    """The results beside the design target, the previous best SMA finger and the human maxima."""
    ref = references()
    human = ref["human_max"]
    target = ref["design_target"]
    lines = [f"{'config':<36}{'posture':<14}{'phalanx':<14}{'force N':>9}{'safe N':>9}{'% human':>9}"
             f"{'power W':>9}{'wire °C':>9}{'t90 s':>8}"]
    for cfg in result["configs"]:
        w = cfg["wires"]
        label = f"{cfg['name']} ({w['mcp']}/{w['pip']}/{w['dip']})"
        for r in cfg["results"]:
            pct = 100.0 * r["force_n"] / human[r["phalanx"]]["max_tip_force_n"]
            lines.append(f"{label:<36}{r['posture']:<14}{r['phalanx']:<14}{r['force_n']:>9.2f}"
                         f"{r['force_safe_n']:>9.2f}{pct:>9.0f}"
                         f"{r['power_w']:>9.2f}{r['wire_temp_c']:>9.1f}{_fmt(r['time_to_90pct_s'], '.2f', 8)}")
            label = ""
    lines.append(f"force N: blocked maximum at I_max; safe N: at the wire's long-life stress "
                 f"{FATIGUE_SAFE_STRESS_PA / 1e6:g} MPa (Flexinol, Dynalloy)")
    lines.append("")
    lines.append(f"design target ({target['source']}): distal tip force ≥ {target['distal_tip_force_n']:g} N "
                 f"at ≤ {target['max_power_w']:g} W for the finger")
    lines.append(f"  judged at the {VERDICT_POSTURE} posture (the grip of Table 3-1 and of the sizing); "
                 "all three bundles at I_max for the power")
    for cfg in result["configs"]:
        distal = {r["posture"]: r["force_n"] for r in cfg["results"] if r["phalanx"] == "distal"}
        if not distal:
            continue
        span = f"{min(distal.values()):.2f}–{max(distal.values()):.2f} N over the postures"
        if VERDICT_POSTURE in distal:
            f = distal[VERDICT_POSTURE]
            ok = f >= target["distal_tip_force_n"] and cfg["total_power_w"] <= target["max_power_w"]
            safe = next(r["force_safe_n"] for r in cfg["results"]
                        if r["phalanx"] == "distal" and r["posture"] == VERDICT_POSTURE)
            verdict = (f"distal {f:.2f} N (fatigue-safe {safe:.2f} N) at {cfg['total_power_w']:.1f} W → "
                       f"{'meets' if ok else 'misses'} it")
        else:
            verdict = f"({VERDICT_POSTURE} not run) {cfg['total_power_w']:.1f} W"
        lines.append(f"  {cfg['name']:<26} {verdict}  ({span})")
    prev = ref["previous_best_sma"]
    lines.append(f"previous best SMA finger ({prev['source']}): {prev['distal_tip_force_n']:g} N distal")
    lines.append(f"human maxima ({human['source']}), cylindrical grip, 31.7 mm cylinder:")
    for ph in PHALANGES:
        h = human[ph]
        lines.append(f"  {ph:<13} phalangeal {h['max_force_n']:>5.1f} N ({h['share_pct']:.1f} %), "
                     f"tip {h['max_tip_force_n']:>5.1f} N")
    pinch = ref["human_pinch"]
    lines.append(f"human pinch ({pinch['source']}): tip {pinch['tip_n']:g} N, palmar {pinch['palmar_n']:g} N")
    return "\n".join(lines)
