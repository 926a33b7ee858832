"""Identification of the controller's plant model on the simulated test bed (Eq. 4-2, 4-9, 5-16…5-19).

Everything here is an *experiment* on a plant that is only driven by a current
and read through its strain (the LVDT) — exactly what a lab can do.  The plant is
any object with ``reset()``, ``hold(current_a, duration_s) -> strain samples at
100 Hz`` (see :class:`TestbedPlant`); the controller model never sees the plant's
internal parameters.  The *analytical* FOPTD columns (Eq. 5-16…5-19) are the one
place that uses the material constants, reported beside the measured ones as the
study did.

1. **FOD protocol** (study's Fig. 4-11).  On an n-level grid over 0…I_max: for
   each α, raise the current from 0 to α and hold to steady state (y_α), then
   step down through every β < α, holding each to steady state (y_αβ); after
   β = 0 cool fully before the next α.  ``EverettTable.from_fod`` turns that into
   the current→strain Everett table, F(α, β) = y_α − y_αβ (Eq. 2-8) — the
   feedforward's static, hysteretic map.
2. **Local step tests at warm operating points** (what the feedback is tuned on).
   On each major branch, the wire is first brought to a *warm steady state* just
   before the operating current — heating branch: from cold up to ``I − δ``;
   cooling branch: from the 400 mA steady state down to ``I + δ`` — and then
   stepped by δ = 10 mA onto the operating current (the *forward* step, along the
   branch) and back (the *reverse* step, into the hysteresis band).  Each
   response is fitted with a FOPTD model ``K·e^(−Td·s)/(τs + 1)`` (Eq. 4-2) by
   Smith's two-point method on the deviation from the starting steady state,
   giving the **local** slope K = Δε/ΔI, τ and Td per current level, per branch
   and per direction.  Around a warm operating point the dead time is tens of
   ms and τ is the wire's thermal lag (1–3 s); the reverse step barely moves the
   strain (K ≈ 0: the minor loop's flat top) — that gap is the inverse
   Preisach feedforward's job, not the feedback's.
3. **Cold reaction curves** (TC1): from ambient, a current step to 200…400 mA,
   30 s.  They measure the *heat-up* of a cold wire, which is a different
   phenomenon from the local dynamics: the strain stays at zero until the wire
   reaches As.  (a) The time to the strain onset is fitted with the first-order
   heating of Eq. 5-18 in normalised form, ``t_on(I) = −τ_th·ln(1 − (I_on/I)²)``
   (steady temperature rise ∝ I², onset when it reaches As − T∞), giving the
   thermal time constant τ_th and the **onset current** I_on — all the preheat
   needs.  (b) The study's cold FOPTD fits (Smith two-point on the whole
   response, reaction-curve gain ε_ss/I, Eq. 4-9) are kept for the study's
   literal a-PID variant (``apid-study``) and reported beside the analytical
   τ/Td of Eq. 5-16…5-19.
4. **Derived quantities**: the preheat current (``I_on·√0.85``: a steady
   temperature 15 % of the onset rise below As — never above the onset); the
   *knee* current at which the heating branch reaches 95 % of its maximum strain
   (beyond it heating buys almost no strain but costs power, the excess-heating
   loss of Eq. 5-15), used as the hold-current cap when the strain stalls.
5. **Gains** (:func:`gain_tables`): ITAE load-disturbance rules (:mod:`.itae`) on
   the local forward models of each branch (``apid``), on one mid-range
   operating point (``pid``), and on the cold reaction curves (``apid-study``).
6. **Artifact**: one versioned JSON (:class:`Identification`) with the Everett
   table, the raw FOD data, the local models, the heat-up fit, the reaction
   curves, the gains and the plant parameters it came from; loading it for a
   different plant issues :class:`PlantMismatchWarning`.

Units in the artifact: currents in mA where the key says so, strains in %,
``K`` in % strain per A, ``kp`` in A per % strain, times in s (see ``units``).
"""
from __future__ import annotations

import dataclasses
import datetime as _dt
import json
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
from scipy.optimize import least_squares

from sma_mujoco.constants import BUNDLE_LENGTH_M
from sma_mujoco.control.itae import itae_disturbance_pid, tune_local
from sma_mujoco.control.kinds import DEFAULT_LEVELS
from sma_mujoco.io import jsonable, write_json_atomic
from sma_mujoco.sim.loop import Constant
from sma_mujoco.testbed import SAMPLE_HZ, RigConfig, Testbed
from sma_mujoco.testbed.characterize import crossing_time
from sma_mujoco.wire import heat
from sma_mujoco.wire.materials import DEFAULT_MATERIAL, WireMaterial
from sma_mujoco.wire.preisach import EverettTable, Preisach

