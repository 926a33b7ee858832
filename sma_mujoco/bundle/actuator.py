"""SMA bundles as MuJoCo actuators (compiled callbacks, state in ``mjData.act``).

An SMA bundle is a ``<general>`` actuator with ``dyntype="user"`` and
``biastype="user"`` on a tendon or joint transmission; its control input is the
bundle current in amperes.  Two native callbacks (numba ``cfunc``) implement it:

* ``mjcb_act_dyn`` advances the wire state by one time step: Joule heating and
  the heat balance with latent heat (Eq. 5-1), the Preisach phase update on the
  effective temperature ``T − (σ − σ_ref)/C`` (docs/model.md §3) with the stress from
  the constitutive law (docs/model.md §4).  The latent heat is coupled implicitly: the
  step solves ``m·c_p·ΔT + m·ΔH·Δξ = Δt·(I²R − h·A·(T − T∞) − k_c·(T − T∞))``
  for the new Preisach input (a monotone scalar root), so energy is conserved
  by construction and the step is stable at any ``Δt`` up to a few ms.
  The heat/phase state is slow (thermal time constants ≳ 1 s), so with physics
  steps shorter than ``thermal_dt_s`` (default 1 ms) it advances every N-th
  step by one implicit step of N·Δt (multirate); the force follows the strain
  at every physics step.
* ``mjcb_act_bias`` returns the bundle force ``−N·A·σ(ξ, ε)`` (tension).

**State lives in ``mjData.act``** (per actuator, ``ACTDIM`` entries, see
``Slot``): temperature above ambient, austenite fraction, the Preisach memory
(alternating extrema and their running Everett sums), stress, and counters of
clamped / invalid current requests.  The dynamics callback never writes
``act``; it writes ``act_dot = (new − old)/Δt`` and MuJoCo's own integration
commits the step.  Hence ``mj_step`` from any caller (plain ``mujoco``,
dm_control, a viewer) advances the bundle; repeated ``mj_forward`` calls are
idempotent; ``mj_resetData`` gives a cold, fully martensitic, virgin wire; and
``mj_getState``/``mj_setState`` save and restore everything.  Use the Euler,
implicit or implicitfast integrators (RK4 would mix the stages).

**Parameters live in ``mjModel``**: per-actuator constants in
``actuator_user`` (``Param``), the plant's Everett table in a ``<numeric>``
field.  The callbacks find these through the ``mjModel``/``mjData`` field
offsets of MuJoCo's own C headers (``_mjlayout``: parsed once per process and
cross-checked against the running library; no read outside a struct, no
per-data registration), so copies of models and data made by any library work
unchanged.
"""
from __future__ import annotations

import enum
import hashlib
import threading
import warnings
from dataclasses import dataclass

import mujoco
import numpy as np
from numba import carray, cfunc, njit, types
from numba.extending import intrinsic

from sma_mujoco.bundle import mjlayout as _mjlayout
from sma_mujoco.wire import heat, mechanics, preisach
from sma_mujoco.wire.materials import WireMaterial, get_material

MAGIC = 5310.0  # actuator_user[0] marks an SMA bundle


class Param(enum.IntEnum):
    """Layout of ``actuator_user`` for an SMA bundle."""

    MAGIC = 0
    WIRES = 1
    DIAMETER = 2
    REST_LENGTH = 3        # wire length at the model's reference configuration [m]
    AUSTENITE_LENGTH = 4   # parent length L_A [m]
    LENGTH0 = 5            # actuator length at qpos0 (set by finalize)
    LENGTH_SIGN = 6        # d(wire length)/d(actuator length): ±1
    DENSITY = 7
    LATENT_HEAT = 8
    CP_M = 9
    CP_A = 10
    RHO_M = 11
    RHO_A = 12
    E_A = 13
    E_M = 14
    EPS_L = 15
    CC_SLOPE = 16
    SIGMA_REF = 17
    SIGMA_Y = 18
    T_AMB = 19
    I_MAX = 20
    H_OFFSET = 21
    H_RISE = 22
    AIR_SPEED = 23
    CONDUCTANCE = 24       # k_c per wire [W/K] (heat sink / supports)
    TABLE_ADR = 25         # index of the Everett table in numeric_data (set by finalize)
    TABLE_LEVELS = 26
    TABLE_LO = 27
    TABLE_DU = 28
    H_ANALYTICAL = 29      # 1: use the analytical h instead of the experimental one
    REST_STRESS = 30
    TABLE_KEY = 31         # 48-bit content hash of the Everett table (names its <numeric>)
    THERMAL_DT = 32        # longest heat/phase step [s]; the state advances every N = ⌊THERMAL_DT/Δt⌋ steps


