"""The prosthetic finger (``docs/model.md`` §9–§11): the MJCF 3R finger with its bundles,
kinematics and underactuation, inverse dynamics, bundle sizing, grip postures and trajectories.

Modules: :mod:`.model` (``FingerParams``, building the MuJoCo model, ``Physics``),
:mod:`.kinematics`, :mod:`.dynamics`, :mod:`.sizing`, :mod:`.trajectories`; the joint and
phalanx names come from :mod:`sma_mujoco.constants`.  The package exposes the model's public API, so
``from sma_mujoco import finger; finger.FingerParams(...)`` works.
"""
from sma_mujoco.constants import JOINTS, PHALANGES
from sma_mujoco.finger.model import (
                                     COOLING_KINDS,
                                     MAX_WIRES_PER_MODULE,
                                     ORIENTATIONS,
                                     TOUCH_SENSORS,
                                     BundleCooling,
                                     FingerParams,
                                     Physics,
                                     add_bundles,
                                     build_model,
                                     build_spec,
                                     induced_rotations_deg,
                                     load_spec,
                                     measured_underactuation_deg,
                                     pulley_layout,
                                     wire_area_m2,
)

__all__ = ["COOLING_KINDS", "JOINTS", "MAX_WIRES_PER_MODULE", "ORIENTATIONS", "PHALANGES", "TOUCH_SENSORS",
           "BundleCooling", "FingerParams", "Physics", "add_bundles", "build_model", "build_spec",
           "induced_rotations_deg", "load_spec", "measured_underactuation_deg", "pulley_layout", "wire_area_m2"]
