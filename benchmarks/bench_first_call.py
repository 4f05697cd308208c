"""First-call time of flexjoint: import, compilation with an empty numba cache, and the cached start.

Every measurement runs in a fresh interpreter (``subprocess``), so start-up, imports and
numba's cache count as a user sees them:

(a) ``import flexjoint`` (and ``import flexjoint.cli``), with the heavy third-party
    modules each one pulls in, and the stand-alone import time of each of them;
(b) ``flexjoint simulate --preset P --no-figures --out TMP`` with an EMPTY numba cache
    (``NUMBA_CACHE_DIR`` a fresh folder), and
(c) the same command again with that cache warm.

For (b) and (c) the command runs in a driver that calls ``flexjoint.cli.main`` and
times its phases: importing the CLI, loading the scenario, the feasibility warning, the
simulation (the engine's first call: numba's cache load or compilation, then the run),
and saving; the compilation is split into numba's front end (typing, lowering) and LLVM
(optimisation and machine code), and the cache load is timed on its own. The run alone
is timed by a second, warm call in the same process, outside the command's total.

References measured in the same run, each in a fresh process, are printed beside the
absolute times (the machine is shared, so only ratios taken side by side compare):
``python -c pass`` (interpreter start-up), ``python -c "import numba"``, the
compilation of a trivial ``@njit`` function with an empty cache, and [F], the floor
of any cached numba program: a process that imports numba and calls a trivial
``@njit(cache=True)`` function loaded from a warm cache (numba's first call in a
process installs its typing and lowering registries, and its BLAS check imports
``scipy.linalg`` when scipy is installed).

The children write and read Python's bytecode cache (``.pyc``) as an installed
package does, in a folder of their own (``PYTHONPYCACHEPREFIX``, so no tree is
written into), even where the environment sets ``PYTHONDONTWRITEBYTECODE``: without
it every module of flexjoint is compiled from source at each start (about 0.3 s
here). ``--no-pyc`` keeps the environment as it is.

Targets (issue 8): first call with an empty cache at most 10 s, with the cache at most
0.5 s.

Usage::

    nice .venv/bin/python benchmarks/bench_first_call.py [--preset paper-tuned-v1] [--repeat 3]
        [--cold 1] [--events] [--no-pyc]
    nice .venv/bin/python benchmarks/bench_first_call.py --vs <older tree>/src [--cached] [--rounds 2]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time

HEAVY = ("numpy", "numba", "llvmlite", "scipy", "matplotlib", "pyarrow", "pandas", "mujoco", "dask",
         "pinocchio", "optuna")

#: Stand-alone import of one module: prints its import seconds.
IMPORT_ONE = """
import time, sys
t0 = time.perf_counter()
import {mod}
print(time.perf_counter() - t0)
"""

#: ``import flexjoint`` / ``flexjoint.cli``: seconds and the heavy modules it loaded.
IMPORT_FJ = """
import json, sys, time
t0 = time.perf_counter()
import {mod}
t = time.perf_counter() - t0
print(json.dumps({{"s": t, "loaded": [m for m in {heavy!r} if m in sys.modules]}}))
"""

#: A trivial njit function compiled (after ``import numba``; ``python -c`` code is never cached).
TRIVIAL_NJIT = """
import time
from numba import njit
@njit
def f(x):
    return x + 1.0
t0 = time.perf_counter()
f(1.0)
print(time.perf_counter() - t0)
"""

#: [F]: a trivial cached njit function called after ``import numba`` (the module written by main()).
FLOOR = """
import sys
sys.path.insert(0, {folder!r})
import triv
triv.f(1.0)
"""
FLOOR_MODULE = """
from numba import njit
@njit(cache=True)
def f(x):
    return x + 1.0
"""

#: The driver of ``flexjoint simulate``: runs ``flexjoint.cli.main(argv)`` with phase timers.
DRIVER = r"""
import json, sys, time
T = {}
t_start = time.perf_counter()
from numba.core import caching, codegen, cpu, event

def acc(key, owner, name):  # wrap owner.name, adding its time to T[key]
    fn = getattr(owner, name)
    def wrapped(*a, **k):
        t0 = time.perf_counter()
        try:
            return fn(*a, **k)
        finally:
            T[key] = T.get(key, 0.0) + time.perf_counter() - t0
    setattr(owner, name, wrapped)

