"""Readouts of the SMA bundles of a model, current checks, and the full state (docs/model.md §5.7).

:class:`BundleReadout` gives vectorised views of all bundles' temperature, phase,
stress, strain, force, current and power (no per-step allocation);
:class:`CurrentCheck` / :func:`set_currents` validate requested currents before they
reach ``mjData.ctrl``; :func:`check_clamps` reports what the callback clamped.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import mujoco
import numpy as np
from numba import njit

from sma_mujoco.bundle.mjcf import sma_actuator_ids
from sma_mujoco.bundle.params import Param, Slot


@dataclass(frozen=True)
class BundleInfo:
    id: int
    name: str
    wires: int
    diameter_m: float
    rest_length_m: float
    max_current_a: float
    act_adr: int


def bundles(model: mujoco.MjModel) -> list[BundleInfo]:
    out = []
    for i in sma_actuator_ids(model):
        u = model.actuator_user[i]
        out.append(BundleInfo(int(i), model.actuator(i).name, int(u[Param.WIRES]), float(u[Param.DIAMETER]),
                              float(u[Param.REST_LENGTH]), float(u[Param.I_MAX]), int(model.actuator_actadr[i])))
    return out


class BundleReadout:
    """Vectorised readouts of all SMA bundles of a model (no per-step allocation)."""

    def __init__(self, model: mujoco.MjModel):
        self.model = model
        self.info = bundles(model)
        if not self.info:
            raise ValueError("model has no SMA bundle actuators")
        self.ids = np.array([b.id for b in self.info])
        self.adr = np.array([b.act_adr for b in self.info])
        u = model.actuator_user[self.ids]
        self.wires = u[:, Param.WIRES]
        self.area = 0.25 * np.pi * u[:, Param.DIAMETER] ** 2
        self.rest_length = u[:, Param.REST_LENGTH]
        self.sign = u[:, Param.LENGTH_SIGN]
        self.length0 = u[:, Param.LENGTH0]
        self.i_max = u[:, Param.I_MAX]
        self.names = [b.name for b in self.info]

    @property
    def t_amb(self) -> np.ndarray:
        return self.model.actuator_user[self.ids, Param.T_AMB]

    def temperature_c(self, data) -> np.ndarray:
        return self.t_amb + data.act[self.adr + Slot.DTEMP]

    def austenite_fraction(self, data) -> np.ndarray:
        return data.act[self.adr + Slot.XI]

    def stress_mpa(self, data) -> np.ndarray:
        return data.act[self.adr + Slot.STRESS]

    def strain(self, data) -> np.ndarray:
        """Contraction strain (fraction of the bundle length) from the qpos0 position."""
        return -self.sign * (data.actuator_length[self.ids] - self.length0) / self.rest_length

    def force_n(self, data) -> np.ndarray:
        """Bundle tension [N] (positive)."""
        return -self.sign * data.actuator_force[self.ids]

    def current_a(self, data) -> np.ndarray:
        c = data.ctrl[self.ids]
        return np.clip(np.nan_to_num(c, nan=0.0, posinf=0.0, neginf=0.0), 0.0, self.i_max)

    def resistance_at(self, austenite_fraction) -> np.ndarray:
        """Bundle resistance [Ω] at the austenite fraction(s) ``austenite_fraction`` (``(..., B)``):
        the wires in series, R = N·ρ(ξ)·L/A with ρ(ξ) = ρ_M + ξ·(ρ_A − ρ_M) (docs/model.md §1.3)."""
        u = self.model.actuator_user[self.ids]
        rho = u[:, Param.RHO_M] + austenite_fraction * (u[:, Param.RHO_A] - u[:, Param.RHO_M])
        return self.wires * rho * self.rest_length / self.area

    def power_at(self, current_a, austenite_fraction) -> np.ndarray:
        """Electrical power [W] of each bundle carrying ``current_a`` at ``austenite_fraction``: I²·R(ξ),
        the Joule term of Eq. 5-1.  The one place electrical power is computed: for a state
        (:meth:`power_w`), for the simulation loop's trace (``sma_mujoco.sim``, once per run over its
        arrays) and for the grip task's energy reward.  Broadcasts over leading axes."""
        return current_a ** 2 * self.resistance_at(austenite_fraction)

    def resistance_ohm(self, data) -> np.ndarray:
        """Bundle resistance (wires in series), from the phase-dependent resistivity."""
        return self.resistance_at(self.austenite_fraction(data))

    def power_w(self, data) -> np.ndarray:
        """Electrical power of each bundle, I²·R_bundle (:meth:`power_at` of the applied current)."""
        return self.power_at(self.current_a(data), self.austenite_fraction(data))

    def voltage_v(self, data) -> np.ndarray:
        return self.current_a(data) * self.resistance_ohm(data)

    def clamp_counts(self, data) -> np.ndarray:
        return np.rint(data.act[self.adr + Slot.CLAMPS]).astype(int)

    def invalid_counts(self, data) -> np.ndarray:
        return np.rint(data.act[self.adr + Slot.INVALID]).astype(int)

    def memory(self, data, k: int = 0) -> np.ndarray:
        """Stored Preisach extrema of bundle ``k`` (effective temperature, °C)."""
        a = self.adr[k]
        n = int(round(data.act[a + Slot.NMEM]))
        return data.act[a + Slot.MEM:a + Slot.MEM + max(n, 0)].copy()


