"""Grip-posture tasks for the SMA finger (dm_control suite style, docs/model.md §10.1, §11.2).

One task per posture × pace: ``load("cylindrical", "fast")``.  An episode is the
grip cycle of study §8.6.1 (docs/model.md §10.2) (``trajectories.GripCycle``): settle 2 s → form the
posture along the human cubic trajectory → hold 2 s → release along the reverse
trajectory.  The agent drives the finger directly:

* **action** — the three bundle currents [A], MCP, PIP, DIP; the bounds [0, I_max]
  come from the actuators' ``ctrlrange``.  A request outside them is clamped by the
  SMA actuator, counted (``physics.clamp_counts()``) and reported once per episode
  (``readout.check_clamps``) when the episode ends.
* **observation** — an ``OrderedDict`` of named arrays, all from MJCF sensors or the
  bundles' state: ``joint_angles`` [rad], ``joint_velocities`` [rad/s],
  ``bundle_strains`` (fraction of the 66 mm bundle), ``reference_joint_angles``
  [rad], ``reference_strains`` (fraction), ``phase`` (one-hot settle/form/hold/
  release), ``phase_progress`` ([0, 1]), ``contact_forces`` (touch sensors of the
  proximal, intermediate, distal pads and the tip [N]); with ``privileged=True``
  also ``wire_temperatures`` [°C] (a prosthesis cannot measure them).
* **reward** — tracking of the human trajectory: the mean over the joints of
  ``rewards.tolerance(|q − q_ref|, bounds=(0, 2°), margin=10°, gaussian)``, times an
  optional energy factor ``1 − w·P/P_max`` (``energy_weight`` w ∈ [0, 1], P the
  electrical power of the three bundles, P_max all three at I_max).  In [0, 1].

The bundle strain references follow the joint references through the finger
kinematics with ``underactuation="model"``: this MuJoCo finger's tendons cross the
proximal joints on their axes, so it couples nothing, and references with the
study's analytical Eq. 7-5…7-9 would leave PIP/DIP short (models/README.md).
``task.reference(t)`` gives both, for a scripted controller.

Grip objects (fixed to the hand, so that contact forces are measured against a
rigid object; all placed in the palm frame):

* **cylindrical** — the study's 31.7 mm cylinder (docs/model.md §10.1), axis along the joint
  axes, centred where the volar faces of the three phalanges touch it in the
  cylindrical posture (least squares; residuals ≤ 0.16 mm); the thumb is behind it.
* **tip_palmar**, **lateral** — a 10 mm diameter cylinder between the distal pad and
  the fixed thumb, touching the pad at 60 % of the distal phalanx in the final
  posture.  (A lateral pinch presses the thumb on the radial side of the finger;
  this planar finger has no side, so it pinches on the volar pad at the lateral
  posture's angles.)
* **fully_closed** — no object (a fist); the thumb is moved beside the palm, out
  of the flexion plane.
"""
from __future__ import annotations

import collections
import math
from dataclasses import dataclass

import mujoco
import numpy as np
from dm_control.rl import control
from dm_control.suite import base
from dm_control.utils import containers, rewards

from sma_mujoco import finger
from sma_mujoco.bundle import callbacks
from sma_mujoco.bundle.readout import check_clamps, first_non_finite
from sma_mujoco.finger import kinematics, trajectories

CONTROL_TIMESTEP_S = 0.01      # the study's 100 Hz control rate (docs/model.md §8.2)
MAX_INIT_NOISE_DEG = 100.0     # the widest joint range (PIP 0..100 deg): beyond it every draw is clipped at a stop
TRACKING_BOUND_DEG = 2.0       # "within 2° of the posture": the formation-time band (docs/model.md §10.5)
TRACKING_MARGIN_DEG = 10.0     # reward falls to 0.1 at 2° + 10° off the trajectory

POSTURES = tuple(trajectories.posture_names())
PACES = tuple(trajectories.pace_names())
ALL_TASKS = tuple((p, s) for p in POSTURES for s in PACES)

SUITE = containers.TaggedTasks()

PHALANX_HALF_THICKNESS_M = 0.006  # finger.xml: phalanx shells 12 mm thick
CYLINDER_RADIUS_M = 0.0317 / 2    # docs/model.md §10.1
SMALL_OBJECT_RADIUS_M = 0.005
THUMB_RADIUS_M = 0.008            # scene.xml


