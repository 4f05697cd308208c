"""Cost of one step-API sample from Python (:class:`flexjoint.stepper.ControllerRuntime`).

For ETABTC with trigger (54) (preset ``paper-v1``) and PD plus gravity
(``pd-v1``): the time of ``step_raw`` (tuple out) and ``step`` (a
``StepOutput``) per call, best of several batches. The measurements fed in are
the states of the feedforward run on the reference (preset
``feedforward-v1``), so the controllers see plausible signals (open loop: their
output is not fed back). In interleaved batches of the same run, two references:

* ``bound``: the one compiled call ``step_raw`` makes
  (:func:`flexjoint.sim.bound.bound_step`: measurement check, sample, step guard,
  the records held by a StructRef), called through its compiled entry point
  (:func:`flexjoint.sim.bound.step_entry`); ``step_raw`` minus this is the Python around it;
* ``dispatched``: the same function called through numba's dispatcher, as ``step_raw``
  did before (which types every argument on every call, the StructRef in Python);
* ``unbound``: the compiled sample called with its records and buffers as
  arguments, as ``step_raw`` did before that (unboxing every record on every call; no
  checks, no guard), for the ratio.

Target: <= 5 us per sample (issue 8).

Usage::

    .venv/bin/python benchmarks/bench_step_api.py [--samples 20000] [--repeat 5]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numba
import numpy as np

import flexjoint as fj
from flexjoint.sim.bound import bound_step
from flexjoint.sim.engine import controller_sample
from flexjoint.stepper import ControllerRuntime


def _bound(rt: ControllerRuntime):
    """``x -> bound_step's entry point(...)`` on ``rt``'s bound sample (advances ``rt.k`` like step_raw)."""
    entry, b = rt._step, rt._bound_sample

    def call(x):
        entry(b, x, rt.k, True)
        rt.k += 1
    return call


def _dispatched(rt: ControllerRuntime):
    """``x -> bound_step(...)`` through numba's dispatcher (the former step_raw's call)."""
    b = rt._bound_sample

    def call(x):
        bound_step(b, x, rt.k, True)
        rt.k += 1
    return call


def _unbound(rt: ControllerRuntime):
    """``x -> controller_sample(records, buffers...)``: the former call, typed once, no dispatch."""
    def args(k):
        return (rt._ctrl, rt._trig, rt._ref, rt._sat, rt.sample_period, k, k * rt._m * rt._h, rt._xm,
                rt._xc, rt._mem, rt._ts, rt._hold, True, rt._ws)
    entry = controller_sample.compile(tuple(numba.typeof(a) for a in args(0)))

    def call(x):
        rt._xm[:] = x
        entry(*args(rt.k))
        rt.k += 1
    return call


def per_call(rt: ControllerRuntime, xs: list[np.ndarray], method: str) -> float:
    """Time per call of one batch of ``method`` over ``xs``, in seconds."""
    rt.reset(xs[0])
    refs = {"bound": _bound, "dispatched": _dispatched, "unbound": _unbound}
    f = refs[method](rt) if method in refs else getattr(rt, method)
    t0 = time.perf_counter()
    for x in xs:
        f(x)
    return (time.perf_counter() - t0) / len(xs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=20_000, help="calls per batch")
    ap.add_argument("--repeat", type=int, default=5, help="batches; the best is kept")
    args = ap.parse_args()
    print(f"python {platform.python_version()}, numpy {np.__version__}, {platform.machine()}, "
          f"{os.cpu_count()} CPUs")
    ff = fj.simulate(fj.load_preset("feedforward-v1", {"sim.t_end": args.samples * 1e-4}))
    xs = [np.ascontiguousarray(x) for x in ff.x[: args.samples]]
    for name in ("paper-v1", "pd-v1"):
        cfg = fj.load_preset(name)
        rt = ControllerRuntime(cfg)
        rt.reset(xs[0])
        rt.step_raw(xs[0])  # compile / load the cache
        rt.step(xs[0])
        bound_step(rt._bound_sample, xs[0], 1, True)  # the dispatched reference: its own compilation
        times = {m: np.inf for m in ("unbound", "dispatched", "bound", "step_raw", "step")}
        for _ in range(args.repeat):  # interleaved batches; the best of each is kept
            for m in times:
                times[m] = min(times[m], per_call(rt, xs, m))
        old, disp, bare, raw, obj = (times[m] * 1e6 for m in ("unbound", "dispatched", "bound", "step_raw",
                                                               "step"))
        rt.reset(xs[0])
        for x in xs:
            rt.step_raw(x)
        finite = bool(np.all(np.isfinite(rt.xc)))
        print(f"{name:9s} ({cfg.controller.NAME}, trigger {cfg.trigger.NAME}), {len(xs)} samples, "
              f"states finite: {finite}\n"
              f"  step_raw {raw:.2f} us, step {obj:.2f} us per sample [target <= 5 us]\n"
              f"  bound compiled call {bare:.2f} us (Python around it +{raw - bare:.2f} us); "
              f"the same through numba's dispatcher {disp:.2f} us: bound/dispatched {bare / disp:.2f}\n"
              f"  unbound compiled sample {old:.2f} us: bound/unbound {bare / old:.2f}")


if __name__ == "__main__":
    main()
