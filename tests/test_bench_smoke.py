import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_bench_actuator_smoke(tmp_path):
    out = tmp_path / "b.json"
    subprocess.run([sys.executable, str(ROOT / "scripts" / "bench_actuator.py"), "--steps", "500",
                    "--repeats", "2", "--json", str(out)], check=True, capture_output=True, text=True)
    data = json.loads(out.read_text())
    assert data["sma_step_us"] > 0 and data["motor_step_us"] > 0
    assert data["ratio"] == data["sma_step_us"] / data["motor_step_us"]


@pytest.mark.slow
def test_closed_loop_bench_smoke():
    """sma-finger bench on one posture: every figure present and positive (no time asserted)."""
    from sma_mujoco.studies import bench

    r = bench.run_bench("tip_palmar", "fast", repeats=1, batch=2, workers=2, fingers=(1, 3), threads=2)
    for key in ("bare_step_us", "sma_step_us", "overhead_ratio", "realtime_factor",
                "preisach_forward_us", "preisach_inverse_us"):
        assert r[key] > 0, key
    assert r["overhead_ratio"] == r["sma_step_us"] / r["bare_step_us"]
    b = r["batch"]
    assert b["rollouts"] == 2 and b["workers"] == 2 and b["bit_identical"] is True
    f = r["fingers"]
    assert f["nsim"] == [1, 3] and f["threads"] == 2 and f["identical_to_loop"] is True
    assert all(v > 0 for v in f["overhead_ratio"] + f["sma_step_us"] + f["bare_step_us"]) and f["thread_speedup"] > 0
    table = bench.format_table(r)
    assert "overhead ratio" in table and "3 fingers" in table


@pytest.mark.parametrize("text, sizes", [("1,8,32", [1, 8, 32]), ("32,8,8", [8, 32]), ("", []), ("0", [])])
def test_bench_batch_sizes_parse(text, sizes):
    from sma_mujoco.cli import bench

    assert bench._batch_sizes(text) == sizes


@pytest.mark.parametrize("text", ["x", "1,-2", "2000"])
def test_bench_bad_batch_sizes_are_refused(text):
    from sma_mujoco.cli import bench

    with pytest.raises(ValueError, match="--fingers"):
        bench._batch_sizes(text)
