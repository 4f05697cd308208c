"""The paper's mixed internal/external event trigger, eq. (54).

``u_c(t) = u_hat_c(t_j)`` for ``t in [t_j, t_{j+1})`` and

``t_{j+1} = inf{ t : |s| >= eps_s u0  or  |z1| >= eps_z u0 }``,
``s = u_c - u_hat_c``, ``u0 = a / (int_{t0}^{t} |s(tau)| dtau + a1)``.

What the paper leaves open (docs/paper-notes.md, sections 4.1-4.4) is a named option:

``integral_reset``
    ``"none"``: the integral runs from ``t0`` over the whole run (literal);
    ``"event"``: it restarts at each event.
``compare``
    ``"command"``: ``s`` compares the commands before saturation (literal);
    ``"applied"``: ``s = sat(u_c) - sat(u_hat_c)``, what the actuator would
    actually change.
``external_mode``
    ``"level"``: the external condition fires at every sample while it holds
    (literal); ``"rising"``: once each time it becomes true (an edge that the
    guard blocks fires as soon as the guard allows, if the condition still holds).
``min_inter_event``
    A guard (s): no event sooner than this after the previous one (paper: 0).

The integral is accumulated at the controller samples (left rectangle rule,
``|s_k| T_s``), from the first sample at or after ``t0``. Each event records
its cause: internal, external, or both.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from numba import njit

from ..errors import check_divisor, check_nonnegative, check_positive
from ..registry import TRIGGERS
from .base import (
    BOTH,
    COMPARES,
    EXTERNAL,
    GUARD_TOL,
    INITIAL,
    INTERNAL,
    NONE,
    TriggerBase,
    command_error,
    guard_open,
)

__all__ = ["MixedTrigger", "mixed_check"]

INTEGRAL_RESETS = ("none", "event")
EXTERNAL_MODES = ("level", "rising")
RESET_EVENT = INTEGRAL_RESETS.index("event")
EXTERNAL_LEVEL = EXTERNAL_MODES.index("level")


@dataclass(frozen=True)
class MixedTrigger(TriggerBase):
    """The paper's rule (54); defaults are the paper's constants.

    Parameters
    ----------
    eps_s : float
        Internal (command error) threshold factor (> 0). Paper: 1.
    eps_z : float
        External (tracking error) threshold factor, rad per unit u0 (> 0). Paper: 1.
    a, a1 : float
        Constants of ``u0 = a/(integral + a1)`` (> 0). Paper: 0.35, 0.35.
    t0 : float
        Start of the integral, s (>= 0). Paper: 0.2.
    integral_reset : {"none", "event"}
        Whether the integral restarts at each event.
    compare : {"command", "applied"}
        What ``s`` compares (before or after saturation).
    external_mode : {"level", "rising"}
        Whether a standing external condition fires every sample.
    min_inter_event : float
        Minimum time between events, s (>= 0). Paper: 0.
    """

    NAME: ClassVar[str] = "mixed"
    THRESHOLD: ClassVar[str] = "a"  # swept by flexjoint compare: a scales u0, both thresholds
    CHOICES: ClassVar[dict[str, tuple[str, ...]]] = {
        "integral_reset": INTEGRAL_RESETS, "compare": COMPARES, "external_mode": EXTERNAL_MODES,
    }
    N_STATE: ClassVar[int] = 3

    eps_s: float = 1.0
    eps_z: float = 1.0
    a: float = 0.35
    a1: float = 0.35
    t0: float = 0.2
    integral_reset: str = "none"
    compare: str = "command"
    external_mode: str = "level"
    min_inter_event: float = 0.0

    def __post_init__(self) -> None:
        for name in ("eps_s", "eps_z", "a", "a1"):
            object.__setattr__(self, name, check_positive(f"trigger.{name}", getattr(self, name)))
        check_divisor("trigger.a1", self.a1, "a1")  # u0 = a/(integral + a1) of (54)
        object.__setattr__(self, "t0", check_nonnegative("trigger.t0", self.t0))
        object.__setattr__(
            self,
            "min_inter_event",
            check_nonnegative("trigger.min_inter_event", self.min_inter_event),
        )
        self.check_choices()


@njit(cache=True, error_model="numpy", _nrt=False)
def mixed_check(p, ts, s) -> int:
    """(54); ``ts = [integral of |s|, last event time, external episode served]``."""
    t = s.t
    if s.first:
        ts[0] = 0.0
        ts[1] = t
        ts[2] = 0.0
        return INITIAL
    # s of (54): s = u_c - u_hat_c
    err, _ = command_error(p.compare, s)
    u0 = p.a / (ts[0] + p.a1)  # u0 of (54)
    internal = abs(err) >= p.eps_s * u0
    ext_now = abs(s.z1) >= p.eps_z * u0
    # "rising": the external condition fires once per episode in which it holds; ts[2]
    # marks the episode as served. An edge the guard blocks stays pending.
    external = ext_now if p.external_mode == EXTERNAL_LEVEL else (ext_now and ts[2] == 0.0)
    if not ext_now:
        ts[2] = 0.0
    cause = NONE
    if (internal or external) and guard_open(t, ts[1], p.min_inter_event):
        if ext_now:
            ts[2] = 1.0
        if internal and external:
            cause = BOTH
        elif internal:
            cause = INTERNAL
        else:
            cause = EXTERNAL
        ts[1] = t
        err = 0.0  # the held command is now u_hat: s = 0
        if p.integral_reset == RESET_EVENT:
            ts[0] = 0.0
    if t >= p.t0 - GUARD_TOL:
        ts[0] += abs(err) * s.T_s  # int_{t0}^{t} |s| dtau, left rectangle rule
    return cause


TRIGGERS.register(MixedTrigger, check=mixed_check)
