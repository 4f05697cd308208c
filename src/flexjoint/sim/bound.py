"""One controller sample bound to its records once: the step API's compiled call.

Calling a compiled function from Python unboxes every argument on every call. The
step API's sample (:func:`flexjoint.sim.engine.controller_sample`) takes the
controller's, trigger's, reference's and saturation's records (for ETABTC with
trigger (54), about 50 fields with arrays among them) and a dozen buffers: their
unboxing alone cost about 2 us of a 6 us sample. Here the records and buffers are
stored once in a numba ``StructRef`` (:func:`bind`), so each call passes one
pointer, the measurement and the sample index (:func:`bound_step`), and the
measurement check, the sample and the step guard of :mod:`flexjoint.stepper` run
in that one compiled call. The numbers are those of ``controller_sample``, bit for
bit: this module adds no arithmetic of its own except the clock ``t = k m h``,
computed as the engine computes it.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numba
from numba import njit
from numba.core import types
from numba.experimental import structref

from .._numba_cache import entry_point
from .engine import controller_sample

__all__ = ["Bound", "bind", "bound_step", "step_entry", "MEASUREMENT", "STEP_OK", "STEP_BAD_INPUT",
           "STEP_BAD_OUTPUT"]

#: :func:`bound_step` status: the sample was taken.
STEP_OK = 0
#: The measurement has a NaN, infinite or out-of-bound entry; nothing changed.
STEP_BAD_INPUT = 1
#: The sample produced a non-finite command or state; the state was rolled back.
STEP_BAD_OUTPUT = 2


@structref.register
class BoundType(types.StructRef):
    """numba type of :class:`Bound` (its fields' types, literals widened)."""

    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class Bound(structref.StructRefProxy):
    """A sample's records and buffers, held by compiled code (see :func:`bind`)."""


_FIELDS = ("ctrl", "trig", "ref", "sat", "T_s", "m", "h", "bound",
           "xm", "xc", "mem", "ts", "hold", "ws", "state", "backup", "n_check")
# (not "st": the constructor numba generates names its instance "st")
structref.define_proxy(Bound, BoundType, list(_FIELDS))


@njit(cache=True)
def bind(ctrl, trig, ref, sat, T_s, m, h, bound, xm, xc, mem, ts, hold, ws, state, backup, n_check):
    """Hold the records and buffers of one runtime (the buffers by reference, not copied).

    ``xm`` is the measurement buffer; ``xc, mem, ts, hold`` and the workspace
    ``ws`` are views into ``state``, the runtime's whole mutable state, whose first
    ``n_check`` entries must stay finite; ``backup`` is its copy from before the
    last sample. ``m, h``: samples are at ``t = k m h`` (s); ``bound``: the
    largest measurement entry accepted.
    """
    return Bound(ctrl, trig, ref, sat, T_s, m, h, bound, xm, xc, mem, ts, hold, ws, state, backup, n_check)


@njit(cache=True)
def bound_step(b, x, k, advance):
    """Sample ``k`` from measurement ``x``: returns ``(status, index, u_hat, u_c, cause)``.

    ``u_hat, u_c, cause`` are those of the first actuator; with several, all of
    them are in ``ws.u_hat``, ``hold`` and ``ws.cause``.

    ``STEP_BAD_INPUT``: entry ``index`` of ``x`` is NaN, infinite or beyond
    ``bound`` (nothing changed). ``STEP_BAD_OUTPUT``: an output or a state came
    out non-finite and ``state`` was restored from ``backup``. ``STEP_OK``: the
    sample was taken (:func:`~flexjoint.sim.engine.controller_sample`) and
    ``backup`` now equals ``state``.
    """
    xm = b.xm
    for j in range(x.shape[0]):
        v = x[j]
        if not abs(v) <= b.bound:  # also catches NaN
            return STEP_BAD_INPUT, j, 0.0, b.hold[0], 0
        xm[j] = v
    u_hat, cause, _ = controller_sample(b.ctrl, b.trig, b.ref, b.sat, b.T_s, k, k * b.m * b.h, xm,
                                        b.xc, b.mem, b.ts, b.hold, advance, b.ws)
    st, bak = b.state, b.backup
    ok = True
    for v in b.ws.u_hat:  # every actuator's output (u_hat is the first one)
        ok = ok and math.isfinite(v)
    j = 0
    while ok and j < b.n_check:
        ok = math.isfinite(st[j])
        j += 1
    if not ok:
        for i in range(st.shape[0]):
            st[i] = bak[i]
        return STEP_BAD_OUTPUT, -1, u_hat, b.hold[0], 0
    for i in range(st.shape[0]):
        bak[i] = st[i]
    return STEP_OK, -1, u_hat, b.hold[0], cause


# called from Python (flexjoint.stepper): entry points whose compiled callees are the twins the
# engine uses too (flexjoint._numba_cache.entry_point)
bind = entry_point(bind)
bound_step = entry_point(bound_step)

#: numba type of the measurement :func:`step_entry`'s function takes: any vector of native float64
#: (``np.dtype(np.float64)``), strided or not, read-only or not, aligned or not (it is only read).
MEASUREMENT = types.Array(types.float64, 1, "A", readonly=True, aligned=False)


def step_entry(b: Bound) -> Callable:
    """:func:`bound_step` compiled for ``b``'s type: the function, called without numba's dispatch.

    A call through the dispatcher first types every argument to pick the compiled version; a
    StructRef is typed in Python (numba's ``typeof`` fallback, not its C fast path), which cost
    about 1.8 us of a 4.4 us ETABTC sample (docs/performance.md, "Step API"). The function
    returned here is numba's compiled entry point for the one signature
    ``(type of b, MEASUREMENT, int64, bool)`` (loaded from the cache or compiled, as a first
    dispatched call would): it converts its arguments but checks none of their numba types, so
    the caller must pass ``b`` itself, a measurement that is a :class:`numpy.ndarray` of
    :data:`MEASUREMENT` (one dimension, native float64) and of ``b``'s state size
    (:mod:`flexjoint.stepper` checks these before every call), an int and a bool.
    """
    return bound_step.compile((numba.typeof(b), MEASUREMENT, types.int64, types.boolean))
