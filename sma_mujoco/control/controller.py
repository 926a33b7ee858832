"""The strain control law for SMA bundles: inverse-Preisach feedforward + scheduled PI(D).

One implementation, compiled and batched: :class:`Controller` runs B bundles,
each with its own identified model (:class:`~.identify.artifact.Identification`), in one
numba call per control instant; a single bundle is the batch of one
(:meth:`Controller.for_bundle`).  The control law (``docs/model.md`` §8)::

    I = clamp( I_IP(ε_ref) + Kp·e + (Kp/Ti)·∫e dt − Kp·Td·dε_f/dt ,  0 … cap ),   e = ε_ref − ε_measured

Strain is the only feedback (a prosthesis cannot measure wire temperature).
``I_IP`` is the inverse of the identified current→strain Preisach model along the
branch its memory selects (Eq. 4-3…4-8); its memory follows the feedforward
current it commands (the model of the reference trajectory).

Controller kinds (:data:`KINDS`; the law, its preheat, release cap and stall-aware
anti-windup in ``docs/model.md`` §8.2, the discretisation §8.3, the tuning §8.4):

* ``"apid"`` — the default, corrected adaptive PID: gains scheduled (PCHIP, :mod:`.gains`)
  by the feedforward current *and* its branch over the ITAE settings of the local models
  identified at warm operating points; preheat, release cap, stall-aware anti-windup.
* ``"apid-study"`` — the study's literal a-PID: gains from the cold reaction curves,
  scheduled by I_IP over 200–400 mA, feedback off (integral reset) below 200 mA, no preheat,
  no stall or release logic.
* ``"pid"`` — feedforward + fixed-gain PI(D) tuned on the local heating-branch model at the
  middle of the stroke; the same preheat, release cap and stall logic as ``apid``.
* ``"ip"`` — inverse-Preisach feedforward alone (open loop), with preheat.

At the control rate (default 100 Hz, the study's): forward-Euler integral stored as the
integral term (bumpless), derivative on the measurement with a Td/N filter, optional seeded
Gaussian sensor noise (one stream per bundle) and a 4th-order Butterworth low-pass; calls
between control instants return the held output.  The hot path is one numba kernel over
preallocated arrays: no per-call allocation.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from sma_mujoco.control import gains as schedule
from sma_mujoco.control.gains import GAIN_TAB_STEP_A
from sma_mujoco.control.identify.artifact import Identification
from sma_mujoco.control.identify.fit import FEEDBACK_MIN_MA, KP_FULL_RANGE_ERROR, NOMINAL_RATE_HZ, gain_tables
from sma_mujoco.control.kinds import KINDS
from sma_mujoco.control.options import ControllerOptions
from sma_mujoco.wire import preisach as _pz

DERIVATIVE_FILTER_N = 10.0
NOISE_BLOCK = 1024           # noise samples pre-drawn per bundle between refills
RATE_FILTER_S = 0.1          # time constant of the strain-rate estimate (stall detector)
# A call up to this fraction of the control period before the next instant is on time.  The
# caller's clock (mjData.time adds up physics steps) and the hold's grid (adds up periods) drift
# apart by float rounding: ~5e-9 of the period after 1e4 periods, ~1e-5 after 1e6 (1 ms and
# 0.5 ms steps at 100 Hz); 1e-3 of the period (10 µs at 100 Hz) is far below any physics step.
DUE_TOLERANCE = 1e-3

_IP, _PID, _APID, _STUDY = 0, 1, 2, 3
_KIND_CODE = {"ip": _IP, "pid": _PID, "apid": _APID, "apid-study": _STUDY}
assert set(_KIND_CODE) == set(KINDS)

# columns of the per-bundle parameter array
(_LO, _DU, _OFFSET, _EPS, _IMAX, _ION, _IPRE, _THETAPRE, _TAUTH, _KNEE, _FBMIN, _TABLO0, _TABLO1, _KP, _TI, _TD,
 _NPRM) = range(17)


# ----------------------------------------------------------------------------- kernels
@njit(cache=True, inline="always")
def _sos_sample(sos, zi, v):
    """One sample through a direct-form-II-transposed SOS cascade (zi: [nsec, 2], updated in place)."""
    for s in range(sos.shape[0]):
        b0, b1, b2, a1, a2 = sos[s, 0], sos[s, 1], sos[s, 2], sos[s, 4], sos[s, 5]  # a0 = 1
        y = b0 * v + zi[s, 0]
        zi[s, 0] = b1 * v - a1 * y + zi[s, 1]
        zi[s, 1] = b2 * v - a2 * y
        v = y
    return v


@njit(cache=True, inline="always")
def _lookup(table, m, lo, step, x):
    """Linear interpolation in the first ``m`` entries of a uniformly tabulated function (clamped)."""
    f = (x - lo) / step
    if f <= 0.0:
        return table[0]
    if f >= m - 1:
        return table[m - 1]
    i = int(f)
    w = f - i
    return table[i] * (1.0 - w) + table[i + 1] * w


@njit(cache=True)
def _control_step(kind, preheat_on, lead_on, ref, meas_in, heat_expected, everett, prm, gain_tab, gain_len, s, cum,
                  n, s_base, cum_base, ref_m, integ, dterm, prev_meas, rate, stall_t, stalled, theta, first, noise,
                  noise_std, sos, zi, zi_unit, counters, law_prm, dt, n_filt, tab_step, meas, i_ff, out):
    """One control instant for every bundle: measure → reference model → feedforward → feedback → caps → preheat.

    ``counters``: [next noise column (advanced here when noisy), Butterworth primed].
    ``law_prm``: [stall error, stall rate, stall margin, stall time, reference-model τ].
    """
    use_filter = sos.shape[0] > 0
    k_noise = counters[0]
    primed = counters[1]
    e_stall, r_stall, m_stall, t_stall = law_prm[0], law_prm[1], law_prm[2], law_prm[3]
    w_ref = dt / (law_prm[4] + dt)
    for b in range(ref.shape[0]):
        # measurement: noise, then the optional Butterworth (primed at its steady state on the first sample)
        y = meas_in[b]
        if noise_std > 0.0:
            y += noise[b, k_noise] * noise_std
        if use_filter:
            zb = zi[b]
            if primed == 0:
                for j in range(zb.shape[0]):
                    zb[j, 0] = zi_unit[j, 0] * y
                    zb[j, 1] = zi_unit[j, 1] * y
            y = _sos_sample(sos, zb, y)
        meas[b] = y
        if first[b]:
            prev_meas[b] = y
            ref_m[b] = ref[b]
            dterm[b] = 0.0
            rate[b] = 0.0
            first[b] = False
        # reference model (first order, τ_ref; 0 = the reference itself) and its rate
        r_prev = ref_m[b]
        r = r_prev + w_ref * (ref[b] - r_prev)
        ref_m[b] = r
        r_dot = (r - r_prev) / dt
        # inverse-Preisach feedforward; its memory follows the commanded static current I_IP (Eq. 4-3…4-8)
        table = everett[b]
        lo, du, eps, i_max = prm[b, _LO], prm[b, _DU], prm[b, _EPS], prm[b, _IMAX]
        u_ff = _pz.inverse(table, lo, du, s[b], cum[b], n[b], r - prm[b, _OFFSET], eps)
        u_ff = min(u_ff, i_max)
        n[b] = _pz.commit(table, lo, du, s[b], cum[b], n[b], u_ff, eps, s[b], cum[b])
        i_ff[b] = u_ff
        ascending = n[b] <= 1 or (n[b] - 1) % 2 == 1
        u = u_ff
        if kind == 0 or (kind == 3 and u_ff < prm[b, _FBMIN]):
            # open loop (IP), or the study's rule: feedback off below its model range (integral reset)
            integ[b] = 0.0
            dterm[b] = 0.0
            stall_t[b] = 0.0
            stalled[b] = False
        else:
            br = 0 if (ascending or kind == 3) else 1
            m = gain_len[b, br]
            tlo = prm[b, _TABLO0 + br]
            if kind == 1:
                kp, ti, td = prm[b, _KP], prm[b, _TI], prm[b, _TD]
            else:
                kp = _lookup(gain_tab[b, br, 0], m, tlo, tab_step, u_ff)
                ti = _lookup(gain_tab[b, br, 1], m, tlo, tab_step, u_ff)
                td = _lookup(gain_tab[b, br, 2], m, tlo, tab_step, u_ff)
            if lead_on and kind == 2:
                # lead: invert the local first-order lag, I = I_IP(ε_m) + τ·(dε_m/dt)/K (Eq. 4-2 per operating point)
                tau_l = _lookup(gain_tab[b, br, 3], m, tlo, tab_step, u_ff)
                k_l = _lookup(gain_tab[b, br, 4], m, tlo, tab_step, u_ff)
                if k_l > 0.0:
                    u += tau_l * r_dot / k_l
            e = r - y
            # derivative on the measurement, first-order filtered (Td/N); Td = 0: PI
            if td > 0.0:
                tf = td / n_filt
                a = tf / (tf + dt)
                dterm[b] = a * dterm[b] - kp * td / (tf + dt) * (y - prev_meas[b])
            else:
                dterm[b] = 0.0
            rate[b] += dt / (RATE_FILTER_S + dt) * ((y - prev_meas[b]) / dt - rate[b])
            prev_meas[b] = y
            u += kp * e + integ[b] + dterm[b]
            cap = i_max
            if kind != 3:
                # stall: the command exceeds what the major heating branch — the most current any
                # history needs for this strain — asks for, and the strain does not follow
                # — computed only while the strain lags and does not move: otherwise no stall can hold
                lagging = e > e_stall and rate[b] < r_stall
                u_heat = math.nan
                if lagging or t_stall <= 0.0:
                    u_heat = _pz.inverse(table, lo, du, s_base[b], cum_base[b], 1, r - prm[b, _OFFSET], eps)
                if lagging:
                    if u > u_heat + m_stall:
                        stall_t[b] += dt
                else:
                    stall_t[b] = 0.0
                stalled[b] = stall_t[b] >= t_stall
                if stalled[b]:
                    cap = max(u_heat + m_stall, prm[b, _KNEE])
                    if cap > i_max:
                        cap = i_max
                # release: strain above the reference (beyond the dead band) while the feedforward descends
                if (not ascending) and e < -e_stall and cap > prm[b, _IPRE]:
                    cap = prm[b, _IPRE]
            # conditional integration (anti-windup); frozen during a stall, while the preheat floor holds
            # the output, and for a strain below a reference that needs no current (a sagging finger at
            # rest: heating cannot lengthen the wire, it would only creep up to the onset)
            di = kp * dt / ti * e
            u_next = u + di
            floor = prm[b, _IPRE] if (preheat_on and heat_expected[b]) else 0.0
            idle = u_ff <= lo and e > 0.0
            if not stalled[b] and not idle and not ((u_next > cap and e > 0.0)
                                                    or (u_next < floor and (e < 0.0 or floor > 0.0))):
                integ[b] += di
                u = u_next
            if stalled[b] and u > cap:
                integ[b] -= u - cap  # bleed the frozen integral so the hold sits at the cap
                u = cap
            if u > cap:
                u = cap
        # preheat: hold (or boost to) the preheat level while a heating command is expected
        i_on, i_pre = prm[b, _ION], prm[b, _IPRE]
        if preheat_on and heat_expected[b]:
            u_pre = i_pre if theta[b] >= prm[b, _THETAPRE] else i_max
            if u < u_pre:
                u = u_pre
        u = min(max(u, 0.0), i_max)
        out[b] = u
        # modelled thermal state θ = (T − T∞)/(As − T∞): first-order heating, Eq. 5-18
        theta[b] += dt / prm[b, _TAUTH] * ((u / i_on) ** 2 - theta[b])
    counters[1] = 1
    if noise_std > 0.0:
        counters[0] = k_noise + 1


@njit(cache=True)
def _instant(t, ref_in, meas_in_src, heat_in, clock, due_tol, kind, preheat_on, lead_on, ref, meas_in, heat_expected,
             everett, prm, gain_tab, gain_len, s, cum, n, s_base, cum_base, ref_m, integ, dterm, prev_meas, rate,
             stall_t, stalled, theta, first, noise, noise_std, sos, zi, zi_unit, counters, law_prm, dt, n_filt,
             tab_step, meas, i_ff, out):
    """One call of the controller at time ``t``: the zero-order hold, the inputs, :func:`_control_step`.

    ``clock[0]``: the next control instant (−inf: none yet; ``Controller._due``'s arithmetic).
    Returns 0 when the instant is not due (``out`` holds the last command), 1 when ``out`` is new,
    2 when the noise block is used up (nothing changed: the caller refills it and calls again).
    """
    t_next = clock[0]
    if t + due_tol * dt < t_next:
        return 0
    if noise_std > 0.0 and counters[0] >= noise.shape[1]:
        return 2
    clock[0] = (t if t_next == -math.inf else max(t_next, t - dt)) + dt
    for b in range(ref.shape[0]):
        ref[b] = ref_in[b]
        meas_in[b] = meas_in_src[b]
        heat_expected[b] = heat_in[b]
    _control_step(kind, preheat_on, lead_on, ref, meas_in, heat_expected, everett, prm, gain_tab, gain_len, s, cum,
                  n, s_base, cum_base, ref_m, integ, dterm, prev_meas, rate, stall_t, stalled, theta, first, noise,
                  noise_std, sos, zi, zi_unit, counters, law_prm, dt, n_filt, tab_step, meas, i_ff, out)
    return 1


# ----------------------------------------------------------------------------- the controller
class Controller:
    """B bundles with their own identified models, one compiled call per control instant.

    ``kind``: one of :data:`KINDS` (module docstring).  ``__call__(t, strain_ref,
    strain_measured, heat_expected=None)`` takes scalars or ``(B,)`` arrays (strain
    fractions; ``heat_expected`` booleans, default False) and returns the ``(B,)``
    currents [A] in an internal buffer, overwritten on the next call; between
    control instants it returns the held output.
    """

    uses_heat_expected = True  # the simulation loop passes the reference's heat_expected

    def __init__(self, identifications: list[Identification], kind: str = "apid", options: ControllerOptions | None = None,
                 *, streams=None):
        """``streams``: the noise stream of each bundle (default: its index); a controller batched
        over N fingers passes ``[0, 1, 2] * N`` so that each finger sees the noise one
        controller of its own would draw."""
        if kind not in KINDS:
            raise ValueError(f"unknown controller kind {kind!r}; valid: {list(KINDS)}")
        identifications = list(identifications)
        if not identifications:
            raise ValueError("a Controller needs at least one identified model")
        levels = {m.levels for m in identifications}
        if len(levels) != 1:
            raise ValueError("a Controller needs every model on the same number of Everett levels, got "
                             f"{[m.levels for m in identifications]}; re-identify with equal --levels")
        self.identifications = identifications
        self.kind = kind
        self.batch = B = len(identifications)
        self._streams = list(range(B)) if streams is None else [int(k) for k in streams]
        if len(self._streams) != B:
            raise ValueError(f"streams: one per bundle ({B}), got {len(self._streams)}")
        self.options = o = options or ControllerOptions()
        self.dt = 1.0 / o.rate_hz
        self._kind_code = _KIND_CODE[kind]

        nl = levels.pop()
        self._everett = np.zeros((B, nl, nl))
        self._prm = np.zeros((B, _NPRM))
        self.i_max_a = np.zeros(B)
        tabs = []
        for b, m in enumerate(identifications):
            t = m.table
            i_max = float(o.i_max_a if o.i_max_a is not None else m.max_current_a)
            if i_max > m.max_current_a + 1e-12:
                raise ValueError(f"i_max_a {i_max} A exceeds bundle {b}'s identified range ({m.max_current_a} A)")
            self.i_max_a[b] = i_max
            self._everett[b] = t.values
            p = self._prm[b]
            p[[_LO, _DU, _OFFSET, _EPS, _IMAX]] = (t.lo, t.du, t.offset, _pz.REVERSAL_EPS * (t.hi - t.lo), i_max)
            p[[_ION, _IPRE, _TAUTH, _KNEE]] = (m.onset_current_a, min(m.preheat_current_a, i_max), m.thermal_tau_s,
                                               min(m.knee_current_a, i_max))
            p[_FBMIN] = FEEDBACK_MIN_MA / 1000.0 if kind == "apid-study" else 0.0
            g = m.gains if o.rate_hz == NOMINAL_RATE_HZ else gain_tables(m, o.rate_hz)
            kp_max = i_max / KP_FULL_RANGE_ERROR  # A per unit strain
            branch_tabs = []
            for br, rows in enumerate(schedule.branch_rows(g, kind)):
                p[_TABLO0 + br], tab = schedule.tabulate_branch(rows, kp_max if kind != "apid-study" else np.inf)
                branch_tabs.append(tab)
            tabs.append(branch_tabs)
            fixed = g.pid
            p[[_KP, _TI, _TD]] = (min(fixed.kp * 100.0, kp_max), fixed.ti_s, fixed.td_s)
        self._gain_tab, self._gain_len = schedule.pack(tabs)
        self._preheat_on = bool(o.preheat and kind != "apid-study")
        self._prm[:, _THETAPRE] = (self._prm[:, _IPRE] / self._prm[:, _ION]) ** 2  # preheat's thermal state
        self._law_prm = np.array([o.stall_error, o.stall_rate, o.stall_margin_a, o.stall_time_s, o.reference_tau_s])
        self._lead_on = bool(o.lead and kind == "apid")

        # state
        K = _pz.STACK_SIZE
        self._s = np.zeros((B, K))
        self._cum = np.zeros((B, K))
        self._n = np.ones(B, dtype=np.int64)
        self._s_base = np.zeros((B, K))    # the virgin memory [lo]: the major heating branch
        self._s_base[:, 0] = self._prm[:, _LO]
        self._cum_base = np.zeros((B, K))
        self._ref_m = np.zeros(B)
        self._integ = np.zeros(B)
        self._dterm = np.zeros(B)
        self._prev = np.zeros(B)
        self._rate = np.zeros(B)
        self._stall_t = np.zeros(B)
        self._stalled = np.zeros(B, dtype=np.bool_)
        self._theta = np.zeros(B)
        self._first = np.ones(B, dtype=np.bool_)
        self._ref = np.zeros(B)
        self._meas_in = np.zeros(B)
        self._heat = np.zeros(B, dtype=np.bool_)
        self._meas = np.zeros(B)
        self._i_ff = np.zeros(B)
        self._out = np.zeros(B)
        self._noise = np.zeros((B, NOISE_BLOCK if o.noise_std > 0 else 1))
        if o.filter_cutoff_hz is not None:
            from scipy.signal import butter, sosfilt_zi  # optional feature; scipy.signal costs ~0.6 s to import

            self._sos = np.ascontiguousarray(butter(4, o.filter_cutoff_hz, fs=o.rate_hz, output="sos"))
            self._zi_unit = np.ascontiguousarray(sosfilt_zi(self._sos))
        else:
            self._sos = np.zeros((0, 6))
            self._zi_unit = np.zeros((0, 2))
        self._zi = np.zeros((B, self._sos.shape[0], 2))
        self._counters = np.zeros(2, dtype=np.int64)
        # the kernel's arguments: persistent buffers and constants, bound once (no per-call lookups)
        self._args = (self._kind_code, self._preheat_on, self._lead_on, self._ref, self._meas_in, self._heat, self._everett,
                      self._prm, self._gain_tab, self._gain_len, self._s, self._cum, self._n, self._s_base, self._cum_base,
                      self._ref_m, self._integ,
                      self._dterm, self._prev, self._rate, self._stall_t, self._stalled, self._theta, self._first,
                      self._noise, float(o.noise_std), self._sos, self._zi, self._zi_unit, self._counters,
                      self._law_prm, self.dt, DERIVATIVE_FILTER_N, GAIN_TAB_STEP_A, self._meas, self._i_ff,
                      self._out)
        self._noisy = o.noise_std > 0
        self.reset()

    @classmethod
    def for_bundle(cls, model: Identification, kind: str = "apid",
                   options: ControllerOptions | None = None) -> "Controller":
        """The controller of a single bundle (a batch of one)."""
        return cls([model], kind, options)

    def reset(self) -> None:
        """Forget everything: memories at negative saturation (cold wires), filters, integrals, noise streams."""
        self._s[:] = 0.0
        self._s[:, 0] = self._prm[:, _LO]
        self._cum[:] = 0.0
        self._n[:] = 1
        for a in (self._ref_m, self._integ, self._dterm, self._prev, self._rate, self._stall_t, self._theta, self._zi,
                  self._out, self._i_ff):
            a[...] = 0.0
        self._stalled[:] = False
        self._first[:] = True
        self._heat[:] = False
        if not hasattr(self, "_clock"):  # the next control instant (_due, _instant): one array for the
            self._clock = np.empty(1)     # controller's life, so that what instant_args() bound stays its own
        self._clock[0] = -math.inf
        # one independent, reproducible stream per bundle
        self._rngs = [np.random.default_rng([self.options.seed, k]) for k in self._streams]
        self._counters[:] = (self._noise.shape[1], 0)  # noise block used up: refill on the first noisy call

    # -- readouts ------------------------------------------------------------
    @property
    def feedforward_a(self) -> np.ndarray:
        """The inverse-Preisach current of the last update, per bundle."""
        return self._i_ff

    @property
    def feedback_on(self) -> np.ndarray:
        """Whether each bundle's feedback acted at the last update."""
        if self.kind == "ip":
            return np.zeros(self.batch, dtype=bool)
        if self.kind == "apid-study":
            return self._i_ff >= FEEDBACK_MIN_MA / 1000.0
        return np.ones(self.batch, dtype=bool)

    @property
    def stalled(self) -> np.ndarray:
        """Whether each bundle's stall detector held the integral at the last update."""
        return self._stalled.copy()

    @property
    def thermal_state(self) -> np.ndarray:
        """The controller's modelled thermal state θ = (T − T∞)/(As − T∞) per bundle (1 = onset)."""
        return self._theta.copy()

    @property
    def preheat_current_a(self) -> np.ndarray:
        return self._prm[:, _IPRE].copy()

    @property
    def onset_current_a(self) -> np.ndarray:
        return self._prm[:, _ION].copy()

    def gains(self, current_a: float, branch: str = "heating", bundle: int = 0) -> tuple[float, float, float]:
        """(Kp [A per unit strain], Ti, Td) the scheduler gives at feedforward ``current_a``."""
        if self.kind == "pid":
            return tuple(float(v) for v in self._prm[bundle, [_KP, _TI, _TD]])
        br = 1 if (branch == "cooling" and self.kind == "apid") else 0
        m = int(self._gain_len[bundle, br])
        lo = float(self._prm[bundle, _TABLO0 + br])
        return tuple(float(_lookup(self._gain_tab[bundle, br, j], m, lo, GAIN_TAB_STEP_A, current_a)) for j in range(3))

    # -- the control instant -------------------------------------------------
    def _due(self, t: float) -> bool:
        """Zero-order hold at the control rate: True once per period (``DUE_TOLERANCE``); the
        arithmetic of the compiled :func:`_instant`."""
        t_next = self._clock[0]
        if t + DUE_TOLERANCE * self.dt < t_next:
            return False
        self._clock[0] = (t if t_next == -math.inf else max(t_next, t - self.dt)) + self.dt
        return True

    def refill_noise(self) -> None:
        """The next block of sensor noise, one stream per bundle (when :func:`_instant` asks for it)."""
        for b, rng in enumerate(self._rngs):
            rng.standard_normal(out=self._noise[b])
        self._counters[0] = 0

    def instant_args(self) -> tuple:
        """``(clock, DUE_TOLERANCE, *kernel arguments)``: what :func:`_instant` takes after its
        inputs, bound once (the simulation loop's compiled control period calls it with them)."""
        return (self._clock, DUE_TOLERANCE, *self._args)

    def __call__(self, t: float, strain_ref, strain_measured, heat_expected=None) -> np.ndarray:
        ref, meas, heat = strain_ref, strain_measured, heat_expected
        if not (_is_row(ref, self.batch, np.float64) and _is_row(meas, self.batch, np.float64)
                and _is_row(heat, self.batch, np.bool_)):
            # scalars, lists, other dtypes: broadcast into the input buffers (the kernel copies them onto themselves)
            if t + DUE_TOLERANCE * self.dt < self._clock[0]:
                return self._out  # held: the inputs are not read
            self._ref[:] = ref
            self._meas_in[:] = meas
            self._heat[:] = False if heat is None else heat
            ref, meas, heat = self._ref, self._meas_in, self._heat
        args = self.instant_args()
        if _instant(float(t), ref, meas, heat, *args) == 2:
            self.refill_noise()
            _instant(float(t), ref, meas, heat, *args)
        return self._out


def _is_row(a, n: int, dtype) -> bool:
    """``a`` is a 1-D array of ``n`` values of ``dtype`` (what the compiled instant reads as it is)."""
    return type(a) is np.ndarray and a.dtype == dtype and a.shape == (n,)
