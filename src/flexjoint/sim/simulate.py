"""``simulate``: the one entry point that runs a scenario."""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np

from ..config import Config
from ..errors import ConfigError
from ..metrics import compute_metrics, compute_metrics_multi
from ..network.channel import channel_results, channel_setup
from ..reference import N_DERIV
from ..registry import SIM_BACKENDS
from ..triggers.bank import engine_record
from .engine import DIVERGED, run_kernel
from .result import SimResult

__all__ = ["simulate", "run_analytic", "initial_state", "noise_matrix", "Recording", "build_result",
           "controller_records", "kernel_args", "engine_args", "kernel_sizes", "reference_rows",
           "signal_names", "set_update_counts"]


class Recording(NamedTuple):
    """Per-sample output buffers of one run (filled by a back-end), one row per recorded sample.

    ``n`` is the number of joints (= actuators) of the plant.
    """

    x: np.ndarray  # (rows, nx) plant state, nx = 4 n
    xc: np.ndarray  # (rows, nc) controller states
    yd: np.ndarray  # (rows, n, 5) reference and derivatives of each joint
    u_hat: np.ndarray  # (rows, n) control law output, N m
    u_c: np.ndarray  # (rows, n) held command, N m
    u: np.ndarray  # (rows, n) applied torque, N m
    cause: np.ndarray  # (rows, n) int8 update cause of each actuator
    diag: np.ndarray  # (rows, nd) controller diagnostics
    updates: np.ndarray  # (n,) int64 updates of each actuator over all samples (recorded or not)

    @classmethod
    def allocate(cls, cfg: Config) -> Recording:
        """Zeroed buffers sized for ``cfg`` (:attr:`~flexjoint.config.SimOptions.n_rows` rows)."""
        rows = cfg.sim.n_rows
        ctrl = cfg.controller
        nu = cfg.n_joints
        nd = len(ctrl.diag_names)
        return cls(
            np.zeros((rows, cfg.plant.n_state)),
            np.zeros((rows, ctrl.n_states)),
            np.zeros((rows, nu, N_DERIV)),
            np.zeros((rows, nu)),
            np.zeros((rows, nu)),
            np.zeros((rows, nu)),
            np.zeros((rows, nu), dtype=np.int8),
            np.zeros((rows, nd)),
            np.zeros(nu, dtype=np.int64),
        )


def reference_rows(cfg: Config, t: float) -> np.ndarray:
    """The reference of every joint and its derivatives 0..4 at ``t``, shape ``(n, N_DERIV)``."""
    return np.atleast_2d(np.asarray(cfg.reference(t), dtype=float))


def initial_state(cfg: Config) -> np.ndarray:
    """The plant's initial state: ``sim.x0``, or the flat-output state on ``y_d(0)`` (``flat_state``)."""
    if cfg.sim.x0_mode == "reference":
        return np.asarray(cfg.plant.flat_state(reference_rows(cfg, 0.0)), dtype=float)
    return np.array(cfg.sim.x0, dtype=float)


def noise_matrix(cfg: Config) -> np.ndarray:
    """Measurement noise per sample, shape ``(n_samples + 1, nx)``; ``(1, nx)`` zeros if off."""
    nx = cfg.plant.n_state
    if not cfg.noise.active:
        return np.zeros((1, nx))
    rng = np.random.default_rng(cfg.sim.seed)
    return rng.standard_normal((cfg.sim.n_samples + 1, nx)) * cfg.noise.stds(nx)


def controller_records(cfg: Config) -> tuple:
    """``(controller, trigger, saturation, reference)`` records of ``cfg``, as compiled code takes them.

    The engine (:func:`kernel_args`) and the step API (:class:`flexjoint.stepper.ControllerRuntime`)
    both build them here. The trigger's is its engine record: the built-in rules share one
    record type (:mod:`flexjoint.triggers.bank`).
    """
    return (
        cfg.controller.record(cfg.plant),
        engine_record(cfg.trigger),
        cfg.saturation.record(),
        cfg.reference.record(),
    )


def kernel_args(cfg: Config) -> tuple:
    """The records of ``cfg`` in :func:`~flexjoint.sim.engine.run_kernel`'s order (before ``x0``)."""
    return (cfg.plant.record(), *controller_records(cfg), cfg.sim.record())


def engine_args(cfg: Config, rec: Recording) -> tuple:
    """:func:`~flexjoint.sim.engine.run_kernel`'s arguments for ``cfg`` recording into ``rec``,
    but the channel's two (``net``, ``chan``: ``None, None`` for an ideal wire)."""
    return (*kernel_args(cfg), initial_state(cfg), noise_matrix(cfg), rec, kernel_sizes(cfg))


def simulate(cfg: Config, *, run_name: str | None = None) -> SimResult:
    """Run one closed loop and return its :class:`SimResult`.

    Parameters
    ----------
    cfg : Config
        The scenario (plant, saturation, reference, controller, trigger,
        options, noise). Same config and seed give the same numbers, bit for bit.
    run_name : str, optional
        Name of the run in ``metrics.json`` (default: the config's name).

    Returns
    -------
    SimResult
        Trajectories at the (recorded) controller samples, updates, status and
        metrics. A diverged run keeps what it computed before it diverged.
    """
    if not isinstance(cfg, Config):
        raise ConfigError("config", f"simulate needs a Config (got {type(cfg).__name__})")
    if cfg.backend != "analytic":
        return SIM_BACKENDS[cfg.backend](cfg, run_name=run_name)
    return run_analytic(cfg, Recording.allocate(cfg), run_name=run_name)


