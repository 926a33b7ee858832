"""The published calibration targets of docs/model.md §2 and §4, each measured on the
simulated test bed with the study's protocol (one test per target)."""
import numpy as np
import pytest

from sma_mujoco.testbed import Testbed
from sma_mujoco.testbed import characterize as ch
from sma_mujoco.wire import heat
from sma_mujoco.wire.materials import FLEXINOL_150UM, FLEXINOL_300UM


@pytest.fixture(scope="module")
def steady():
    """8 × 150 µm, each current heated from cold for 30 s (MC5–MC7)."""
    rows = ch.steady_state_table([160, 200, 240, 300, 320, 360, 400])
    return {int(r["current_ma"]): r for r in rows}


# --- docs/model.md §2: heat ------------------------------------------------------------
def test_single_wire_at_400ma_reaches_127c():
    assert ch.single_wire_temp_c(0.4) == pytest.approx(127.0, abs=10.0)


def test_power_per_wire_at_400ma(steady):
    assert steady[400]["power_w_per_wire"] == pytest.approx(0.5, abs=0.08)


def test_below_200ma_no_transformation(steady):
    assert steady[160]["strain_pct"] < 0.01 and steady[200]["strain_pct"] < 0.05


# --- docs/model.md §4: mechanics -------------------------------------------------------
def test_max_strain_at_400ma(steady):
    assert steady[400]["strain_pct"] == pytest.approx(3.6, abs=0.2)


def test_strain_at_320ma(steady):
    assert steady[320]["strain_pct"] == pytest.approx(3.1, abs=0.3)


def test_strain_at_160ma_and_300ma(steady):
    full = steady[400]["strain_pct"]
    assert steady[160]["strain_pct"] < 0.10 * full
    assert steady[300]["strain_pct"] > 0.75 * full


def test_lower_current_gives_lower_strain_and_longer_delay(steady):
    strains = [steady[k]["strain_pct"] for k in (240, 300, 320, 360, 400)]
    assert np.all(np.diff(strains) > 0)
    delays = []
    for ma in (280, 320, 400):
        rec = Testbed().run(ma / 1000, 10.0).arrays()
        delays.append(ch.crossing_time(rec["t"], rec["strain"], 0.1 * rec["strain"][-1]))
    assert delays[0] > delays[1] > delays[2]


def test_max_strain_independent_of_wire_count_and_diameter():
    values = [ch.max_strain_pct(m, n) for m in (FLEXINOL_150UM, FLEXINOL_300UM) for n in ch.COUNTS]
    assert all(abs(v - 3.6) <= 0.2 for v in values), values


def test_blocked_force_150um_at_400ma():
    assert ch.blocked_force_per_wire(FLEXINOL_150UM) == pytest.approx(4.0, abs=0.6)


def test_blocked_force_300um_at_1750ma():
    assert ch.blocked_force_per_wire(FLEXINOL_300UM) == pytest.approx(16.0, abs=3.0)


def test_rise_time_15_wires_at_400ma():
    assert ch.rise_time_s(15) == pytest.approx(0.7, abs=0.15)


def test_more_wires_rise_faster():
    times = [ch.rise_time_s(n) for n in (3, 9, 15)]
    assert times[0] > times[1] > times[2]


def test_natural_cooling_time_8_wires():
    assert ch.cooling_time_s(FLEXINOL_150UM) == pytest.approx(3.4, abs=0.6)


def test_300um_cools_much_more_slowly():
    assert ch.cooling_time_s(FLEXINOL_300UM) > 2 * ch.cooling_time_s(FLEXINOL_150UM)


def test_heat_sink_cooling_time():
    """With the aluminium heat sink the 8 × 150 µm bundle cools to 10 % in ≈ 1.9 s (study;
    ≈ 3.4 s without).  Band ±0.35 s: the same ±18 % as natural cooling's ±0.6 s."""
    assert ch.cooling_time_s(FLEXINOL_150UM, conductance_w_k=heat.HEAT_SINK_ALUMINIUM_W_K) == pytest.approx(1.9, abs=0.35)


@pytest.mark.slow
def test_heat_sink_conductance_is_the_calibrated_one():
    """Re-running the bisection on the TC2 protocol finds the stored conductance (rel. 1 %)."""
    found = ch.calibrate_heat_sink_w_k(1.9)
    assert found["conductance_w_k"] == pytest.approx(heat.HEAT_SINK_ALUMINIUM_W_K, rel=0.01)
