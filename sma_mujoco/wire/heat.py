"""Heat balance of one wire (docs/model.md §2, Eq. 5-1…5-7) and its convection coefficients.

Eq. 5-1 (per wire):
    I²·R(ξ) = h(ΔT)·A·(T − T∞) + k_c·(T − T∞) + m·ΔH·dξ/dt + m·c_p(ξ)·dT/dt
The time integration lives in :mod:`sma_mujoco.bundle.kernel` (it is coupled to the
Preisach phase state); this module supplies the constitutive pieces, as numba
``njit`` functions so the compiled per-step kernel and Python share one code path.

Convection coefficient h:
* analytical, thin vertical cylinder (Eq. 5-3…5-6; the correlation Elahinia uses):
  ``Nu = 4/3·[7·Ra·Pr / (5·(20 + 21·Pr))]^¼ + 4·(272 + 315·Pr)·L / (35·(64 + 63·Pr)·D)``,
  ``Ra = g·β·ΔT·L³/(α·ν)``, ``h = Nu·k_air/L``, air properties at the film temperature;
* experimental (what the plant uses): the analytical curve plus an offset that
  builds up with ΔT as buoyancy develops, ``h_exp = h_an + Δh·(1 − e^(−ΔT/ΔT_c))``
  (≈30 W/(m²·K) above the analytical curve past ≈35 K, docs/model.md §2);
* air flow across the wire: Churchill–Bernstein cross-flow cylinder, combined
  with natural convection as ``h = (h_nat³ + h_forced³)^⅓`` (Churchill's
  mixed-convection rule).
Radiation is ~1000× smaller at these temperatures and is neglected (docs/model.md §2).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from sma_mujoco.constants import BUNDLE_LENGTH_M

GRAVITY_M_S2 = 9.81
KELVIN = 273.15
AIR_PRESSURE_PA = 101325.0
AIR_GAS_CONSTANT = 287.05


@njit(cache=True)
def air_properties(temp_k: float):
    """Dry air at 1 atm: (k [W/(m·K)], ν [m²/s], α [m²/s], Pr) at ``temp_k``.

    Sutherland's law for viscosity, a cubic fit for conductivity (250–1000 K),
    ideal-gas density and a mild quadratic c_p.
    """
    t = max(temp_k, 200.0)
    mu = 1.458e-6 * t * math.sqrt(t) / (t + 110.4)
    k = ((1.5207e-11 * t - 4.8574e-8) * t + 1.0184e-4) * t - 3.9333e-4
    rho = AIR_PRESSURE_PA / (AIR_GAS_CONSTANT * t)
    cp = 1002.5 + 275e-6 * (t - 200.0) ** 2
    nu = mu / rho
    alpha = k / (rho * cp)
    return k, nu, alpha, nu / alpha


@njit(cache=True)
def h_analytical(delta_t_k: float, temp_amb_c: float, diameter_m: float, length_m: float) -> float:
    """Thin-cylinder natural convection h [W/(m²·K)] (Eq. 5-3…5-6)."""
    dt = abs(delta_t_k)
    t_film_k = temp_amb_c + KELVIN + 0.5 * dt
    k, nu, alpha, pr = air_properties(t_film_k)
    beta = 1.0 / t_film_k
    ra = GRAVITY_M_S2 * beta * dt * length_m**3 / (alpha * nu)
    nusselt = (4.0 / 3.0) * math.sqrt(math.sqrt(7.0 * ra * pr / (5.0 * (20.0 + 21.0 * pr)))) + (
        4.0 * (272.0 + 315.0 * pr) * length_m / (35.0 * (64.0 + 63.0 * pr) * diameter_m)
    )
    return nusselt * k / length_m


@njit(cache=True)
def h_forced(air_speed_m_s: float, delta_t_k: float, temp_amb_c: float, diameter_m: float) -> float:
    """Churchill–Bernstein cross-flow cylinder h [W/(m²·K)]; 0 in still air."""
    if air_speed_m_s <= 0.0:
        return 0.0
    t_film_k = temp_amb_c + KELVIN + 0.5 * abs(delta_t_k)
    k, nu, alpha, pr = air_properties(t_film_k)
    re = air_speed_m_s * diameter_m / nu
    nusselt = 0.3 + (0.62 * math.sqrt(re) * pr ** (1.0 / 3.0) / (1.0 + (0.4 / pr) ** (2.0 / 3.0)) ** 0.25) * (
        1.0 + (re / 282000.0) ** 0.625
    ) ** 0.8
    return nusselt * k / diameter_m


@njit(cache=True)
def h_experimental(delta_t_k: float, temp_amb_c: float, diameter_m: float, length_m: float,
                   offset_w_m2k: float, rise_k: float) -> float:
    """Experimental natural-convection h [W/(m²·K)]: analytical + buoyancy offset (docs/model.md §2)."""
    dt = abs(delta_t_k)
    return h_analytical(dt, temp_amb_c, diameter_m, length_m) + offset_w_m2k * (1.0 - math.exp(-dt / rise_k))


@njit(cache=True)
def h_total(delta_t_k: float, temp_amb_c: float, diameter_m: float, length_m: float,
            offset_w_m2k: float, rise_k: float, air_speed_m_s: float, analytical: bool) -> float:
    """Convection coefficient the plant uses: natural (experimental or analytical) ⊕ forced."""
    if analytical:
        h_nat = h_analytical(delta_t_k, temp_amb_c, diameter_m, length_m)
    else:
        h_nat = h_experimental(delta_t_k, temp_amb_c, diameter_m, length_m, offset_w_m2k, rise_k)
    if air_speed_m_s <= 0.0:
        return h_nat
    h_f = h_forced(air_speed_m_s, delta_t_k, temp_amb_c, diameter_m)
    return (h_nat**3 + h_f**3) ** (1.0 / 3.0)


def h_curves(material, length_m: float, delta_t_k: np.ndarray, temp_amb_c: float = 21.0):
    """Experimental and analytical h over a ΔT grid, side by side (for reports)."""
    d = material.diameter_m
    exp_ = np.array([h_experimental(x, temp_amb_c, d, length_m, material.h_offset_w_m2k, material.h_rise_k)
                     for x in delta_t_k])
    ana = np.array([h_analytical(x, temp_amb_c, d, length_m) for x in delta_t_k])
    return exp_, ana


def steady_state_temperature_c(material, current_a: float, length_m: float = BUNDLE_LENGTH_M,
                               temp_amb_c: float = 21.0, austenite_fraction: float = 1.0,
                               air_speed_m_s: float = 0.0, analytical: bool = False) -> float:
    """Solve Newton cooling ``I²R = h(ΔT)·A·ΔT`` (Eq. 5-2) for the wire temperature."""
    from scipy.optimize import brentq

    power = current_a**2 * material.resistance_ohm(length_m, austenite_fraction)
    if power <= 0:
        return temp_amb_c
    area = material.surface_m2(length_m)

    def residual(dt: float) -> float:
        h = h_total(dt, temp_amb_c, material.diameter_m, length_m, material.h_offset_w_m2k,
                    material.h_rise_k, air_speed_m_s, analytical)
        return h * area * dt - power

    return temp_amb_c + brentq(residual, 1e-9, 2000.0)


def h_from_steady_state(power_w: float, surface_m2: float, temp_ss_c: float, temp_amb_c: float) -> float:
    """The study's experimental h: ``h = P_in / (A·(T_ss − T∞))`` (Eq. 5-7)."""
    return power_w / (surface_m2 * (temp_ss_c - temp_amb_c))