NPARAM = len(Param)
K = preisach.STACK_SIZE


class Slot(enum.IntEnum):
    """Layout of an SMA actuator's activation vector in ``mjData.act``."""

    DTEMP = 0      # T − T∞ [K]  (0 after mj_resetData = ambient)
    XI = 1         # austenite fraction
    NMEM = 2       # number of stored extrema (0 = virgin)
    CLAMPS = 3     # steps with a requested current outside [0, I_max]
    INVALID = 4    # steps with a NaN/inf current request (treated as 0 A)
    STRESS = 5     # wire stress of the last step [MPa]
    STEPS = 6      # physics steps since reset (schedules the multirate heat/phase update)
    MEM = 7        # MEM … MEM+K-1: extrema; MEM+K … MEM+2K-1: running Everett sums


ACTDIM = Slot.MEM + 2 * K
_TABLE_EPS = preisach.REVERSAL_EPS


def set_environment(model: mujoco.MjModel, ids, ambient_c: float | None = None,
                    air_speed_m_s: float | None = None) -> None:
    """Set the ambient temperature [°C] and the air speed [m/s] around the SMA bundles ``ids``.

    ``None`` keeps the model's value.  Both are parameters (``Param.T_AMB``,
    ``Param.AIR_SPEED`` in ``actuator_user``, docs/model.md §5.2) that every step
    reads, so they may change between steps (air flow §2.5, disturbances §6.5).
    The wire state is the temperature above ambient (``Slot.DTEMP``): a cold wire
    (after ``mj_resetData``) starts at the new ambient.
    """
    if ambient_c is not None:
        if not np.isfinite(ambient_c):
            raise ValueError(f"ambient temperature must be a finite number of °C, got {ambient_c!r}")
        model.actuator_user[ids, Param.T_AMB] = ambient_c
    if air_speed_m_s is not None:
        if not (np.isfinite(air_speed_m_s) and air_speed_m_s >= 0):
            raise ValueError(f"air speed must be a finite number ≥ 0 m/s, got {air_speed_m_s!r}")
        model.actuator_user[ids, Param.AIR_SPEED] = air_speed_m_s


# ----------------------------------------------------------------------------- raw memory
@intrinsic
def _addr(typingctx, ptr):
    sig = types.int64(types.voidptr)

    def codegen(context, builder, signature, args):
        return builder.ptrtoint(args[0], context.get_value_type(types.int64))

    return sig, codegen


def _pointer_cast(element_type):
    """An intrinsic ``int64 address → CPointer(element_type)`` (raw access to MuJoCo's arrays)."""
    ptr_type = types.CPointer(element_type)

    @intrinsic
    def cast(typingctx, addr):
        sig = ptr_type(types.int64)

        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], context.get_value_type(ptr_type))

        return sig, codegen

    return cast


_f64p = _pointer_cast(types.float64)
_i32p = _pointer_cast(types.int32)
_i64p = _pointer_cast(types.int64)


# the mjModel/mjData fields the callbacks read, with their C types in the MuJoCo 4 headers
_MODEL_FIELDS = {"nuser_actuator": "int64_t", "opt.timestep": "double", "actuator_user": "double*",
                 "actuator_actadr": "int*", "numeric_data": "double*"}
_DATA_FIELDS = {"act": "double*", "act_dot": "double*", "ctrl": "double*", "actuator_length": "double*"}


def _callback_fields() -> dict[str, tuple[_mjlayout.Field, int]]:
    """The fields the callbacks read and ``sizeof`` of their struct, from MuJoCo's C headers.

    The layout is parsed from the headers of the installed wheel and cross-checked
    against the running library (:func:`_mjlayout.verify`: version, then every size,
    option and array pointer of two probe models); a different MuJoCo, or a field
    whose type is not the one the callbacks read, raises a clear error here, before
    any callback is built.  Every read lies inside its struct: offset + size ≤ sizeof.
    """
    layouts = _mjlayout.parse_headers()
    _mjlayout.verify(layouts, tuple(_MODEL_FIELDS), tuple(_DATA_FIELDS))
    out = {}
    for struct, fields in (("mjModel", _MODEL_FIELDS), ("mjData", _DATA_FIELDS)):
        layout = layouts[struct]
        for name, ctype in fields.items():
            f = layout[name]
            if f.ctype != ctype or not 0 <= f.offset <= layout.size - f.size:
                raise _mjlayout.UnsupportedMuJoCoError(
                    f"{struct}.{name} is {f.ctype} at offset {f.offset} (sizeof {layout.size}) in MuJoCo "
                    f"{mujoco.__version__}; the SMA callbacks read it as {ctype}: unsupported MuJoCo "
                    f"(supported: mujoco>=4,<5)")
            out[name] = (f, layout.size)
    return out


