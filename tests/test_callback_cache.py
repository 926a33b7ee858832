"""The SMA callbacks compiled once per MuJoCo build and loaded from numba's on-disk cache by the
next process (docs/model.md §5.6)."""
import json
import os
import subprocess
import sys

import pytest

from sma_mujoco.bundle import callbacks

# one process: install the callbacks, run the test bed 2 s under a constant current, report
_PROBE = """
import hashlib, json
from sma_mujoco import sim
from sma_mujoco.bundle import callbacks
from sma_mujoco.testbed import Testbed
callbacks.install()
trace = Testbed().loop(sim.Constant([0.3]), 200)
print(json.dumps({"cached": callbacks.loaded_from_cache(),
                  "trace": hashlib.sha256(trace.buffer.tobytes()).hexdigest()}))
"""
_COMPILING = "compiling the SMA actuator callbacks"


def _probe(env=None):
    run = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, timeout=900,
                         env={**os.environ, "MUJOCO_GL": "disable", **(env or {})})
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout.strip().splitlines()[-1]), run.stderr


def _offsets():
    return {name: f.offset for name, (f, _size) in callbacks._callback_fields().items()}


def test_the_compiled_module_holds_the_offsets_as_literals_and_is_named_by_them():
    off = _offsets()
    source = callbacks._native_source(off)
    assert f"OFF_ACT = {off['act']}  # act" in source and f"OFF_DT = {off['opt.timestep']}  # opt.timestep" in source
    assert "<offsets>" not in source and "= -1" not in source
    path = callbacks._native_path(source)
    assert path.parent.parent == callbacks.Path(os.environ["NUMBA_CACHE_DIR"])
    other = dict(off, act=off["act"] + 8)  # another build's layout: another module, compiled apart
    assert callbacks._native_path(callbacks._native_source(other)) != path
    with pytest.raises(ValueError, match="callback offsets"):
        callbacks._native_source({k: v for k, v in off.items() if k != "ctrl"})


def test_a_second_process_loads_the_callbacks_from_the_cache():
    """Two processes on the session's cache: the second loads the callbacks (numba's cache hits),
    prints no compile line, and its trajectory is the first's bit for bit."""
    first, _ = _probe()
    second, err = _probe()
    assert second["cached"] is True
    assert _COMPILING not in err
    assert second["trace"] == first["trace"]


@pytest.mark.slow
def test_a_cold_cache_compiles_once_and_says_so_once(tmp_path):
    """On an empty cache the first process compiles (one line on stderr naming it), the second
    loads what it compiled (silent) and runs the same trajectory bit for bit."""
    env = {"NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    first, err_first = _probe(env)
    second, err_second = _probe(env)
    assert first["cached"] is False and err_first.count(_COMPILING) == 1
    assert second["cached"] is True and _COMPILING not in err_second
    assert second["trace"] == first["trace"]
    assert len(list((tmp_path / "numba" / "callbacks").glob("sma_callbacks_*.py"))) == 1