#: Bump when the artifact layout or the protocol changes meaning.
ARTIFACT_VERSION = 2
DEFAULT_STEP_CURRENTS_MA = tuple(range(200, 401, 20))
#: Operating points of the local step tests, per branch (mA); the forward step ends on them.
LOCAL_HEATING_MA = tuple(range(220, 401, 20))
LOCAL_COOLING_MA = tuple(range(120, 301, 20))
LOCAL_STEP_MA = 10.0
LOCAL_RECORD_S = 15.0                     # ≥ 4 τ of the slowest local response
#: The study's a-PID rule: no linear model (and no feedback) below ~200 mA (Eq. 4-2 stack from 200 mA).
FEEDBACK_MIN_MA = 200.0
ONSET_STRAIN = 2e-4                       # 0.02 % strain: the transformation has begun
PREHEAT_FRACTION = 0.85                   # preheat steady temperature rise / onset temperature rise
KNEE_FRACTION = 0.95                      # knee: 95 % of the heating branch's maximum strain
NOMINAL_RATE_HZ = 100.0                   # control rate the artifact's gain tables are computed for
MIN_RESPONSE = 2e-4                       # a local step response below 0.02 % strain (the onset level) gives no model
KP_FULL_RANGE_ERROR = 1e-3                # 0.1 % strain error may command at most the whole current range
UNITS = {"current_ma": "mA", "K": "% strain per A", "tau_s": "s", "td_s": "s", "kp": "A per % strain",
         "ti_s": "s", "strain": "%", "reaction_curves.K": "reaction-curve gain eps_ss/I (Eq. 4-9)",
         "local_models.K": "local slope d eps/dI of a 10 mA step at a warm steady state"}


class PlantMismatchWarning(UserWarning):
    """A controller model is being used on a plant other than the one it was identified on."""


# ----------------------------------------------------------------------------- plant adapter
class TestbedPlant:
    """The test bed as an identification plant: command a current, read the LVDT at 100 Hz."""

    def __init__(self, testbed: Testbed):
        self.tb = testbed

    def reset(self) -> None:
        self.tb.reset()

    def hold(self, current_a: float, duration_s: float) -> np.ndarray:
        """Hold ``current_a`` for ``duration_s``; the LVDT strain after each 10 ms sample."""
        trace = self.tb.loop(Constant([current_a]), int(round(duration_s * SAMPLE_HZ)))
        return trace.strain[1:, 0]


def hold_to_steady(plant, current_a: float, min_s: float = 3.0, max_s: float = 40.0,
                   window_s: float = 2.0, tol: float = 2e-5) -> float:
    """Hold ``current_a`` until the strain changed less than ``tol`` over the last
    ``window_s`` (and at least ``min_s``, at most ``max_s``); return the mean of the last 0.2 s."""
    chunk_s = 1.0
    samples = [plant.hold(current_a, min_s)]
    total = min_s
    win = int(round(window_s * SAMPLE_HZ))
    while True:
        y = np.concatenate(samples[-int(math.ceil(window_s / chunk_s)) - 2:])
        if y.size > win and abs(y[-1] - y[-1 - win]) < tol:
            break
        if total >= max_s - 1e-9:
            break
        samples.append(plant.hold(current_a, chunk_s))
        total += chunk_s
    y = samples[-1]
    return float(np.mean(y[-max(1, int(0.2 * SAMPLE_HZ)):]))


# ----------------------------------------------------------------------------- FOD protocol
def fod_grid_a(levels: int, max_current_a: float) -> np.ndarray:
    if levels < 2:
        raise ValueError(f"the FOD grid needs at least 2 levels, got {levels}")
    return np.linspace(0.0, max_current_a, levels)