# ----------------------------------------------------------------------------- the step
@njit(cache=True, inline="always")
def wire_strain(p, length) -> float:
    """Strain relative to the austenite length from the actuator length."""
    wire_len = p[Param.REST_LENGTH] + p[Param.LENGTH_SIGN] * (length - p[Param.LENGTH0])
    return wire_len / p[Param.AUSTENITE_LENGTH] - 1.0


@njit(cache=True)
def bundle_force(p, act, length) -> float:
    """Actuator force (negative = tension shortening the wire), Eq. of docs/model.md §4 × N wires."""
    area = 0.25 * np.pi * p[Param.DIAMETER] ** 2
    sigma = mechanics.wire_stress(act[Slot.XI], wire_strain(p, length), p[Param.E_A], p[Param.E_M],
                                  p[Param.EPS_L], p[Param.SIGMA_Y])
    return -p[Param.LENGTH_SIGN] * p[Param.WIRES] * area * sigma


@njit(cache=True, inline="always")
def _residual(table, lo, du, s, cum, n, eps, u, strain, p, temp, xi, mc, mdh, rhs):
    """Energy residual of the implicit step at trial input ``u`` (Eq. 5-1 × Δt) and its slope.

    Returns ``(r, dr/du, T_new)``; r is strictly increasing in u (dr/du ≥ m·c_p)."""
    xi_new, dxi = preisach.trial_output_slope(table, lo, du, s, cum, n, u, eps)
    e_a = p[Param.E_A]
    e_m = p[Param.E_M]
    eps_l = p[Param.EPS_L]
    modulus = e_m + xi_new * (e_a - e_m)
    elastic = strain - eps_l * (1.0 - xi_new)
    sigma = modulus * elastic
    dsigma = (e_a - e_m) * elastic + modulus * eps_l
    if sigma < 0.0:
        sigma = 0.0
        dsigma = 0.0
    elif sigma > p[Param.SIGMA_Y]:
        sigma = p[Param.SIGMA_Y]
        dsigma = 0.0
    c = p[Param.CC_SLOPE]
    temp_new = u + (sigma - p[Param.SIGMA_REF]) / c
    r = mc * (temp_new - temp) + mdh * (xi_new - xi) - rhs
    slope = mc * (1.0 + dsigma * dxi / c) + mdh * dxi
    return r, slope, temp_new


