"""The controller's gain schedules, tabulated for its compiled kernel (``docs/model.md`` §8).

The identified settings (:mod:`.identify.fit`: ITAE gains at warm operating points, one row per
feedforward current and branch) are interpolated by PCHIP onto a 1 mA grid per bundle, branch
and quantity (Kp, Ti, Td and the local model's τ and K), so that the kernel schedules a gain by
one table lookup.
"""
from __future__ import annotations

import numpy as np
from scipy.interpolate import PchipInterpolator

from sma_mujoco.control.identify.artifact import Gains

GAIN_TAB_STEP_A = 1e-3       # 1 mA tabulation of the gain splines
QUANTITIES = 5               # Kp, Ti, Td, the local τ, the local K


def branch_rows(gains: Gains, kind: str) -> tuple:
    """The scheduled rows of a controller ``kind``: (heating, cooling) — the study's a-PID has one."""
    return (gains.apid.heating, gains.apid.cooling) if kind == "apid" else (gains.apid_study,) * 2


def tabulate_branch(rows, kp_max: float) -> tuple[float, list[np.ndarray]]:
    """One branch's rows → (its lowest current [A], the five quantities on the 1 mA grid).

    Kp in A per unit strain is capped at ``kp_max``; K in strain per A."""
    ia = np.array([x.current_ma for x in rows], float) / 1000.0
    kp = np.minimum(np.array([x.kp for x in rows], float) * 100.0, kp_max)
    ti = np.array([x.ti_s for x in rows], float)
    td = np.array([x.td_s for x in rows], float)
    tau = np.array([x.model_tau_s or 0.0 for x in rows], float)
    kk = np.array([x.model_K or 0.0 for x in rows], float) / 100.0  # %/A → strain per A
    grid = np.linspace(ia[0], ia[-1], int(round((ia[-1] - ia[0]) / GAIN_TAB_STEP_A)) + 1)
    return float(ia[0]), [np.ascontiguousarray(PchipInterpolator(ia, v, extrapolate=False)(grid))
                          for v in (kp, ti, td, tau, kk)]


def pack(tabs: list[list[list[np.ndarray]]]) -> tuple[np.ndarray, np.ndarray]:
    """Per-bundle branch tables → the kernel's ``(B, 2, 5, n)`` table (zero-padded) and ``(B, 2)`` lengths."""
    length = np.array([[t[0].size for t in bt] for bt in tabs], dtype=np.int64)
    table = np.zeros((len(tabs), 2, QUANTITIES, int(length.max())))
    for b, bt in enumerate(tabs):
        for br, t in enumerate(bt):
            for j in range(QUANTITIES):
                table[b, br, j, : t[j].size] = t[j]
    return table, length
