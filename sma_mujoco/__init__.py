"""sma_mujoco: shape-memory-alloy bundle actuators and a prosthetic index finger in MuJoCo.

Data flow, one subpackage per stage (the model: ``docs/model.md``):
  wire (materials -> heat, Eq. 5-1 -> preisach, shared by plant and controller -> mechanics)
  -> bundle (the MuJoCo actuator: callbacks, state in mjData.act, readouts)
  -> testbed / finger (MJCF models) -> control (identification, inverse Preisach + a-PID)
  -> sim (metrics) -> studies (rollouts, limits, tip force, bench, sweeps)
  -> viz (plots, rerun, headless frames and video, the live viewer).
``cli`` is the ``sma-finger`` command, ``io`` the atomic output files.
"""
import hashlib as _hashlib
import os as _os
from pathlib import Path as _Path

# dm_control reads MUJOCO_GL at import; default to headless unless the user chose
# (a command that renders chooses a GL backend before that: sma_mujoco.viz.gl).
_os.environ.setdefault("MUJOCO_GL", "disable")


def _numba_cache_dir() -> str:
    """numba's on-disk cache keyed by the package sources.

    numba invalidates a cached function when its own file changes, not when a
    function it calls from another module does; a per-source-hash directory makes
    any edit of the package recompile everything once instead of running stale code.
    """
    root = _Path(__file__).resolve().parent
    h = _hashlib.sha1()
    for path in sorted(root.rglob("*.py")):
        h.update(path.relative_to(root).as_posix().encode())
        h.update(path.read_bytes())
    base = _Path(_os.environ.get("XDG_CACHE_HOME", _Path.home() / ".cache")) / "sma_mujoco"
    return str(base / f"numba-{h.hexdigest()[:12]}")


if "NUMBA_CACHE_DIR" not in _os.environ:
    _os.environ["NUMBA_CACHE_DIR"] = _numba_cache_dir()

__version__ = "0.1.0"
