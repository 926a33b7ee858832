"""The characterisation test bed (``docs/model.md`` §6): the MuJoCo rig for one bundle and
the study's protocols MC1–MC7, TC1–TC2, C1 run on it.

Modules: :mod:`.rig` (``RigConfig``, ``Testbed``, the recorder), :mod:`.characterize`
(the protocols), :mod:`.constants` (its fixed values).  The package exposes the rig's public API.
"""

import importlib as _importlib

from sma_mujoco.testbed.constants import (CARRIAGE_MASS_KG, DEFAULT_PRELOAD_N, DEFAULT_SPRING_N_M, SAMPLE_HZ,
                                          STILL_LOAD_KG)

#: Name → the module that defines it (``rig`` imports MuJoCo and the compiled bundle).
_API = {name: "sma_mujoco.testbed.rig" for name in ("Record", "RigConfig", "TemperatureWatch", "Testbed", "build")}
_SUBMODULES = ("characterize", "constants", "rig")

__all__ = ["CARRIAGE_MASS_KG", "DEFAULT_PRELOAD_N", "DEFAULT_SPRING_N_M", "SAMPLE_HZ", "STILL_LOAD_KG", "Record",
           "RigConfig", "TemperatureWatch", "Testbed", "build"]


def __getattr__(name: str):
    """PEP 562: the API above loads on first use, so that a light submodule does not pay for the
    heavy ones (a command's ``--help`` imports only light modules)."""
    if name in _API:
        value = getattr(_importlib.import_module(_API[name]), name)
    elif name in _SUBMODULES:
        value = _importlib.import_module(f"{__name__}.{name}")
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value
    return value