@njit(cache=True)
def sma_step(p, act, act_dot, ctrl, length, dt, table):
    """One physics step of an SMA bundle; writes ``act_dot`` (never ``act``).

    Multirate: the heat balance and phase (slow: thermal time constants ≳ 1 s) are
    advanced every N = ⌊THERMAL_DT/Δt⌋ physics steps by one implicit step of N·Δt,
    and held in between; the force (``bundle_force``) follows the strain every step.
    N = 1 whenever Δt ≥ THERMAL_DT (the test bed at 1 ms)."""
    inv_dt = 1.0 / dt
    i_max = p[Param.I_MAX]
    clamp_inc = 0.0
    invalid_inc = 0.0
    current = ctrl
    if not np.isfinite(current):
        current = 0.0
        invalid_inc = 1.0
    elif current < 0.0:
        current = 0.0
        clamp_inc = 1.0
    elif current > i_max:
        current = i_max
        clamp_inc = 1.0
    n_sub = max(1, int(p[Param.THERMAL_DT] * inv_dt + 1e-9))
    steps = int(act[Slot.STEPS] + 0.5)
    if steps % n_sub != 0:  # between heat/phase updates: only the counters move
        for i in range(act_dot.shape[0]):
            act_dot[i] = 0.0
        act_dot[Slot.STEPS] = inv_dt
        act_dot[Slot.CLAMPS] = clamp_inc * inv_dt
        act_dot[Slot.INVALID] = invalid_inc * inv_dt
        return
    dt = n_sub * dt  # this update covers the next N physics steps
    lo = p[Param.TABLE_LO]
    du = p[Param.TABLE_DU]
    eps = _TABLE_EPS * du * (table.shape[0] - 1)

    t_amb = p[Param.T_AMB]
    dtemp = act[Slot.DTEMP]
    temp = t_amb + dtemp
    xi = act[Slot.XI]
    n_raw = act[Slot.NMEM]
    n = int(n_raw + 0.5)
    s_out = act_dot[Slot.MEM:Slot.MEM + K]
    cum_out = act_dot[Slot.MEM + K:Slot.MEM + 2 * K]
    if n < 1:  # virgin memory after mj_resetData: negative saturation at the grid base
        s_out[0] = lo
        cum_out[0] = 0.0
        s = s_out
        cum = cum_out
        n = 1
    else:
        s = act[Slot.MEM:Slot.MEM + K]
        cum = act[Slot.MEM + K:Slot.MEM + 2 * K]

    diameter = p[Param.DIAMETER]
    rest_len = p[Param.REST_LENGTH]
    area = 0.25 * np.pi * diameter * diameter
    surface = np.pi * diameter * rest_len
    mass = p[Param.DENSITY] * area * rest_len
    rho_e = p[Param.RHO_M] + xi * (p[Param.RHO_A] - p[Param.RHO_M])
    power = current * current * rho_e * rest_len / area
    h = heat.h_total(dtemp, t_amb, diameter, rest_len, p[Param.H_OFFSET], p[Param.H_RISE],
                     p[Param.AIR_SPEED], p[Param.H_ANALYTICAL] > 0.5)
    q_out = (h * surface + p[Param.CONDUCTANCE]) * dtemp
    mc = mass * (p[Param.CP_M] + xi * (p[Param.CP_A] - p[Param.CP_M]))
    mdh = mass * p[Param.LATENT_HEAT]
    rhs = dt * (power - q_out)
    strain = wire_strain(p, length)

    # Newton on the new Preisach input from the explicit (no latent heat) guess; the
    # residual is increasing and piecewise smooth (linear in u within an Everett cell),
    # so a step or two converge; a bracket falls back to bisection across kinks.
    sigma_now = mechanics.wire_stress(xi, strain, p[Param.E_A], p[Param.E_M], p[Param.EPS_L], p[Param.SIGMA_Y])
    u = mechanics.effective_temperature(temp, sigma_now, p[Param.SIGMA_REF], p[Param.CC_SLOPE]) + rhs / mc
    below = -np.inf
    above = np.inf
    tol = 1e-10 * mc  # |ΔT| ≲ 1e-10 K
    for _ in range(60):
        r, slope, _t = _residual(table, lo, du, s, cum, n, eps, u, strain, p, temp, xi, mc, mdh, rhs)
        if abs(r) <= tol:
            break
        if r > 0.0:
            above = u
        else:
            below = u
        u_next = u - r / slope
        if not (below < u_next < above):
            u_next = 0.5 * (below + above) if (np.isfinite(below) and np.isfinite(above)) else u_next
        elif abs(u_next - u) <= 1e-7:
            # a Newton step this small leaves |r| ≲ curvature·1e-14 (exact within an Everett cell)
            u = u_next
            break
        u = u_next

    n_new = preisach.commit(table, lo, du, s, cum, n, u, eps, s_out, cum_out)
    xi_new = cum_out[n_new - 1] if n_new > 1 else 0.0
    if xi_new < 0.0:
        xi_new = 0.0
    elif xi_new > 1.0:
        xi_new = 1.0
    sigma_new = mechanics.wire_stress(xi_new, strain, p[Param.E_A], p[Param.E_M], p[Param.EPS_L], p[Param.SIGMA_Y])
    temp_new = u + (sigma_new - p[Param.SIGMA_REF]) / p[Param.CC_SLOPE]
    # the step's new state, written as rates so that MuJoCo's integration commits it
    for i in range(n_new, K):
        s_out[i] = 0.0
        cum_out[i] = 0.0
    for i in range(2 * K):
        act_dot[Slot.MEM + i] = (act_dot[Slot.MEM + i] - act[Slot.MEM + i]) * inv_dt
    act_dot[Slot.DTEMP] = (temp_new - temp) * inv_dt
    act_dot[Slot.XI] = (xi_new - xi) * inv_dt
    act_dot[Slot.NMEM] = (n_new - n_raw) * inv_dt
    act_dot[Slot.STEPS] = inv_dt
    act_dot[Slot.CLAMPS] = clamp_inc * inv_dt
    act_dot[Slot.INVALID] = invalid_inc * inv_dt
    act_dot[Slot.STRESS] = (sigma_new * 1e-6 - act[Slot.STRESS]) * inv_dt


