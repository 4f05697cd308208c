"""The compiled hybrid engine: continuous plant, sampled controller, event-held actuator.

Time is ``t = (k m + i) h``: fixed RK4 steps of length ``h``, ``m`` steps
per controller sample ``T_s = m h`` (the one sample period of every path:
:attr:`flexjoint.config.SimOptions.T_s`). At every sample ``k``:

1. the controller sees the measurement ``x_m = x + n_k`` (noise held over
   the sample) and the reference, and computes ``u_hat`` (its memory may
   update);
2. the trigger decides whether the actuator takes ``u_hat`` (the first
   sample always does); otherwise the held command ``u_c`` stays;
3. the actuator applies ``u = sat(u_c)``, constant until the next sample
   (zero-order hold);
4. the plant, and in ``joint`` mode the controller's continuous states
   (filters, adaptive estimates), are integrated together over ``m`` RK4
   steps. In ``sampled`` mode the controller states instead advance by one
   RK4 step of length ``T_s`` with the measurement held (exactly what the
   step API does, :func:`advance_controller`), and the plant alone is
   integrated.

Steps 1-3 are :func:`controller_sample`, the one definition of a sample
shared by this engine, the step API (:mod:`flexjoint.stepper`) and the
Python hybrid loop of the other plant back-ends (:mod:`flexjoint.sim.loop`).

Every compiled function takes typed records (:mod:`flexjoint.records`):
``plant``, ``ctrl``, ``trig``, ``sat``, ``ref`` (the components' fields by
name) and ``opts`` (:meth:`flexjoint.config.SimOptions.record`); the kinds'
functions are chosen from the records' types (:mod:`flexjoint.registry`).
The plant state has ``nx = 4 n`` entries for ``n`` joints, in the order
link positions, link velocities, rotor positions, rotor velocities
(``[q_1..q_n, q_1'..q_n', theta_1..theta_n, theta_1'..theta_n']``; for one
joint ``[q, q', q_m, q_m']``); the input has ``n`` entries. ``u_hat``, the held
command ``hold``, the applied ``u`` and the update ``cause`` are arrays of
``n`` (one per actuator), the reference ``yd`` an array ``(n, N_DERIV)`` (one
row per joint). One-joint kinds see joint 0 only (:mod:`flexjoint.registry`),
so a one-joint run does exactly the arithmetic it always did.

After every RK4 step the state is checked: a non-finite value, or one above
``bound`` in magnitude, stops the run with status ``DIVERGED``, the time,
and the index of the signal: plant states ``0 .. nx-1``, then controller
states ``nx .. nx+nc-1``, then ``u_hat`` of actuator ``i`` at ``nx + nc + i``
(:func:`flexjoint.sim.simulate.signal_names`). Rows recorded up to that point are kept. With
``sim.record_every = r`` only every ``r``-th sample is recorded (and the
last one); the metrics are computed on the recorded rows.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from .._numba_cache import entry_point
from ..config import JOINT
from ..network.channel import channel_command, channel_sensor
from ..reference import N_DERIV
from ..registry import ctrl_eval_vec, ctrl_init_vec, plant_rhs, ref_eval_vec
from ..saturation import saturate_of
from ..triggers.base import trig_check_vec

__all__ = [
    "run_kernel",
    "controller_sample",
    "controller_init",
    "controller_output",
    "advance_controller",
    "rk4_plant_step",
    "Workspace",
    "new_workspace",
    "OK",
    "DIVERGED",
]

OK, DIVERGED = 0, 1


class Workspace(NamedTuple):
    """Per-sample buffers of the controller: reference, outputs, diagnostics, RK4 stages."""

    yd: np.ndarray  # (n, N_DERIV) reference and derivatives of each joint at the sample
    dxc: np.ndarray  # (nc,) controller state derivative
    diag: np.ndarray  # (n_diag,) diagnostics of the sample
    k1: np.ndarray  # (nc,) RK4 stages of advance_controller
    k2: np.ndarray
    k3: np.ndarray
    k4: np.ndarray
    tmp: np.ndarray  # (nc,)
    wdiag: np.ndarray  # (n_diag,) diagnostics of the intermediate stages (discarded)
    u_hat: np.ndarray  # (n,) control law output of the sample, N m
    wu: np.ndarray  # (n,) outputs of the intermediate stages (discarded)
    cause: np.ndarray  # (n,) int64 update cause of each actuator at the sample
    yds: np.ndarray  # (n, N_DERIV) reference of the later RK4 stages of advance_controller


@njit(cache=True)
def new_workspace(nc, n_diag, nu):
    """A zeroed :class:`Workspace`: ``nc`` controller states, ``n_diag`` diagnostics, ``nu`` actuators."""
    return Workspace(
        np.zeros((nu, N_DERIV)), np.zeros(nc), np.zeros(n_diag), np.zeros(nc), np.zeros(nc),
        np.zeros(nc), np.zeros(nc), np.zeros(nc), np.zeros(n_diag), np.zeros(nu), np.zeros(nu),
        np.zeros(nu, dtype=np.int64), np.zeros((nu, N_DERIV)),
    )


@njit(cache=True, _nrt=False)
def _joint_deriv(plant, ctrl, ref, nx, nc, t, y, u, nrow, dy, xm, yd, mem, diag, wu):
    """Right-hand side of the joint plant + controller state ``y = [x, xc]``."""
    plant_rhs(plant, y[:nx], u, dy[:nx])
    if nc > 0:
        ref_eval_vec(ref, t, yd)
        for j in range(nx):
            xm[j] = y[j] + nrow[j]
        ctrl_eval_vec(ctrl, t, xm, yd, y[nx:], mem, nc < 0, dy[nx:], diag, wu)  # runtime False


@njit(cache=True, inline="always", error_model="numpy")
def rk4_plant_step(plant, x, u, h, k1, k2, k3, k4, tmp) -> None:
    """One classical RK4 step of the plant alone with constant input ``u`` (in place).

    The engine's step for every plant kind (the hybrid loop below, the network
    plant glue and the tests' step drivers), through the registry's
    ``plant_rhs`` on the kind's record, scratch ``k1..k4``, ``tmp`` from the
    workspace. :func:`flexjoint.robots.elastic.rk4_step` is the robot layer's
    copy on a :class:`~flexjoint.robots.elastic.RobotRecord` (its own rhs, its
    own scratch): that layer sits below this module (this module imports it
    through the plant kinds), so it cannot call this step; see its docstring.
    """
    n = x.shape[0]
    plant_rhs(plant, x, u, k1)
    for j in range(n):
        tmp[j] = x[j] + 0.5 * h * k1[j]
    plant_rhs(plant, tmp, u, k2)
    for j in range(n):
        tmp[j] = x[j] + 0.5 * h * k2[j]
    plant_rhs(plant, tmp, u, k3)
    for j in range(n):
        tmp[j] = x[j] + h * k3[j]
    plant_rhs(plant, tmp, u, k4)
    for j in range(n):
        x[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])


# inlined into controller_sample, its one compiled caller: one compiled copy of the law's four
# stage calls fewer (the first compilation about 10 % shorter, the sampled engine faster; measured
# with benchmarks/bench_first_call.py, docs/performance.md "First call")
@njit(cache=True, inline="always", error_model="numpy")
def advance_controller(ctrl, ref, t, T, xm, xc, mem, ws) -> None:
    """Advance the controller states ``xc`` over ``[t, t + T]`` by one RK4 step, ``xm`` held.

    ``ws.yd`` must hold ``y_d(t)`` (the sample's, :func:`controller_sample`) and keeps it;
    the later stages' references go to ``ws.yds``.
    """
    nc = xc.shape[0]
    if nc == 0:
        return
    k1, k2, k3, k4, tmp, diag, wu = ws.k1, ws.k2, ws.k3, ws.k4, ws.tmp, ws.wdiag, ws.wu
    # a runtime False, not the literal: numba compiles a separate specialisation of every
    # controller for each *literal* boolean it is called with
    no = nc < 0
    ctrl_eval_vec(ctrl, t, xm, ws.yd, xc, mem, no, k1, diag, wu)  # the first stage at the sample's y_d(t)
    for j in range(nc):
        tmp[j] = xc[j] + 0.5 * T * k1[j]
    yd = ws.yds
    ref_eval_vec(ref, t + 0.5 * T, yd)
    ctrl_eval_vec(ctrl, t + 0.5 * T, xm, yd, tmp, mem, no, k2, diag, wu)
    for j in range(nc):
        tmp[j] = xc[j] + 0.5 * T * k2[j]
    ctrl_eval_vec(ctrl, t + 0.5 * T, xm, yd, tmp, mem, no, k3, diag, wu)
    for j in range(nc):
        tmp[j] = xc[j] + T * k3[j]
    ref_eval_vec(ref, t + T, yd)
    ctrl_eval_vec(ctrl, t + T, xm, yd, tmp, mem, no, k4, diag, wu)
    for j in range(nc):
        xc[j] += T / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])


@njit(cache=True)
def controller_init(ctrl, ref, xm, xc, mem, ts, hold, ws) -> None:
    """Start a run at ``t = 0`` from measurement ``xm``: zero the memory, the trigger state and the hold."""
    mem[:] = 0.0
    ts[:] = 0.0
    hold[:] = 0.0
    xc[:] = 0.0
    ref_eval_vec(ref, 0.0, ws.yd)
    ctrl_init_vec(ctrl, 0.0, xm, ws.yd, xc, mem)


@njit(cache=True, error_model="numpy", _nrt=False)
def controller_sample(ctrl, trig, ref, sat, T_s, k, t, xm, xc, mem, ts, hold, advance, ws):
    """Everything that happens at controller sample ``k``; returns ``(u_hat[0], cause[0], updated)``.

    Evaluates the control law on the measurement ``xm`` (its memory may
    update) into ``ws.u_hat``, asks the trigger whether each actuator takes
    its output (the first sample always does) into ``ws.cause``, updates the
    held commands ``hold[i]`` of the actuators with a cause, and with
    ``advance`` moves the controller states over ``[t, t + T_s]`` with ``xm``
    held (:func:`advance_controller`). ``ws.yd`` and ``ws.diag`` hold the
    sample's reference and diagnostics afterwards; ``updated`` is the number
    of actuators updated. Shared by the engine, the step API and the Python
    hybrid loop.
    """
    yd = ws.yd
    u_hat = ws.u_hat
    cause = ws.cause
    ref_eval_vec(ref, t, yd)
    ctrl_eval_vec(ctrl, t, xm, yd, xc, mem, k >= 0, ws.dxc, ws.diag, u_hat)  # runtime True
    trig_check_vec(trig, ts, k == 0, k, t, T_s, xm, yd, u_hat, hold, sat, cause)
    updated = 0
    for i in range(hold.shape[0]):
        if cause[i] != 0:
            hold[i] = u_hat[i]
            updated += 1
    if advance:  # ws.yd keeps y_d(t) (the stages evaluate the reference into ws.yds)
        advance_controller(ctrl, ref, t, T_s, xm, xc, mem, ws)
    return u_hat[0], cause[0], updated


# inlined into run_kernel (the final row) for the same reason; the step API calls its entry point
@njit(cache=True, inline="always", error_model="numpy")
def controller_output(ctrl, ref, t, xm, xc, mem, ws) -> float:
    """The control law's output at ``t`` into ``ws.u_hat`` (returns ``u_hat[0]``); no trigger, no hold.

    What the final recorded row holds. Evaluated as at a sample (``mem`` may
    change: pass a copy to keep it); ``ws.cause`` is set to zeros.
    """
    ref_eval_vec(ref, t, ws.yd)
    ctrl_eval_vec(ctrl, t, xm, ws.yd, xc, mem, xc.shape[0] >= 0, ws.dxc, ws.diag, ws.u_hat)  # runtime True
    ws.cause[:] = 0
    return ws.u_hat[0]


@njit(cache=True, inline="always", error_model="numpy")
def _bad(y, bound):
    """Index of the first non-finite or out-of-bound entry of ``y``, or -1."""
    for j in range(y.shape[0]):
        v = y[j]
        if not (abs(v) <= bound):  # also catches NaN
            return j
    return -1


# _nrt=False: numba counts no references here (it allocates nothing): the view of the plant
# state cost an atomic increment and decrement per RK4 step inside run_kernel (docs/performance.md)
@njit(cache=True, error_model="numpy", _nrt=False)
def _plant_sample(plant, y, nx, u, h, m, bound, k1, k2, k3, k4, tmp):
    """The plant's ``m`` RK4 steps over one sample (``y[:nx]`` in place), each followed by the bound check.

    Returns ``(i, signal)`` of the first step ``i`` after which entry ``signal`` of ``y``
    is non-finite or beyond ``bound``, or ``(m, -1)``.
    """
    xp = y[:nx]
    for i in range(m):
        rk4_plant_step(plant, xp, u, h, k1, k2, k3, k4, tmp)
        bad = _bad(y, bound)
        if bad >= 0:
            return i, bad
    return m, -1


@njit(cache=True, error_model="numpy", nogil=True)
def run_kernel(plant, ctrl, trig, sat, ref, opts, x0, noise, out, sizes, net, chan):
    """Run one closed loop and fill the recording ``out`` (a :class:`~flexjoint.sim.simulate.Recording`).

    ``opts`` is :meth:`flexjoint.config.SimOptions.record`; ``x0`` the
    initial plant state (``nx`` entries); ``noise`` the measurement noise,
    one row per sample or a single row; ``sizes = (n_mem, n_diag, n_ts)``
    the controller's memory and diagnostics and the trigger's state sizes
    (``n_mem``, ``len(diag_names)`` of the controller, ``state_size`` of the
    trigger); ``net``, ``chan`` the controller-actuator channel
    (:func:`flexjoint.network.channel.channel_setup`, one actuator only), or
    ``None`` and ``None`` for an ideal wire: numba prunes the ``is not None``
    branches of that specialisation at compile time, so the channel costs
    nothing when off). The number of actuators is ``out.u_hat.shape[1]``.

    Returns ``(status, rows, t_stop, signal, transmissions)``: ``rows``
    recorded rows, ``t_stop`` the time the run ended, ``signal`` the index of
    the offending signal when ``status == DIVERGED`` (else -1),
    ``transmissions`` the samples at which at least one actuator was updated
    (recorded or not); ``out.updates[i]`` counts actuator ``i``'s updates.

    It releases the GIL (``nogil``): runs of their own records and
    recordings go on threads of one process at the same time
    (:class:`flexjoint.jobs.executor.LocalExecutor` with ``threads=True``,
    a Dask worker's threads). It writes nothing but ``out``, its own
    buffers and a record's declared scratch arrays, so two threads must not
    share one run's records or recording.
    """
    h, m, n_samples, bound = opts.h, opts.steps_per_sample, opts.n_samples, opts.divergence_bound
    every = opts.record_every
    T_s = opts.T_s
    joint = opts.controller_integration == JOINT
    nx = x0.shape[0]
    nc = out.xc.shape[1]
    nu = out.u_hat.shape[1]
    ny = nx + nc
    y = np.zeros(ny)
    for j in range(nx):
        y[j] = x0[j]
    k1 = np.zeros(ny)
    k2 = np.zeros(ny)
    k3 = np.zeros(ny)
    k4 = np.zeros(ny)
    tmp = np.zeros(ny)
    xm = np.zeros(nx)
    xm_s = np.zeros(nx)
    n_mem, n_diag, n_ts = sizes
    ws = new_workspace(nc, max(n_diag, 1), nu)
    mem = np.zeros(max(n_mem, 1))
    ts = np.zeros(max(n_ts, 1))
    hold = np.zeros(nu)
    uc = np.zeros(nu)
    u = np.zeros(nu)
    u_hat = ws.u_hat
    cause = ws.cause
    upd = out.updates
    upd[:] = 0
    noisy = noise.shape[0] > 1

    for j in range(nx):
        xm[j] = y[j] + noise[0, j]
    xc = y[nx:]
    controller_init(ctrl, ref, xm, xc, mem, ts, hold, ws)

    r = 0  # rows recorded
    n_tx = 0
    for k in range(n_samples + 1):
        t = k * m * h
        nrow = noise[k] if noisy else noise[0]
        for j in range(nx):
            xm_s[j] = y[j] + nrow[j]
        if net is not None:  # sensor -> controller through the channel (flexjoint.network)
            channel_sensor(net, chan, k, t, xm_s)
        keep = k % every == 0 or k == n_samples
        if keep:  # x and xc are recorded before the sample update
            for j in range(nx):
                out.x[r, j] = y[j]
            for j in range(nc):
                out.xc[r, j] = y[nx + j]
        if k < n_samples:
            _, _, updated = controller_sample(
                ctrl, trig, ref, sat, T_s, k, t, xm_s, xc, mem, ts, hold, not joint, ws
            )
        else:  # final row: the law's output is recorded, no update and no step
            controller_output(ctrl, ref, t, xm_s, xc, mem, ws)
            updated = 0
        for i in range(nu):
            if not (abs(u_hat[i]) <= bound):
                return DIVERGED, r, t, ny + i, n_tx
        if updated > 0:
            n_tx += 1
            for i in range(nu):
                if cause[i] != 0:
                    upd[i] += 1
        for i in range(nu):
            uc[i] = hold[i]
        if net is not None:  # trigger -> actuator through the channel: what the actuator applies
            uc[0] = channel_command(net, chan, k, t, cause[0], uc[0])
        for i in range(nu):
            u[i] = saturate_of(sat, i, uc[i])
        if keep:
            for i in range(nu):
                for j in range(N_DERIV):
                    out.yd[r, i, j] = ws.yd[i, j]
                out.u_hat[r, i] = u_hat[i]
                out.u_c[r, i] = uc[i]
                out.u[r, i] = u[i]
                out.cause[r, i] = cause[i]
            for j in range(out.diag.shape[1]):
                out.diag[r, j] = ws.diag[j]
            r += 1
        if k == n_samples:
            break
        if joint and nc > 0:  # without controller states both modes are the plant-only loop
            wu = ws.wu
            for i in range(m):
                ti = (k * m + i) * h
                _joint_deriv(plant, ctrl, ref, nx, nc, ti, y, u, nrow, k1, xm, ws.yd, mem, ws.diag, wu)
                for j in range(ny):
                    tmp[j] = y[j] + 0.5 * h * k1[j]
                _joint_deriv(plant, ctrl, ref, nx, nc, ti + 0.5 * h, tmp, u, nrow, k2, xm, ws.yd, mem,
                             ws.diag, wu)
                for j in range(ny):
                    tmp[j] = y[j] + 0.5 * h * k2[j]
                _joint_deriv(plant, ctrl, ref, nx, nc, ti + 0.5 * h, tmp, u, nrow, k3, xm, ws.yd, mem,
                             ws.diag, wu)
                for j in range(ny):
                    tmp[j] = y[j] + h * k3[j]
                _joint_deriv(plant, ctrl, ref, nx, nc, ti + h, tmp, u, nrow, k4, xm, ws.yd, mem, ws.diag,
                             wu)
                for j in range(ny):
                    y[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
                bad = _bad(y, bound)
                if bad >= 0:
                    return DIVERGED, r, (k * m + i + 1) * h, bad, n_tx
        else:  # controller states already advanced by controller_sample
            i, bad = _plant_sample(plant, y, nx, u, h, m, bound, k1, k2, k3, k4, tmp)
            if bad >= 0:
                return DIVERGED, r, (k * m + i + 1) * h, bad, n_tx
    return OK, r, n_samples * m * h, -1, n_tx


@njit(cache=True)
def controller_derivative(ctrl, ref, t, xm, xc, mem, ws) -> None:
    """``xc'`` into ``ws.dxc`` at ``t`` for measurement ``xm`` (joint integration).

    No controller state changes; a law may refresh its evaluation cache in ``mem`` (ETABTC's RBF
    norms, keyed by the measurement: the same results either way).
    """
    ref_eval_vec(ref, t, ws.yd)
    ctrl_eval_vec(ctrl, t, xm, ws.yd, xc, mem, xc.shape[0] < 0, ws.dxc, ws.wdiag, ws.wu)  # runtime False


# The functions called from Python (the simulator, the step API) are entry points: copies
# whose compiled callees are twins without the wrappers for calls from Python, which numba
# would otherwise compile, optimise and link with every signature of every callee
# (flexjoint._numba_cache.compiled_only, entry_point; docs/performance.md, "First call").
run_kernel = entry_point(run_kernel)
controller_init = entry_point(controller_init)
controller_output = entry_point(controller_output)
controller_derivative = entry_point(controller_derivative)
new_workspace = entry_point(new_workspace)
