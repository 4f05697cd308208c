"""Send-on-delta rule: transmit when ``|u_hat - u_last_sent| >= delta``.

The classic rule of networked control and sensor networks (Miskowicz,
"Send-on-delta concept: an event-based data reporting strategy", Sensors
6(1), 2006): a new value goes out when it differs from the last value sent
by at least ``delta``.

It is the same algebra as the fixed threshold of :mod:`.fixed`: the held
command ``u_c`` *is* the last value sent, so ``|u_hat - u_last_sent| =
|u_c - u_hat| = |e|`` and ``delta`` plays the role of ``m``. The rule is kept
separate because it is stated and used differently (a channel property,
independent of any controller or stability argument; the reference frontier
of :mod:`flexjoint.frontier` is feedforward sent by send-on-delta), and it
keeps its own record of the last value it sent (``ts[1]``) instead of relying
on the held command, so a test can check that both agree. Options
``compare`` and ``min_inter_event`` as in :mod:`.fixed`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from numba import njit

from ..errors import check_nonnegative, check_positive
from ..registry import TRIGGERS
from .base import COMPARE_APPLIED, COMPARES, INITIAL, INTERNAL, NONE, TriggerBase, guard_open

__all__ = ["SendOnDelta", "send_on_delta_check"]


@dataclass(frozen=True)
class SendOnDelta(TriggerBase):
    """``|u_hat - u_last_sent| >= delta``.

    Parameters
    ----------
    delta : float
        Change that triggers a transmission, N m (> 0). Default 0.05.
    compare : {"command", "applied"}
        Whether the values compared (and remembered) are the commands before
        the actuator's saturation or after it.
    min_inter_event : float
        Minimum time between transmissions, s (>= 0). Default 0.
    """

    NAME: ClassVar[str] = "send_on_delta"
    THRESHOLD: ClassVar[str] = "delta"
    CHOICES: ClassVar[dict[str, tuple[str, ...]]] = {"compare": COMPARES}
    N_STATE: ClassVar[int] = 2

    delta: float = 0.05
    compare: str = "command"
    min_inter_event: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "delta", check_positive("trigger.delta", self.delta))
        self.check_choices()
        object.__setattr__(
            self, "min_inter_event", check_nonnegative("trigger.min_inter_event", self.min_inter_event)
        )


@njit(cache=True)
def send_on_delta_check(p, ts, s) -> int:
    """Send-on-delta; ``ts = [last event time, last value sent]``."""
    value = s.sat_u_hat if p.compare == COMPARE_APPLIED else s.u_hat
    if s.first:
        ts[0] = s.t
        ts[1] = value
        return INITIAL
    # |u_hat - u_sent| >= delta, guard
    if abs(value - ts[1]) >= p.delta and guard_open(s.t, ts[0], p.min_inter_event):
        ts[0] = s.t
        ts[1] = value
        return INTERNAL
    return NONE


TRIGGERS.register(SendOnDelta, check=send_on_delta_check)