# ----------------------------------------------------------------------------- objects
@dataclass(frozen=True)
class GripObject:
    """A fixed object for a grip, in the palm frame (x along the finger, z volar), metres."""

    name: str
    center_xz: tuple
    radius_m: float
    thumb_fromto: tuple  # thumb capsule (x1, y1, z1, x2, y2, z2)


def _capsule_xz(center, direction, half_length_m=0.01) -> tuple:
    """``fromto`` of a capsule in the finger plane (y = 0) centred at ``center`` (x, z)."""
    a, b = np.asarray(center) - half_length_m * direction, np.asarray(center) + half_length_m * direction
    return (float(a[0]), 0.0, float(a[1]), float(b[0]), 0.0, float(b[1]))


def _link_frames(q_rad):
    """Joint positions, link directions and volar normals of the DH chain at ``q_rad``."""
    pts = kinematics.forward_kinematics(q_rad)
    phi = np.cumsum(q_rad)
    u = np.stack([np.cos(phi), np.sin(phi)], 1)
    n = np.stack([-np.sin(phi), np.cos(phi)], 1)
    return pts, u, n


def grip_object(posture_name: str) -> GripObject | None:
    """The object of a posture's task (module docstring), from the posture's angles."""
    q = np.radians(trajectories.posture(posture_name).angles_deg)
    pts, u, n = _link_frames(q)
    h = PHALANX_HALF_THICKNESS_M
    if posture_name == "cylindrical":
        r = CYLINDER_RADIUS_M
        # the centre c is at distance h + r from each link line on its volar side:
        # n_i·(c − p_i) = h + r, three linear equations in c (least squares)
        b = np.array([n[i] @ pts[i] for i in range(3)]) + h + r
        c = np.linalg.lstsq(n, b, rcond=None)[0]
        # thumb on the open side of the cylinder, opposite the finger's three contacts
        # (unit vectors from c towards them are −n_i)
        away = np.sum(n, axis=0)
        away /= np.linalg.norm(away)
        thumb = _capsule_xz(c + (r + THUMB_RADIUS_M) * away, np.array([-away[1], away[0]]))
        return GripObject("cylinder", (float(c[0]), float(c[1])), r, thumb)
    if posture_name in ("tip_palmar", "lateral"):
        r = SMALL_OBJECT_RADIUS_M
        contact = pts[2] + 0.6 * kinematics.DH_A_M[2] * u[2]
        c = contact + (h + r) * n[2]
        thumb = _capsule_xz(c + (r + THUMB_RADIUS_M) * n[2], u[2])
        return GripObject("pinch_object", (float(c[0]), float(c[1])), r, thumb)
    return None  # fully_closed: a fist, nothing to hold


THUMB_ASIDE_FROMTO = (0.03, -0.03, 0.02, 0.05, -0.03, 0.03)  # beside the palm, out of the finger's plane


def _scene_editor(obj: GripObject | None):
    """``finger.build_model(edit_spec=...)``: place the thumb and add the grip object."""
    def edit(spec):
        thumb = spec.geom("thumb")
        thumb.fromto = list(THUMB_ASIDE_FROMTO if obj is None else obj.thumb_fromto)
        if obj is None:
            return
        body = spec.body("thumb")  # the fixed thumb's frame is the palm frame (scene.xml)
        geom = body.add_geom(default=spec.find_default("stiff_contact"))  # friction, softness: finger.xml
        geom.name = obj.name
        geom.type = mujoco.mjtGeom.mjGEOM_CYLINDER
        geom.size = [obj.radius_m, 0.012, 0.0]
        geom.pos = [obj.center_xz[0], 0.0, obj.center_xz[1]]
        geom.quat = [math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0]  # axis along y
        geom.rgba = [0.35, 0.6, 0.85, 0.5]  # translucent: the phalanges show through it from the side
    return edit


