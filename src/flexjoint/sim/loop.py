"""The hybrid loop for plant back-ends driven from Python (MuJoCo, the scipy reference).

The loop is the compiled engine's (:func:`flexjoint.sim.engine.run_kernel`):
record the state, sample (the compiled
:func:`~flexjoint.sim.engine.controller_sample` through the step API,
:class:`flexjoint.stepper.ControllerRuntime`), hold ``sat(u_c)``, let the
plant advance over the sample, check for divergence; the last row records
the law's output without an update. A back-end is a :class:`PlantBackend`:

* ``state()`` -> the plant state now (``nx`` floats, a fresh array);
* ``advance(u, k, rt)`` -> integrate over sample ``k`` with the held input
  ``u`` (the applied torque after saturation: a float for a one-joint plant,
  a 1-D float64 array of the ``n`` torques for ``n > 1`` joints); returns
  ``(signal, step)`` of a divergence (plant index, or ``nx + j`` for
  controller state ``j``, or ``nx + nc + i`` for ``u_hat`` of actuator ``i``; ``step`` the RK4 step within the
  sample) or ``(-1, -1)``. A back-end that integrates the controller states
  with the plant (``joint`` mode) reads ``rt.xc`` and writes back with ``rt.set_states``.

Every back-end gets the same sample clock ``t_k = k m h`` and ``T_s = m h``.

With a ``[network]`` section on (one actuator, ``Config`` checks) the measurement
and the command go through the controller-actuator channel as in the engine: the
same compiled :func:`~flexjoint.network.channel.channel_sensor` (before the sample)
and :func:`~flexjoint.network.channel.channel_command` (after it: what the actuator
applies) at the same points of the sample, on a state from
:func:`~flexjoint.network.channel.channel_setup`, so the channel draws, drops and
delays the same packets whatever the back-end, and the metrics get the channel's
(:func:`~flexjoint.network.channel.channel_results`).
"""

from __future__ import annotations

import math
import time
from typing import Protocol

import numpy as np

from ..config import Config
from ..errors import MeasurementError
from ..network.channel import channel_command, channel_results, channel_sensor, channel_setup
from ..stepper import ControllerRuntime
from .result import SimResult
from .simulate import Recording, build_result, noise_matrix, set_update_counts

__all__ = ["PlantBackend", "hybrid_loop"]


class PlantBackend(Protocol):
    """A plant the hybrid loop can drive (module docstring)."""

    def state(self) -> np.ndarray: ...

    def advance(self, u: float | np.ndarray, k: int, rt: ControllerRuntime) -> tuple[int, int]: ...


def hybrid_loop(cfg: Config, backend: PlantBackend, rt: ControllerRuntime, x_first: np.ndarray, *,
                advance: bool = True, run_name: str | None = None) -> SimResult:
    """Run the closed loop of ``cfg`` on ``backend`` with controller runtime ``rt``.

    ``rt`` is reset to the first measurement ``x_first``. With ``advance`` the
    runtime advances the controller states at each sample (``sampled``
    semantics); without, the back-end integrates them (``joint``). A
    measurement the runtime refuses (:class:`~flexjoint.errors.MeasurementError`:
    a state beyond ``sim.divergence_bound``, a law that overflows) ends the run
    as diverged, as the engine's bound check does.
    """
    sim = cfg.sim
    n, m, h, bound = sim.n_samples, sim.steps_per_sample, sim.h, sim.divergence_bound
    sat = cfg.saturation
    nu = cfg.n_joints
    rec = Recording.allocate(cfg)
    noise = noise_matrix(cfg)
    noisy = noise.shape[0] > 1
    nx = rec.x.shape[1]
    ny = nx + rec.xc.shape[1]
    every = sim.record_every
    diverged, r, t_stop, sig, updates = False, 0, n * m * h, -1, 0
    channel = cfg.network.active  # one actuator (Config checks), as in the engine
    if channel:
        net, chan = channel_setup(cfg.network, sim.seed, n, sim.T_s, sat.limit(0), nx)
        sensor = cfg.network.sensor_active
    t0 = time.perf_counter()
    try:
        rt.reset(x_first)
    except MeasurementError:  # x0 beyond the bound, or initial controller states that overflow
        x_bad = np.asarray(x_first, dtype=float)
        out = np.flatnonzero(~(np.abs(x_bad) <= bound))
        res = build_result(cfg, True, 0, 0.0, int(out[0]) if out.size else ny, rec, run_name=run_name)
        return res
    for k in range(n + 1):
        t = k * m * h
        x = backend.state()
        xm = x + (noise[k] if noisy else noise[0])
        if channel and sensor:  # sensor -> controller: the newest measurement that has arrived
            channel_sensor(net, chan, k, t, xm)
        keep = k % every == 0 or k == n
        if keep:
            rec.x[r] = x
            rec.xc[r] = rt.xc
        try:
            if k < n:
                u_hat, u_c, cause = rt.step_raw(xm, advance=advance)
            else:  # final row: the law's output is recorded, no update (as the engine)
                u_hat, u_c, cause = rt.output(xm), (rt.u_c if nu == 1 else rt.u_c_all), 0
        except MeasurementError:  # refused (noisy) state or an overflowing law: diverged at u_hat
            u_hat, u_c, cause = np.full(nu, math.nan), rt.u_c_all, 0
        u_hat_v = np.atleast_1d(u_hat)
        bad_u = np.flatnonzero(~(np.abs(u_hat_v) <= bound))
        if bad_u.size:
            diverged, t_stop, sig = True, t, ny + int(bad_u[0])
            break
        cause_v = np.atleast_1d(cause)
        if np.any(cause_v != 0):
            updates += 1
            rec.updates[:] += cause_v != 0
        if channel:  # trigger -> actuator: the command the actuator applies over the sample
            u_c = channel_command(net, chan, k, t, int(cause), float(u_c))
        u_c_v = np.atleast_1d(u_c)
        u_v = np.array([sat(float(u_c_v[i]), i) for i in range(nu)])
        if keep:
            rec.yd[r] = rt.yd
            rec.diag[r] = rt.diag_array[: rec.diag.shape[1]]
            rec.u_hat[r] = u_hat_v
            rec.u_c[r] = u_c_v
            rec.u[r] = u_v
            rec.cause[r] = cause_v
            r += 1
        if k == n:
            break
        bad, i_bad = backend.advance(float(u_v[0]) if nu == 1 else u_v, k, rt)
        if bad >= 0:
            diverged, t_stop, sig = True, (k * m + i_bad + 1) * h, bad
            break
    wall = time.perf_counter() - t0
    res = build_result(cfg, diverged, r, t_stop, sig, rec, run_name=run_name, wall=wall)
    if every > 1:
        set_update_counts(cfg, res.metrics, updates, rec.updates)
    if channel:
        res.metrics.update(channel_results(cfg.network, chan, sim.T_s))
    return res

