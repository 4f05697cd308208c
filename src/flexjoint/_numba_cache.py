"""Point numba's on-disk cache at a folder keyed by a hash of this package's sources.

numba's ``cache=True`` invalidates a cached function only when *its own*
source file changes. The engine's compiled functions call functions from
other files (plant, controllers, triggers), whose machine code is linked into
the caller's cache entry; an edit there would silently run stale code. Keying
the cache folder by the hash of every ``.py`` file of the package makes any
source change start a fresh cache. Set ``NUMBA_CACHE_DIR`` yourself to
override. This module must be imported before any ``@njit(cache=True)``
function is defined (``flexjoint/__init__.py`` does so first).

:func:`compiled_only` makes the twin of a compiled function that other compiled
functions call (the engine, the registries' dispatch): the same code without the
wrappers numba builds for calls from Python, which cost a large part of the first
compilation (docs/performance.md, "First call").

The first time flexjoint's kernels really compile in a process (an empty or
stale cache; not when they load from the cache) one line goes to stderr,
``compiling flexjoint kernels, once, about N s``, so that a first run does
not look like a hang.
"""

from __future__ import annotations

import hashlib
import os
import sys
import types
from pathlib import Path
from typing import Any


def _source_hash() -> str:
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def configure() -> None:
    """Set numba's cache folder unless the user chose one.

    The folder goes into the environment (``NUMBA_CACHE_DIR``), not only into
    ``numba.config``: numba re-reads its whole configuration from the
    environment whenever a ``NUMBA_*`` variable changes, which would silently
    undo a setting made on ``numba.config`` alone.
    """
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "flexjoint" / "numba"
    folder = base / _source_hash()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return  # read-only home: numba falls back to its default locations
    os.environ["NUMBA_CACHE_DIR"] = str(folder)
    if "numba" in sys.modules:  # imported before flexjoint: update the live config too
        sys.modules["numba"].config.CACHE_DIR = str(folder)


#: Typical first compilation of one combination of kinds, s: paper-tuned-v1 (ETABTC, mixed
#: trigger, hard saturation) took 21.9-22.3 s of CPU time for import, compilation and a 0.01 s run
#: on the 2-core machine (docs/performance.md, "First call"; the CPU time is about what an idle
#: core takes); the PD and feed-forward kinds compile in less.
COMPILE_ESTIMATE_S = 20
_notice = {"shown": False}


def _notify(ev) -> None:
    """The one-line notice at the first compilation of a flexjoint kernel in this process."""
    if _notice["shown"] or not ev.is_start:
        return
    disp = (ev.data or {}).get("dispatcher")
    module = getattr(getattr(disp, "py_func", None), "__module__", "") or ""
    if module.split(".")[0] != __name__.split(".")[0]:
        return
    _notice["shown"] = True
    print(f"compiling flexjoint kernels, once, about {COMPILE_ESTIMATE_S} s", file=sys.stderr, flush=True)


def install_compile_notice() -> None:
    """Listen to numba's ``numba:compile`` events (a load from the cache sends none)."""
    from numba.core import event

    class _Notice(event.Listener):
        def on_start(self, ev) -> None:
            _notify(ev)

        def on_end(self, ev) -> None:
            return

    event.register("numba:compile", _Notice())


def compiled_only(disp: Any) -> Any:
    """The twin of numba dispatcher ``disp`` for calls from compiled code only.

    numba compiles two wrappers with every signature of a function: one that
    unboxes the arguments of a call from Python (for a function taking the
    ETABTC record, about 50 fields) and a C-callable one; both are optimised
    and turned into machine code with the function, and again in every
    compiled caller they are linked into. Compiled callers need neither. The
    twin is a copy of the Python function (named ``<name>__compiled``, so it has
    its own entries in numba's on-disk cache) compiled with the same options
    but without both wrappers, whose global names that are compiled functions
    point to their twins in turn (so the callees of a twin are twins too; the
    globals are those of the function's module when the twin is made, so make
    it after the module has defined them, e.g. at registration). Calling a twin
    from Python raises ``TypeError``; the original stays as it is, callable from
    Python. Anything that is not a CPU dispatcher is returned unchanged.
    """
    from numba.core.registry import CPUDispatcher

    if not isinstance(disp, CPUDispatcher) or isinstance(disp, _compiled_only_class()):
        return disp
    twin = _TWINS.get(disp)
    if twin is None:
        twin = _copy(disp, "compiled", _compiled_only_class(),
                     {"no_cpython_wrapper": True, "no_cfunc_wrapper": True})
    return twin


def entry_point(disp: Any) -> Any:
    """A copy of dispatcher ``disp`` for calls from Python whose compiled callees are twins.

    The copy (``<name>__entry``) has the wrapper for calls from Python; every
    compiled function it calls is the :func:`compiled_only` twin, which it
    shares with every other entry point and kind dispatch (so the engine and
    the step API compile a controller once, without wrappers). Make it at the
    end of the module, after the functions it calls are defined.
    """
    from numba.core.registry import CPUDispatcher

    copy = _copy(disp, "entry", CPUDispatcher, {})
    _TWINS[copy] = compiled_only(disp)  # a compiled caller of the entry point gets the one twin
    return copy


def _copy(disp: Any, suffix: str, cls: type, flags: dict) -> Any:
    """``disp``'s function as a new dispatcher of class ``cls``, its compiled callees twins."""
    from numba.core.caching import NullCache
    from numba.core.registry import CPUDispatcher

    f = disp.py_func
    env: dict[str, Any] = {}
    g = types.FunctionType(f.__code__, env, f"{f.__name__}__{suffix}", f.__defaults__, f.__closure__)
    g.__qualname__ = f"{f.__qualname__}__{suffix}"  # its own cache files
    g.__module__ = f.__module__
    g.__doc__ = f.__doc__
    g.__kwdefaults__ = f.__kwdefaults__
    new = cls(py_func=g, locals=dict(disp.locals), targetoptions={**disp.targetoptions, **flags})
    if not isinstance(disp._cache, NullCache):
        new.enable_caching()
    if cls is _compiled_only_class():
        _TWINS[disp] = new  # before the globals: a function that calls itself gets its twin
    env.update(f.__globals__)
    for name, value in f.__globals__.items():
        if isinstance(value, CPUDispatcher):
            env[name] = compiled_only(value)
    return new


_TWINS: dict[Any, Any] = {}
_CLASS: list[type] = []


def _compiled_only_class() -> type:
    """The dispatcher class of :func:`compiled_only` twins (created once, on first use)."""
    if not _CLASS:
        from numba.core.registry import CPUDispatcher

        class CompiledOnlyDispatcher(CPUDispatcher):
            """A dispatcher without Python wrappers: callable from compiled code only."""

            def __call__(self, *args: Any, **kwargs: Any) -> Any:
                raise TypeError(f"{self.py_func.__qualname__} is compiled-only (no Python wrapper): "
                                "call the function it twins")

        _CLASS.append(CompiledOnlyDispatcher)
    return _CLASS[0]


configure()
install_compile_notice()
