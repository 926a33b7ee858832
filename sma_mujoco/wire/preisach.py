"""The Preisach hysteresis operator (docs/model.md §3), one implementation for plant and controller.

Numerical form (§2.8.5 of the study): the model is stored as its **Everett function**
``F(α, β)`` on a uniform grid (Eq. 2-8; the table, its interpolation and how it is made:
:mod:`sma_mujoco.wire.everett`, re-exported here).

Memory (Eq. 2-15/2-16).  The state is the alternating sequence of dominant
extrema ``s = [s0 = lo, M1, m1, M2, m2, …, u]`` whose last entry is the current
input.  The output is the sum of Everett differences over that sequence::

    y = offset + Σ_j term_j,   term_j = +F(s_j, s_{j−1}) if j odd (s_j a maximum)
                                        −F(s_{j−1}, s_j) if j even (s_j a minimum)

A new input beyond a stored extremum of its own direction erases it together
with the extremum before it (**wiping-out**).  Alongside ``s`` the state keeps
the running sums ``cum_k = Σ_{j≤k} term_j``, so evaluating the output after a
trial input costs O(1) Everett look-ups plus the wiping scan.

**Inverse** (Eq. 4-3…4-8): for a desired output y_d, the input is found on the
branch the history selects — a decreasing y_d moves β along the line of the
last α (Eq. 4-4), an increasing y_d moves α along the diagonal (Eq. 4-6), and
the history contribution is the running sum below the wiped part (Eq. 4-7/4-8).
Because the trial output is monotone in the input for a fixed memory (and
piecewise linear: bilinear or triangular Everett cells), that is solved as a 1-D root of
``trial_output``: Newton steps on its exact slope (``trial_output_slope``) inside a
bracket that shrinks with every step, bisecting where a step would leave it (a
kink or a flat piece); :func:`inverse`.

The same kernels serve the plant (input = effective temperature ``T − (σ−σ_ref)/C``
in °C, output = austenite fraction; table built from a density, ``plant_everett``)
and the controller (input = bundle current, output = steady-state strain; table
identified from first-order-descending curves, ``EverettTable.from_fod``).
All kernels are numba ``njit`` so the MuJoCo actuator callback can call them.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from sma_mujoco.wire.everett import EverettTable, everett, everett_grad, plant_everett

__all__ = ["REVERSAL_EPS", "STACK_SIZE", "EverettTable", "Preisach", "commit", "everett", "everett_grad", "inverse",
           "locate", "plant_everett", "trial_output", "trial_output_slope"]

#: Maximum number of stored extrema (including the base and the current input).
STACK_SIZE = 16
#: Reversals smaller than this (in input units × span) are treated as noise.
REVERSAL_EPS = 1e-9


# ----------------------------------------------------------------------------- memory kernels
@njit(cache=True, inline="always")
def _term(table, lo, du, k, prev, u):
    """Contribution of the k-th extremum ``u`` that follows ``prev``."""
    if k % 2 == 1:
        return everett(table, lo, du, u, prev)
    return -everett(table, lo, du, prev, u)


@njit(cache=True, inline="always")
def locate(s, n, u, eps):
    """Where a trial input ``u`` lands in the memory ``s[:n]``.

    Returns ``k``: the state after the input is ``s[:k] + [u]``; ``k == 0`` means
    the input fell to the base (state ``[lo]``), ``k == -1`` means no change
    (a reversal smaller than ``eps``).
    """
    if n <= 1:
        if u > s[0]:
            return 1
        return 0
    top = s[n - 1]
    up = (n - 1) % 2 == 1
    if up:
        if u >= top:
            k = n - 1
        elif u < top - eps:
            k = n
        else:
            return -1
    else:
        if u <= top:
            k = n - 1
        elif u > top + eps:
            k = n
        else:
            return -1
    # wiping-out: erase stored extrema of the same direction that u exceeds
    while k >= 2:
        ref = s[k - 2]
        if k % 2 == 1:  # u is a maximum candidate
            if u >= ref:
                k -= 2
            else:
                break
        else:  # u is a minimum candidate
            if u <= ref:
                if k - 2 == 0:
                    return 0
                k -= 2
            else:
                break
    return k


@njit(cache=True, inline="always")
def trial_output(table, lo, du, s, cum, n, u, eps):
    """Output the operator would give for input ``u`` (memory unchanged)."""
    return trial_output_slope(table, lo, du, s, cum, n, u, eps)[0]


# a call, not inlined into each caller: numba inlines at its IR level, so every caller (the SMA step, the
# inverse, commit) would compile the branch search and the Everett lookups again — a cold rollout compiles
# in ≈ 25 s instead of ≈ 55 s, for ≈ 0.3 µs more per Preisach inverse and no change in the closed loop
@njit(cache=True)
def trial_output_slope(table, lo, du, s, cum, n, u, eps):
    """``(y, dy/du)``: trial output and its slope along the branch the memory selects.

    The output is piecewise linear in the input within a grid cell (bilinear
    Everett function), so Newton's method on it converges in a step or two.
    Outside the grid the slope is 0 (saturation)."""
    hi = lo + du * (table.shape[0] - 1)
    inside = lo < u < hi
    if u < lo:
        u = lo
    elif u > hi:
        u = hi
    k = locate(s, n, u, eps)
    if k == -1:
        return cum[n - 1], 0.0
    if k == 0:
        return 0.0, 0.0
    prev = s[k - 1]
    if k % 2 == 1:
        f, da, db = everett_grad(table, lo, du, u, prev)
        return cum[k - 1] + f, da if inside else 0.0
    f, da, db = everett_grad(table, lo, du, prev, u)
    return cum[k - 1] - f, -db if inside else 0.0


@njit(cache=True)
def commit(table, lo, du, s, cum, n, u, eps, s_out, cum_out):
    """Apply input ``u``: write the new memory into ``s_out``/``cum_out``; return its length.

    ``s_out``/``cum_out`` may alias ``s``/``cum``.  When the memory is full, the
    innermost stored loop (the two most recent committed extrema) is merged away.
    """
    hi = lo + du * (table.shape[0] - 1)
    if u < lo:
        u = lo
    elif u > hi:
        u = hi
    cap = s_out.shape[0]
    k = locate(s, n, u, eps)
    if k == -1:
        for i in range(n):
            s_out[i] = s[i]
            cum_out[i] = cum[i]
        return n
    if k == 0:
        s_out[0] = s[0]
        cum_out[0] = 0.0
        return 1
    for i in range(k):
        s_out[i] = s[i]
        cum_out[i] = cum[i]
    if k >= cap:
        # overflow: drop the innermost stored pair s[k-2], s[k-1] (k stays odd/even parity)
        k -= 2
    s_out[k] = u
    cum_out[k] = cum_out[k - 1] + _term(table, lo, du, k, s_out[k - 1], u)
    return k + 1


@njit(cache=True)
def inverse(table, lo, du, s, cum, n, y_target, eps):
    """Input that brings the output to ``y_target`` from memory ``s`` (Eq. 4-3…4-8).

    Targets outside the reachable range return the bound (lo or hi).  The trial
    output is monotone and piecewise linear in the input (bilinear Everett cells),
    so a safeguarded Newton iteration on it converges in a few steps.
    """
    hi = lo + du * (table.shape[0] - 1)
    y_now = cum[n - 1] if n > 1 else 0.0
    u_now = s[n - 1]
    if y_target >= y_now:
        a, b = u_now, hi
    else:
        a, b = lo, u_now
    fa = trial_output(table, lo, du, s, cum, n, a, eps) - y_target
    fb = trial_output(table, lo, du, s, cum, n, b, eps) - y_target
    if fb <= 0.0:
        return b
    if fa >= 0.0:
        return a
    tol = 1e-12 * (hi - lo)
    u = a if -fa < fb else b  # start from the nearer end
    for _ in range(100):
        y, dy = trial_output_slope(table, lo, du, s, cum, n, u, eps)
        f = y - y_target
        if f == 0.0:
            return u
        if f > 0.0:
            b = u
        else:
            a = u
        if b - a <= tol:
            return u
        u_next = u - f / dy if dy > 0.0 else 0.5 * (a + b)
        if not (a < u_next < b):
            u_next = 0.5 * (a + b)  # kink or flat piece: bisect
        if abs(u_next - u) <= tol:
            return u_next
        u = u_next
    return u


@njit(cache=True)
def _batch_update(table, lo, du, s, cum, n, u, eps, y_out):
    for b in range(u.shape[0]):
        n[b] = commit(table, lo, du, s[b], cum[b], n[b], u[b], eps, s[b], cum[b])
        y_out[b] = cum[b, n[b] - 1] if n[b] > 1 else 0.0


@njit(cache=True)
def _batch_inverse(table, lo, du, s, cum, n, y, eps, u_out):
    for b in range(y.shape[0]):
        u_out[b] = inverse(table, lo, du, s[b], cum[b], n[b], y[b], eps)


@njit(cache=True)
def _batch_trial(table, lo, du, s, cum, n, u, eps, y_out):
    for b in range(u.shape[0]):
        y_out[b] = trial_output(table, lo, du, s[b], cum[b], n[b], u[b], eps)


# ----------------------------------------------------------------------------- operator
@dataclass
class Preisach:
    """A batch of Preisach operators sharing one Everett table (state in arrays).

    ``update(u)`` applies inputs (one per operator) and returns the outputs;
    ``trial(u)`` evaluates without changing the memory; ``inverse(y)`` returns
    the inputs that would produce outputs ``y`` from the current memory.
    """

    table: EverettTable
    batch: int = 1
    stack_size: int = STACK_SIZE
    s: np.ndarray = field(init=False, repr=False)
    cum: np.ndarray = field(init=False, repr=False)
    n: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.batch < 1:
            raise ValueError("batch must be ≥ 1")
        self.s = np.zeros((self.batch, self.stack_size))
        self.cum = np.zeros((self.batch, self.stack_size))
        self.n = np.ones(self.batch, dtype=np.int64)
        self._y = np.zeros(self.batch)
        self._eps = REVERSAL_EPS * (self.table.hi - self.table.lo)
        self.reset()

    def reset(self) -> None:
        """Negative saturation: every relay off, memory = [lo]."""
        self.s[:] = 0.0
        self.s[:, 0] = self.table.lo
        self.cum[:] = 0.0
        self.n[:] = 1

    def _as_batch(self, x) -> np.ndarray:
        arr = np.asarray(x, dtype=np.float64)
        if arr.ndim == 0:
            arr = np.full(self.batch, float(arr))
        if arr.shape != (self.batch,):
            raise ValueError(f"expected {self.batch} values, got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError("Preisach input contains NaN or inf")
        return arr

    def update(self, u) -> np.ndarray:
        u = self._as_batch(u)
        t = self.table
        _batch_update(t.values, t.lo, t.du, self.s, self.cum, self.n, u, self._eps, self._y)
        return self._y + t.offset

    def trial(self, u) -> np.ndarray:
        u = self._as_batch(u)
        t = self.table
        out = np.empty(self.batch)
        _batch_trial(t.values, t.lo, t.du, self.s, self.cum, self.n, u, self._eps, out)
        return out + t.offset

    def inverse(self, y) -> np.ndarray:
        y = self._as_batch(y)
        t = self.table
        out = np.empty(self.batch)
        _batch_inverse(t.values, t.lo, t.du, self.s, self.cum, self.n, y - t.offset, self._eps, out)
        return out

    @property
    def output(self) -> np.ndarray:
        idx = np.maximum(self.n - 1, 0)
        return np.where(self.n > 1, self.cum[np.arange(self.batch), idx], 0.0) + self.table.offset

    @property
    def input(self) -> np.ndarray:
        return self.s[np.arange(self.batch), self.n - 1].copy()

    def memory(self, i: int = 0) -> np.ndarray:
        """The stored alternating extrema (base first, current input last)."""
        return self.s[i, : self.n[i]].copy()

    def get_state(self):
        return self.s.copy(), self.cum.copy(), self.n.copy()

    def set_state(self, state) -> None:
        s, cum, n = state
        self.s[:] = s
        self.cum[:] = cum
        self.n[:] = n

    def run(self, inputs) -> np.ndarray:
        """Apply a sequence of inputs to operator 0 (convenience for analysis)."""
        inputs = np.asarray(inputs, dtype=float)
        out = np.empty(inputs.size)
        for i, u in enumerate(inputs):
            out[i] = self.update(np.full(self.batch, u))[0]
        return out
