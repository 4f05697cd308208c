"""Triggers for several actuators: per-actuator rules and one vector transmission.

Every single-actuator rule (``periodic``, ``mixed`` (54), ``fixed``, ...) runs
per actuator on actuator ``i``'s :class:`~flexjoint.triggers.base.TriggerInput`
(:func:`~flexjoint.triggers.base.actuator_input`: ``z1 = q_i - y_d,i``, its
``u_hat_i``, held ``u_c,i``, and the saturated values with its own
``saturation.u_max``), with its own state (a block of the trigger state,
actuator by actuator, each block as long as the largest rule's ``N_STATE``).

``kind = "per-actuator"`` with ``[[trigger.actuators]]`` (one single-actuator
rule table per actuator, kinds may differ; one table is used for every
actuator): each actuator decides alone. It takes its ``u_hat_i`` when its
own rule fires; its cause is its rule's; ``updates`` counts every actuator
update (one transmission each; ``updates_j<i>`` per actuator).

``kind = "vector"`` with ``[trigger.rule]`` (one single-actuator rule table):
the rule is evaluated for every actuator, each on its own input and state,
and when it fires for at least one of them, **all** actuators take their
``u_hat`` in one transmission. Precisely, at a sample where some actuator's
rule fires:

* an actuator whose rule fired keeps that rule's cause and the state update
  the rule made;
* every other actuator's rule state is reset as at a first sample (its check
  is called once more with ``first = True`` on the same input, so its "last
  event" is now, its integrals are zero and a send-on-delta reference is the
  value just sent), and its cause is the cause of the first actuator (lowest
  index) whose rule fired.

So every actuator has the same update instants; ``updates`` counts the
transmissions (once each, however many actuators fired) and
``updates_j<i>`` equals ``updates`` for every ``i``. With identical joints the
vector trigger gives the run of one joint.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, ClassVar

from numba import literal_unroll, njit

from ..composite import broadcast_tables, member_tables
from ..errors import ConfigError
from ..records import make_record
from ..registry import TRIGGERS, trig_check
from .bank import engine_record
from .base import TriggerBase, actuator_input
from .periodic import Periodic

__all__ = ["PerActuator", "VectorTrigger"]


def _check_rule(rule: Any, key: str) -> None:
    cls = type(rule)
    if cls not in TRIGGERS.values() or not TRIGGERS.has(cls, "check") or getattr(cls, "ACTUATORS", 1) != 1:
        raise ConfigError(key, f"{getattr(rule, 'NAME', cls.__name__)!r} is not a single-actuator rule")


@dataclass(frozen=True)
class PerActuator(TriggerBase):
    """Each actuator its own rule, state, decision and update count (module docstring).

    Parameters
    ----------
    actuators : tuple of trigger components
        Actuator ``i``'s single-actuator rule (kinds may differ); one is used
        for every actuator (:meth:`broadcast`).
    """

    NAME: ClassVar[str] = "per-actuator"
    SUB_KINDS: ClassVar[dict[str, Any]] = {"actuators": TRIGGERS}
    SHARED_TRANSMISSION: ClassVar[bool] = False
    ACTUATORS: ClassVar[int | None] = None

    actuators: tuple[Any, ...] = field(default_factory=lambda: (Periodic(),))

    def __post_init__(self) -> None:
        acts = member_tables(self.actuators, "trigger.actuators", "single-actuator rule",
                             lambda i, r: _check_rule(r, f"trigger.actuators[{i}].kind"))
        object.__setattr__(self, "actuators", acts)

    @property
    def n_actuators(self) -> int:
        """Actuators (one rule each)."""
        return len(self.actuators)

    @property
    def state_size(self) -> int:
        return len(self.actuators) * max(max(r.state_size for r in self.actuators), 1)

    def broadcast(self, n: int) -> PerActuator:
        """This trigger for ``n`` actuators (one table is used for all)."""
        acts = broadcast_tables(self.actuators, n, "trigger.actuators", "actuator")
        return self if acts is self.actuators else replace(self, actuators=acts)

    def check_choices(self) -> None:
        for r in self.actuators:
            r.check_choices()

    def record(self) -> Any:
        """The compiled record: the rules' engine records (a tuple, one per actuator).

        Each is :func:`~flexjoint.triggers.bank.engine_record` of the actuator's rule: the
        built-in rules all give the bank's one record type, so the tuple has one type
        whatever their kinds; a user-registered rule brings its own type.

        ``ns`` is the size of one actuator's block of the trigger state, the
        largest of the rules' state sizes.
        """
        return make_record(self, actuators=tuple(engine_record(r) for r in self.actuators),
                           ns=max(max(int(r.state_size) for r in self.actuators), 1))


@njit(cache=True)
def per_actuator_check(p, ts, first, k, t, T_s, xm, yd, u_hat, hold, sat, cause) -> None:
    """Actuator ``i``'s rule on its own input and state block ``ts[i ns:(i + 1) ns]``."""
    ns = p.ns
    i = 0
    for r in literal_unroll(p.actuators):  # a user rule's record type may differ from the bank's
        s = actuator_input(first, k, t, T_s, xm, yd, u_hat, hold, sat, i)
        cause[i] = trig_check(r, ts[i * ns:(i + 1) * ns], s)
        i += 1


