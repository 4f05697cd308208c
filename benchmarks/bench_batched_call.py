"""Batched runs in one compiled call: a ``prange`` over runs against ``simulate`` one by one.

Issue 8 (item 6) asks whether the engine should run a batch of scenarios that
share their kinds in one compiled call. This script is the measured
prototype (docs/performance.md, "Batched runs in one compiled call, measured
again"); the package does not ship it. It calls
:func:`flexjoint.sim.engine.run_kernel` for each run inside a
``numba.prange`` loop (``parallel=True``, ``cache=True``) over numba typed
lists of the runs' records, initial states, noise and recordings, and
prints, in one process:

* the time to fill the typed lists (numba compiles their methods for each
  record type, once per process, uncached) and to compile or load the batch
  function;
* per repetition, the batch call against ``fj.simulate`` of the same runs one
  after the other, and their ratio;
* whether every run's recorded plant state equals ``fj.simulate``'s bit for bit.

Run from the repository root: ``.venv/bin/python benchmarks/bench_batched_call.py``
(``--runs``, ``--t-end``, ``--repeat``; ``NUMBA_NUM_THREADS`` sets the threads).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
from numba import get_num_threads, njit, prange, typed

import flexjoint as fj
from flexjoint.sim.engine import run_kernel
from flexjoint.sim.simulate import Recording, engine_args


@njit(parallel=True, cache=True)
def run_batch(plants, ctrls, trigs, sats, refs, opts, x0s, noises, outs, sizes, res):
    """``run_kernel`` of every run ``i`` (no network channel); ``res[i]`` its five return values."""
    for j in prange(len(plants)):
        i = np.int64(j)  # the parallel loop's index is unsigned; the lists take a signed one
        st, nrec, t_stop, sig, tr = run_kernel(plants[i], ctrls[i], trigs[i], sats[i], refs[i],
                                               opts[i], x0s[i], noises[i], outs[i], sizes[i],
                                               None, None)
        res[i, 0] = st
        res[i, 1] = nrec
        res[i, 2] = t_stop
        res[i, 3] = sig
        res[i, 4] = tr


def batch_lists(cfgs: list[fj.Config]) -> list[typed.List]:
    """The ten typed lists ``run_batch`` takes, one entry per run."""
    lists = [typed.List() for _ in range(10)]
    for c in cfgs:
        for j, a in enumerate(engine_args(c, Recording.allocate(c))):
            lists[j].append(a)
    return lists


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=16, help="runs in the batch (plant.K varied)")
    ap.add_argument("--t-end", type=float, default=20.0, help="horizon of each run, s")
    ap.add_argument("--repeat", type=int, default=3, help="repetitions of the timed pair")
    args = ap.parse_args()
    print(f"{os.cpu_count()} CPUs, numba threads {get_num_threads()}, load {os.getloadavg()[0]:.2f}; "
          f"{args.runs} runs of paper-tuned-v1, t_end {args.t_end} s")
    cfgs = [fj.load_preset("paper-tuned-v1", {"sim.t_end": args.t_end, "plant.K": 2.0 + 0.01 * i})
            for i in range(args.runs)]
    fj.simulate(cfgs[0])  # the engine compiled or loaded, as for the serial runs

    t = time.perf_counter()
    lists = batch_lists(cfgs)
    print(f"typed lists filled, first time in this process: {time.perf_counter() - t:.3f} s")
    res = np.zeros((args.runs, 5))
    t = time.perf_counter()
    run_batch(*lists, res)
    print(f"first batch call (compiles or loads the batch function): {time.perf_counter() - t:.3f} s")

    for r in range(args.repeat):
        t = time.perf_counter()
        lists = batch_lists(cfgs)
        t_lists = time.perf_counter() - t
        t = time.perf_counter()
        run_batch(*lists, res)
        t_batch = time.perf_counter() - t
        t = time.perf_counter()
        serial = [fj.simulate(c) for c in cfgs]
        t_serial = time.perf_counter() - t
        print(f"  repetition {r + 1}: batch {t_batch:.3f} s (+ lists {t_lists:.3f} s), simulate one by "
              f"one {t_serial:.3f} s: serial/batch {t_serial / t_batch:.2f}x (load {os.getloadavg()[0]:.2f})")
    same = all(np.array_equal(s.x, lists[8][i].x[: s.x.shape[0]]) and int(res[i, 1]) == s.x.shape[0]
               for i, s in enumerate(serial))
    print(f"every run's plant state bit for bit equal to simulate's: {same}")


if __name__ == "__main__":
    main()