# LLVM: function passes, the module passes after linking, machine code (none of them nest)
acc("llvm_opt", codegen.CPUCodeLibrary, "_optimize_functions")
acc("llvm_opt", codegen.CPUCodeLibrary, "_optimize_final_module")
acc("llvm_codegen", codegen.JITCodeLibrary, "_finalize_specific")
acc("cache_load", caching.Cache, "load_overload")
acc("cache_save", caching.Cache, "save_overload")
compiles = []
funcs = {}  # every compiled function, nested ones included: name -> [own CPU s, CPU s with callees]
stack = []  # [CPU at the start, CPU of the callees compiled inside] of the compilations under way

class L(event.Listener):
    depth = 0
    t0 = 0.0
    def on_start(self, ev):
        if L.depth == 0:
            L.t0 = time.perf_counter()
        L.depth += 1
        stack.append([time.process_time(), 0.0])
    def on_end(self, ev):
        L.depth -= 1
        c0, inner = stack.pop()
        c = time.process_time() - c0
        if stack:
            stack[-1][1] += c
        g = getattr((ev.data or {}).get("dispatcher"), "py_func", None)
        key = f"{getattr(g, '__module__', '?')}.{getattr(g, '__qualname__', '?')}"
        row = funcs.setdefault(key, [0.0, 0.0])
        row[0] += c - inner
        row[1] += c
        if L.depth == 0:  # a top-level compilation (its callees' compilations are inside it)
            s = time.perf_counter() - L.t0
            T["compile"] = T.get("compile", 0.0) + s
            f = getattr((ev.data or {}).get("dispatcher"), "py_func", None)
            compiles.append([f"{getattr(f, '__module__', '?')}.{getattr(f, '__qualname__', '?')}",
                             round(s, 3)])

event.register("numba:compile", L())
T["numba_import"] = time.perf_counter() - t_start
t0 = time.perf_counter()
import flexjoint.cli as cli
import flexjoint.feasibility as feas
import flexjoint.sim as fsim
from flexjoint.sim.result import SimResult
T["import_cli"] = time.perf_counter() - t0

acc("scenario", cli, "scenario_from_args")
acc("feasibility", feas, "warning_line")
acc("simulate", fsim, "simulate")
acc("save", SimResult, "save")
t0 = time.perf_counter()
rc = cli.main(sys.argv[1:])
T["main"] = time.perf_counter() - t0
T["total"] = time.perf_counter() - t_start
heavy = [m for m in HEAVY if m in sys.modules]
# the run alone: the same scenario again, warm, outside the command's total
cfg = cli.scenario_from_args(cli.build_parser().parse_args(sys.argv[1:]))
snap = dict(T)
t0 = time.perf_counter()
res = fsim.simulate(cfg)
snap["run_warm"] = res.info["wall_time_s"]
snap["after_main"] = time.perf_counter() - t0  # not part of the command: subtracted
print("@@" + json.dumps({"T": snap, "rc": rc, "heavy": heavy, "compiles": compiles, "funcs": funcs}))
"""


def load() -> str:
    """The 1-minute load average, for the record beside every number."""
    return f"{os.getloadavg()[0]:.2f}"


def run_py(code: str, env: dict | None = None, args: tuple[str, ...] = ()) -> tuple[str, float, float]:
    """Run ``python -c code args`` in a fresh process: (stdout, wall s, CPU s of the child)."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code, *args], env=env if env is not None else env_with(),
                         capture_output=True, text=True)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if out.returncode != 0:
        raise RuntimeError(f"child failed ({out.returncode}):\n{out.stderr[-3000:]}")
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    return out.stdout, wall, cpu


#: ``--src``: the flexjoint sources the children import (default: the installed package / PYTHONPATH)
SRC: list[str] = []
#: The children's bytecode folder (``PYTHONPYCACHEPREFIX``); empty with ``--no-pyc``.
PYC: list[str] = []


def env_with(cache: str | None = None) -> dict:
    env = dict(os.environ)
    if PYC:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPYCACHEPREFIX"] = PYC[0]
    if cache is not None:
        env["NUMBA_CACHE_DIR"] = cache
    if SRC:
        env["PYTHONPATH"] = os.pathsep.join([SRC[0], *filter(None, [env.get("PYTHONPATH")])])
    return env


