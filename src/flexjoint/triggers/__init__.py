"""Trigger rules: when the actuator receives a new command (one rule per module).

Each module registers its rule in :data:`flexjoint.registry.TRIGGERS`;
``TRIGGERS`` maps a ``trigger.kind`` name to its class.
"""

from ..registry import TRIGGERS
from .actuators import PerActuator, VectorTrigger
from .bank import BANK_RULES, RuleBank, engine_record
from .base import CAUSES, TriggerBase
from .fixed import FixedThreshold
from .mixed import MixedTrigger
from .periodic import Periodic
from .relative import RelativeThreshold
from .send_on_delta import SendOnDelta
from .switching import SwitchingThreshold

__all__ = [
    "CAUSES", "TRIGGERS", "TriggerBase", "Periodic", "MixedTrigger",
    "FixedThreshold", "RelativeThreshold", "SwitchingThreshold", "SendOnDelta", "PerActuator",
    "VectorTrigger", "BANK_RULES", "RuleBank", "engine_record",
]
