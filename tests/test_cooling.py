"""Cooling assist in the plant (docs/model.md §2.7): none, a heat sink, forced air.

Defaults are natural cooling; each assist reaches the bundles it is given to; bad
inputs raise located errors; the fan's power follows its datasheets and counts in the
finger's budget; a heat sink's heating cost is measured on the plant."""
import math

import mujoco
import numpy as np
import pytest

from sma_mujoco import finger
from sma_mujoco.bundle.params import Param
from sma_mujoco.bundle.readout import BundleReadout, set_currents
from sma_mujoco.testbed import RigConfig, Testbed
from sma_mujoco.testbed import characterize as ch
from sma_mujoco.wire import heat

SINK = heat.HEAT_SINK_ALUMINIUM_W_K


def _bundle_params(model):
    readout = BundleReadout(model)
    user = model.actuator_user[readout.ids]
    return user[:, Param.AIR_SPEED], user[:, Param.CONDUCTANCE]


def test_default_cooling_is_natural():
    params = finger.FingerParams()
    assert all(c.kind == "none" for c in params.cooling.values())
    air, conductance = _bundle_params(finger.build_model(params))
    assert np.all(air == 0.0) and np.all(conductance == 0.0)
    assert params.cooling_power_w() == 0.0


def test_cooling_assist_reaches_its_bundles():
    params = finger.FingerParams(cooling={"mcp": "none", "pip": "heat_sink",
                                          "dip": {"kind": "forced_air", "air_speed_m_s": 2.0}})
    air, conductance = _bundle_params(finger.build_model(params))
    assert list(air) == [0.0, 0.0, 2.0]
    assert list(conductance) == [0.0, SINK, 0.0]
    assert params.cooling_power_w() == pytest.approx(heat.fan_power_w(2.0))
    # one table for every bundle; the defaults of each kind
    every = finger.FingerParams(cooling="forced_air")
    assert every.cooling_power_w() == pytest.approx(3 * heat.fan_power_w(heat.FAN_MAX_AIR_SPEED_M_S))
    assert finger.FingerParams(cooling={"kind": "heat_sink", "conductance_w_k": 1e-3}).cooling["dip"].conductance_w_k == 1e-3


@pytest.mark.parametrize("cooling, match", [
    ({"mcp": "none", "pip": "none", "dip": "fan"}, r"cooling\['dip'\]: unknown cooling kind 'fan'"),
    ({"mcp": "none", "pip": {"kind": "heat_sink", "conductance_w_k": -1e-3}, "dip": "none"},
     r"cooling\['pip'\]: conductance_w_k must be finite and ≥ 0"),
    ({"kind": "forced_air", "air_speed_m_s": -0.5}, r"cooling: air_speed_m_s must be finite and ≥ 0"),
    ({"kind": "forced_air", "air_speed_m_s": float("nan")}, "air_speed_m_s must be finite"),
    ({"kind": "forced_air", "air_speed_m_s": 10.0}, "more than the fan model"),
    ({"kind": "forced_air", "air_speed_m_s": 0.0}, "forced_air needs air_speed_m_s > 0"),
    ({"kind": "none", "air_speed_m_s": 1.0}, "only for kind 'forced_air'"),
    ({"kind": "forced_air", "conductance_w_k": 1e-3}, "only for kind 'heat_sink'"),
    ({"kind": "heat_sink", "colour": "red"}, "unknown key"),
    ({"mcp": "none", "pip": "none"}, "missing joint"),
    (3, "expected a kind name"),
])
def test_bad_cooling_raises_located_errors(cooling, match):
    with pytest.raises(ValueError, match=match):
        finger.FingerParams(cooling=cooling)


@pytest.mark.parametrize("key, value", [("conductance_w_k", -1e-3), ("air_speed_m_s", -1.0),
                                        ("conductance_w_k", float("inf"))])
def test_rig_rejects_negative_cooling(key, value):
    with pytest.raises(ValueError, match=f"RigConfig.{key}"):
        RigConfig(**{key: value})


def test_fan_power_follows_its_datasheets():
    """The power law through the three AFB0405 datasheet points stays within 15 % of each."""
    for _, power_w, flow_m3_min in heat.FAN_DATASHEET_POINTS:
        speed = flow_m3_min / 60.0 / heat.FAN_BORE_AREA_M2
        assert heat.fan_power_w(speed) == pytest.approx(power_w, rel=0.15)
    assert heat.fan_power_w(0.0) == 0.0
    speeds = np.linspace(0.1, heat.FAN_MAX_AIR_SPEED_M_S, 20)
    assert np.all(np.diff([heat.fan_power_w(u) for u in speeds]) > 0)
    for bad in (-0.1, math.nan, heat.FAN_MAX_AIR_SPEED_M_S * 1.01):
        with pytest.raises(ValueError):
            heat.fan_power_w(bad)


def test_cooling_assist_cools_the_finger_bundles_faster():
    """All three bundles at 400 mA for 3 s, then 1 s off: with a heat sink or forced air
    every wire ends cooler than with natural cooling."""
    def temps_after_release(cooling):
        model = finger.build_model(finger.FingerParams(cooling=cooling), scene=False)
        data = mujoco.MjData(model)
        readout = BundleReadout(model)
        set_currents(readout, data, readout.i_max)
        mujoco.mj_step(model, data, nstep=int(3.0 / model.opt.timestep))
        set_currents(readout, data, np.zeros(3))
        mujoco.mj_step(model, data, nstep=int(1.0 / model.opt.timestep))
        return readout.temperature_c(data)

    natural = temps_after_release("none")
    assert np.all(temps_after_release("heat_sink") < natural - 5.0)
    assert np.all(temps_after_release({"kind": "forced_air", "air_speed_m_s": 1.0}) < natural - 5.0)


def test_heat_sink_costs_heating_power():
    """Holding the bundle at the temperature the sink leaves at 400 mA costs the sink's
    conduction, N·k_c·(T − T∞), more than without it (measured, bisection on the current)."""
    tb = Testbed(wires=8, conductance_w_k=SINK)
    temp = ch._steady(tb, 0.4).temp_c[-1]
    natural = ch.holding_power_w(temp, wires=8)
    sink = ch.holding_power_w(temp, conductance_w_k=SINK, wires=8)
    extra = sink["power_w"] - natural["power_w"]
    assert extra == pytest.approx(8 * SINK * (temp - 21.0), rel=0.03)
    assert sink["current_a"] > natural["current_a"] + 0.05