class CurrentLimitWarning(UserWarning):
    """A requested bundle current was outside [0, I_max] and was clamped."""


@njit(cache=True)
def first_non_finite(values) -> int:
    """Index of the first NaN/inf in ``values`` (1-D), or −1: a compiled check, no temporaries."""
    for k in range(values.shape[0]):
        if not np.isfinite(values[k]):
            return k
    return -1


@njit(cache=True)
def _current_fault(currents, i_max) -> int:
    """−1 if every current is finite and in [0, I_max]; k for the first non-finite one;
    B + k for the first one outside [0, I_max] (all finite)."""
    n = currents.shape[0]
    out = -1
    for k in range(n):
        c = currents[k]
        if not np.isfinite(c):
            return k
        if out < 0 and (c < 0.0 or c > i_max[k]):
            out = n + k
    return out


class CurrentCheck:
    """Validation of requested bundle currents [A] before they are written to ``mjData.ctrl``.

    ``check(currents)`` raises ``ValueError`` naming the bundle for a NaN/inf; a value
    outside [0, I_max] is passed on as requested (the callback clamps and counts it,
    :func:`check_clamps` reports the counts) and a :class:`CurrentLimitWarning` is issued,
    once per check object unless ``warn_every``.  One compiled call when all is well
    (the simulation loop runs it at every control step).  Returns ``currents``.
    """

    def __init__(self, readout: BundleReadout, *, warn_every: bool = False):
        self.readout = readout
        self.warn_every = warn_every
        self._warned = False

    def __call__(self, currents: np.ndarray) -> np.ndarray:
        r = self.readout
        fault = _current_fault(currents, r.i_max)
        if fault < 0:
            return currents
        n = currents.shape[0]
        if fault < n:
            raise ValueError(f"current for bundle {r.names[fault]!r} is {currents[fault]} "
                             "(must be a finite number of A)")
        if self.warn_every or not self._warned:
            k = fault - n
            self._warned = True
            warnings.warn(f"bundle {r.names[k]!r}: requested {currents[k]:.4g} A is outside "
                          f"[0, {r.i_max[k]:.4g}] A; clamped", CurrentLimitWarning, stacklevel=3)
        return currents


def set_currents(readout: BundleReadout, data, currents) -> np.ndarray:
    """Validate (:class:`CurrentCheck`) and write bundle currents [A] into ``data.ctrl``.

    NaN/inf raises ``ValueError`` naming the bundle; values outside [0, I_max]
    are written as requested (the callback clamps and counts them) and a
    :class:`CurrentLimitWarning` is issued.  Returns the currents applied.
    """
    currents = np.asarray(currents, dtype=float).reshape(-1)
    if currents.size != len(readout.ids):
        raise ValueError(f"expected {len(readout.ids)} currents ({readout.names}), got {currents.size}")
    CurrentCheck(readout, warn_every=True)(currents)
    data.ctrl[readout.ids] = currents
    return np.clip(currents, 0.0, readout.i_max)


def check_clamps(readout: BundleReadout, data, _seen: dict | None = None) -> np.ndarray:
    """Warn (once per bundle) if the callback clamped any current; return the counters."""
    counts = readout.clamp_counts(data)
    invalid = readout.invalid_counts(data)
    for k, name in enumerate(readout.names):
        if counts[k] > 0:
            warnings.warn(f"bundle {name!r}: {counts[k]} step(s) requested a current outside "
                          f"[0, {readout.i_max[k]:.4g}] A and were clamped", CurrentLimitWarning, stacklevel=2)
        if invalid[k] > 0:
            warnings.warn(f"bundle {name!r}: {invalid[k]} step(s) had a NaN/inf current (applied 0 A)",
                          CurrentLimitWarning, stacklevel=2)
    return counts


# ----------------------------------------------------------------------------- state
def get_state(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """Full physics state (qpos, qvel, act incl. the SMA memory, time, ...)."""
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, state, spec)
    return state


def set_state(model: mujoco.MjModel, data: mujoco.MjData, state: np.ndarray) -> None:
    mujoco.mj_setState(model, data, np.asarray(state, dtype=float), mujoco.mjtState.mjSTATE_FULLPHYSICS)