# ----------------------------------------------------------------------------- reference
@dataclass(frozen=True)
class Reference:
    """The desired state at time t of the grip cycle."""

    joint_angles: np.ndarray      # [rad], (..., 3)
    joint_velocities: np.ndarray  # [rad/s]
    strains: np.ndarray           # bundle strain references (fraction), (..., 3)
    phase: np.ndarray             # index into trajectories.PHASES
    progress: np.ndarray          # [0, 1] within the phase
    heat_expected: np.ndarray     # bool (..., 3): a heating command is coming or under way (settle, form)


class Physics(finger.Physics):
    """The finger's Physics (readouts by name, :class:`sma_mujoco.finger.Physics`)."""


# ----------------------------------------------------------------------------- task
class GripTask(base.Task):
    """Form, hold and release one grip posture at one pace, tracking the human trajectory."""

    def __init__(self, posture: str, pace: str, *, params: finger.FingerParams = finger.FingerParams(),
                 settle_s: float = 2.0, hold_s: float = 2.0, privileged: bool = False,
                 energy_weight: float = 0.0, init_noise_deg: float = 0.0, random=None):
        if not 0.0 <= energy_weight <= 1.0:
            raise ValueError(f"energy_weight must be in [0, 1], got {energy_weight!r}")
        if not 0 <= init_noise_deg <= MAX_INIT_NOISE_DEG:
            raise ValueError(f"init_noise_deg must be in [0, {MAX_INIT_NOISE_DEG:g}] deg (the widest joint range), "
                             f"got {init_noise_deg!r}")
        self.cycle = trajectories.GripCycle(posture, pace, settle_s=settle_s, hold_s=hold_s)
        self.params = params
        self.privileged = privileged
        self.energy_weight = float(energy_weight)
        self.init_noise_deg = float(init_noise_deg)
        self._kin = dict(gear=tuple(params.gear[j] for j in finger.JOINTS), pulley_radius_m=params.pulley_radius_m,
                         passive_radius_m=params.passive_radius_m, bundle_length_m=params.bundle_length_m,
                         underactuation="model")
        self._max_power_w = None
        super().__init__(random=random)

    # --- what a scripted controller needs
    def reference(self, t) -> Reference:
        """Joint and bundle-strain references at time(s) ``t`` [s] of the episode."""
        q, qd = self.cycle.joints(t)
        strains_pct = kinematics.strain_for_posture(*np.moveaxis(np.degrees(q), -1, 0), **self._kin)
        phase, progress = self.cycle.phase(t)
        heat = np.repeat((np.asarray(phase) <= trajectories.PHASES.index("form"))[..., None], 3, axis=-1)
        return Reference(q, qd, np.moveaxis(strains_pct, 0, -1) / 100.0, phase, progress, heat)

    # --- dm_control Task API
    def initialize_episode(self, physics):
        """Cold wires (mj_resetData), extended finger (± ``init_noise_deg``, seeded)."""
        callbacks.install()  # the SMA callbacks are process-global: make sure they are ours
        if self.init_noise_deg > 0:
            lo, hi = physics.model.jnt_range[:3].T
            q = self.random.uniform(-1.0, 1.0, size=3) * math.radians(self.init_noise_deg)
            physics.data.qpos[:3] = np.clip(q, lo, hi)
        physics.data.ctrl[:] = 0.0
        self._clamps_reported = False
        super().initialize_episode(physics)

    def check_action(self, action) -> np.ndarray:
        """The action as the bundle currents [A]: a wrong shape or a NaN/inf raises; out-of-range
        requests go to the actuator, which clamps and counts them (reported at the end of the
        episode).  Run by :meth:`before_step` and, at every control step, by the rollout loop
        (``sma_mujoco.sim.run(validate=...)``): one compiled check, no temporaries."""
        action = np.asarray(action, dtype=float)
        if action.shape != (3,):
            raise ValueError(f"action must be the 3 bundle currents (mcp, pip, dip) in A, got shape {action.shape}")
        bad = first_non_finite(action)
        if bad >= 0:
            raise ValueError(f"bundle currents must be finite, got {action} ({finger.JOINTS[bad]}: {action[bad]})")
        return action

    # the identity on finite currents, raising otherwise: sim.run checks the same in its compiled
    # control period and calls this only on a non-finite current (the message is this one's)
    check_action.loop_check = "finite"

    def before_step(self, action, physics):
        """Bundle currents [A], checked by :meth:`check_action`."""
        physics.data.ctrl[:] = self.check_action(action)

    def after_step(self, physics):
        if not self._clamps_reported and physics.time() >= self.cycle.duration_s - 0.5 * CONTROL_TIMESTEP_S:
            check_clamps(physics.bundles, physics.data.ptr)
            self._clamps_reported = True

    def get_observation(self, physics):
        ref = self.reference(physics.time())
        obs = collections.OrderedDict()
        obs["joint_angles"] = physics.joint_angles()
        obs["joint_velocities"] = physics.joint_velocities()
        obs["bundle_strains"] = physics.bundle_strains()
        obs["reference_joint_angles"] = ref.joint_angles
        obs["reference_strains"] = ref.strains
        obs["phase"] = np.eye(len(trajectories.PHASES))[int(ref.phase)]
        obs["phase_progress"] = np.array([float(ref.progress)])
        obs["contact_forces"] = physics.touch_forces_n()
        if self.privileged:
            obs["wire_temperatures"] = physics.wire_temperatures_c()
        return obs

    def max_power_w(self, physics) -> float:
        """All three bundles at I_max with martensite (the higher) resistivity (ξ = 0)."""
        if self._max_power_w is None:
            b = physics.bundles
            self._max_power_w = float(np.sum(b.power_at(b.i_max, 0.0)))
        return self._max_power_w

    def get_reward(self, physics):
        error_deg = np.degrees(np.abs(physics.joint_angles() - self.reference(physics.time()).joint_angles))
        tracking = float(np.mean(rewards.tolerance(error_deg, bounds=(0.0, TRACKING_BOUND_DEG),
                                                   margin=TRACKING_MARGIN_DEG, sigmoid="gaussian")))
        if self.energy_weight == 0.0:
            return tracking
        power = float(np.sum(physics.bundle_power_w()))
        saving = 1.0 - min(power / self.max_power_w(physics), 1.0)
        return tracking * (1.0 - self.energy_weight + self.energy_weight * saving)


