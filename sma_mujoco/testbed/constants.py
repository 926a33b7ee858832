"""The test bed's fixed values (``docs/model.md`` §6), defined once; light to import (the
``calibrate`` command's defaults come from here)."""
import math

SAMPLE_HZ = 100.0
DEFAULT_PRELOAD_N = 8 * 70e6 * math.pi * (150e-6) ** 2 / 4  # 70 MPa on 8 x 150 um: 9.90 N
DEFAULT_SPRING_N_M = 600.0
CARRIAGE_MASS_KG = 0.02
STILL_LOAD_KG = 1e-4
