"""The test bed's fixed values (``docs/model.md`` §6.1), defined once; light to import (the
``calibrate`` command's defaults come from here).  Defaults it shares with other stages (the
bundle length, the wire count, the step, the ambient) come from :mod:`sma_mujoco.constants`."""
import math

from sma_mujoco.constants import REST_STRESS_PA, RIG_WIRES
from sma_mujoco.wire.materials import DEFAULT_MATERIAL

SAMPLE_HZ = 100.0
#: The bias preload that re-stretches the default bundle at the rest stress: 8 × 70 MPa × 1.767e-8 m² = 9.90 N.
DEFAULT_PRELOAD_N = RIG_WIRES * REST_STRESS_PA * math.pi * DEFAULT_MATERIAL.diameter_m ** 2 / 4
DEFAULT_SPRING_N_M = 600.0
CARRIAGE_MASS_KG = 0.02
STILL_LOAD_KG = 1e-4
