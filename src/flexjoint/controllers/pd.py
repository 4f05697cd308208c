"""PD with gravity compensation: the simplest controller an engineer would try.

With nominal parameters ``(M, g, L, K)`` and ``G(q) = M g L sin q``:

* ``error_on = "motor"`` (default; Tomei's PD for elastic joints): the
  rotor tracks ``q_md = y_d + G(y_d)/K`` with
  ``u = G(y_d) + kp (q_md - q_m) + kd (q_md' - q_m')``;
* ``error_on = "link"``: ``u = G(q) + kp (y_d - q) + kd (y_d' - q')``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

from numba import njit

from ..errors import ConfigError, check_nonnegative
from ..plant import PlantParams
from ..records import make_record
from ..registry import CONTROLLERS
from .base import ControllerBase

__all__ = ["PDGravity", "pd_eval"]

ERROR_ON = ("motor", "link")
ERROR_ON_MOTOR = ERROR_ON.index("motor")


@dataclass(frozen=True)
class PDGravity(ControllerBase):
    """PD feedback plus static gravity compensation.

    Parameters
    ----------
    kp : float
        Proportional gain, N m/rad (>= 0).
    kd : float
        Derivative gain, N m s/rad (>= 0).
    error_on : {"motor", "link"}
        Which angle the PD acts on (see the module docstring).
    nominal : PlantParams or None
        Model for the gravity term; ``None`` uses the true plant.
    """

    NAME: ClassVar[str] = "pd_gravity"
    DIAG_NAMES: ClassVar[tuple[str, ...]] = ("gravity_torque",)
    CHOICES: ClassVar[dict[str, tuple[str, ...]]] = {"error_on": ERROR_ON}

    kp: float = 5.0
    kd: float = 0.5
    error_on: str = "motor"
    nominal: PlantParams | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "kp", check_nonnegative("controller.kp", self.kp))
        object.__setattr__(self, "kd", check_nonnegative("controller.kd", self.kd))
        self.check_choices()
        if self.nominal is not None and not isinstance(self.nominal, PlantParams):
            raise ConfigError("controller.nominal", "must be a plant parameter table")

    def record(self, plant: PlantParams | None = None) -> Any:
        """``kp``, ``kd``, ``error_on`` and ``nominal``, the record of the model (the true plant if none)."""
        return make_record(self, nominal=(self.nominal or plant or PlantParams()).record())


@njit(cache=True, _nrt=False)
def pd_eval(p, t, x, yd, xc, mem, at_sample, dxc, diag) -> float:
    """PD plus gravity compensation (module docstring)."""
    kp, kd, n = p.kp, p.kd, p.nominal
    mgl = n.M * n.g * n.L
    K = n.K
    if p.error_on == ERROR_ON_MOTOR:
        g_d = mgl * math.sin(yd[0])
        qmd = yd[0] + g_d / K
        qmd1 = yd[1] + mgl * math.cos(yd[0]) * yd[1] / K
        diag[0] = g_d
        return g_d + kp * (qmd - x[2]) + kd * (qmd1 - x[3])
    g_q = mgl * math.sin(x[0])
    diag[0] = g_q
    return g_q + kp * (yd[0] - x[0]) + kd * (yd[1] - x[1])


CONTROLLERS.register(PDGravity, eval=pd_eval)
