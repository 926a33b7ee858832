"""The source of the SMA bundles' native callbacks, compiled once per MuJoCo build (docs/model.md §5.6).

Not imported as it is: :func:`sma_mujoco.bundle.callbacks.install` writes a copy of this
file with the running MuJoCo's struct offsets as literals in place of the ``OFF_*``
line below (a module in numba's cache directory, named by a hash of this source, the
package sources, the MuJoCo version and the offsets) and compiles the two callbacks of
that copy with numba's on-disk cache.  A later process with the same build loads them
from the cache instead of compiling them; an edit of the package, another MuJoCo or
other offsets name another copy, compiled once.  The offsets are those of
:func:`~sma_mujoco.bundle.callbacks._callback_fields` (from ``mujoco.introspect``,
verified against the running library in every process before a callback is made).
"""
from numba import carray, njit, types

from sma_mujoco.bundle.callbacks import _addr, _f64p, _i32p, _i64p
from sma_mujoco.bundle.kernel import bundle_force, sma_step
from sma_mujoco.bundle.params import ACTDIM, MAGIC, NPARAM, Param

# byte offsets of the fields the callbacks read (mjModel: OFF_NUSER … OFF_NUMERIC, mjData: the rest)
OFF_ACT = OFF_ACTDOT = OFF_CTRL = OFF_LEN = OFF_USER = OFF_ACTADR = OFF_NUMERIC = OFF_NUSER = OFF_DT = -1  # <offsets>

#: The callbacks' C signature: ``mjtNum (*)(const mjModel*, const mjData*, int)``.
SIGNATURE = types.float64(types.voidptr, types.voidptr, types.int32)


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


def act_dyn(m, d, i):
    """``mjcb_act_dyn``: one physics step of SMA bundle i (:func:`~sma_mujoco.bundle.kernel.sma_step`)."""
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


def act_bias(m, d, i):
    """``mjcb_act_bias``: the force of SMA bundle i (:func:`~sma_mujoco.bundle.kernel.bundle_force`)."""
    mi = _addr(m)
    di = _addr(d)
    pa = sma_params(mi, i)
    if pa == 0:
        return 0.0
    length = _f64p(_i64p(di + OFF_LEN)[0])[i]
    return bundle_force(carray(_f64p(pa), (NPARAM,)), act_of(mi, di, i, OFF_ACT), length)