# ----------------------------------------------------------------------------- callbacks
_lock = threading.Lock()
_callbacks = {}


def _build_callbacks(off: dict[str, int]):
    OFF_ACT = off["act"]
    OFF_ACTDOT = off["act_dot"]
    OFF_CTRL = off["ctrl"]
    OFF_LEN = off["actuator_length"]
    OFF_USER = off["actuator_user"]
    OFF_ACTADR = off["actuator_actadr"]
    OFF_NUMERIC = off["numeric_data"]
    OFF_NUSER = off["nuser_actuator"]
    OFF_DT = off["opt.timestep"]
    sig = types.float64(types.voidptr, types.voidptr, types.int32)

    @njit(inline="always")
    def sma_params(mi, i):
        """Address of actuator i's parameters if it is an SMA bundle, else 0."""
        nuser = _i64p(mi + OFF_NUSER)[0]  # mjtSize
        if nuser < NPARAM:
            return 0
        adr = _i64p(mi + OFF_USER)[0] + 8 * i * nuser
        return adr if _f64p(adr)[0] == MAGIC else 0  # Param.MAGIC = 0

    @njit(inline="always")
    def act_of(mi, di, i, offset):
        """Actuator i's slice of d->act (offset OFF_ACT) or d->act_dot (OFF_ACTDOT)."""
        adr = _i32p(_i64p(mi + OFF_ACTADR)[0])[i]
        return carray(_f64p(_i64p(di + offset)[0] + 8 * adr), (ACTDIM,))

    @cfunc(sig, nopython=True)
    def act_dyn(m, d, i):
        mi = _addr(m)
        di = _addr(d)
        pa = sma_params(mi, i)
        if pa == 0:
            return 0.0
        p = carray(_f64p(pa), (NPARAM,))
        ctrl = _f64p(_i64p(di + OFF_CTRL)[0])[i]
        length = _f64p(_i64p(di + OFF_LEN)[0])[i]
        dt = _f64p(mi + OFF_DT)[0]
        nl = int(p[Param.TABLE_LEVELS])
        table = carray(_f64p(_i64p(mi + OFF_NUMERIC)[0] + 8 * int(p[Param.TABLE_ADR])), (nl, nl))
        sma_step(p, act_of(mi, di, i, OFF_ACT), act_of(mi, di, i, OFF_ACTDOT), ctrl, length, dt, table)
        return 0.0

    @cfunc(sig, nopython=True)
    def act_bias(m, d, i):
        mi = _addr(m)
        di = _addr(d)
        pa = sma_params(mi, i)
        if pa == 0:
            return 0.0
        length = _f64p(_i64p(di + OFF_LEN)[0])[i]
        return bundle_force(carray(_f64p(pa), (NPARAM,)), act_of(mi, di, i, OFF_ACT), length)

    return act_dyn, act_bias


def install() -> None:
    """Install the SMA callbacks as MuJoCo's (process-global) actuator callbacks.

    Idempotent.  Replaces any other ``mjcb_act_dyn``/``mjcb_act_bias``; actuators
    that are not SMA bundles (no marker in ``actuator_user``) get zero from them.
    """
    with _lock:
        if "dyn" not in _callbacks:
            offsets = {name: f.offset for name, (f, _size) in _callback_fields().items()}
            dyn, bias = _build_callbacks(offsets)
            _callbacks["dyn"], _callbacks["bias"] = dyn, bias
        mujoco.set_mjcb_act_dyn(_callbacks["dyn"].ctypes)
        mujoco.set_mjcb_act_bias(_callbacks["bias"].ctypes)


def uninstall() -> None:
    mujoco.set_mjcb_act_dyn(None)
    mujoco.set_mjcb_act_bias(None)


