"""Monte Carlo speed: this tree against a baseline, the job's two code paths, the pool and Dask.

Modes (``--mode``):

``vs`` (default)
    The command ``flexjoint montecarlo --preset P --n N --seed 1 --workers W
    --no-progress --no-figures`` run as a fresh process on this tree and on a
    baseline (``--baseline``, a git revision exported with ``git archive``,
    default ``main``), alternating ``--repeat`` times, each tree warmed first
    by a 2-run job (compiled kernels loaded or compiled into its own numba
    cache). Printed per tree: wall time, CPU time (user + sys of the whole
    process tree: the command and its pool workers), runs/s, the load average
    before and after, and the ratios baseline/this; then whether the two
    results tables are identical in every column but ``wall_s``.
``kernel``
    CPU time of one ``simulate`` of the preset (best of ``--n-compare``
    after a warm-up), in a fresh process per tree: baseline and this tree,
    alternating ``--repeat`` times.
``paths``
    In this process, the same ``--n-compare`` runs through plain
    ``simulate`` (a fresh recording per run) and through the jobs' path
    (:class:`flexjoint.sim.batch.BatchRunner`, one buffer reused), CPU time,
    ratio, whether the metrics are identical; and the fixed cost of a run
    (a 1-sample run, a fresh 20 s recording).
``pool``
    Warm throughput of the executors: an N-run job on every core, the first
    ``--n-compare`` runs in-process, on 2 worker processes (speed-up) and on
    2 threads of this process, and on a ``dask.distributed`` LocalCluster of
    2 processes x 1 thread and of 1 process x 2 threads (overhead per run).
``executors``
    The command ``flexjoint montecarlo --preset P --n N --seed 1
    --no-progress --no-figures`` as a fresh process, with ``--workers 1``,
    ``--workers W`` and ``--threads W`` (W = ``--workers``), each ``--repeat``
    times in turn: wall and CPU time, with a warm numba cache (loaded, not
    compiled) and, with ``--cold``, also with an empty cache per command
    (``XDG_CACHE_HOME`` a new folder: the command compiles the engine);
    then whether the three results tables are identical.

Usage::

    python benchmarks/bench_montecarlo.py                                  # 1000 runs, this vs main
    python benchmarks/bench_montecarlo.py --n 100 --repeat 2 --baseline fd9dc44
    python benchmarks/bench_montecarlo.py --mode kernel --n-compare 8 --repeat 2
    python benchmarks/bench_montecarlo.py --mode paths --n-compare 40
    python benchmarks/bench_montecarlo.py --mode pool --n 40 --n-compare 10 --set sim.t_end=2.0
    python benchmarks/bench_montecarlo.py --mode executors --n 40 --repeat 3 --cold
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import flexjoint as fj
from flexjoint.jobs import (
    DaskExecutor,
    LocalExecutor,
    default_dists,
    execute,
    montecarlo_job,
)
from flexjoint.jobs.executor import default_workers

ROOT = Path(__file__).resolve().parents[1]


def timed(job, ex, folder: Path, name: str, batch_size: int | None = None):
    t0 = time.perf_counter()
    rep = execute(job, folder / name, ex, progress=False, batch_size=batch_size)
    return time.perf_counter() - t0, rep


def load() -> str:
    """The 1-, 5- and 15-minute load averages."""
    return "/".join(f"{v:.2f}" for v in os.getloadavg())


def cli_run(src: Path, argv: list[str], env_extra: dict[str, str] | None = None) -> tuple[float, float]:
    """Run ``python -m flexjoint ARGV`` with ``src`` first on the path; return (wall, CPU of the tree), s.

    The CPU time is the user + sys time of the command and every process it
    waited for (its pool workers), from ``getrusage(RUSAGE_CHILDREN)``.
    """
    env = {**os.environ, "PYTHONPATH": str(src), **(env_extra or {})}
    env.pop("NUMBA_CACHE_DIR", None)  # each tree its own cache, keyed by its sources
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "flexjoint", *argv], env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if out.returncode != 0:
        raise SystemExit(f"{src}: flexjoint {' '.join(argv)} failed ({out.returncode}): {out.stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def same_rows(a: Path, b: Path) -> tuple[bool, str]:
    """Whether two results folders hold the same rows in every column but ``wall_s``."""
    import pandas as pd

    da = pd.read_parquet(a / "results.parquet").sort_values("run_id").reset_index(drop=True)
    db = pd.read_parquet(b / "results.parquet").sort_values("run_id").reset_index(drop=True)
    da, db = da.drop(columns="wall_s"), db.drop(columns="wall_s")
    if list(da.columns) != list(db.columns):
        return False, f"columns differ: {list(da.columns)} / {list(db.columns)}"
    if da.equals(db):
        return True, f"{len(da)} rows x {len(da.columns)} columns identical (all but wall_s)"
    bad = [c for c in da.columns if not da[c].equals(db[c])]
    return False, f"columns that differ: {', '.join(bad)}"


def mode_vs(a: argparse.Namespace) -> None:
    """This tree against ``--baseline`` on the same command, alternating, in fresh processes."""
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        if a.baseline_src:  # a checkout of its own: a stable path keeps its numba cache valid
            old, rev = Path(a.baseline_src).resolve().parent, "given"
        else:
            old, rev = export_tree(a.baseline, tmp / "baseline")
            old = old.parent
        here = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                              capture_output=True, text=True, check=True).stdout.strip()
        label = a.baseline_src or f"{a.baseline} ({rev})"
        trees = {f"baseline {label}": old / "src", f"this tree ({here}+work tree)": ROOT / "src"}
        sets = sum((["--set", x] for x in a.sets), [])
        common = ["montecarlo", "--preset", a.preset, *sets, "--seed", str(a.seed), "--workers",
                  str(a.workers), "--no-progress", "--no-figures"]
        for i, (name, src) in enumerate(trees.items()):  # warm-up: load (or compile) each tree's kernels
            t, c = cli_run(src, [*common, "--n", "2", "--out", str(tmp / f"warm-{i}")])
            print(f"warm-up {name}: {t:.1f} s wall, {c:.1f} s CPU")
        best: dict[str, tuple[float, float]] = {}
        outs: dict[str, Path] = {}
        print(f"\ncommand: flexjoint {' '.join(common)} --n {a.n} --out DIR")
        for r in range(a.repeat):
            for name, src in trees.items():
                out = tmp / f"run-{r}-{src.parent.name}"
                la = load()
                t, c = cli_run(src, [*common, "--n", str(a.n), "--out", str(out)])
                print(f"  round {r + 1}, {name}: {t:.2f} s wall, {c:.2f} s CPU, {a.n / t:.2f} runs/s "
                      f"(load {la} -> {load()})")
                outs[name] = out
                bw, bc = best.get(name, (float("inf"), float("inf")))
                best[name] = (min(bw, t), min(bc, c))
        (ob, (bw, bc)), (on, (nw, nc)) = best.items()
        print(f"\nbest of {a.repeat}: {ob}: {bw:.2f} s wall, {bc:.2f} s CPU ({a.n / bw:.2f} runs/s); "
              f"{on}: {nw:.2f} s wall, {nc:.2f} s CPU ({a.n / nw:.2f} runs/s)")
        print(f"ratio baseline/this: wall {bw / nw:.2f}x, CPU {bc / nc:.2f}x")
        ok, text = same_rows(outs[ob], outs[on])
        print(f"rows: {'identical' if ok else 'DIFFERENT'}: {text}")


KERNEL = """
import time, flexjoint as fj
cfg = fj.load_preset({preset!r}, {sets!r})
fj.simulate(cfg)
ts = []
for _ in range({repeat}):
    c = time.process_time()
    fj.simulate(cfg)
    ts.append(time.process_time() - c)
