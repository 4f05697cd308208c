"""What each further combination of kinds costs to compile, in one process from an empty cache.

numba compiles the engine once per combination of record types. This script
runs, in one fresh process with an empty numba cache (a temporary folder),
``fj.simulate`` with ``t_end = 0.01`` s of, in order:

1. ``paper-tuned-v1`` (ETABTC, rule (54)): the first compilation;
2. the same with ``trigger.kind = "fixed"``: another built-in rule;
3. the same with the rule of docs/extending.md (``capped``, user code, taken
   from the page's first Python block as ``tests/test_extending.py`` does);
4. ``pd-v1``: another controller (periodic rule);
5. ``model-dsc-v1``: another controller;

and prints the CPU seconds of each call. With ``--cache-dir DIR`` it only
counts the distinct ``run_kernel`` signatures in the numba cache ``DIR``
(e.g. the ``XDG_CACHE_HOME`` of a ``.ci/run``), the number of engines the
suite compiled.

Run from the repository root: ``.venv/bin/python benchmarks/bench_compile_kinds.py``;
an older tree: ``PYTHONPATH=<tree>/src .venv/bin/python benchmarks/bench_compile_kinds.py``.
"""

from __future__ import annotations

import argparse
import os
import pickle
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = """
import sys, time
sys.path.insert(0, {folder!r})
import flexjoint as fj
print("flexjoint from", fj.__file__, flush=True)
def run(name, over, label):
    t = time.process_time()
    fj.simulate(fj.load_preset(name, {{"sim.t_end": 0.01, **over}}))
    print(f"  {{label:62s}} {{time.process_time() - t:6.2f}} s CPU", flush=True)
run("paper-tuned-v1", {{}}, "paper-tuned-v1 (first compilation)")
run("paper-tuned-v1", {{"trigger.kind": "fixed"}}, "the same with trigger.kind = fixed (another rule)")
import capped  # noqa: F401  (registers the user rule of docs/extending.md)
run("paper-tuned-v1", {{"trigger.kind": "capped"}}, "the same with the user rule capped (docs/extending.md)")
run("pd-v1", {{}}, "pd-v1 (another controller)")
run("model-dsc-v1", {{}}, "model-dsc-v1 (another controller)")
"""


def count_signatures(cache: Path) -> None:
    """Print the distinct signatures of every ``run_kernel`` index under ``cache``."""
    for index in sorted(cache.rglob("engine.run_kernel*.nbi")):
        with open(index, "rb") as fh:
            pickle.load(fh)  # the numba version
            _stamp, overloads = pickle.loads(fh.read())
        print(f"{index}: {len(overloads)} entries, {len({str(k[0]) for k in overloads})} distinct signatures")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache-dir", type=Path, help="only count the run_kernel signatures cached there")
    args = ap.parse_args()
    if args.cache_dir is not None:
        count_signatures(args.cache_dir)
        return
    blocks = re.findall(r"```python\n(.*?)```", (ROOT / "docs" / "extending.md").read_text(), flags=re.S)
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "capped.py").write_text(blocks[0])
        env = {**os.environ, "XDG_CACHE_HOME": str(Path(tmp) / "cache")}
        print(f"{os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}; empty numba cache, one process")
        subprocess.run([sys.executable, "-c", CHILD.format(folder=tmp)], env=env, check=True)
        print(f"load average at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