def run_fod(plant, grid_a: Sequence[float], *, cool_s: float = 15.0, min_hold_s: float = 3.0,
            max_hold_s: float = 40.0, tol: float = 2e-5,
            progress: Callable[[str], None] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """FOD protocol (Fig. 4-11): returns ``y_alpha[i]`` and ``y_alpha_beta[i, j]`` (strain fractions)."""
    grid = np.asarray(grid_a, dtype=float)
    n = grid.size
    y_a = np.zeros(n)
    y_ab = np.zeros((n, n))
    plant.reset()
    plant.hold(0.0, cool_s)
    for i in range(n):
        # from 0 (cooled) up to α, hold to steady state
        y_a[i] = hold_to_steady(plant, grid[i], min_hold_s, max_hold_s, tol=tol)
        y_ab[i, i] = y_a[i]
        # down through every β < α, each to steady state
        for j in range(i - 1, -1, -1):
            y_ab[i, j] = hold_to_steady(plant, grid[j], min_hold_s, max_hold_s, tol=tol)
        # cool fully before the next α (wipes the memory: input back at its minimum)
        plant.hold(0.0, cool_s)
        if progress:
            progress(f"FOD alpha = {grid[i] * 1e3:.0f} mA: y_alpha = {y_a[i] * 100:.3f} %")
    return y_a, y_ab


# ----------------------------------------------------------------------------- step-response fits
def fit_fopdt_step(t: np.ndarray, y: np.ndarray, y0: float, step_a: float,
                   min_response: float = MIN_RESPONSE) -> dict:
    """Smith's two-point FOPTD fit (Smith 1972) of a step of ``step_a`` applied at t = 0
    to a plant at rest at ``y0``: with t28/t63 the times the deviation reaches 28.3 % /
    63.2 % of its final value, ``τ = 1.5·(t63 − t28)``, ``Td = max(t63 − τ, 0)``.

    Returns ``K`` (strain fraction per A, signed with the step), ``tau_s``, ``td_s``,
    ``delta`` (final deviation) and ``valid`` (False when the response is smaller
    than ``min_response``: no usable model).
    """
    final = float(np.mean(y[-int(SAMPLE_HZ):]))
    delta = final - y0
    k = delta / step_a
    if not abs(delta) > min_response:
        return {"K": k, "tau_s": math.nan, "td_s": math.nan, "delta": delta, "valid": False}
    z = (np.asarray(y) - y0) / delta
    t28 = crossing_time(t, z, 0.283)
    t63 = crossing_time(t, z, 0.632)
    tau = 1.5 * (t63 - t28)
    td = max(t63 - tau, 0.0)
    ok = bool(math.isfinite(tau) and tau > 0 and k > 0)
    return {"K": k, "tau_s": float(tau), "td_s": float(td), "delta": delta, "valid": ok}


def fit_fopdt_two_point(t: np.ndarray, y: np.ndarray, step_a: float, min_response: float = 5e-4) -> dict:
    """The cold reaction-curve fit: a step from rest at zero strain (``K_step`` = ε_ss/I, Eq. 4-9);
    ``Td`` is at least one sample."""
    fit = fit_fopdt_step(t, y, 0.0, step_a, min_response)
    td = fit["td_s"] if not math.isfinite(fit["td_s"]) else max(fit["td_s"], 1.0 / SAMPLE_HZ)
    return {"K_step": fit["K"], "tau_s": fit["tau_s"], "td_s": td, "valid": fit["valid"]}


# ----------------------------------------------------------------------------- local (warm) step tests
def _local_row(branch: str, level_a: float, start_a: float, y_start: float, fwd: dict, y_level: float,
               rev: dict) -> dict:
    return {"branch": branch, "current_ma": int(round(level_a * 1000)), "from_ma": round(start_a * 1000, 3),
            "strain_pct": y_level * 100.0, "start_strain_pct": y_start * 100.0,
            "K": fwd["K"] * 100.0, "tau_s": fwd["tau_s"], "td_s": fwd["td_s"], "valid": fwd["valid"],
            "K_reverse": rev["K"] * 100.0, "tau_reverse_s": rev["tau_s"], "td_reverse_s": rev["td_s"],
            "valid_reverse": rev["valid"]}


def run_local_steps(plant, branch: str, levels_ma: Sequence[float], *, step_ma: float = LOCAL_STEP_MA,
                    record_s: float = LOCAL_RECORD_S, max_current_a: float = 0.4,
                    progress: Callable[[str], None] | None = None) -> list[dict]:
    """Local FOPTD models at warm steady states on one major branch (module docstring, step 2).

    ``branch="heating"``: from cold up to ``I − δ`` (steady), forward step to ``I``,
    reverse step back to ``I − δ``.  ``branch="cooling"``: from the ``max_current_a``
    steady state down to ``I + δ`` (steady), forward step down to ``I``, reverse
    step back up to ``I + δ``.
    """
    if branch not in ("heating", "cooling"):
        raise ValueError(f"branch must be 'heating' or 'cooling', got {branch!r}")
    d = step_ma / 1000.0
    sign = 1.0 if branch == "heating" else -1.0
    t = (np.arange(int(round(record_s * SAMPLE_HZ))) + 1) / SAMPLE_HZ
    rows = []
    for ma in levels_ma:
        level = ma / 1000.0
        start = level - sign * d
        if not (0.0 <= start <= max_current_a and 0.0 <= level <= max_current_a):
            continue
        plant.reset()
        if branch == "cooling":
            hold_to_steady(plant, max_current_a, 5.0, 40.0)
        y_start = hold_to_steady(plant, start)
        fwd = fit_fopdt_step(t, plant.hold(level, record_s), y_start, sign * d)
        y_level = float(np.mean(plant.hold(level, 1.0)[-20:]))
        rev = fit_fopdt_step(t, plant.hold(start, record_s), y_level, -sign * d)
        rows.append(_local_row(branch, level, start, y_start, fwd, y_level, rev))
        if progress:
            progress(f"local {branch} {ma:.0f} mA: K {fwd['K'] * 100:.2f} %/A, tau {fwd['tau_s']:.2f} s, "
                     f"Td {fwd['td_s']:.3f} s (reverse K {rev['K'] * 100:.2f} %/A)")
    return rows


# ----------------------------------------------------------------------------- cold reaction curves
def reaction_curve(plant, current_a: float, duration_s: float = 30.0) -> tuple[np.ndarray, np.ndarray]:
    """TC1: from ambient, a current step at t = 0; strain sampled at 100 Hz."""
    plant.reset()
    y = plant.hold(current_a, duration_s)
    t = (np.arange(y.size) + 1) / SAMPLE_HZ
    return t, y


def onset_time_s(t: np.ndarray, y: np.ndarray, threshold: float = ONSET_STRAIN) -> float:
    """Time at which a cold step response first exceeds ``threshold`` strain (NaN if never)."""
    return crossing_time(t, y, threshold)


def fit_heatup(currents_a: Sequence[float], onset_s: Sequence[float]) -> dict:
    """Eq. 5-18 in normalised form, ``t_on(I) = −τ_th·ln(1 − (I_on/I)²)``, by least squares.

    The first-order heating of a wire from ambient reaches the fraction
    ``(As − T∞)/(T_ss(I) − T∞)`` of its steady rise at the onset of the
    transformation; with the steady rise ∝ I² (Joule heating over a near-constant
    h·A, Eq. 5-2) that fraction is ``(I_on/I)²``.  Returns ``tau_s``,
    ``onset_current_a``, the RMS residual and the per-current points.
    """
    i = np.asarray(currents_a, dtype=float)
    t = np.asarray(onset_s, dtype=float)
    ok = np.isfinite(t) & (i > 0)
    if ok.sum() < 2:
        raise ValueError("the heat-up fit needs the strain onset of at least two cold step tests")
    i, t = i[ok], t[ok]
    ion_max = float(i.min()) * (1 - 1e-6)

    def resid(p):
        return -p[0] * np.log1p(-(np.minimum(p[1], ion_max) / i) ** 2) - t

    fit = least_squares(resid, [1.0, 0.9 * ion_max], bounds=([1e-3, 1e-3], [100.0, ion_max]))
    tau, ion = (float(v) for v in fit.x)
    r = resid(fit.x)
    return {"tau_s": tau, "onset_current_a": ion, "rms_residual_s": float(np.sqrt(np.mean(r * r))),
            "points": [{"current_ma": float(a * 1000), "onset_s": float(b), "fit_s": float(b + e)}
                       for a, b, e in zip(i, t, r)]}


def heatup_time_s(tau_s: float, onset_current_a: float, current_a: float, theta0: float = 0.0,
                  theta1: float = 1.0) -> float:
    """Time for the normalised thermal state θ = (T − T∞)/(As − T∞) to go from ``theta0``
    to ``theta1`` under a constant ``current_a`` (first-order heating, Eq. 5-18); inf if never."""
    r = (current_a / onset_current_a) ** 2
    if r <= theta1:
        return math.inf
    return float(tau_s * math.log((r - theta0) / (r - theta1)))


# ----------------------------------------------------------------------------- analytical model
def analytic_fopdt(material: WireMaterial, current_a: float, length_m: float = BUNDLE_LENGTH_M,
                   temp_amb_c: float = 21.0, conductance_w_k: float = 0.0) -> dict:
    """τ and Td from the heat balance (Eq. 5-16…5-19), per wire; NaN where undefined.

    * Eq. 5-18, heating delay: first-order heating of martensite from ambient to As,
      ``Td = −τ_th·ln(1 − (As − T∞)/(T_ss − T∞))``, ``τ_th = m·c_p·(T_ss − T∞)/P``
      (``h·A`` taken from Newton cooling at the steady state, Eq. 5-2);
    * Eq. 5-16, 10–90 % transformation time over the band [As, min(Af, T_ss)]:
      ``t = (m·c_p·ΔT + m·ΔH) / (I²R − h·A·(T − T∞) − k·(T − T∞))`` at the band's
      mid temperature, and Eq. 5-17, ``τ = t/(−ln 0.2)``;
    * Eq. 5-19, cooling delay: from the austenite steady state T_max to Ms.
    """
    m = material
    mass = m.mass_kg(length_m)
    area = m.surface_m2(length_m)
    cp = m.cp_martensite_j_kgk
    out = {"tau_analytic_s": math.nan, "td_analytic_s": math.nan, "td_cool_analytic_s": math.nan}
    if current_a <= 0:
        return out
    # heating delay (martensite resistance until As)
    p_m = current_a**2 * m.resistance_ohm(length_m, 0.0)
    t_ss_m = heat.steady_state_temperature_c(m, current_a, length_m, temp_amb_c, austenite_fraction=0.0)
    if t_ss_m > m.as_c:
        tau_th = mass * cp * (t_ss_m - temp_amb_c) / p_m
        out["td_analytic_s"] = float(-tau_th * math.log(1.0 - (m.as_c - temp_amb_c) / (t_ss_m - temp_amb_c)))
        # transformation time over [As, min(Af, T_ss)]
        t_ss_mix = heat.steady_state_temperature_c(m, current_a, length_m, temp_amb_c, austenite_fraction=0.5)
        top = min(m.af_c, t_ss_mix)
        if top > m.as_c:
            t_mid = 0.5 * (m.as_c + top)
            h = heat.h_experimental(t_mid - temp_amb_c, temp_amb_c, m.diameter_m, length_m,
                                    m.h_offset_w_m2k, m.h_rise_k)
            p = current_a**2 * m.resistance_ohm(length_m, 0.5)
            denom = p - h * area * (t_mid - temp_amb_c) - conductance_w_k * (t_mid - temp_amb_c)
            if denom > 0:
                t_tr = (mass * cp * (top - m.as_c) + mass * m.latent_heat_j_kg) / denom
                out["tau_analytic_s"] = float(t_tr / (-math.log(0.2)))
    # cooling delay: from the austenite steady state to Ms
    t_max = heat.steady_state_temperature_c(m, current_a, length_m, temp_amb_c, austenite_fraction=1.0)
    if t_max > m.ms_c:
        p_a = current_a**2 * m.resistance_ohm(length_m, 1.0)
        tau_c = mass * cp * (t_max - temp_amb_c) / p_a
        out["td_cool_analytic_s"] = float(tau_c * math.log((t_max - temp_amb_c) / (m.ms_c - temp_amb_c)))
    return out


# ----------------------------------------------------------------------------- gains
def _nearest_valid(rows: list[dict], r: dict) -> dict:
    valid = [v for v in rows if v["valid"]]
    if not valid:
        raise ValueError(f"no {r.get('branch', '')} operating point gave a usable local model "
                         "(no strain response above the threshold)")
    return r if r["valid"] else min(valid, key=lambda v: abs(v["current_ma"] - r["current_ma"]))


def _tuned_row(src: dict, current_ma: float, loop_delay_s: float, source: str, kp_max: float) -> dict:
    lt = tune_local(src["K"], src["tau_s"], src["td_s"], loop_delay_s)
    return {"current_ma": current_ma, "kp": min(lt.gains.kp, kp_max), "kp_capped": lt.gains.kp > kp_max,
            "ti_s": lt.gains.ti_s, "td_s": lt.gains.td_s,
            "model_K": src["K"], "model_tau_s": src["tau_s"],
            "form": lt.form, "theta_over_tau": lt.ratio, "theta_over_tau_used": lt.ratio_used,
            "in_range": lt.ratio == lt.ratio_used, "in_fit_range": lt.gains.in_range, "source": source}


def kp_limit(max_current_a: float) -> float:
    """Largest proportional gain [A per % strain]: an error of ``KP_FULL_RANGE_ERROR`` commands the
    whole current range (a near-zero local slope — a saturated branch — would otherwise turn the
    ITAE settings into a bang-bang relay)."""
    return max_current_a / (KP_FULL_RANGE_ERROR * 100.0)


def local_gain_rows(rows: list[dict], rate_hz: float = NOMINAL_RATE_HZ, max_current_a: float = 0.4) -> list[dict]:
    """ITAE settings per operating point of one branch, from its forward local models
    (:func:`.itae.tune_local`, the loop adding half a control period of zero-order hold, Kp
    limited by :func:`kp_limit`); a point without a model takes its nearest valid
    neighbour's (``source`` says which)."""
    out = []
    for r in rows:
        src = _nearest_valid(rows, r)
        out.append(_tuned_row(src, r["current_ma"], 0.5 / rate_hz,
                              "local" if src is r else f"held from {src['current_ma']} mA", kp_limit(max_current_a)))
    return out


def study_gain_rows(reaction: list[dict]) -> list[dict]:
    """The study's literal tuning: ITAE load-disturbance PID on the *cold* reaction-curve FOPTD
    models (reaction-curve gain, dead time = heat-up + transformation delay), extrapolated
    outside the rule's range; rows without a model take the nearest valid row's gains."""
    valid = [r for r in reaction if r["valid"]]
    if not valid:
        raise ValueError("no current gave a usable FOPTD model (no strain response above the threshold)")
    out = []
    for r in reaction:
        src = r if r["valid"] else min(valid, key=lambda v: abs(v["current_ma"] - r["current_ma"]))
        g = itae_disturbance_pid(src["K"], src["tau_s"], src["td_s"])
        out.append({"current_ma": r["current_ma"], "kp": g.kp, "ti_s": g.ti_s, "td_s": g.td_s, "form": "PID",
                    "model_K": src["K"], "model_tau_s": src["tau_s"],
                    "theta_over_tau": src["td_s"] / src["tau_s"], "in_range": g.in_range,
                    "source": "itae (cold)" if src is r else f"held from {src['current_ma']} mA"})
    return out


def mid_range_operating_point(table: EverettTable, heating: list[dict]) -> dict:
    """The fixed PID's tuning point: the heating-branch local model whose steady strain is
    nearest the middle of the identified stroke."""
    mid = 0.5 * (table(table.hi, table.lo) + table.offset) * 100.0
    valid = [r for r in heating if r["valid"]]
    if not valid:
        raise ValueError("no heating-branch operating point gave a usable local model")
    return min(valid, key=lambda r: abs(r["strain_pct"] - mid))


def gain_tables(model: "Identification", rate_hz: float = NOMINAL_RATE_HZ) -> dict:
    """All controllers' gains from an identified model, for a control rate ``rate_hz``."""
    heating, cooling = model.local["heating"], model.local["cooling"]
    op = mid_range_operating_point(model.table, heating)
    i_max = model.max_current_a
    return {"apid": {"heating": local_gain_rows(heating, rate_hz, i_max),
                     "cooling": local_gain_rows(cooling, rate_hz, i_max)},
            "pid": _tuned_row(op, op["current_ma"], 0.5 / rate_hz, f"local heating model at {op['current_ma']} mA",
                              kp_limit(i_max)),
            "apid-study": study_gain_rows(model.reaction_curves)}


# ----------------------------------------------------------------------------- derived quantities
def knee_current_a(table: EverettTable, fraction: float = KNEE_FRACTION) -> float:
    """Current at which the identified major heating branch reaches ``fraction`` of its maximum strain."""
    top = table(table.hi, table.lo)
    lo, hi = table.lo, table.hi
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if table(mid, table.lo) < fraction * top:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def heating_branch_slope(table: EverettTable, current_a: float, h_a: float | None = None) -> float:
    """Local gain dε/dI of the major heating branch ε(I) = offset + F(I, lo) (Eq. 4-9), central difference."""
    h = h_a if h_a is not None else table.du
    lo_i = max(table.lo, current_a - h)
    hi_i = min(table.hi, current_a + h)
    return (table(hi_i, table.lo) - table(lo_i, table.lo)) / (hi_i - lo_i)


# ----------------------------------------------------------------------------- artifact
def plant_fingerprint(config: RigConfig) -> dict:
    """The plant parameters an identification depends on (wire count, material, rig)."""
    rig = {k: v for k, v in dataclasses.asdict(config).items() if k != "material"}
    return {"wires": int(config.wires), "material": dataclasses.asdict(config.material), "rig": rig}


def _diff(a, b, path="") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        keys = sorted(set(a) | set(b))
        return [d for k in keys for d in _diff(a.get(k), b.get(k), f"{path}.{k}" if path else k)]
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        return [] if math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=1e-12) else [f"{path}: {b!r} → {a!r}"]
    return [] if a == b else [f"{path}: {b!r} → {a!r}"]