print(min(ts))
"""


def export_tree(rev: str, dest: Path) -> tuple[Path, str]:
    """``git archive`` of ``rev``'s ``src`` into ``dest``; returns (its src folder, short hash)."""
    dest.mkdir()
    arch = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "src"], capture_output=True,
                          check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=arch, check=True)
    short = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", rev],
                           capture_output=True, text=True, check=True).stdout.strip()
    return dest / "src", short


def mode_kernel(a: argparse.Namespace) -> None:
    """CPU time of one ``simulate`` of the preset (best of ``--n-compare``), baseline and this tree."""
    with tempfile.TemporaryDirectory() as tmp:
        old, rev = export_tree(a.baseline, Path(tmp) / "baseline")
        code = KERNEL.format(preset=a.preset, sets=a.sets, repeat=a.n_compare)
        got = {}
        for r in range(a.repeat):
            for name, src in ((f"baseline {a.baseline} ({rev})", old), ("this tree", ROOT / "src")):
                env = {**os.environ, "PYTHONPATH": str(src)}
                env.pop("NUMBA_CACHE_DIR", None)
                la = load()
                out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                                     check=True)
                t = float(out.stdout.strip().splitlines()[-1])
                print(f"  round {r + 1}, {name}: simulate {a.preset} {' '.join(a.sets)}: {t:.4f} s CPU "
                      f"(best of {a.n_compare}; load {la} -> {load()})")
                got[name] = min(got.get(name, float("inf")), t)
        (ob, tb), (on, tn) = got.items()
        print(f"best: {ob} {tb:.4f} s, {on} {tn:.4f} s CPU per run: ratio baseline/this {tb / tn:.2f}x")


