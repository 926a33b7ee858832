"""Metrics of recorded traces: the grip cycle's (docs/model.md §10.5) and the level crossing every
step-response measure is read with (:func:`crossing_time`).

All functions take plain arrays sampled on a common time base ``t`` [s];
angles in degrees, strains in % of the bundle length.
"""
from __future__ import annotations

import math

import numpy as np


def crossing_time(t: np.ndarray, y: np.ndarray, level: float, rising: bool = True, start: int = 0) -> float:
    """First time (linear interpolation) after index ``start`` at which y crosses ``level``."""
    y = np.asarray(y)
    idx = np.nonzero(y[start:] >= level)[0] if rising else np.nonzero(y[start:] <= level)[0]
    if idx.size == 0:
        return math.nan
    k = start + int(idx[0])
    if k == 0:
        return float(t[0])
    y0, y1 = y[k - 1], y[k]
    frac = 0.0 if y1 == y0 else (level - y0) / (y1 - y0)
    return float(t[k - 1] + frac * (t[k] - t[k - 1]))


def formation_time_s(t, q_deg, target_deg, t_start: float, t_end: float, tol_deg: float = 2.0) -> float:
    """Time from ``t_start`` until every joint is within ``tol_deg`` of the posture
    and stays there until ``t_end`` (the start of the release); NaN if never."""
    t = np.asarray(t)
    q = np.asarray(q_deg)
    window = (t >= t_start) & (t <= t_end)
    idx = np.nonzero(window)[0]
    if idx.size == 0:
        return float("nan")
    ok = np.all(np.abs(q[idx] - np.asarray(target_deg)) <= tol_deg, axis=1)
    if not ok[-1]:
        return float("nan")
    bad = np.nonzero(~ok)[0]
    first_good = 0 if bad.size == 0 else bad[-1] + 1
    return float(t[idx[first_good]] - t_start)


def tracking_delay_s(t, q_des_deg, q_deg, t_start: float, t_end: float, max_lag_s: float = 3.0) -> float:
    """Lag that best aligns actual with desired angles during forming:
    argmin over lag ≥ 0 of Σ_j Σ_t (q_j(t + lag) − q_des,j(t))², t in [t_start, t_end]."""
    t = np.asarray(t)
    dt = float(np.median(np.diff(t)))
    q_des = np.asarray(q_des_deg)
    q = np.asarray(q_deg)
    i0 = int(np.searchsorted(t, t_start))
    i1 = int(np.searchsorted(t, t_end))
    if i1 <= i0 + 1:
        return float("nan")
    best, best_lag = np.inf, 0
    for lag in range(0, int(max_lag_s / dt) + 1):
        if i1 + lag > len(t):
            break
        err = np.sum((q[i0 + lag:i1 + lag] - q_des[i0:i1]) ** 2)
        if err < best:
            best, best_lag = err, lag
    return best_lag * dt


def rmse(a, b, axis=0) -> np.ndarray:
    return np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2, axis=axis))


def window_rmse(t, a, b, t_start: float, t_end: float) -> np.ndarray:
    """Per-column RMSE of ``a − b`` over the samples with ``t_start ≤ t < t_end`` (NaN if none)."""
    t = np.asarray(t)
    m = (t >= t_start) & (t < t_end)
    if not np.any(m):
        return np.full(np.asarray(a).shape[1], np.nan)
    return rmse(np.asarray(a)[m], np.asarray(b)[m])


def release_lag_s(t, q_deg, t_end: float, tol_deg: float = 2.0) -> float:
    """Time from ``t_end`` (the end of the reference release) until every joint is within
    ``tol_deg`` of open (0°); NaN if that never happens in the recorded samples."""
    t = np.asarray(t)
    after = np.nonzero(t >= t_end - 1e-9)[0]
    if after.size == 0:
        return float("nan")
    ok = np.all(np.abs(np.asarray(q_deg)[after]) <= tol_deg, axis=1)
    if not np.any(ok):
        return float("nan")
    return float(max(0.0, t[after[np.argmax(ok)]] - t_end))


def overshoot_deg(q_deg, q_start_deg, target_deg) -> float:
    """Largest excursion beyond the posture, in the direction of motion, over all joints."""
    q = np.asarray(q_deg)
    direction = np.sign(np.asarray(target_deg) - np.asarray(q_start_deg))
    beyond = (q - np.asarray(target_deg)) * direction
    return float(max(0.0, np.max(beyond)))


def energy_j(t, power_w) -> float:
    """∫ P dt (trapezoidal) of the total electrical power."""
    return float(np.trapezoid(np.asarray(power_w), np.asarray(t)))
