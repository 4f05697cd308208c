"""Relative-threshold rule: update when ``|e| >= delta |u_c| + m1``.

Xing, Wen, Liu, Su, Cai, IEEE TAC 62(4), 2017, relative threshold strategy::

    u(t) = w(t_k),  t in [t_k, t_{k+1}),
    t_{k+1} = inf{ t > t_k : |e(t)| >= delta |u(t)| + m1 },   0 < delta < 1, m1 > 0,

with ``e = w - u``; ``w`` is the control law's output ``u_hat`` and ``u`` the
held command ``u_c``. A large command tolerates a large error: fewer updates
where the command is large, finer ones near zero.

Xing et al. pair this rule with a modified control law,
``w = -(1 + delta) (alpha tanh(z_n alpha / eps) + m1_bar tanh(z_n m1_bar / eps))``
with ``m1_bar > m1 / (1 - delta)``, where ``alpha`` is the designed last
control and ``z_n`` the last error coordinate. That modification changes the
*command*, which a rule in this package cannot do (a rule only decides when
the held command is replaced), so it is an option of the controllers whose
structure has the pair ``(alpha, z_n)``: ``xing_tanh`` of
:class:`flexjoint.controllers.etabtc.ETABTC` (``alpha`` = (52), ``z_n = z4``; the
argument carries over since the input gain ``psi_2`` has a known sign),
:class:`flexjoint.controllers.linear_dsc.LinearDSC` and
:class:`flexjoint.controllers.model_dsc.ModelDSC`, computed by
:func:`flexjoint.controllers.xing.xing_tanh_law`.

Options ``compare`` and ``min_inter_event`` as in :mod:`.fixed`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from numba import njit

from ..errors import ConfigError, check_nonnegative, check_positive
from ..registry import TRIGGERS
from .base import COMPARES, INITIAL, INTERNAL, NONE, TriggerBase, command_error, guard_open

__all__ = ["RelativeThreshold", "relative_check", "check_delta"]


def check_delta(value: object) -> float:
    """``trigger.delta`` in ``[0, 1)``."""
    v = check_nonnegative("trigger.delta", value)
    if not v < 1.0:
        raise ConfigError("trigger.delta", f"must be in [0, 1) (got {value!r})")
    return v


@dataclass(frozen=True)
class RelativeThreshold(TriggerBase):
    """``|e| >= delta |u_c| + m1`` (Xing et al. 2017, relative threshold).

    Parameters
    ----------
    delta : float
        Relative part, dimensionless, in ``[0, 1)``. Default 0.1.
    m1 : float
        Absolute part, N m (> 0). Default 0.02.
    compare : {"command", "applied"}
        ``"command"``: ``e = u_c - u_hat`` and ``|u_c|``; ``"applied"``: the
        same after the actuator's saturation.
    min_inter_event : float
        Minimum time between events, s (>= 0). Default 0.
    """

    NAME: ClassVar[str] = "relative"
    THRESHOLD: ClassVar[str] = "m1"
    CHOICES: ClassVar[dict[str, tuple[str, ...]]] = {"compare": COMPARES}

    delta: float = 0.1
    m1: float = 0.02
    compare: str = "command"
    min_inter_event: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "delta", check_delta(self.delta))
        object.__setattr__(self, "m1", check_positive("trigger.m1", self.m1))
        self.check_choices()
        object.__setattr__(
            self, "min_inter_event", check_nonnegative("trigger.min_inter_event", self.min_inter_event)
        )


@njit(cache=True)
def relative_check(p, ts, s) -> int:
    """Relative threshold; ``ts = [last event time]``."""
    if s.first:
        ts[0] = s.t
        return INITIAL
    e, held = command_error(p.compare, s)
    if abs(e) >= p.delta * abs(held) + p.m1 and guard_open(s.t, ts[0], p.min_inter_event):
        ts[0] = s.t
        return INTERNAL
    return NONE


TRIGGERS.register(RelativeThreshold, check=relative_check)