def _nan(x):
    return math.nan if x is None else float(x)


def _rows(rows) -> list[dict]:
    keep = ("valid", "valid_reverse", "current_ma", "branch", "form", "source", "in_range", "in_fit_range",
            "kp_capped")
    return [{k: (_nan(v) if k not in keep else v) for k, v in row.items()} for row in rows]


@dataclass
class Identification:
    """An identified controller model: Everett table (A → strain), local and cold dynamic
    models, heat-up fit, gains, provenance."""

    table: EverettTable
    reaction_curves: list[dict]
    local: dict
    heatup: dict
    gains: dict
    plant: dict
    fod: dict = field(default_factory=dict)
    protocol: dict = field(default_factory=dict)
    version: int = ARTIFACT_VERSION
    created: str = ""

    # -- use -----------------------------------------------------------------
    @property
    def levels(self) -> int:
        return self.table.levels

    @property
    def max_current_a(self) -> float:
        return float(self.table.hi)

    @property
    def max_strain(self) -> float:
        """Strain of the identified major heating branch at the top of the grid (fraction)."""
        return float(self.table(self.table.hi, self.table.lo) + self.table.offset)

    @property
    def onset_current_a(self) -> float:
        return float(self.heatup["onset_current_a"])

    @property
    def thermal_tau_s(self) -> float:
        return float(self.heatup["tau_s"])

    @property
    def preheat_current_a(self) -> float:
        return float(self.heatup["preheat_current_a"])

    @property
    def knee_current_a(self) -> float:
        return float(self.heatup["knee_current_a"])

    def preisach(self, batch: int = 1) -> Preisach:
        return Preisach(self.table, batch=batch)

    @property
    def material(self) -> WireMaterial:
        """The wire it was identified on, parsed from the artifact's plant parameters."""
        try:
            return WireMaterial(**self.plant["material"])
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"controller model artifact: 'plant.material' is not a wire material ({exc})") from None

    def check_plant(self, plant: dict, *, stacklevel: int = 2) -> list[str]:
        """Warn (PlantMismatchWarning) if ``plant`` differs from the identified one; return the diffs."""
        diffs = _diff(plant, self.plant)
        if diffs:
            warnings.warn("controller model was identified on a different plant — re-identify "
                          "(`sma-finger identify`) before trusting it; differences (identified → now): "
                          + "; ".join(diffs[:8]) + (" …" if len(diffs) > 8 else ""),
                          PlantMismatchWarning, stacklevel=stacklevel + 1)
        return diffs

    # -- (de)serialisation ---------------------------------------------------
    def to_dict(self) -> dict:
        t = self.table
        return jsonable({
            "format": "sma_mujoco.controller_model", "version": self.version, "created": self.created,
            "units": UNITS, "plant": self.plant, "protocol": self.protocol,
            "levels": t.levels,
            "everett": {"input": "bundle current [A]", "output": "steady-state strain [fraction]",
                        "lo_a": t.lo, "du_a": t.du, "offset": t.offset, "values": np.round(t.values, 12)},
            "fod": self.fod, "local_models": self.local, "heatup": self.heatup,
            "reaction_curves": self.reaction_curves, "gains": self.gains})

    @classmethod
    def from_dict(cls, d: dict, *, source: str = "<dict>") -> "Identification":
        if d.get("format") != "sma_mujoco.controller_model":
            raise ValueError(f"{source}: not a controller model artifact")
        version = int(d.get("version", 0))
        if version > ARTIFACT_VERSION:
            raise ValueError(f"{source}: artifact version {version} is newer than supported ({ARTIFACT_VERSION})")
        if version < ARTIFACT_VERSION:
            raise ValueError(f"{source}: artifact version {version} is older than {ARTIFACT_VERSION} (it has no "
                             "warm local models); re-identify with `sma-finger identify`")
        for key in ("everett", "local_models", "heatup", "reaction_curves", "gains", "plant"):
            if key not in d:
                raise ValueError(f"{source}: controller model artifact has no {key!r} section")
        e = d["everett"]
        table = EverettTable(values=np.array(e["values"], dtype=float), lo=float(e["lo_a"]),
                             du=float(e["du_a"]), offset=float(e["offset"]))
        local = {k: (_rows(v) if isinstance(v, list) else v) for k, v in d["local_models"].items()}
        heatup = {k: (v if k == "points" else _nan(v)) for k, v in d["heatup"].items()}
        gains = {"apid": {b: _rows(v) for b, v in d["gains"]["apid"].items()},
                 "pid": _rows([d["gains"]["pid"]])[0], "apid-study": _rows(d["gains"]["apid-study"])}
        return cls(table=table, reaction_curves=_rows(d["reaction_curves"]), local=local, heatup=heatup,
                   gains=gains, plant=d["plant"], fod=d.get("fod", {}), protocol=d.get("protocol", {}),
                   version=version, created=d.get("created", ""))

    def save(self, path: "str | Path") -> Path:
        return write_json_atomic(path, self.to_dict())