def best(rows: list[dict]) -> dict:
    """The repetition with the smallest process wall time."""
    return min(rows, key=lambda r: r["wall"])


def simulate_cmd(preset: str, cache: str, out: str) -> dict:
    """One instrumented ``flexjoint simulate`` in a fresh process (phases, wall, CPU)."""
    argv = ("simulate", "--preset", preset, "--no-figures", "--out", out)
    code = f"HEAVY = {HEAVY!r}\n" + DRIVER
    stdout, wall, cpu = run_py(code, env_with(cache), argv)
    line = next(ln for ln in stdout.splitlines() if ln.startswith("@@"))
    d = json.loads(line[2:])
    d.update(wall=wall, cpu=cpu, load=load())
    return d


#: The library's first call (no CLI): import, compilation with an empty cache, a 0.01 s run.
FIRST_SIM = """
import flexjoint as fj
fj.simulate(fj.load_preset({preset!r}, {{"sim.t_end": 0.01}}))
"""


def alternate(preset: str, other: str, rounds: int, cached: bool = False) -> None:
    """``--vs``: the first call alternating this tree and ``other``, best of ``rounds`` each.

    By default the library's first call with an empty cache; with ``cached``, ``flexjoint simulate``
    as a user runs it (:func:`plain_cmd`) with each tree's cache warm.
    """
    trees = {"this": SRC[0] if SRC else None, "other": os.path.abspath(other)}
    rows: dict[str, list[tuple[float, float]]] = {k: [] for k in trees}
    what = (f"flexjoint simulate --preset {preset} --no-figures, cache warm" if cached else
            f"first call with an empty cache, fj.simulate({preset}, t_end = 0.01 s)")
    print(f"{what}, alternating (this = {trees['this'] or 'PYTHONPATH'}, other = {trees['other']}; "
          f"bytecode cache {'on' if PYC else 'as the environment says'}):")
    with tempfile.TemporaryDirectory() as work:
        caches = {name: os.path.join(work, name) for name in trees}
        if cached:
            for name, src in trees.items():  # warm each tree's cache (and its bytecode)
                SRC[:] = [src] if src else []
                plain_cmd(preset, caches[name], os.path.join(work, f"warm-{name}"))
        for r in range(rounds):
            for name, src in trees.items():
                SRC[:] = [src] if src else []
                if cached:
                    d = plain_cmd(preset, caches[name], os.path.join(work, f"out-{name}-{r}"))
                    cpu, wall = d["cpu"], d["wall"]
                else:
                    with tempfile.TemporaryDirectory() as tmp:
                        _, wall, cpu = run_py(FIRST_SIM.format(preset=preset), env_with(tmp))
                rows[name].append((cpu, wall))
                print(f"  round {r + 1} {name:<5} {cpu:7.3f} s CPU {wall:7.3f} s wall (load {load()})",
                      flush=True)
    c_this, w_this = (min(v) for v in zip(*rows["this"], strict=True))
    c_other, w_other = (min(v) for v in zip(*rows["other"], strict=True))
    print(f"  best: this {c_this:.3f} s CPU / {w_this:.3f} s wall, other {c_other:.3f} s CPU / "
          f"{w_other:.3f} s wall; this/other {c_this / c_other:.3f} CPU, {w_this / w_other:.3f} wall")


def plain_cmd(preset: str, cache: str, out: str) -> dict:
    """``python -m flexjoint simulate ...`` as a user runs it (no driver): wall and CPU of the process."""
    code = "import sys; from flexjoint.cli import main; sys.exit(main())"
    argv = ("simulate", "--preset", preset, "--no-figures", "--out", out)
    _, wall, cpu = run_py(code, env_with(cache), argv)
    return {"wall": wall, "cpu": cpu, "load": load()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="paper-tuned-v1")
    ap.add_argument("--repeat", type=int, default=3, help="repetitions of the cached and import runs")
    ap.add_argument("--cold", type=int, default=1, help="repetitions of the empty-cache run")
    ap.add_argument("--events", action="store_true",
                    help="list the functions numba compiled (cold), and the largest own compilations")
    ap.add_argument("--src", help="import flexjoint from this src folder (e.g. an exported older tree)")
    ap.add_argument("--vs", metavar="OTHER_SRC",
                    help="only compare with another tree's src, alternating: the empty-cache first call "
                         "(or, with --cached, the cached command)")
    ap.add_argument("--rounds", type=int, default=2, help="rounds of --vs")
    ap.add_argument("--cached", action="store_true",
                    help="with --vs: the cached flexjoint simulate command instead of the empty-cache call")
    ap.add_argument("--no-pyc", action="store_true",
                    help="children inherit the environment's bytecode settings (PYTHONDONTWRITEBYTECODE)")
    args = ap.parse_args()
    if args.src:
        SRC.append(os.path.abspath(args.src))
    with tempfile.TemporaryDirectory() as pyc:
        if not args.no_pyc:
            PYC.append(pyc)
        run(args)