# ----------------------------------------------------------------------------- building
def _table_key(table: preisach.EverettTable) -> int:
    h = hashlib.sha1(np.ascontiguousarray(table.values).tobytes())
    h.update(np.array([table.lo, table.du]).tobytes())
    return int(h.hexdigest()[:12], 16)


def _table_name(key: int) -> str:
    return f"sma_everett_{key:012x}"


_plant_tables: dict[WireMaterial, tuple[preisach.EverettTable, int]] = {}
#: Tables kept per process (≈ 1.8 MB each): the few materials a study uses stay cached, while a
#: calibration, which builds a new material for every model evaluation, does not grow memory.
PLANT_TABLE_CACHE = 32


def plant_table(material: WireMaterial) -> preisach.EverettTable:
    """The plant's Everett table of a material (built once per process while it is cached)."""
    return _plant_table_and_key(material)[0]


def _plant_table_and_key(material: WireMaterial) -> tuple[preisach.EverettTable, int]:
    entry = _plant_tables.pop(material, None)
    if entry is None:
        table = preisach.plant_everett(material)
        entry = (table, _table_key(table))
        while len(_plant_tables) >= PLANT_TABLE_CACHE:
            del _plant_tables[next(iter(_plant_tables))]  # the least recently used
    _plant_tables[material] = entry
    return entry


def add_bundle(spec: mujoco.MjSpec, name: str, *, tendon: str | None = None, joint: str | None = None,
               wires: int, material: "str | WireMaterial" = "150um", gear: float = 1.0,
               bundle_length_m: float = 0.066, length_sign: float = 1.0, rest_stress_pa: float = 70e6,
               temp_amb_c: float = 21.0, air_speed_m_s: float = 0.0, conductance_w_k: float = 0.0,
               analytical_h: bool = False, thermal_dt_s: float = 0.001):
    """Add an SMA bundle actuator to ``spec`` on a tendon (or joint) transmission.

    Actuator length = ``gear`` × transmission length; the wire is
    ``bundle_length_m`` long (cold, pre-stretched by ``rest_stress_pa``) when the
    model is at ``qpos0``, and its length changes by ``length_sign`` × the change
    of the actuator length.  The control input is the bundle current [A].
    ``thermal_dt_s`` (≤ 2 ms) is the longest heat/phase step; shorter physics
    steps advance the thermal state every ⌊thermal_dt_s/Δt⌋ steps.
    Call :func:`finalize` on the compiled model (or use :func:`compile_spec`).
    """
    mat = get_material(material)
    if (tendon is None) == (joint is None):
        raise ValueError(f"bundle {name!r}: give exactly one of tendon= or joint=")
    if isinstance(wires, bool) or not isinstance(wires, (int, np.integer)) or wires < 1:
        raise ValueError(f"bundle {name!r}: wire count must be a positive integer, got {wires!r}")
    for key, value in (("bundle_length_m", bundle_length_m), ("gear", gear), ("rest_stress_pa", rest_stress_pa)):
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"bundle {name!r}: {key} must be positive and finite, got {value!r}")
    if length_sign not in (1.0, -1.0, 1, -1):
        raise ValueError(f"bundle {name!r}: length_sign must be +1 or -1")
    if not 0 < thermal_dt_s <= 0.002:
        raise ValueError(f"bundle {name!r}: thermal_dt_s must be in (0, 2 ms] (the validated range), got {thermal_dt_s!r}")
    if air_speed_m_s < 0 or conductance_w_k < 0:
        raise ValueError(f"bundle {name!r}: air speed and conductance must be ≥ 0")

    table, key = _plant_table_and_key(mat)
    tname = _table_name(key)
    if spec.nuser_actuator not in (-1, 0, NPARAM) and spec.nuser_actuator < NPARAM:
        raise ValueError(f"spec has nuser_actuator={spec.nuser_actuator} < {NPARAM} needed by SMA bundles")
    spec.nuser_actuator = max(NPARAM, spec.nuser_actuator)
    if all(nm.name != tname for nm in spec.numerics):
        spec.add_numeric(name=tname, data=table.values.ravel(), size=table.values.size)

    user = np.zeros(spec.nuser_actuator)
    user[Param.MAGIC] = MAGIC
    user[Param.WIRES] = wires
    user[Param.DIAMETER] = mat.diameter_m
    user[Param.REST_LENGTH] = bundle_length_m
    user[Param.AUSTENITE_LENGTH] = mechanics.austenite_length_m(bundle_length_m, rest_stress_pa, mat)
    user[Param.LENGTH0] = np.nan  # set by finalize()
    user[Param.LENGTH_SIGN] = float(length_sign)
    user[Param.DENSITY] = mat.density_kg_m3
    user[Param.LATENT_HEAT] = mat.latent_heat_j_kg
    user[Param.CP_M] = mat.cp_martensite_j_kgk
    user[Param.CP_A] = mat.cp_austenite_j_kgk
    user[Param.RHO_M] = mat.resistivity_martensite_ohm_m
    user[Param.RHO_A] = mat.resistivity_austenite_ohm_m
    user[Param.E_A] = mat.youngs_austenite_pa
    user[Param.E_M] = mat.youngs_martensite_pa
    user[Param.EPS_L] = mat.transformation_strain
    user[Param.CC_SLOPE] = mat.clausius_clapeyron_pa_k
    user[Param.SIGMA_REF] = mat.reference_stress_pa
    user[Param.SIGMA_Y] = mat.yield_stress_pa
    user[Param.T_AMB] = temp_amb_c
    user[Param.I_MAX] = mat.max_current_a
    user[Param.H_OFFSET] = mat.h_offset_w_m2k
    user[Param.H_RISE] = mat.h_rise_k
    user[Param.AIR_SPEED] = air_speed_m_s
    user[Param.CONDUCTANCE] = conductance_w_k
    user[Param.TABLE_ADR] = np.nan  # set by finalize()
    user[Param.TABLE_LEVELS] = table.levels
    user[Param.TABLE_LO] = table.lo
    user[Param.TABLE_DU] = table.du
    user[Param.H_ANALYTICAL] = 1.0 if analytical_h else 0.0
    user[Param.REST_STRESS] = rest_stress_pa
    user[Param.TABLE_KEY] = key
    user[Param.THERMAL_DT] = thermal_dt_s

    act = spec.add_actuator()
    act.name = name
    if tendon is not None:
        act.trntype = mujoco.mjtTrn.mjTRN_TENDON
        act.target = tendon
    else:
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.target = joint
    act.gear = [gear, 0, 0, 0, 0, 0]
    act.dyntype = mujoco.mjtDyn.mjDYN_USER
    act.actdim = ACTDIM
    act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
    act.gainprm = [0.0] * 10
    act.biastype = mujoco.mjtBias.mjBIAS_USER
    # ctrlrange carries I_max for dm_control's action_spec; the callback reads the raw
    # request and does the clamping itself, so that it can count and report it.
    act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    act.ctrlrange = [0.0, mat.max_current_a]
    act.userdata = user.tolist()
    act.info = f"SMA bundle: {wires} x {mat.name} Flexinol, {bundle_length_m * 1e3:.1f} mm"
    return act