# ----------------------------------------------------------------------------- cooling assist
# docs/model.md §2.7.  Two ways to release a bundle faster than natural convection:
#
# * a passive heat sink, modelled as a conductance k_c per wire to ambient (the k_c term
#   of Eq. 5-1).  Calibrated, not assumed: HEAT_SINK_ALUMINIUM_W_K is the k_c for which
#   the test bed's natural-cooling protocol (characterize.cooling_time_s: 8 × 150 µm,
#   400 mA steady state, current off, strain back to 10 % of its contracted value) takes
#   the study's 1.9 s with an aluminium sink (3.4 s without; the model gives 3.78 s
#   without).  Found once by characterize.calibrate_heat_sink_w_k (bisection on the
#   simulated protocol, the sink attached while heating and cooling alike, 13 runs); the
#   model gives 1.899 s with it (tests/test_calibration.py::test_heat_sink_cooling_time).
#   With it the bundle reaches 92 °C instead of 130 °C at 400 mA and contracts 3.32 %
#   instead of 3.56 %; holding 92 °C costs 4.05 W instead of 2.53 W (+1.52 W = 8·k_c·ΔT,
#   measured by characterize.holding_power_w).
#   The physical object is the study's aluminium sink of m·c_p = 18.3 J/K.  A pure
#   conductance to ambient treats that sink as a reservoir held at T∞.  Within the
#   protocol that holds: the 8-wire bundle puts ≈ 1.5 W into it while at 400 mA (+2.5 K in
#   30 s) and ≈ 1.8 J per release (+0.1 K).  It neglects the sink's own warming over long
#   holds or fast cycling (its time constant is m·c_p over its conductance to air, which
#   the study does not give: minutes for a sink of this size), the contact resistance and
#   its spread along the wire, and the use of the thermal mass by a sink attached only for
#   the release (that variant needs 4.2 mW/K per wire for the same 1.9 s).  No
#   brass/copper variants: the study gives them as heat capacities (13 / 12.4 J/K), which a
#   pure conductance does not contain, so no scaling of k_c from them is justified.
HEAT_SINK_ALUMINIUM_W_K = 2.666e-3
HEAT_SINK_TARGET_COOLING_S = 1.9   # the study's measurement with the aluminium sink

