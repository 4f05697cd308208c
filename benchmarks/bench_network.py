"""The network's costs: the channel in the engine, and the UDP loop of ``flexjoint hil``.

Prints, in one run, on preset paper-tuned-v1 (20 s, 1 kHz controller, h = 1e-4):

(a) ``simulate`` with the ``[network]`` section off, against the engine kernel
    called directly (what ``simulate`` ran before the section existed): the
    ratio is the cost of the switch (target: within 2 %);
(b) ``simulate`` through the channel, ideal (``network.enabled = true``) and
    with ``loss = 0.2, delay = 0.005, jitter = 0.002``, as ratios to (a)
    (target: at most 1.3x);
(c) ``flexjoint hil --mode lockstep`` wall time, the whole loop (two processes,
    one UDP round per sample), and the process's wall from start to results
    (target: at most 10 s on 2 cores);
(d) ``--mode realtime`` over ``--realtime-horizon`` s: loop period median, p99,
    max, lateness, deadline misses and one-way latencies (target: p99 within
    0.2 ms of the period), reported as measured;
(e) with ``--mujoco``: (c) and (d) with ``plant.backend = "mujoco"`` (the
    plant process steps MuJoCo), beside ``simulate`` of the same scenario
    (the in-process hybrid loop on the same back-end).

Timings are best of ``--repeat`` warm runs for (a)/(b), one run for (c) and (d).
Usage::

    .venv/bin/python benchmarks/bench_network.py [--repeat 5] [--realtime-horizon 5] [--skip-realtime]
                                                 [--mujoco]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import flexjoint as fj
from flexjoint.network.hil import run_hil
from flexjoint.sim.engine import run_kernel
from flexjoint.sim.simulate import Recording, engine_args


def direct_kernel(cfg) -> float:
    """The engine kernel called as ``simulate`` calls it (no [network] switch); seconds."""
    args = (*engine_args(cfg, Recording.allocate(cfg)), None, None)
    t0 = time.perf_counter()
    run_kernel(*args)
    return time.perf_counter() - t0


def best(fn, repeat: int) -> float:
    fn()  # warm
    return min(fn() for _ in range(repeat))


def timed_simulate(cfg):
    def run() -> float:
        t0 = time.perf_counter()
        fj.simulate(cfg)
        return time.perf_counter() - t0

    return run


def ms(v) -> str:
    return "n/a" if v is None else f"{v * 1e3:.3f} ms"


def realtime(cfg, horizon: float, label: str) -> None:
    """Run (d) on ``cfg`` and print it."""
    hr = run_hil(cfg.with_overrides({"sim.t_end": horizon}), "realtime")
    r = hr.hil["realtime"]
    lp, late = r["loop_period_s"], r["lateness_s"]
    cl = hr.hil["plant"]["command_latency_s"]
    mlat = hr.hil["controller"].get("measurement_latency_s", {})
    print(f"{label} hil realtime, {horizon:g} s at 1 kHz: status {hr.hil['status']}")
    print(f"    loop period median {ms(lp['median'])}, p99 {ms(lp['p99'])}, max {ms(lp['max'])}")
    print(f"    lateness median {ms(late['median'])}, p99 {ms(late['p99'])}, max {ms(late['max'])}; "
          f"deadline misses {r['deadline_misses']} of {r['ticks']}")
    print(f"    one-way latency: command median {ms(cl['median'])}, p99 {ms(cl['p99'])}; "
          f"measurement median {ms(mlat.get('median'))}, p99 {ms(mlat.get('p99'))}")


def lockstep(cfg, label: str) -> float:
    """Run (c) on ``cfg``, print it, return the loop's wall time (s)."""
    t0 = time.perf_counter()
    hr = run_hil(cfg, "lockstep")
    whole = time.perf_counter() - t0
    h = hr.hil
    n = cfg.sim.n_samples
    print(f"{label} hil lockstep, 20 s at 1 kHz    loop {h['wall_time_s']:.2f} s "
          f"({h['wall_time_s'] / n * 1e6:.0f} us per sample), with start-up {whole:.2f} s; "
          f"status {h['status']}, commands {h['command_packets_received']} = updates {h['updates']}")
    return h["wall_time_s"]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--realtime-horizon", type=float, default=5.0)
    ap.add_argument("--skip-realtime", action="store_true")
    ap.add_argument("--mujoco", action="store_true", help="also (c), (d) with the MuJoCo plant")
    a = ap.parse_args()
    print(f"# {platform.node()} {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}")
    cfg = fj.load_preset("paper-tuned-v1")
    t_kernel = best(lambda: direct_kernel(cfg), a.repeat)
    t_off = best(timed_simulate(cfg), a.repeat)
    ideal = cfg.with_overrides({"network.enabled": True})
    lossy = cfg.with_overrides({"network.loss": 0.2, "network.delay": 0.005, "network.jitter": 0.002})
    t_ideal = best(timed_simulate(ideal), a.repeat)
    t_lossy = best(timed_simulate(lossy), a.repeat)
    print(f"(a) engine kernel direct           {t_kernel * 1e3:8.2f} ms")
    print(f"    simulate, [network] off        {t_off * 1e3:8.2f} ms   ratio {t_off / t_kernel:.3f}")
    print(f"(b) simulate, ideal channel        {t_ideal * 1e3:8.2f} ms   ratio to off {t_ideal / t_off:.3f}")
    print(f"    simulate, loss 0.2 delay 5 ms  {t_lossy * 1e3:8.2f} ms   ratio to off {t_lossy / t_off:.3f}")

    lockstep(cfg, "(c)")
    if not a.skip_realtime:
        realtime(cfg, a.realtime_horizon, "(d)")
    if a.mujoco:
        mcfg = cfg.with_overrides({"plant.backend": "mujoco"})
        t0 = time.perf_counter()
        fj.simulate(mcfg)
        t_sim = time.perf_counter() - t0
        print(f"(e) simulate, plant.backend mujoco {t_sim:8.2f} s")
        t_loop = lockstep(mcfg, "   ")
        print(f"    ratio of the mujoco lockstep loop to simulate with mujoco: {t_loop / t_sim:.2f}")
        if not a.skip_realtime:
            realtime(mcfg, a.realtime_horizon, "   ")
    print(f"# load average at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
