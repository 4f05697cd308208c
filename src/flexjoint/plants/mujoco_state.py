"""MuJoCo's process-wide state as the single-link and the robot back-ends share it.

MuJoCo resets a simulation whose state went bad and counts it in its warnings;
the back-ends clear those counters before a sample, read them after it, and
name the first offending signal as the engine does (plant states, then
controller states). :data:`MUJOCO_LOCK` orders model compilation against the
single link's process-wide friction callback.
"""

from __future__ import annotations

import threading
from typing import Any

import numpy as np

__all__ = ["MUJOCO_LOCK", "clear_warnings", "warned", "first_bad"]

#: Held (re-entrant) while flexjoint compiles a MuJoCo model and while the single link's
#: friction callback is installed (:func:`flexjoint.plants.mujoco_backend.friction_callback`):
#: the callback is process-wide, and MuJoCo's Python bindings cannot compile a model while a
#: Python passive callback is installed. So MuJoCo runs on threads of one process (the jobs'
#: default executor) take turns instead of failing at random; runs side by side need worker
#: processes (``--workers``).
MUJOCO_LOCK = threading.RLock()

_BAD_WARNINGS = ("mjWARN_BADQPOS", "mjWARN_BADQVEL", "mjWARN_BADQACC")


def clear_warnings(mj: Any, d: Any) -> None:
    """Zero MuJoCo's bad-state warning counters (it resets the state and sets them to 1)."""
    for w in _BAD_WARNINGS:
        d.warning[int(getattr(mj.mjtWarning, w))].number = 0


def warned(mj: Any, d: Any) -> bool:
    """Whether MuJoCo flagged a bad state (and reset itself) since :func:`clear_warnings`."""
    return any(int(d.warning[int(getattr(mj.mjtWarning, w))].number) > 0 for w in _BAD_WARNINGS)


def first_bad(x: np.ndarray, xc: np.ndarray, bound: float) -> int:
    """First non-finite or out-of-bound signal of ``[x, xc]`` (as the engine), or -1."""
    nx = x.shape[0]
    for j in range(nx):
        if not abs(x[j]) <= bound:
            return j
    for j in range(xc.shape[0]):
        if not abs(xc[j]) <= bound:
            return nx + j
    return -1
