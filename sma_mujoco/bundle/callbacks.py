"""The SMA bundles' native MuJoCo callbacks (numba ``cfunc``, docs/model.md §5.6).

An SMA bundle is a ``<general>`` actuator with ``dyntype="user"`` and
``biastype="user"``; :func:`install` makes two compiled callbacks MuJoCo's
(process-global) ``mjcb_act_dyn`` (:func:`~sma_mujoco.bundle.kernel.sma_step`) and
``mjcb_act_bias`` (:func:`~sma_mujoco.bundle.kernel.bundle_force`).  Hence ``mj_step``
from any caller (plain ``mujoco``, dm_control, a viewer) advances the bundle, and
repeated ``mj_forward`` calls are idempotent.  Use the Euler, implicit or implicitfast
integrators (RK4 would mix the stages).

The callbacks find the parameters and state through the ``mjModel``/``mjData`` field
offsets that ``mujoco.introspect`` describes (:mod:`.mjlayout`: laid out once per
process and cross-checked against the running library; no read outside a struct, no
per-data registration), so copies of models and data made by any library work
unchanged.
"""
from __future__ import annotations

import threading

import mujoco
from numba import carray, cfunc, njit, types
from numba.extending import intrinsic

from sma_mujoco.bundle import mjlayout as _mjlayout
from sma_mujoco.bundle.kernel import bundle_force, sma_step
from sma_mujoco.bundle.params import ACTDIM, MAGIC, NPARAM, Param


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


# the mjModel/mjData fields the callbacks read, with their C types in MuJoCo 4
_MODEL_FIELDS = {"nuser_actuator": "int64_t", "opt.timestep": "double", "actuator_user": "double*",
                 "actuator_actadr": "int*", "numeric_data": "double*"}
_DATA_FIELDS = {"act": "double*", "act_dot": "double*", "ctrl": "double*", "actuator_length": "double*"}


def _callback_fields() -> dict[str, tuple[_mjlayout.Field, int]]:
    """The fields the callbacks read and ``sizeof`` of their struct, from ``mujoco.introspect``.

    The layout is built from the struct description of the installed bindings and cross-checked
    against the running library (:func:`_mjlayout.verify`: version, then every size,
    option and array pointer of two probe models); a different MuJoCo, or a field
    whose type is not the one the callbacks read, raises a clear error here, before
    any callback is built.  Every read lies inside its struct: offset + size ≤ sizeof.
    """
    layouts = _mjlayout.struct_layouts()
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
