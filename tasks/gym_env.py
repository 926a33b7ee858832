"""A thin Gymnasium wrapper over the dm_control grip tasks.

    import gymnasium, sma_mujoco.tasks.gym_env  # registers the ids
    env = gymnasium.make("SMAFinger-Cylindrical-Fast-v0")

Action: the three bundle currents [A] (Box over [0, I_max]); observation: the
dm_control task's (``finger_grip.GripTask``) named arrays as a ``Dict`` space; an
episode is one grip cycle and ends by truncation (time limit), never by termination.

Each id is registered with ``max_episode_steps``, the grip cycle's steps at the 100 Hz
control rate (the dm_control task ends at the same step); a task made with other
``settle_s``/``hold_s`` needs ``gymnasium.make(id, max_episode_steps=...)`` too.
The observation boxes are bounded where the quantity is (:func:`observation_bounds`):
joint angles and their references within the joints' ranges, the phase one-hot and its
progress in [0, 1], contact forces ≥ 0, strains > −1, temperatures above absolute zero.
"""
from __future__ import annotations

import math

import gymnasium
import numpy as np
from gymnasium import spaces
from sma_mujoco.finger import JOINTS, trajectories
from sma_mujoco.tasks import finger_grip

# MuJoCo's joint limits are soft: a joint held on its stop passes it by a little (0.03° at rest)
JOINT_LIMIT_MARGIN_RAD = math.radians(5.0)
# no physical bound on that side: the largest float (gymnasium wants finite bounds, inf it flags)
UNBOUNDED = float(np.finfo(np.float64).max)
ABSOLUTE_ZERO_C = -273.15


def _camel(name: str) -> str:
    return "".join(part.capitalize() for part in name.split("_"))


def observation_bounds(physics) -> dict[str, tuple[float | np.ndarray, float | np.ndarray]]:
    """``(low, high)`` of each observation of ``finger_grip.GripTask`` (module docstring)."""
    joint_range = np.array([physics.model.jnt_range[physics.model.joint(j).id] for j in JOINTS])
    angles = (joint_range[:, 0] - JOINT_LIMIT_MARGIN_RAD, joint_range[:, 1] + JOINT_LIMIT_MARGIN_RAD)
    strain = (-1.0, UNBOUNDED)   # a bundle never shorter than nothing
    return {"joint_angles": angles, "reference_joint_angles": angles,
            "joint_velocities": (-UNBOUNDED, UNBOUNDED),
            "bundle_strains": strain, "reference_strains": strain,
            "phase": (0.0, 1.0), "phase_progress": (0.0, 1.0),
            "contact_forces": (0.0, UNBOUNDED),
            "wire_temperatures": (ABSOLUTE_ZERO_C, UNBOUNDED)}


class SMAFingerEnv(gymnasium.Env):
    metadata = {"render_modes": []}

    def __init__(self, posture: str = "cylindrical", pace: str = "medium", **task_kwargs):
        self.posture, self.pace = posture, pace
        self._task_kwargs = task_kwargs
        self._env = finger_grip.load(posture, pace, **task_kwargs)
        spec = self._env.action_spec()
        self.action_space = spaces.Box(low=spec.minimum.astype(np.float64), high=spec.maximum.astype(np.float64),
                                       dtype=np.float64)
        bounds = observation_bounds(self._env.physics)
        self.observation_space = spaces.Dict({
            k: spaces.Box(*bounds.get(k, (-UNBOUNDED, UNBOUNDED)), shape=v.shape, dtype=np.float64)
            for k, v in self._env.observation_spec().items()})

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if seed is not None:
            self._env = finger_grip.load(self.posture, self.pace, **{**self._task_kwargs, "random": seed})
        ts = self._env.reset()
        return self._obs(ts), {}

    def step(self, action):
        ts = self._env.step(np.asarray(action, dtype=float))
        return self._obs(ts), float(ts.reward), False, bool(ts.last()), {}

    @staticmethod
    def _obs(ts):
        return {k: np.asarray(v, dtype=np.float64) for k, v in ts.observation.items()}


def env_id(posture: str, pace: str) -> str:
    return f"SMAFinger-{_camel(posture)}-{_camel(pace)}-v0"


def episode_steps(posture: str, pace: str) -> int:
    """Control steps of one grip cycle with the task's default settle and hold times."""
    duration_s = trajectories.GripCycle(posture, pace).duration_s
    return math.ceil(duration_s / finger_grip.CONTROL_TIMESTEP_S - 1e-9)


def register_all() -> list[str]:
    ids = []
    for posture, pace in finger_grip.ALL_TASKS:
        i = env_id(posture, pace)
        if i not in gymnasium.registry:
            gymnasium.register(id=i, entry_point=SMAFingerEnv, kwargs={"posture": posture, "pace": pace},
                               max_episode_steps=episode_steps(posture, pace))
        ids.append(i)
    return ids


IDS = register_all()