def run(args: argparse.Namespace) -> None:
    """Everything main() measures, with the bytecode settings in place."""
    if args.vs:
        alternate(args.preset, args.vs, args.rounds, args.cached)
        return

    # also writes the children's bytecode (PYC) of everything the commands import
    probe = run_py("import flexjoint, flexjoint.cli, scipy.linalg, pyarrow.parquet; print(flexjoint.__file__)"
                   )[0].strip()
    print(f"flexjoint from {probe}")
    print("bytecode cache: " + ("on (PYTHONPYCACHEPREFIX, a temporary folder)" if PYC else
                                f"as the environment says (PYTHONDONTWRITEBYTECODE="
                                f"{os.environ.get('PYTHONDONTWRITEBYTECODE', '')!r})"))
    print(f"python {platform.python_version()}, {platform.machine()}, {os.cpu_count()} CPUs; "
          f"load average {load()} at the start (wall times inflate when the load exceeds the CPUs; "
          "CPU seconds of the child are given too)")

    # ---- references -------------------------------------------------------
    ref_pass = best([dict(zip(("wall", "cpu"), run_py("pass")[1:], strict=True))
                     for _ in range(args.repeat)])
    ref_numba = best([dict(zip(("wall", "cpu"), run_py("import numba")[1:], strict=True))
                      for _ in range(args.repeat)])
    ref_njit = min(float(run_py(TRIVIAL_NJIT)[0]) for _ in range(args.repeat))
    with tempfile.TemporaryDirectory() as folder:
        with open(os.path.join(folder, "triv.py"), "w") as f:
            f.write(FLOOR_MODULE)
        floor_env = env_with(os.path.join(folder, "cache"))
        run_py(FLOOR.format(folder=folder), floor_env)  # compiles into the cache
        ref_floor = best([dict(zip(("wall", "cpu"), run_py(FLOOR.format(folder=folder), floor_env)[1:],
                                   strict=True)) for _ in range(args.repeat)])
    print(f"\nreferences (fresh processes, best of {args.repeat}; load {load()}):")
    print(f"  python -c pass                    {ref_pass['wall']:7.3f} s wall {ref_pass['cpu']:7.3f} s CPU")
    print(f"  python -c 'import numba'  [R]     {ref_numba['wall']:7.3f} s wall "
          f"{ref_numba['cpu']:7.3f} s CPU")
    print(f"  trivial @njit compile             {ref_njit:7.3f} s  [J]")
    print(f"  import numba + a cached @njit call {ref_floor['wall']:6.3f} s wall "
          f"{ref_floor['cpu']:7.3f} s CPU  [F]")
    R, J = ref_numba["wall"], ref_njit

    # ---- (a) imports ------------------------------------------------------
    print(f"\n(a) imports, fresh process each, best of {args.repeat} (load {load()}):")
    for mod in ("flexjoint", "flexjoint.cli"):
        rows = []
        for _ in range(args.repeat):
            with tempfile.TemporaryDirectory() as tmp:
                s, wall, cpu = run_py(IMPORT_FJ.format(mod=mod, heavy=HEAVY), env_with(tmp))
                d = json.loads(s)
                rows.append({"wall": wall, "cpu": cpu, **d})
        b = min(rows, key=lambda r: r["s"])
        print(f"  import {mod:<14} {b['s']:6.3f} s in process ({b['s'] / R:5.2f} R); process "
              f"{b['wall']:6.3f} s wall, {b['cpu']:6.3f} s CPU; loads {', '.join(b['loaded'])}")
    for mod in ("numpy", "numba", "scipy.linalg", "pyarrow", "matplotlib.pyplot", "mujoco", "dask"):
        try:
            t = min(float(run_py(IMPORT_ONE.format(mod=mod))[0]) for _ in range(args.repeat))
        except RuntimeError:
            print(f"  import {mod:<20} not installed")
            continue
        print(f"  import {mod:<20} alone {t:6.3f} s ({t / R:5.2f} R)")

    # ---- (b) empty cache, (c) cached --------------------------------------
    with tempfile.TemporaryDirectory() as work:
        cold = []
        for i in range(args.cold):
            cache = os.path.join(work, f"cache{i}")
            os.mkdir(cache)
            cold.append(simulate_cmd(args.preset, cache, os.path.join(work, f"out-cold{i}")))
        warm = [simulate_cmd(args.preset, os.path.join(work, "cache0"), os.path.join(work, f"out{i}"))
                for i in range(args.repeat)]
        plain = [plain_cmd(args.preset, os.path.join(work, "cache0"), os.path.join(work, f"plain{i}"))
                 for i in range(args.repeat)]
    cmd = f"flexjoint simulate --preset {args.preset} --no-figures"
    for title, rows in ((f"(b) {cmd}, EMPTY cache", cold),
                        ("(c) the same, cache warm", warm)):
        b = best(rows)
        T = b["T"]
        print(f"\n{title} (best of {len(rows)}; load {b['load']}; exit code {b['rc']}):")
        wall, cpu = b["wall"] - T["after_main"], b["cpu"] - T["after_main"]
        print(f"  process            {wall:7.3f} s wall ({wall / R:6.2f} R), {cpu:7.3f} s CPU (the driver's "
              "process less its check run after the command)   [target: (b) <= 10 s, (c) <= 0.5 s]")
        print(f"  in the driver      {T['total']:7.3f} s from start to exit of main")
        print(f"    import numba          {T['numba_import']:7.3f} s")
        print(f"    import flexjoint.cli  {T['import_cli']:7.3f} s")
        print(f"    scenario              {T.get('scenario', 0):7.3f} s")
        print(f"    feasibility warning   {T.get('feasibility', 0):7.3f} s")
        sim_s = T.get("simulate", 0.0)
        print(f"    simulate              {sim_s:7.3f} s  (of which: compile {T.get('compile', 0):.3f} s "
              f"[{T.get('compile', 0) / J:.0f} J], cache load {T.get('cache_load', 0):.3f} s, "
              f"cache save {T.get('cache_save', 0):.3f} s, the run alone {T['run_warm']:.3f} s)")
        print(f"    save                  {T.get('save', 0):7.3f} s")
        if T.get("compile"):
            front = T["compile"] - T.get("llvm_opt", 0) - T.get("llvm_codegen", 0) - T.get("cache_save", 0)
            print(f"  compilation {T['compile']:.3f} s = numba front end (typing, lowering, wrappers) "
                  f"{front:.3f} s + LLVM optimisation {T.get('llvm_opt', 0):.3f} s + machine code "
                  f"{T.get('llvm_codegen', 0):.3f} s + cache save {T.get('cache_save', 0):.3f} s; "
                  f"{len(b['compiles'])} top-level compilations")
        print(f"  heavy modules loaded: {', '.join(b['heavy'])}")
        if args.events and b["compiles"]:
            for name, s in b["compiles"]:
                print(f"      {s:7.3f} s  {name}")
            # each function's own compilation (typing, lowering, LLVM of its module), callees apart
            print("    the 15 largest own compilations (CPU s; with the callees compiled inside it):")
            for name, (own, incl) in sorted(b["funcs"].items(), key=lambda kv: -kv[1][0])[:15]:
                print(f"      {own:7.3f} s ({incl:7.3f} s)  {name}")
    p = best(plain)
    print(f"\n(c') {cmd} as a user runs it (no driver), cache warm (best of {len(plain)}; "
          f"load {p['load']}): {p['wall']:.3f} s wall ({p['wall'] / R:.2f} R), {p['cpu']:.3f} s CPU   "
          "[target <= 0.5 s]")
    print(f"     above the floor [F]: {p['wall'] - ref_floor['wall']:.3f} s wall, "
          f"{p['cpu'] - ref_floor['cpu']:.3f} s CPU")
    print(f"\nR = python -c 'import numba' {R:.3f} s; J = trivial njit compile {J:.3f} s (same run); "
          f"load average at the end {load()}")


if __name__ == "__main__":
    main()