def default_identification_path() -> Path:
    return Path(__file__).resolve().parent.parent / "data" / "controller_8x150um.json"


def load_identification(path: "str | Path | None" = None, plant: "dict | Testbed | None" = None) -> Identification:
    """Load an artifact (default: the shipped 8 × 150 µm model); warn if ``plant`` differs."""
    p = Path(path) if path is not None else default_identification_path()
    try:
        with open(p) as fh:
            data = json.load(fh)
    except FileNotFoundError:
        raise FileNotFoundError(f"no controller model artifact at {p}") from None
    except IsADirectoryError:
        raise ValueError(f"{p}: is a directory, not a controller model artifact") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{p}: not valid JSON ({exc}); not a controller model artifact") from None
    if not isinstance(data, dict):
        raise ValueError(f"{p}: not a controller model artifact (a JSON {type(data).__name__})")
    _check_artifact_keys(data, p)
    try:
        model = Identification.from_dict(data, source=str(p))
    except (KeyError, TypeError, ValueError) as exc:
        if isinstance(exc, ValueError) and str(p) in str(exc):
            raise
        raise ValueError(f"{p}: damaged controller model artifact ({type(exc).__name__}: {exc})") from None
    if plant is not None:
        fp = plant_fingerprint(plant.config) if isinstance(plant, Testbed) else plant
        model.check_plant(fp, stacklevel=2)
    return model