def run_analytic(cfg: Config, rec: Recording, *, run_name: str | None = None) -> SimResult:
    """:func:`simulate` on the compiled analytic back-end, recording into ``rec``.

    ``rec`` has the shapes of :meth:`Recording.allocate` ``(cfg)`` (its
    content does not matter: every row the result holds is written by the
    engine). The result's arrays are views of ``rec``: a caller that
    reuses one buffer for many runs (:mod:`flexjoint.sim.batch`) keeps the
    scalars only.
    """
    sim = cfg.sim
    net, chan = None, None  # an ideal wire: the engine's specialisation without the channel
    if cfg.network.active:  # one actuator (Config checks)
        net, chan = channel_setup(cfg.network, sim.seed, sim.n_samples, sim.T_s, cfg.saturation.limit(0),
                                  cfg.plant.n_state)
    args = (*engine_args(cfg, rec), net, chan)
    t0 = time.perf_counter()
    status, nrec, t_stop, sig, transmissions = run_kernel(*args)
    wall = time.perf_counter() - t0
    res = build_result(cfg, status == DIVERGED, nrec, t_stop, sig, rec, run_name=run_name, wall=wall)
    if cfg.sim.record_every > 1:  # updates counted on every sample, not only the recorded rows
        set_update_counts(cfg, res.metrics, int(transmissions), rec.updates)
    if cfg.network.active:
        res.metrics.update(channel_results(cfg.network, chan, sim.T_s))
    return res


def kernel_sizes(cfg: Config) -> tuple[int, int, int]:
    """``(n_mem, n_diag, n_ts)``: the controller's memory and diagnostics, the trigger's state."""
    c = cfg.controller
    return (int(c.n_mem), len(c.diag_names), int(cfg.trigger.state_size))


def set_update_counts(cfg: Config, metrics: dict, transmissions: int, per_actuator: np.ndarray) -> None:
    """Put the update counts over all samples (not only the recorded rows) into ``metrics``.

    ``transmissions``: samples with at least one update; ``per_actuator``: each actuator's
    updates. ``updates`` is the total of transmissions: one per sample under a shared
    decision (one actuator, or ``trigger.kind = "vector"``), else the sum over the actuators.
    """
    n = cfg.n_joints
    shared = n == 1 or cfg.trigger.SHARED_TRANSMISSION
    metrics["updates"] = int(transmissions) if shared else int(np.sum(per_actuator))
    if n > 1:
        for i in range(n):
            metrics[f"updates_j{i + 1}"] = int(per_actuator[i])


def signal_names(cfg: Config) -> tuple[str, ...]:
    """Names of the signals the divergence check watches, by index.

    Plant states, then controller states, then ``u_hat`` (one joint) or
    ``u_hat1 .. u_hatn`` (one per actuator).
    """
    n = cfg.n_joints
    u = ("u_hat",) if n == 1 else tuple(f"u_hat{i + 1}" for i in range(n))
    return (*cfg.plant.state_names(), *cfg.controller.state_names, *u)


def build_result(
    cfg: Config,
    diverged: bool,
    nrec: int,
    t_stop: float,
    sig: int,
    rec: Recording,
    *,
    run_name: str | None = None,
    wall: float = 0.0,
) -> SimResult:
    """Trim the recorded rows, compute the metrics and wrap them in a :class:`SimResult`."""
    sim = cfg.sim
    k = int(nrec)
    if sim.record_every == 1:
        t = np.arange(k) * sim.sample_period
    else:
        t = sim.row_samples()[:k] * sim.sample_period
    n = rec.u_hat.shape[1]
    if n == 1:  # one joint: the arrays of one actuator, (rows,) and (rows, 5), as always
        yd, u_hat, u_c, u, cause = (rec.yd[:k, 0], rec.u_hat[:k, 0], rec.u_c[:k, 0], rec.u[:k, 0],
                                    rec.cause[:k, 0])
    else:
        yd, u_hat, u_c, u, cause = rec.yd[:k], rec.u_hat[:k], rec.u_c[:k], rec.u[:k], rec.cause[:k]
    res = SimResult(
        config=cfg,
        t=t,
        x=rec.x[:k],
        yd=yd,
        u_hat=u_hat,
        u_c=u_c,
        u=u,
        cause=cause,
        xc=rec.xc[:k],
        xc_names=tuple(cfg.controller.state_names),
        diag=rec.diag[:k],
        diag_names=tuple(cfg.controller.diag_names[: rec.diag.shape[1]]),
        status="diverged" if diverged else "ok",
        t_end=float(t_stop),
        diverged_signal=signal_names(cfg)[sig] if diverged else None,
        metrics={},
        info={"wall_time_s": wall, **({"run_name": run_name} if run_name else {})},
    )
    common = dict(sample_period=sim.sample_period * sim.record_every, t_horizon=sim.t_end,
                  saturating=cfg.saturation.kind != "none")
    if n == 1:
        res.metrics = compute_metrics(t, res.z1, res.u, res.u_c, res.cause,
                                      u_max=cfg.saturation.limit(0), **common)
    else:
        res.metrics = compute_metrics_multi(t, res.z1, res.u, res.u_c, res.cause,
                                            u_max=cfg.saturation.limits(n),
                                            shared=cfg.trigger.SHARED_TRANSMISSION,
                                            **common)
    return res