# ----------------------------------------------------------------------------- loading
def make_physics(posture: str, params: finger.FingerParams = finger.FingerParams()) -> Physics:
    """The finger with the posture's grip object and thumb (module docstring)."""
    trajectories.posture(posture)  # validate first: the error lists the valid names
    return Physics.from_params(params, edit_spec=_scene_editor(grip_object(posture)))


def load(posture: str, pace: str, *, params: finger.FingerParams = finger.FingerParams(),
         environment_kwargs=None, **task_kwargs) -> control.Environment:
    """The grip-cycle task ``posture`` × ``pace`` as a dm_control Environment.

    ``task_kwargs`` go to :class:`GripTask` (``privileged``, ``energy_weight``,
    ``settle_s``, ``hold_s``, ``init_noise_deg``, ``random`` = seed or RandomState).
    The episode lasts one grip cycle, at 100 Hz control with 0.5 ms physics substeps.
    """
    if posture not in POSTURES:
        raise ValueError(f"unknown posture {posture!r}; valid: {list(POSTURES)}")
    if pace not in PACES:
        raise ValueError(f"unknown pace {pace!r}; valid: {list(PACES)}")
    physics = make_physics(posture, params)
    task = GripTask(posture, pace, params=params, **task_kwargs)
    kwargs = dict(time_limit=task.cycle.duration_s, control_timestep=CONTROL_TIMESTEP_S)
    kwargs.update(environment_kwargs or {})
    return control.Environment(physics, task, **kwargs)


def _register(posture: str, pace: str):
    def factory(**kwargs):
        return load(posture, pace, **kwargs)

    factory.__name__ = f"{posture}_{pace}"
    factory.__doc__ = f"The {posture} grip at {pace} pace (one grip cycle)."
    SUITE.add(pace, posture)(factory)
    return factory


TASKS = {f"{p}_{s}": _register(p, s) for p, s in ALL_TASKS}


def load_by_name(name: str, **kwargs) -> control.Environment:
    """``load_by_name("cylindrical_fast")``; unknown names raise listing the valid ones."""
    if name not in SUITE:
        raise ValueError(f"unknown task {name!r}; valid: {sorted(SUITE)}")
    return SUITE[name](**kwargs)
