"""The tables of a composite component: one single-joint (single-actuator) component per joint.

Three composites hold an array of kinded tables, one per joint or actuator:
the decentralised controller (``[[controller.joints]]``,
:class:`~flexjoint.controllers.decentralised.Decentralised`), the per-joint
reference (``[[reference.joints]]``, :class:`~flexjoint.reference.PerJoint`)
and the per-actuator trigger (``[[trigger.actuators]]``,
:class:`~flexjoint.triggers.actuators.PerActuator`). They share the rules
written here: at least one table, every table checked by the composite, and
one table stands for every joint of the plant (:func:`broadcast_tables`). The
tables' kinds may differ (joint 1 ETABTC, joint 2 PD + gravity; actuator 1
rule (54), actuator 2 periodic): their records then form a heterogeneous tuple,
and the compiled loops over joints use ``literal_unroll``, which compiles the
loop's body once per kind.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from .errors import ConfigError

__all__ = ["member_tables", "broadcast_tables"]


def member_tables(value: Any, key: str, table: str,
                  check: Callable[[int, Any], None]) -> tuple[Any, ...]:
    """The composite's tables as a tuple, checked; ``ConfigError`` naming ``key`` otherwise.

    Parameters
    ----------
    value : component or sequence of components
        The tables as given (one component is one table).
    key : str
        The field's name in the scenario, e.g. ``"controller.joints"``.
    table : str
        What one table is, for the error of an empty array, e.g. ``"single-joint controller"``.
    check : callable ``(i, component) -> None``
        Raises ``ConfigError`` if table ``i`` is not allowed in this composite.
    """
    items = tuple(value) if isinstance(value, list | tuple) else (value,)
    if not items:
        raise ConfigError(key, f"needs at least one {table} table")
    for i, item in enumerate(items):
        check(i, item)
    return items


def broadcast_tables(items: tuple[Any, ...], n: int, key: str, unit: str) -> tuple[Any, ...]:
    """``items`` for ``n`` joints (actuators): as they are if there are ``n``, one repeated ``n`` times.

    Any other count is a ``ConfigError`` naming ``key``. ``unit`` is what one
    table is for (singular, e.g. ``"joint"``). The same tuple is returned when
    nothing changes, so a caller can keep its component.
    """
    if len(items) == n:
        return items
    if len(items) == 1:
        return items * n
    raise ConfigError(key, f"needs 1 or {n} tables, one per {unit} (got {len(items)})")
