"""One compiled record for every built-in single-actuator rule: a kernel per controller, not per pair.

numba compiles the engine once per combination of record *types*. With each
rule its own record type, a comparison of the six built-in rules with one
controller would compile six engines (6 to 13 s of CPU each, by machine), and a
second controller six more. The engine is therefore given the rule through
a :class:`RuleBank`: one record with a default instance of **every**
built-in single-actuator rule (``BANK_RULES``), the scenario's own rule in
its place, and ``active``, the index of the rule in use. Its check calls
the active rule's check, chosen at run time (a branch per rule, unrolled at
compile time). Every built-in rule then shares one record type, so the engine
compiled for a controller serves all of them, and so does the step API.

Nothing else changes: the active rule's check receives its own record and
the same state array and input as before, so the numbers are the same bit
for bit, and the other rules are never called. A rule registered by user
code (docs/extending.md) is not in the bank and keeps its own record type
(its own compilation), so registering one never changes the bank's type.

The bank is an implementation detail of the compiled boundary, not a
``trigger.kind``: it is registered unlisted, so the TOML cannot name it.
:func:`engine_record` is what the engine and the step API are given;
:meth:`TriggerBase.record` stays the rule's own record.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from numba import literal_unroll, njit

from ..records import make_record
from ..registry import TRIGGERS, trig_check
from .base import TriggerBase
from .fixed import FixedThreshold
from .mixed import MixedTrigger
from .periodic import Periodic
from .relative import RelativeThreshold
from .send_on_delta import SendOnDelta
from .switching import SwitchingThreshold

__all__ = ["BANK_RULES", "RuleBank", "engine_record", "bank_check"]

#: The built-in single-actuator rules that share one record type, in bank order.
BANK_RULES: tuple[type, ...] = (Periodic, MixedTrigger, FixedThreshold, RelativeThreshold,
                                SwitchingThreshold, SendOnDelta)


@dataclass(frozen=True)
class RuleBank(TriggerBase):
    """Every rule of :data:`BANK_RULES` (defaults, but the one in use), and which one is in use.

    Parameters
    ----------
    active : int
        Index in :data:`BANK_RULES` of the rule the engine calls.
    rules : tuple of trigger components
        One instance of each rule of :data:`BANK_RULES`, in that order.
    """

    NAME: ClassVar[str] = "rule-bank"

    active: int
    rules: tuple[Any, ...]

    @classmethod
    def of(cls, rule: TriggerBase) -> RuleBank:
        """The bank whose active rule is ``rule`` (an instance of a :data:`BANK_RULES` class)."""
        i = BANK_RULES.index(type(rule))
        return cls(active=i, rules=tuple(rule if j == i else k() for j, k in enumerate(BANK_RULES)))

    @property
    def state_size(self) -> int:
        return self.rules[self.active].state_size

    def record(self) -> Any:
        return make_record(self, rules=tuple(r.record() for r in self.rules))


def engine_record(rule: TriggerBase) -> Any:
    """The record the compiled code is given for trigger ``rule``.

    A :class:`RuleBank` record for a built-in single-actuator rule (module
    docstring); any other rule's (a composite's or a user-registered rule's)
    own :meth:`~TriggerBase.record`.
    """
    if type(rule) in BANK_RULES:
        return RuleBank.of(rule).record()
    return rule.record()


@njit(cache=True)
def bank_check(p, ts, s) -> int:
    """The check of the active rule ``p.rules[p.active]`` (its own record, state and input)."""
    cause = 0
    i = 0
    for r in literal_unroll(p.rules):  # one branch per rule, the record types differ
        if i == p.active:
            cause = trig_check(r, ts, s)
        i += 1
    return cause


TRIGGERS.register(RuleBank, listed=False, check=bank_check)
