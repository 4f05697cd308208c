"""Switching-threshold rule: relative while ``|u_c| < D``, fixed otherwise.

Xing, Wen, Liu, Su, Cai, IEEE TAC 62(4), 2017, switching threshold strategy::

    t_{k+1} = inf{ t : |e| >= delta |u| + m1 }   if |u(t)| <  D,
    t_{k+1} = inf{ t : |e| >= m }                if |u(t)| >= D,

with ``e = w - u``, ``w`` the control law's output ``u_hat``, ``u`` the held
command ``u_c``. Small commands get the relative rule's fine resolution;
large ones a bounded absolute error instead of ``delta |u|``, which would
grow with the command. Xing et al. use the relative strategy's modified
control law with it (see :mod:`.relative` and ``xing_tanh`` of the DSC
baselines). Options ``compare`` and ``min_inter_event`` as in :mod:`.fixed`;
with ``compare = "applied"``, ``|u|`` is the saturated held command too.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from numba import njit

from ..errors import check_nonnegative, check_positive
from ..registry import TRIGGERS
from .base import COMPARES, INITIAL, INTERNAL, NONE, TriggerBase, command_error, guard_open
from .relative import check_delta

__all__ = ["SwitchingThreshold", "switching_check"]


@dataclass(frozen=True)
class SwitchingThreshold(TriggerBase):
    """Relative rule while ``|u_c| < D``, fixed rule ``|e| >= m`` otherwise.

    Parameters
    ----------
    delta : float
        Relative part, in ``[0, 1)``. Default 0.1.
    m1 : float
        Absolute part of the relative rule, N m (> 0). Default 0.02.
    m : float
        Fixed threshold for large commands, N m (> 0). Default 0.1.
    D : float
        Switching level on ``|u_c|``, N m (> 0). Default 1.
    compare : {"command", "applied"}
        Before or after the actuator's saturation.
    min_inter_event : float
        Minimum time between events, s (>= 0). Default 0.
    """

    NAME: ClassVar[str] = "switching"
    THRESHOLD: ClassVar[str] = "m1"
    CHOICES: ClassVar[dict[str, tuple[str, ...]]] = {"compare": COMPARES}

    delta: float = 0.1
    m1: float = 0.02
    m: float = 0.1
    D: float = 1.0
    compare: str = "command"
    min_inter_event: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "delta", check_delta(self.delta))
        for name in ("m1", "m", "D"):
            object.__setattr__(self, name, check_positive(f"trigger.{name}", getattr(self, name)))
        self.check_choices()
        object.__setattr__(
            self, "min_inter_event", check_nonnegative("trigger.min_inter_event", self.min_inter_event)
        )


@njit(cache=True)
def switching_check(p, ts, s) -> int:
    """Switching threshold; ``ts = [last event time]``."""
    if s.first:
        ts[0] = s.t
        return INITIAL
    e, held = command_error(p.compare, s)
    if abs(held) < p.D:
        fire = abs(e) >= p.delta * abs(held) + p.m1  # relative branch, |u| < D
    else:
        fire = abs(e) >= p.m  # fixed branch, |u| >= D
    if fire and guard_open(s.t, ts[0], p.min_inter_event):
        ts[0] = s.t
        return INTERNAL
    return NONE


TRIGGERS.register(SwitchingThreshold, check=switching_check)