def sma_actuator_ids(model: mujoco.MjModel) -> np.ndarray:
    if model.nuser_actuator < NPARAM:
        return np.zeros(0, dtype=int)
    return np.nonzero(model.actuator_user[:, Param.MAGIC] == MAGIC)[0]


def finalize(model: mujoco.MjModel) -> mujoco.MjModel:
    """Resolve table addresses and rest lengths of the SMA bundles in a compiled model."""
    ids = sma_actuator_ids(model)
    if ids.size == 0:
        return model
    if model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4:
        raise ValueError("SMA bundles need the Euler, implicit or implicitfast integrator (not RK4)")
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    mujoco.mj_tendon(model, data)
    mujoco.mj_transmission(model, data)
    for i in ids:
        user = model.actuator_user[i]
        name = _table_name(int(user[Param.TABLE_KEY]))
        try:
            k = model.numeric(name).id
        except KeyError:
            raise ValueError(f"actuator {model.actuator(i).name!r}: its Everett table {name!r} "
                             "is missing from the model") from None
        levels = int(user[Param.TABLE_LEVELS])
        if model.numeric_size[k] != levels * levels:
            raise ValueError(f"numeric {name!r} has {model.numeric_size[k]} values, expected {levels ** 2}")
        user[Param.TABLE_ADR] = model.numeric_adr[k]
        user[Param.LENGTH0] = data.actuator_length[i]
    return model


def compile_spec(spec: mujoco.MjSpec) -> mujoco.MjModel:
    """``spec.compile()`` + :func:`finalize`."""
    return finalize(spec.compile())


# ----------------------------------------------------------------------------- readouts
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
