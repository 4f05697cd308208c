"""``design --knowledge exact``, then ``design_refine.refine``, on the suite's published sets.

Usage::

    .venv/bin/python benchmarks/refine_published.py [--budget 60] [--ids paper,quanser-rotflex,...]

For each published set of ``fjr-suite-v1`` (the plant, its ``u_max``, the suite's reference; 20 s),
prints the rule's run and the refined run (status, rms_z1, tail, updates, whether every suite
target is met) and the refinement's wall time (on two local workers).
"""

from __future__ import annotations

import argparse
import time

import flexjoint as fj
from flexjoint.design_refine import refine
from flexjoint.plant_suite import meets_targets, published_plants
from flexjoint.robot_design import design


def _line(res: fj.SimResult, u_max: float) -> str:
    m = res.metrics
    meets = meets_targets({"status": res.status, **m}, u_max)
    return (f"{res.status}, rms {m['rms_z1']:.4f}, tail {m['max_abs_z1_tail']:.4f}, {m['updates']} updates, "
            f"meets {meets}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=int, default=60, help="runs of each refinement (default 60)")
    ap.add_argument("--ids", default="", help="comma-separated published ids (default: all)")
    args = ap.parse_args()
    ids = set(filter(None, args.ids.split(",")))
    for sp in published_plants():
        if ids and sp.id not in ids:
            continue
        designed = design(sp.scenario(fj.load_preset("paper-tuned-v1"), saturation_kind="hard"), "exact")[0]
        before = fj.simulate(designed)
        t = time.perf_counter()
        refined = refine(designed, budget=args.budget, seed=0, workers=2)
        wall = time.perf_counter() - t
        after = fj.simulate(refined.config)
        print(f"{sp.id}: rule {_line(before, sp.u_max)} | refined {_line(after, sp.u_max)} | "
              f"{refined.result.n_evaluations} runs in {wall:.1f} s wall", flush=True)


if __name__ == "__main__":
    main()
