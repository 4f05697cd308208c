"""numba's on-disk cache finds a kernel compiled for a record type in another process.

A record class exists in a process only once its component has built a record
(:func:`flexjoint.records.record_class`). The cache index of a compiled
function names the record classes of every signature it holds, so a process
reads (and, when it compiles something new, rewrites) entries whose classes it
has not created. Such an entry must survive the rewrite: a later process, or
this one once it builds that record, must find the kernel instead of compiling
it again. (A placeholder class pickled by value used to make every such entry
unreachable, so each test process compiled the engine anew for each kind
combination another process had compiled.)
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent(
    """
    import dataclasses, sys
    from numba import njit
    from flexjoint.records import make_record

    @dataclasses.dataclass(frozen=True)
    class Alpha:
        a: float = 1.5

    @dataclasses.dataclass(frozen=True)
    class Beta:
        b: float = 2.5
        n: int = 3

    @njit(cache=True)
    def first_field(r):
        return r[0]

    for name in sys.argv[1:]:
        rec = make_record({"alpha": Alpha(), "beta": Beta()}[name])
        before = sum(first_field.stats.cache_hits.values())
        value = first_field(rec)
        hit = sum(first_field.stats.cache_hits.values()) > before
        print(name, value, "hit" if hit else "compiled")
    """
)


def _run(tmp_path, *names: str) -> list[str]:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    out = subprocess.run([sys.executable, str(tmp_path / "kinds.py"), *names], env=env, text=True,
                         capture_output=True, timeout=120, check=True)
    return out.stdout.split("\n")[:-1]


def test_a_kernel_cached_by_another_process_is_found_after_compiling_another_kind(tmp_path):
    (tmp_path / "kinds.py").write_text(SCRIPT)
    assert _run(tmp_path, "alpha") == ["alpha 1.5 compiled"]
    # this process has no Alpha record when it compiles Beta and rewrites the index
    assert _run(tmp_path, "beta", "alpha") == ["beta 2.5 compiled", "alpha 1.5 hit"]
    assert _run(tmp_path, "alpha", "beta") == ["alpha 1.5 hit", "beta 2.5 hit"]
