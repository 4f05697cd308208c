"""Open-loop inverse dynamics (flatness) feedforward.

The plant is flat in ``q``: with a nominal model, the torque that keeps the
link on ``y_d`` follows from ``y_d`` and its first four derivatives
(:func:`flexjoint.plant.inverse_dynamics`). With the exact model and the
matching initial state (``sim.x0_mode = "reference"``) the link follows
``y_d`` up to the integration and zero-order-hold errors: the plant's
verification scenario ``feedforward-v1``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from numba import njit

from ..errors import ConfigError
from ..plant import PlantParams, inverse_dynamics
from ..records import make_record
from ..registry import CONTROLLERS
from .base import ControllerBase

__all__ = ["Feedforward", "feedforward_eval"]


@dataclass(frozen=True)
class Feedforward(ControllerBase):
    """``u_hat(t) = u_ff(y_d(t), ..., y_d''''(t))`` from a nominal plant model.

    Parameters
    ----------
    nominal : PlantParams or None
        Model used for the inverse dynamics; ``None`` uses the true plant.
    """

    NAME: ClassVar[str] = "feedforward"
    DIAG_NAMES: ClassVar[tuple[str, ...]] = ("q_m_ref",)

    nominal: PlantParams | None = None

    def __post_init__(self) -> None:
        if self.nominal is not None and not isinstance(self.nominal, PlantParams):
            raise ConfigError("controller.nominal", "must be a plant parameter table")

    def record(self, plant: PlantParams | None = None) -> Any:
        """``nominal``: the record of the nominal plant (the true plant if none is given)."""
        return make_record(self, nominal=(self.nominal or plant or PlantParams()).record())


@njit(cache=True)
def feedforward_eval(p, t, x, yd, xc, mem, at_sample, dxc, diag) -> float:
    """Inverse-dynamics torque at the reference (see :func:`inverse_dynamics`)."""
    u, q, q1, qm, qm1 = inverse_dynamics(p.nominal, yd)
    diag[0] = qm
    return u


CONTROLLERS.register(Feedforward, eval=feedforward_eval)