def mode_paths(a: argparse.Namespace) -> None:
    """Plain simulate per run against the jobs' BatchRunner, in this process."""
    from flexjoint.metrics import METRIC_NAMES
    from flexjoint.sim.batch import BatchRunner
    from flexjoint.sim.simulate import Recording

    base = fj.load_preset(a.preset, a.sets)
    job = montecarlo_job(base, {"preset": a.preset}, a.n_compare, a.seed, default_dists(0.2))
    cfgs = [base.with_overrides(s.overrides) for s in job.specs]
    fj.simulate(cfgs[0])  # load the kernels
    runner = BatchRunner()
    results = {}
    for name, run in (("simulate per run", fj.simulate), ("BatchRunner (jobs)", runner.run)):
        c0, t0 = time.process_time(), time.perf_counter()
        res = [run(c) for c in cfgs]
        c, t = time.process_time() - c0, time.perf_counter() - t0
        results[name] = (c, [tuple(r.metrics[m] for m in METRIC_NAMES) + (r.status, r.t_end) for r in res])
        print(f"{name}: {a.n_compare} runs, {t:.2f} s wall, {c:.2f} s CPU, "
              f"{a.n_compare / c:.2f} runs per CPU s (load {load()})")
    (c1, r1), (c2, r2) = results.values()
    same = all(repr(x) == repr(y) for x, y in zip(r1, r2, strict=True))
    print(f"ratio simulate/BatchRunner (CPU): {c1 / c2:.3f}x; metrics identical: {same}")
    tiny = base.with_overrides({"sim.t_end": base.sim.T_s})
    fj.simulate(tiny)
    n = 200
    c0 = time.process_time()
    for _ in range(n):
        fj.simulate(tiny)
    ms = 1e3 * (time.process_time() - c0) / n
    print(f"fixed cost of a run outside the kernel's loop (1-sample run): {ms:.2f} ms CPU")
    c0 = time.process_time()
    for _ in range(20):
        rec = Recording.allocate(base)
        for arr in rec:
            arr[...] = 1
    print(f"a fresh recording of the {base.sim.t_end:g} s run, allocated and written: "
          f"{1e3 * (time.process_time() - c0) / 20:.2f} ms CPU")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mode", choices=("vs", "kernel", "paths", "pool", "executors"), default="vs")
    ap.add_argument("--preset", default="paper-tuned-v1")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--n", type=int, default=1000, help="runs of the Monte Carlo (vs, pool)")
    ap.add_argument("--n-compare", type=int, default=40,
                    help="runs of the paths comparison and of the 1-vs-2-worker and Dask comparisons")
    ap.add_argument("--workers", type=int, default=default_workers())
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--baseline", default="main", help="git revision to compare with (vs)")
    ap.add_argument("--baseline-src", default=None, metavar="DIR",
                    help="the baseline's src folder instead of a git archive (vs; a fixed path keeps its "
                    "numba cache: an archive in a new folder compiles again)")
    ap.add_argument("--repeat", type=int, default=1, help="alternating rounds (vs); the best is kept")
    ap.add_argument("--no-dask", action="store_true")
    ap.add_argument("--cold", action="store_true", help="executors: also from an empty numba cache")
    a = ap.parse_args()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores "
          f"({default_workers()} usable); python {platform.python_version()}; load average {load()} "
          "(1/5/15 min; other processes make every figure below slower)")
    {"vs": mode_vs, "kernel": mode_kernel, "paths": mode_paths, "pool": mode_pool,
     "executors": mode_executors}[a.mode](a)
    print(f"\nload average at the end: {load()}")