@dataclass(frozen=True)
class VectorTrigger(TriggerBase):
    """One rule per actuator, one transmission for all (module docstring).

    Parameters
    ----------
    rule : trigger component
        The single-actuator rule evaluated for every actuator.
    """

    NAME: ClassVar[str] = "vector"
    SUB_KINDS: ClassVar[dict[str, Any]] = {"rule": TRIGGERS}
    SHARED_TRANSMISSION: ClassVar[bool] = True
    ACTUATORS: ClassVar[int | None] = None

    rule: Any = field(default_factory=Periodic)
    n_actuators: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        rule = self.rule
        if isinstance(rule, list | tuple):
            if len(rule) != 1:
                raise ConfigError("trigger.rule", "needs one table ([trigger.rule]), not an array")
            rule = rule[0]
        _check_rule(rule, "trigger.rule.kind")
        object.__setattr__(self, "rule", rule)

    @property
    def state_size(self) -> int:
        return max(self.n_actuators, 1) * max(self.rule.state_size, 1)

    def broadcast(self, n: int) -> VectorTrigger:
        """This trigger for ``n`` actuators."""
        if self.n_actuators == n:
            return self
        out = VectorTrigger(rule=self.rule)
        object.__setattr__(out, "n_actuators", n)
        return out

    def check_choices(self) -> None:
        self.rule.check_choices()

    def record(self) -> Any:
        """The compiled record: the rule's engine record and its state size.

        The rule's record is :func:`~flexjoint.triggers.bank.engine_record` of it (the bank's
        for a built-in rule).
        """
        return make_record(self, rule=engine_record(self.rule), ns=max(int(self.rule.state_size), 1))


@njit(cache=True)
def vector_check(p, ts, first, k, t, T_s, xm, yd, u_hat, hold, sat, cause) -> None:
    """Every actuator's rule; if one fires, all actuators are updated (module docstring)."""
    ns = p.ns
    n = cause.shape[0]
    lead = 0
    for i in range(n):
        s = actuator_input(first, k, t, T_s, xm, yd, u_hat, hold, sat, i)
        cause[i] = trig_check(p.rule, ts[i * ns:(i + 1) * ns], s)
        if lead == 0 and cause[i] != 0:
            lead = cause[i]
    if lead == 0:
        return
    for i in range(n):
        if cause[i] == 0:  # carried by the transmission: its rule restarts as at a first sample
            s = actuator_input(True, k, t, T_s, xm, yd, u_hat, hold, sat, i)
            trig_check(p.rule, ts[i * ns:(i + 1) * ns], s)
            cause[i] = lead


TRIGGERS.register(PerActuator, check_vec=per_actuator_check)
TRIGGERS.register(VectorTrigger, check_vec=vector_check)