def _check_artifact_keys(d: dict, path: Path) -> None:
    """The keys the controllers read, each named with the file when missing or empty."""
    if d.get("format") != "sma_mujoco.controller_model" or d.get("version") != ARTIFACT_VERSION:
        return  # from_dict says "not a controller model artifact" / which version is wrong
    for key in ("everett", "local_models", "heatup", "reaction_curves", "gains", "plant"):
        if key not in d:
            raise ValueError(f"{path}: controller model artifact without the key '{key}'")
    e = d["everett"]
    missing = [k for k in ("values", "lo_a", "du_a", "offset") if not isinstance(e, dict) or k not in e]
    if missing:
        raise ValueError(f"{path}: 'everett' lacks {missing}")
    h = d["heatup"]
    missing = [k for k in ("tau_s", "onset_current_a", "preheat_current_a", "knee_current_a")
               if not isinstance(h, dict) or k not in h]
    if missing:
        raise ValueError(f"{path}: 'heatup' lacks {missing}")
    g = d["gains"]
    tables = {f"gains.apid.{br}": (g.get("apid") or {}).get(br) if isinstance(g, dict) else None
              for br in ("heating", "cooling")}
    tables["gains.apid-study"] = g.get("apid-study") if isinstance(g, dict) else None
    for name, rows in tables.items():
        if not isinstance(rows, list) or len(rows) < 2:
            raise ValueError(f"{path}: '{name}' needs at least 2 rows (a gain schedule over current), "
                             f"got {len(rows) if isinstance(rows, list) else rows!r}")
        for k, row in enumerate(rows):
            lacks = [c for c in ("current_ma", "kp", "ti_s", "td_s") if not isinstance(row, dict) or c not in row]
            if lacks:
                raise ValueError(f"{path}: '{name}[{k}]' lacks {lacks}")
    pid = g.get("pid") if isinstance(g, dict) else None
    lacks = [c for c in ("kp", "ti_s", "td_s") if not isinstance(pid, dict) or c not in pid]
    if lacks:
        raise ValueError(f"{path}: 'gains.pid' lacks {lacks}")
    # the values the controller reads: a number of the right sign (a negative time constant
    # would make the preheat and the gains meaningless, silently)
    _check_numbers(path, "heatup", h, {"tau_s": "positive", "onset_current_a": "non-negative",
                                       "preheat_current_a": "non-negative", "knee_current_a": "non-negative"})
    row_signs = {"current_ma": "non-negative", "kp": "non-negative", "ti_s": "positive", "td_s": "non-negative",
                 "model_tau_s": "non-negative"}
    for name, rows in tables.items():
        for k, row in enumerate(rows):
            _check_numbers(path, f"{name}[{k}]", row, row_signs)
    _check_numbers(path, "gains.pid", pid, {"kp": "non-negative", "ti_s": "positive", "td_s": "non-negative"})