def mode_pool(a: argparse.Namespace) -> None:
    """The former benchmark: warm executor throughput, 1 -> 2 workers, Dask overhead."""

    cfg = fj.load_preset(a.preset, a.sets)
    src = {"preset": a.preset, "set": a.sets}
    print(f"scenario: {a.preset} {' '.join(a.sets)} | controller {cfg.controller.NAME}, trigger "
          f"{cfg.trigger.NAME}, t_end {cfg.sim.t_end:g} s, h {cfg.sim.h:g} s, "
          f"T_s {cfg.sim.sample_period:g} s; K, J, B, M uniform +-20 %")
    dists = default_dists(0.2)
    job = montecarlo_job(cfg, src, a.n, a.seed, dists)
    small = montecarlo_job(cfg, src, a.n_compare, a.seed, dists)
    warm = montecarlo_job(cfg, src, 2 * max(a.workers, 2), a.seed + 1, dists)

    t0 = time.perf_counter()
    fj.simulate(cfg)  # in-process: load (or compile) the engine once
    print(f"first in-process run (JIT load/compile + run): {time.perf_counter() - t0:.2f} s")

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        with LocalExecutor(a.workers) as ex:
            tw, _ = timed(warm, ex, folder, "warm-w", batch_size=1)
            print(f"pool start + warm-up ({a.workers} workers, {len(warm.specs)} runs): {tw:.2f} s")
            t, rep = timed(job, ex, folder, "main")
            print(f"\nMonte Carlo {a.n} runs on {a.workers} workers: {t:.2f} s, "
                  f"{a.n / t:.2f} runs/s; reached the end {rep.ok}/{a.n} "
                  f"(diverged {rep.diverged}, error {rep.error})")

        with LocalExecutor(1) as ex1:
            t1, rep1 = timed(small, ex1, folder, "w1")
        with LocalExecutor(2) as ex2:
            timed(warm, ex2, folder, "warm-2", batch_size=1)
            t2, _ = timed(small, ex2, folder, "w2")
        with LocalExecutor(2, threads=True) as ext:
            tt, _ = timed(small, ext, folder, "t2")
        m = a.n_compare
        print(f"\n{m} runs: 1 worker (in-process) {t1:.2f} s ({m / t1:.2f} runs/s), "
              f"2 workers {t2:.2f} s ({m / t2:.2f} runs/s): speed-up {t1 / t2:.2f}x; "
              f"2 threads {tt:.2f} s ({m / tt:.2f} runs/s): speed-up {t1 / tt:.2f}x")
        print(f"rows identical (in-process, 2 workers, 2 threads): "
              f"{same_rows(folder / 'w1', folder / 'w2')[0] and same_rows(folder / 'w1', folder / 't2')[0]}")

        if not a.no_dask:
            from distributed import LocalCluster

            for procs, threads in ((2, 1), (1, 2)):
                tag = f"dask{procs}x{threads}"
                with LocalCluster(n_workers=procs, threads_per_worker=threads, processes=True,
                                  dashboard_address=None) as cluster:
                    with DaskExecutor(cluster.scheduler_address) as dx:
                        timed(warm, dx, folder, f"warm-{tag}", batch_size=1)
                        td, _ = timed(small, dx, folder, tag)
                print(f"{m} runs on a Dask LocalCluster ({procs} x {threads}, processes x threads): "
                      f"{td:.2f} s ({m / td:.2f} runs/s): speed-up over in-process {t1 / td:.2f}x, "
                      f"overhead over the local pool {1e3 * (td - t2) / m:+.1f} ms per run")


def mode_executors(a: argparse.Namespace) -> None:
    """The Monte Carlo command on 1 process, W processes and W threads, warm and from an empty cache."""
    w = a.workers
    ways = [("--workers 1", ["--workers", "1"]), (f"--workers {w}", ["--workers", str(w)]),
            (f"--threads {w}", ["--threads", str(w)])]

    def command(n: int) -> list[str]:
        return ["montecarlo", "--preset", a.preset, "--n", str(n), "--seed", str(a.seed),
                "--no-progress", "--no-figures", *sum((["--set", s] for s in a.sets), [])]

    def key(name: str) -> str:  # a folder name for a way
        return name.replace(" ", "")

    src = ROOT / "src"
    print(f"flexjoint {' '.join(command(a.n))} [way] --out DIR; this tree; {a.repeat} rounds in turn")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        cli_run(src, [*command(2), "--workers", "1", "--out", str(folder / "warm")])
        caches = [("warm", False)] + ([("empty", True)] if a.cold else [])
        times: dict[tuple[str, str], list[tuple[float, float]]] = {}
        for r in range(a.repeat):
            for cache, empty in caches:
                for name, argv in ways:
                    out = folder / f"{cache}-{key(name)}-{r}"
                    env = {"XDG_CACHE_HOME": str(folder / f"cache-{key(name)}-{r}")} if empty else None
                    wall, cpu = cli_run(src, [*command(a.n), *argv, "--out", str(out)], env)
                    times.setdefault((cache, name), []).append((wall, cpu))
                    print(f"  round {r + 1}, {cache} cache, {name}: {wall:.2f} s wall, {cpu:.2f} s CPU "
                          f"(load {load()})")
        print("\nbest of the rounds (wall; CPU of the process tree):")
        for cache, _ in caches:
            one = min(t[0] for t in times[(cache, "--workers 1")])
            for name, _ in ways:
                best = min(times[(cache, name)])
                print(f"  {cache:5s} cache  {name:12s} {best[0]:7.2f} s  {best[1]:7.2f} s CPU  "
                      f"speed-up over --workers 1: {one / best[0]:.2f}x")
        ref = folder / f"warm-{key(ways[0][0])}-0"
        for name, _ in ways[1:]:
            ok, text = same_rows(ref, folder / f"warm-{key(name)}-0")
            print(f"rows of {name} = rows of --workers 1: {ok} ({text})")


if __name__ == "__main__":
    main()
