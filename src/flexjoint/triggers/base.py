"""What every trigger rule provides, and the update causes.

A trigger rule decides, at each controller sample, whether the actuator
receives the control law's new output. The rule is a frozen parameter object;
its compiled record (:meth:`TriggerBase.record`, the dataclass's fields by
name, :mod:`flexjoint.records`) goes to the compiled check; its evolving
state (an integral, the last event time, ...) is an explicit array ``ts`` of
``N_STATE`` entries owned by the caller. The compiled check has the signature::

    check(p, ts, s) -> cause

``s`` is a :class:`TriggerInput`: ``s.u_c`` the held command, ``s.u_hat`` the
control law's output at this sample, ``s.sat_*`` the same after the
actuator's saturation, ``s.z1`` the tracking error, ``s.T_s`` the sample
period, ``s.t``, ``s.k`` the sample time and index, ``s.first`` whether it is
the first sample. It returns a cause code (0 = no update) and updates ``ts``;
at the first sample it resets its state and returns :data:`INITIAL`. A new
input for the rules is one new field of :class:`TriggerInput`.

A rule is registered once, at the end of its module:
``TRIGGERS.register(MyRule, check=my_check)`` (:mod:`flexjoint.registry`).

Several actuators. The engine calls :func:`trig_check_vec`, which fills one
cause per actuator. A kind for several actuators (``triggers/actuators.py``)
registers ``check_vec(p, ts, first, k, t, T_s, xm, yd, u_hat, hold, sat, cause)``
instead of ``check``; a single-actuator rule's ``check`` is called on actuator
0 with the same :class:`TriggerInput` as always. :func:`actuator_input` builds
actuator ``i``'s input: ``z1 = xm[i] - yd[i, 0]`` (joint ``i``'s link error), its
``u_hat[i]``, held ``hold[i]`` and the saturated values with its own limit.
"""

from __future__ import annotations

from typing import Any, ClassVar, NamedTuple

import numpy as np
from numba import njit
from numba.extending import overload

from .._numba_cache import compiled_only
from ..errors import check_choice
from ..records import make_record
from ..registry import TRIGGERS
from ..saturation import saturate_of

__all__ = [
    "TriggerBase", "TriggerInput", "CAUSES", "NONE", "INITIAL", "PERIODIC", "INTERNAL", "EXTERNAL",
    "BOTH", "COMPARES", "COMPARE_APPLIED", "GUARD_TOL", "command_error", "guard_open",
    "actuator_input", "trig_check_vec",
]

NONE, INITIAL, PERIODIC, INTERNAL, EXTERNAL, BOTH = range(6)
#: Names of the cause codes, indexed by code.
CAUSES = ("none", "initial", "periodic", "internal", "external", "both")
#: The ``compare`` option shared by the threshold rules (docs/paper-notes.md, section 4.4).
COMPARES = ("command", "applied")
COMPARE_APPLIED = COMPARES.index("applied")
#: Tolerance of the ``min_inter_event`` guard, s (sample times are sums of rounded steps).
GUARD_TOL = 1e-12


class TriggerInput(NamedTuple):
    """What a rule sees at one controller sample (built in compiled code)."""

    first: bool  # the first sample of the run
    k: int  # sample index
    t: float  # sample time, s
    u_hat: float  # control law output, N m
    u_c: float  # held command, N m
    sat_u_hat: float  # sat(u_hat), N m
    sat_u_c: float  # sat(u_c), N m
    z1: float  # tracking error q - y_d, rad
    T_s: float  # sample period, s


class TriggerBase:
    """Mixin for trigger dataclasses (see the module docstring)."""

    KIND: ClassVar[int]
    NAME: ClassVar[str]
    #: Allowed values of each ``str`` field (validation and record encoding).
    CHOICES: ClassVar[dict[str, tuple[str, ...]]] = {}
    #: Entries of the rule's state array ``ts``.
    N_STATE: ClassVar[int] = 1

    #: Whether one decision covers every actuator (a one-actuator rule: trivially; the
    #: ``vector`` kind: one transmission updates all): ``updates`` counts samples then.
    SHARED_TRANSMISSION: ClassVar[bool] = True
    #: Actuators the rule can drive (``None``: any number; a one-actuator rule: 1).
    ACTUATORS: ClassVar[int | None] = 1

    @property
    def state_size(self) -> int:
        """Entries of the state array ``ts`` this rule needs (``N_STATE``; a composite: its own size)."""
        return self.N_STATE

    def check_choices(self) -> None:
        """Validate every ``str`` field against :attr:`CHOICES`."""
        for name, allowed in self.CHOICES.items():
            check_choice(f"trigger.{name}", getattr(self, name), allowed)

    def record(self) -> Any:
        """The compiled parameter record (the dataclass's fields by name)."""
        return make_record(self)


@njit(cache=True)
def command_error(compare, s):
    """``(e, held)``: ``e = u_c - u_hat`` and ``u_c``, both after saturation if ``compare`` is applied."""
    if compare == COMPARE_APPLIED:
        return s.sat_u_c - s.sat_u_hat, s.sat_u_c
    return s.u_c - s.u_hat, s.u_c


@njit(cache=True)
def guard_open(t, t_last, min_inter_event) -> bool:
    """The ``min_inter_event`` guard: at least that long (s) since the last event at ``t_last``."""
    return (t - t_last) >= min_inter_event - GUARD_TOL


@njit(cache=True, _nrt=False)
def actuator_input(first, k, t, T_s, xm, yd, u_hat, hold, sat, i):
    """The :class:`TriggerInput` of actuator ``i`` (joint ``i``'s error, command and limit)."""
    uh = u_hat[i]
    uc = hold[i]
    return TriggerInput(first, k, t, uh, uc, saturate_of(sat, i, uh), saturate_of(sat, i, uc),
                        xm[i] - yd[i, 0], T_s)


def trig_check_vec(p, ts, first, k, t, T_s, xm, yd, u_hat, hold, sat, cause):  # pragma: no cover
    """Update causes of all actuators into ``cause`` (module docstring; compiled-only)."""
    raise NotImplementedError("compiled-only")


@overload(trig_check_vec, inline="always")
def _trig_check_vec(p, ts, first, k, t, T_s, xm, yd, u_hat, hold, sat, cause):
    vec = TRIGGERS.impl(p, "check_vec")
    if vec is not None:
        def impl_vec(p, ts, first, k, t, T_s, xm, yd, u_hat, hold, sat, cause):
            vec(p, ts, first, k, t, T_s, xm, yd, u_hat, hold, sat, cause)

        return impl_vec
    fn = TRIGGERS.impl(p, "check")
    inp = compiled_only(actuator_input)  # called from compiled code only: no Python wrappers

    def impl(p, ts, first, k, t, T_s, xm, yd, u_hat, hold, sat, cause):
        # actuator np.intp(0): a runtime 0, not the literal (numba would compile the limit and
        # saturation helpers a second time, for the literal index)
        cause[0] = fn(p, ts, inp(first, k, t, T_s, xm, yd, u_hat, hold, sat, np.intp(0)))

    return impl