def _check_numbers(path: Path, where: str, table: dict, signs: dict) -> None:
    for key, sign in signs.items():
        if key not in table:
            continue
        v = table[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                or v < 0 or (sign == "positive" and v == 0):
            raise ValueError(f"{path}: '{where}.{key}' must be a {sign} finite number, got {v!r}")


# ----------------------------------------------------------------------------- the whole identification
def reaction_rows(table: EverettTable, curves: dict[float, tuple[np.ndarray, np.ndarray]],
                  material: WireMaterial | None = None, rig: RigConfig | None = None) -> list[dict]:
    """The cold reaction-curve table: two-point FOPTD, onset time, analytical τ/Td (Eq. 5-16…5-19)."""
    rows = []
    for current_a, (t, y) in sorted(curves.items()):
        fit = fit_fopdt_two_point(t, y, current_a)
        row = {"current_ma": int(round(current_a * 1000)), "K": fit["K_step"] * 100.0,
               "K_preisach": (table(current_a, table.lo) + table.offset) / current_a * 100.0,
               "K_slope": heating_branch_slope(table, current_a) * 100.0,
               "tau_s": fit["tau_s"], "td_s": fit["td_s"], "onset_s": onset_time_s(t, y),
               "final_strain_pct": float(np.mean(y[-int(SAMPLE_HZ):]) * 100.0)}
        if material is not None:
            row.update(analytic_fopdt(material, current_a, rig.bundle_length_m if rig else BUNDLE_LENGTH_M,
                                      rig.temp_amb_c if rig else 21.0, rig.conductance_w_k if rig else 0.0))
        row["valid"] = bool(fit["valid"] and row["K"] > 0)
        rows.append(row)
    return rows


def heatup_summary(reaction: list[dict], table: EverettTable) -> dict:
    """Heat-up fit (Eq. 5-18) from the reaction curves' onsets, with the preheat and knee currents."""
    fit = fit_heatup([r["current_ma"] / 1000.0 for r in reaction], [r["onset_s"] for r in reaction])
    ion = fit["onset_current_a"]
    return {**fit, "preheat_fraction": PREHEAT_FRACTION, "preheat_current_a": ion * math.sqrt(PREHEAT_FRACTION),
            "knee_fraction": KNEE_FRACTION, "knee_current_a": knee_current_a(table),
            "onset_strain": ONSET_STRAIN}


def build_model(grid_a: np.ndarray, y_alpha: np.ndarray, y_alpha_beta: np.ndarray,
                curves: dict[float, tuple[np.ndarray, np.ndarray]], local: dict, plant: dict,
                material: WireMaterial | None = None, rig: RigConfig | None = None,
                protocol: dict | None = None) -> Identification:
    """Assemble the artifact from the FOD data, the local step tests and the reaction curves
    (no plant access)."""
    table = EverettTable.from_fod(grid_a, y_alpha, y_alpha_beta)
    reaction = reaction_rows(table, curves, material, rig)
    model = Identification(table=table, reaction_curves=reaction, local=local,
                            heatup=heatup_summary(reaction, table), gains={}, plant=plant,
                            fod={"grid_ma": grid_a * 1000.0, "y_alpha_pct": y_alpha * 100.0,
                                 "y_alpha_beta_pct": y_alpha_beta * 100.0},
                            protocol=protocol or {},
                            created=_dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"))
    model.gains = gain_tables(model)
    return model


def identify(levels: int = DEFAULT_LEVELS, wires: int | None = None, material: WireMaterial | None = None,
             step_currents_ma: Sequence[float] = DEFAULT_STEP_CURRENTS_MA, *, testbed: Testbed | None = None,
             step_duration_s: float = 30.0, local_heating_ma: Sequence[float] = LOCAL_HEATING_MA,
             local_cooling_ma: Sequence[float] = LOCAL_COOLING_MA,
             progress: Callable[[str], None] | None = None, **fod_kwargs) -> Identification:
    """Run the whole identification on the test bed (FOD, local step tests, reaction curves).

    The plant is ``testbed``, or a default rig with ``wires`` (default 8) wires of ``material``
    (default the 150 µm preset); with a ``testbed`` the wire count and the material are its own,
    and a ``wires`` or ``material`` that differs from them is an error."""
    if testbed is None:
        tb = Testbed(wires=8 if wires is None else wires, material=material or DEFAULT_MATERIAL)
    else:
        tb = testbed
        if wires is not None and wires != tb.config.wires:
            raise ValueError(f"identify: wires={wires} but the test bed has {tb.config.wires} wires")
        if material is not None and material != tb.material:
            raise ValueError(f"identify: material {material.key} but the test bed's wire is {tb.material.key}")
    plant = TestbedPlant(tb)
    i_max = tb.material.max_current_a
    grid = fod_grid_a(levels, i_max)
    y_a, y_ab = run_fod(plant, grid, progress=progress, **fod_kwargs)
    scale = i_max / 0.4  # the operating-point grids are written for a 400 mA wire
    local = {"step_ma": LOCAL_STEP_MA * scale,
             "heating": run_local_steps(plant, "heating", [m * scale for m in local_heating_ma],
                                        step_ma=LOCAL_STEP_MA * scale, max_current_a=i_max, progress=progress),
             "cooling": run_local_steps(plant, "cooling", [m * scale for m in local_cooling_ma],
                                        step_ma=LOCAL_STEP_MA * scale, max_current_a=i_max, progress=progress)}
    curves = {}
    for ma in step_currents_ma:
        curves[ma * scale / 1000.0] = reaction_curve(plant, ma * scale / 1000.0, step_duration_s)
        if progress:
            progress(f"reaction curve {ma * scale:.0f} mA: final strain {curves[ma * scale / 1000.0][1][-1] * 100:.3f} %")
    protocol = {"fod": {"levels": levels, "grid_max_ma": i_max * 1000.0, **fod_kwargs},
                "local_steps": {"heating_ma": [m * scale for m in local_heating_ma],
                                "cooling_ma": [m * scale for m in local_cooling_ma],
                                "step_ma": LOCAL_STEP_MA * scale, "record_s": LOCAL_RECORD_S,
                                "fit": "Smith two-point on the deviation from a warm steady state"},
                "reaction_curves": {"currents_ma": [m * scale for m in step_currents_ma],
                                    "duration_s": step_duration_s, "fit": "Smith two-point (t28.3, t63.2)",
                                    "onset_strain": ONSET_STRAIN},
                "tuning": "ITAE load disturbance, Lopez et al. 1967 (local: tune_local; study: cold PID)",
                "nominal_rate_hz": NOMINAL_RATE_HZ}
    return build_model(grid, y_a, y_ab, curves, local, plant_fingerprint(tb.config),
                       material=tb.material, rig=tb.config, protocol=protocol)
