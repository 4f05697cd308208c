"""Periodic (time-triggered) rule: update every ``every``-th controller sample.

With ``every = 1`` this is the paper's time-triggered comparison
``u_c = u_hat_c`` (Section IV): the same controller, updated at every sample.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from numba import njit

from ..errors import ConfigError
from ..registry import TRIGGERS
from .base import INITIAL, NONE, PERIODIC, TriggerBase

__all__ = ["Periodic", "periodic_check"]


@dataclass(frozen=True)
class Periodic(TriggerBase):
    """Update at samples ``0, n, 2n, ...``.

    Parameters
    ----------
    every : int
        Update period in controller samples (>= 1). Default 1.
    """

    NAME: ClassVar[str] = "periodic"

    every: int = 1

    def __post_init__(self) -> None:
        if isinstance(self.every, bool) or not isinstance(self.every, int) or self.every < 1:
            raise ConfigError("trigger.every", f"must be an integer >= 1 (got {self.every!r})")


@njit(cache=True)
def periodic_check(p, ts, s) -> int:
    """Fire when ``every`` samples have passed since the last update; ``ts = [last update sample]``."""
    if s.first:
        ts[0] = s.k
        return INITIAL
    if s.k - ts[0] >= p.every:
        ts[0] = s.k
        return PERIODIC
    return NONE


TRIGGERS.register(Periodic, check=periodic_check)
