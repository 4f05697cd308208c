"""Fixed-threshold rule: update when ``|e| >= m``.

Xing, Wen, Liu, Su, Cai, "Event-triggered adaptive control for a class of
uncertain nonlinear systems", IEEE TAC 62(4), 2017, fixed threshold strategy::

    u(t) = w(t_k),  t in [t_k, t_{k+1}),
    t_{k+1} = inf{ t > t_k : |e(t)| >= m },   e(t) = w(t) - u(t).

Here ``w`` is the control law's output ``u_hat`` and ``u`` the held command
``u_c``, so the measured error is ``e = u_c - u_hat`` (the sign does not
matter, only ``|e|``; it is the paper's ``s`` of (54)). The condition is
checked at the controller samples. Options shared by every rule in this
package:

``compare``
    ``"command"`` (default): ``e`` compares the commands before the
    actuator's saturation; ``"applied"``: ``e = sat(u_c) - sat(u_hat)``, the
    change the actuator would actually make (docs/paper-notes.md, section 4.4).
``min_inter_event``
    A guard, s: no event sooner than this after the previous one (default 0:
    Xing et al.'s rule as printed; with ``m > 0`` the rule has a positive
    minimum inter-event time on its own, since ``|e|`` grows from 0 at
    a bounded rate).

Xing et al. pair each strategy with a modified control law that dominates
the bounded event error. It changes the command, so it lives in the
controllers (``xing_tanh`` of :class:`flexjoint.controllers.etabtc.ETABTC`,
:class:`flexjoint.controllers.model_dsc.ModelDSC` and
:class:`flexjoint.controllers.linear_dsc.LinearDSC`, law
:func:`flexjoint.controllers.xing.xing_tanh_law`); for this rule use it with
``xing_delta = 0`` and ``xing_m1 > m``, see docs/compare.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from numba import njit

from ..errors import check_nonnegative, check_positive
from ..registry import TRIGGERS
from .base import COMPARES, INITIAL, INTERNAL, NONE, TriggerBase, command_error, guard_open

__all__ = ["FixedThreshold", "fixed_check"]


@dataclass(frozen=True)
class FixedThreshold(TriggerBase):
    """``|e| >= m`` (Xing et al. 2017, fixed threshold).

    Parameters
    ----------
    m : float
        Threshold on the command error, N m (> 0). Default 0.05.
    compare : {"command", "applied"}
        What ``e`` compares: the commands before saturation, or after.
    min_inter_event : float
        Minimum time between events, s (>= 0). Default 0.
    """

    NAME: ClassVar[str] = "fixed"
    #: the field a Pareto sweep varies
    THRESHOLD: ClassVar[str] = "m"
    CHOICES: ClassVar[dict[str, tuple[str, ...]]] = {"compare": COMPARES}

    m: float = 0.05
    compare: str = "command"
    min_inter_event: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "m", check_positive("trigger.m", self.m))
        self.check_choices()
        object.__setattr__(
            self, "min_inter_event", check_nonnegative("trigger.min_inter_event", self.min_inter_event)
        )


@njit(cache=True)
def fixed_check(p, ts, s) -> int:
    """Fixed threshold; ``ts = [last event time]``."""
    if s.first:
        ts[0] = s.t
        return INITIAL
    e, _ = command_error(p.compare, s)  # e = u - w
    if abs(e) >= p.m and guard_open(s.t, ts[0], p.min_inter_event):  # |e| >= m, guard
        ts[0] = s.t
        return INTERNAL
    return NONE


TRIGGERS.register(FixedThreshold, check=fixed_check)