# * forced air from a small DC axial fan blowing across the bundle (the Churchill–Bernstein
#   term of h_forced).  Fan model: the 40 × 40 mm, 5 V DC brushless axial fans of Delta
#   Electronics' AFB0405 family, three datasheet points (input power at rated voltage,
#   maximum air flow at zero static pressure):
#     AFB0405LA-A     0.15 W, 4000 rpm, 0.124 m³/min   (Delta spec sheet, via Digi-Key)
#     AFB0405MA-AFGE  0.25 W, 5000 rpm, 0.161 m³/min   (Delta spec sheet, rev. 01, 2019)
#     AFB0405VHA-AW3M 0.55 W, 8000 rpm, 0.262 m³/min   (Delta spec sheet published by Prusa
#                     Research: github.com/prusa3d/Original-Prusa-MINI, DOCUMENTATION/
#                     ELECTRONICS/mini-extruder-fan-DS.pdf)
#   The air speed over the bundle is the flow over the fan's bore (38 mm assumed for the
#   40 mm frame, hub neglected): the mean outlet speed at free delivery.  A least-squares
#   power law through the three points, P = a·Q^n, gives n ≈ 1.7 (not the affinity laws'
#   3: the smaller fans' motors and electronics are less efficient), so the fan power for
#   an air speed U is that fit at Q = U·A_bore.  Speeds above the largest member's
#   (≈ 3.85 m/s) are rejected; below the smallest's (≈ 1.8 m/s) the fit is extrapolated.
#   Assumptions, stated: free-delivery flow is an upper bound (a palm duct adds
#   back-pressure, less flow for the same power); the bundle lies in the outlet jet; one
#   fan per cooled bundle, running whenever the finger is powered (its power counts in
#   the 45 W budget at all times).
FAN_MODEL = "Delta AFB0405 family, 40 x 40 mm 5 V DC axial fans"
FAN_DATASHEET_POINTS = (   # (model, input power [W], free-delivery air flow [m³/min])
    ("AFB0405LA-A", 0.15, 0.124),
    ("AFB0405MA-AFGE", 0.25, 0.161),
    ("AFB0405VHA-AW3M", 0.55, 0.262),
)
FAN_BORE_M = 0.038
FAN_BORE_AREA_M2 = 0.25 * math.pi * FAN_BORE_M**2


def _fan_fit() -> tuple[float, float]:
    """Least-squares power law P = a·U^n through the datasheet points (U = flow / bore area)."""
    u = np.array([q / 60.0 / FAN_BORE_AREA_M2 for _, _, q in FAN_DATASHEET_POINTS])
    p = np.array([w for _, w, _ in FAN_DATASHEET_POINTS])
    n, log_a = np.polyfit(np.log(u), np.log(p), 1)
    return float(math.exp(log_a)), float(n)


FAN_POWER_COEFF, FAN_POWER_EXPONENT = _fan_fit()          # P = coeff·U^exponent [W, m/s]
FAN_MAX_AIR_SPEED_M_S = max(q for _, _, q in FAN_DATASHEET_POINTS) / 60.0 / FAN_BORE_AREA_M2


def fan_power_w(air_speed_m_s: float) -> float:
    """Electrical power [W] of the fan model giving ``air_speed_m_s`` over one bundle.

    0 in still air; ``ValueError`` for a negative, non-finite or undeliverable speed."""
    u = float(air_speed_m_s)
    if not (math.isfinite(u) and u >= 0.0):
        raise ValueError(f"air speed must be finite and ≥ 0 m/s, got {air_speed_m_s!r}")
    if u > FAN_MAX_AIR_SPEED_M_S * (1.0 + 1e-12):
        raise ValueError(f"air speed {u:g} m/s is more than the fan model ({FAN_MODEL}) delivers: "
                         f"at most {FAN_MAX_AIR_SPEED_M_S:.3g} m/s")
    return 0.0 if u == 0.0 else FAN_POWER_COEFF * u ** FAN_POWER_EXPONENT
