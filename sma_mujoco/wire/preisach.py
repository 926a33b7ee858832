"""The Preisach hysteresis operator (docs/model.md §3), one implementation for plant and controller.

Numerical form (§2.8.5 of the study): the Preisach triangle α ≥ β is discretised
on an n-level uniform grid ``u_k = lo + k·du`` and the model is stored as its
**Everett function** ``F(α, β) = y_α − y_αβ`` (Eq. 2-8): the output drop when the
input, raised from its minimum to α, is lowered to β.  Values between grid
nodes come from bilinear interpolation, linear on the lower triangle of a cell the
diagonal cuts (F is continuous and vanishes on α = β).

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

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

#: Maximum number of stored extrema (including the base and the current input).
STACK_SIZE = 16
#: Reversals smaller than this (in input units × span) are treated as noise.
REVERSAL_EPS = 1e-9


# ----------------------------------------------------------------------------- kernels
@njit(cache=True, inline="always")
def _cell(table, lo, du, a, b):
    """Cell indices and fractions of (a, b) on the grid (clamped)."""
    nl = table.shape[0]
    x = (a - lo) / du
    y = (b - lo) / du
    top = nl - 1.0
    x = 0.0 if x < 0.0 else (top if x > top else x)
    y = 0.0 if y < 0.0 else (top if y > top else y)
    i = min(int(x), nl - 2)
    j = min(int(y), nl - 2)
    return i, j, x - i, y - j


@njit(cache=True, inline="always")
def everett_grad(table, lo, du, a, b):
    """(F, ∂F/∂α, ∂F/∂β) of the Everett function at (a, b); zeros when a ≤ b.

    Bilinear in a cell below the diagonal; in a cell the diagonal cuts (same α and β
    cell) linear on its lower triangle (nodes (i, i), (i+1, i), (i+1, i+1)), so that
    F → 0 as α → β: a vanishing minor loop changes the output by a vanishing amount
    (docs/model.md §3.2).  Bilinear there would leave F(β⁺, β) = F(u_{i+1}, u_i)·f·(1 − f)."""
    if a <= b:
        return 0.0, 0.0, 0.0
    i, j, fx, fy = _cell(table, lo, du, a, b)
    t00 = table[i, j]
    t10 = table[i + 1, j]
    t11 = table[i + 1, j + 1]
    if i == j:  # fx > fy: the lower triangle
        return t00 + (t10 - t00) * fx + (t11 - t10) * fy, (t10 - t00) / du, (t11 - t10) / du
    t01 = table[i, j + 1]
    f = (t00 * (1.0 - fx) + t10 * fx) * (1.0 - fy) + (t01 * (1.0 - fx) + t11 * fx) * fy
    da = ((t10 - t00) * (1.0 - fy) + (t11 - t01) * fy) / du
    db = ((t01 - t00) * (1.0 - fx) + (t11 - t10) * fx) / du
    return f, da, db


@njit(cache=True, inline="always")
def everett(table, lo, du, a, b):
    """Everett function F(a, b) on the grid (0 when a ≤ b; interpolation: :func:`everett_grad`)."""
    return everett_grad(table, lo, du, a, b)[0]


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


@njit(cache=True, inline="always")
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


# ----------------------------------------------------------------------------- tables
@dataclass(frozen=True)
class EverettTable:
    """An Everett function on an n-level grid over ``[lo, lo + (n−1)·du]``.

    ``values[i, j] = F(u_i, u_j)`` for ``i ≥ j`` (zero on and above the
    diagonal); ``offset`` is the output in the base state (input at ``lo``).
    """

    values: np.ndarray
    lo: float
    du: float
    offset: float = 0.0

    def __post_init__(self) -> None:
        v = np.ascontiguousarray(self.values, dtype=np.float64)
        if v.ndim != 2 or v.shape[0] != v.shape[1] or v.shape[0] < 2:
            raise ValueError(f"Everett table must be square with ≥ 2 levels, got shape {v.shape}")
        if not np.all(np.isfinite(v)):
            raise ValueError("Everett table contains NaN or inf")
        if not (self.du > 0 and math.isfinite(self.lo)):
            raise ValueError(f"Everett grid needs du > 0 and finite lo (lo={self.lo}, du={self.du})")
        v = np.tril(v, -1)  # F(α, β) = 0 for α ≤ β
        v.setflags(write=False)
        object.__setattr__(self, "values", v)

    @property
    def levels(self) -> int:
        return self.values.shape[0]

    @property
    def hi(self) -> float:
        return self.lo + self.du * (self.levels - 1)

    @property
    def grid(self) -> np.ndarray:
        return self.lo + self.du * np.arange(self.levels)

    @property
    def span(self) -> float:
        """Output range of the major loop, F(hi, lo)."""
        return float(self.values[-1, 0])

    def __call__(self, alpha: float, beta: float) -> float:
        return float(everett(self.values, self.lo, self.du, float(alpha), float(beta)))

    @classmethod
    def from_density(cls, density, lo: float, hi: float, levels: int) -> "EverettTable":
        """Integrate a Preisach density ``density(α, β)`` (vectorised) over the triangle.

        The density is sampled at cell centres and normalised to a unit major loop.
        """
        edges = np.linspace(lo, hi, levels)
        du = edges[1] - edges[0]
        centres = edges[:-1] + 0.5 * du
        a, b = np.meshgrid(centres, centres, indexing="ij")
        mu = np.where(a >= b, density(a, b), 0.0) * du * du
        total = mu.sum()
        if not total > 0:
            raise ValueError("Preisach density integrates to zero over the grid")
        mu /= total
        # F[i, j] = Σ over cells with centre α' < u_i and β' > u_j (cells j..i-1 in both axes)
        # cumulative over α ascending and β descending:
        c = np.cumsum(mu, axis=0)[:, ::-1].cumsum(axis=1)[:, ::-1]
        values = np.zeros((levels, levels))
        values[1:, :-1] = c
        return cls(values=values, lo=float(lo), du=float(du))

    @classmethod
    def from_fod(cls, grid: np.ndarray, y_alpha: np.ndarray, y_alpha_beta: np.ndarray,
                 offset: float | None = None) -> "EverettTable":
        """Everett table from first-order-descending measurements (Eq. 2-8).

        ``y_alpha[i]`` is the output after raising the input from its minimum to
        ``grid[i]``; ``y_alpha_beta[i, j]`` (``j ≤ i``) after then lowering it to
        ``grid[j]``.  ``F[i, j] = y_alpha[i] − y_alpha_beta[i, j]``.
        Measurement noise can make F slightly non-monotone; it is projected onto
        the monotone cone (F rising in α, falling in β) so the inverse stays unique.
        """
        grid = np.asarray(grid, dtype=float)
        n = grid.size
        if n < 2:
            raise ValueError("FOD identification needs at least 2 grid levels")
        du = np.diff(grid)
        if not np.allclose(du, du[0], rtol=1e-6, atol=1e-12) or du[0] <= 0:
            raise ValueError("FOD grid must be uniform and increasing")
        y_alpha = np.asarray(y_alpha, dtype=float)
        y_ab = np.asarray(y_alpha_beta, dtype=float)
        if y_alpha.shape != (n,) or y_ab.shape != (n, n):
            raise ValueError(f"FOD data shapes {y_alpha.shape}, {y_ab.shape} do not match the grid ({n})")
        f = np.zeros((n, n))
        for i in range(n):
            for j in range(i):
                f[i, j] = y_alpha[i] - y_ab[i, j]
        f = np.tril(f, -1)
        # monotone projection: non-decreasing in α (down a column), non-increasing in β (along a row)
        for _ in range(2):
            f = np.maximum.accumulate(f, axis=0)
            f = np.tril(f, -1)
            f = np.maximum.accumulate(f[:, ::-1], axis=1)[:, ::-1]
            f = np.tril(f, -1)
        f = np.maximum(f, 0.0)
        base = float(y_alpha[0]) if offset is None else float(offset)
        return cls(values=f, lo=float(grid[0]), du=float(du[0]), offset=base)


def plant_everett(material, lo: float = -20.0, hi: float = 220.0, levels: int = 481) -> EverettTable:
    """The plant's Everett table: effective temperature (°C) → austenite fraction.

    Factorised density μ(α, β) = f_h(α)·f_c(β) on α ≥ β (docs/model.md §3, plant use):
    * f_h, the switch-up (heating) thresholds: a logistic core placing 5 %…95 %
      of it between As and Af, plus a tail of weight ``tail_fraction`` above Af
      (exponential, width ``tail_width_k``);
    * f_c, the switch-down (cooling) thresholds: a logistic core over [Mf, Ms]
      with a tail of weight ``cooling_tail_fraction`` *above* Ms.
    The tails stand for the temperature profile along the wire, which a lumped
    model does not resolve: the ends, held in the crimps, run cooler than the
    middle, so on heating they finish the transformation late (a tail above Af:
    ≈85–90 % of the contraction is done when Af is reached, the rest follows
    over the next tens of kelvin), and on cooling they start it early (a tail
    above Ms).  The major heating branch is then ≈ the CDF of f_h, the major
    cooling branch ≈ the CDF of f_c; minor loops follow from the construction.
    """
    m = material

    def logistic_pdf(x, centre, scale):
        z = np.exp(-np.abs(x - centre) / scale)
        return z / (scale * (1.0 + z) ** 2)

    def tail_pdf(x, start, width):
        d = x - start
        return np.where(d >= 0, np.exp(-np.clip(d, 0, None) / width) / width, 0.0)

    s_h = (m.af_c - m.as_c) / (2.0 * math.log(19.0))
    s_c = (m.ms_c - m.mf_c) / (2.0 * math.log(19.0))
    c_h = 0.5 * (m.as_c + m.af_c)
    c_c = 0.5 * (m.ms_c + m.mf_c)
    w_h, w_c = m.tail_fraction, m.cooling_tail_fraction

    def f_h(x):
        return (1 - w_h) * logistic_pdf(x, c_h, s_h) + w_h * tail_pdf(x, m.af_c, m.tail_width_k)

    def f_c(x):
        return (1 - w_c) * logistic_pdf(x, c_c, s_c) + w_c * tail_pdf(x, m.ms_c, m.cooling_tail_width_k)

    return EverettTable.from_density(lambda a, b: f_h(a) * f_c(b), lo, hi, levels)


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
