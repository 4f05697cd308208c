"""Batched runs: many scenarios one after the other, their status and metrics only.

A Monte Carlo or sweep job keeps one row per run (status, end time, the
scalar metrics), never the trajectories. :class:`BatchRunner` runs each
scenario through the one compiled engine (:func:`~flexjoint.sim.simulate.run_analytic`,
the analytic path of :func:`~flexjoint.sim.simulate.simulate`) but records
into a buffer it keeps between runs of the same shape, instead of a fresh
:class:`~flexjoint.sim.simulate.Recording` per run, and returns a
:class:`RunSummary`. The numbers are those of ``simulate(cfg)``, bit for bit:
the engine writes every row the metrics read. Other back-ends (MuJoCo, the
scipy reference) go through :func:`~flexjoint.sim.simulate.simulate`.

Why one compiled call per run, not one per batch (``prange`` over runs):
measured on ``paper-tuned-v1`` (20 s, h = 1e-4 s), the compiled kernel is
about 98 % of a run's time; the Python around it (dispatch, records,
metrics) is about 0.45 ms and a fresh recording about 0.9 ms, against
about 110 ms in the kernel (``benchmarks/bench_montecarlo.py --paths``). A
batch call would save only the 0.45 ms, would have to hold one recording
per run of the batch (5.6 MB each for this scenario) or compute the metrics
a second time in compiled code, and on two cores a process pool already
runs two runs at once.

Runs of a batch on threads of one process: :func:`~flexjoint.sim.engine.run_kernel`
releases the GIL, so the jobs' executor (``LocalExecutor(threads=True)``,
``--threads``) gets the effect of one batched call (one process, one
compilation, every core busy) without a second compiled function. One
compiled call with a ``prange`` over runs was tried twice and is refused by
numba's parallel lowering unless the records go in typed lists, which cost
about 2.8 s per process (docs/performance.md, "Batched runs").
"""

from __future__ import annotations

from typing import Any, NamedTuple

from ..config import Config
from ..errors import ConfigError
from .simulate import Recording, run_analytic, simulate

__all__ = ["RunSummary", "BatchRunner"]


class RunSummary(NamedTuple):
    """What a batch job keeps of one run.

    Attributes
    ----------
    status : {"ok", "diverged"}
        How the run ended.
    t_end : float
        Time the run ended, s.
    metrics : dict
        :attr:`flexjoint.sim.result.SimResult.metrics` (see :mod:`flexjoint.metrics`).
    diverged_signal : str or None
        The signal that left its bound, when diverged.
    """

    status: str
    t_end: float
    metrics: dict[str, Any]
    diverged_signal: str | None


def _shape_key(cfg: Config) -> tuple[int, ...]:
    """What the shapes of ``Recording.allocate(cfg)`` are made of: rows, plant states, joints,
    controller states, diagnostics."""
    ctrl = cfg.controller
    return (cfg.sim.n_rows, cfg.plant.n_state, cfg.n_joints, ctrl.n_states, len(ctrl.diag_names))


class BatchRunner:
    """Run scenarios one after the other, reusing one recording buffer per shape.

    Parameters
    ----------
    max_buffers : int
        Buffers kept at most (shapes seen; the oldest is dropped beyond).
    """

    def __init__(self, max_buffers: int = 4) -> None:
        if isinstance(max_buffers, bool) or not isinstance(max_buffers, int) or max_buffers < 1:
            raise ConfigError("max_buffers", f"must be an integer >= 1 (got {max_buffers!r})")
        self.max_buffers = max_buffers
        self._buffers: dict[tuple[int, ...], Recording] = {}

    def buffer(self, cfg: Config) -> Recording:
        """The recording buffer for runs shaped like ``cfg`` (allocated on first use)."""
        key = _shape_key(cfg)
        rec = self._buffers.get(key)
        if rec is None:
            rec = Recording.allocate(cfg)
            if len(self._buffers) >= self.max_buffers:
                self._buffers.pop(next(iter(self._buffers)))
            self._buffers[key] = rec
        return rec

    def run(self, cfg: Config) -> RunSummary:
        """Simulate ``cfg``; return its status, end time and metrics (as ``simulate(cfg)``)."""
        if not isinstance(cfg, Config):
            raise ConfigError("config", f"a batch run needs a Config (got {type(cfg).__name__})")
        if cfg.backend != "analytic":
            res = simulate(cfg)
        else:
            res = run_analytic(cfg, self.buffer(cfg))
        return RunSummary(res.status, float(res.t_end), dict(res.metrics), res.diverged_signal)
