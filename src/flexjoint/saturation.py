"""Actuator saturation: the block between the command ``u_c`` and the plant input ``u``.

Kept out of the plant dynamics on purpose (as Drake's ``Saturation`` block):
the simulator applies it to the held command and records both ``u_c`` and
``u``. docs/paper-notes.md, section 2.4: (3) and (4) are the same hard saturation; the erf
function (5) is the paper's design device, selectable here as a plant-side
model too.

* ``"hard"``  (3)/(4): ``u = sgn(u_c) u_max`` if ``|u_c| > u_max`` else ``u_c``
* ``"erf"``   (5):     ``u = u_max erf(sqrt(pi) u_c / (2 u_max))``
* ``"none"``:          ``u = u_c``

With several actuators ``u_max`` is one number for all of them or a list of
one limit per actuator (the compiled record always holds an array:
:func:`limit_of` picks actuator ``i``'s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numba import njit

from .errors import ConfigError, check_choice, check_divisor, check_positive
from .records import make_record

__all__ = ["Saturation", "saturate", "saturate_of", "limit_of", "SATURATION_KINDS"]

SATURATION_KINDS = ("none", "hard", "erf")
SAT_NONE, SAT_HARD, SAT_ERF = range(len(SATURATION_KINDS))
_SQRT_PI_2 = math.sqrt(math.pi) / 2.0


@dataclass(frozen=True)
class Saturation:
    """Actuator input model.

    Parameters
    ----------
    kind : {"hard", "erf", "none"}
        Saturation model, see the module docstring. Default ``"hard"`` (3).
    u_max : float or tuple of float
        Torque limit, N m (> 0). Paper: 2.2. With several actuators, one
        number for all or one per actuator (``u_max = [20.0, 10.0]``; the
        length is checked against the plant's joints by the config).
    """

    CHOICES: ClassVar[dict[str, tuple[str, ...]]] = {"kind": SATURATION_KINDS}

    kind: str = "hard"
    u_max: float | tuple[float, ...] = 2.2

    def __post_init__(self) -> None:
        check_choice("saturation.kind", self.kind, self.CHOICES["kind"])
        if isinstance(self.u_max, list | tuple):
            if len(self.u_max) == 0:
                raise ConfigError("saturation.u_max", "needs a number or a non-empty list of numbers")
            lim = tuple(check_positive(f"saturation.u_max[{i}]", v) for i, v in enumerate(self.u_max))
            for i, v in enumerate(lim):
                check_divisor(f"saturation.u_max[{i}]", v, "u_max")
            object.__setattr__(self, "u_max", lim)
            return
        object.__setattr__(self, "u_max", check_positive("saturation.u_max", self.u_max))
        check_divisor("saturation.u_max", self.u_max, "u_max")  # (5) divides by u_max

    @property
    def code(self) -> int:
        """Integer code used by the compiled kernel."""
        return SATURATION_KINDS.index(self.kind)

    @property
    def per_actuator(self) -> bool:
        """Whether ``u_max`` is a list (one limit per actuator)."""
        return isinstance(self.u_max, tuple)

    def limits(self, n: int) -> np.ndarray:
        """The ``n`` actuators' limits, N m (a number is broadcast; a list must have ``n`` entries)."""
        if self.per_actuator:
            if len(self.u_max) != n:
                raise ConfigError("saturation.u_max", f"needs 1 or {n} values, one per actuator "
                                  f"(got {len(self.u_max)})")
            return np.array(self.u_max, dtype=float)
        return np.full(n, float(self.u_max))

    def limit(self, i: int = 0) -> float:
        """Actuator ``i``'s limit, N m."""
        return float(self.u_max[i]) if self.per_actuator else float(self.u_max)

    def record(self) -> Any:
        """The compiled record: ``kind`` as its code, ``u_max`` an array (1 entry, or one per actuator)."""
        lim = self.u_max if self.per_actuator else (self.u_max,)
        return make_record(self, u_max=np.array(lim, dtype=float))

    def __call__(self, u_c: float, i: int = 0) -> float:
        """Applied torque for command ``u_c`` (N m) at actuator ``i``."""
        return float(saturate(self.code, self.limit(i), float(u_c)))


@njit(cache=True)
def saturate(kind: int, u_max: float, u_c: float) -> float:
    """Applied input for command ``u_c`` under saturation model ``kind``."""
    if kind == SAT_HARD:  # (3): hard saturation
        if u_c > u_max:
            return u_max
        if u_c < -u_max:
            return -u_max
        return u_c
    if kind == SAT_ERF:  # (5): u = u_max G(sqrt(pi) u_c / (2 u_max)), G = erf
        return u_max * math.erf(_SQRT_PI_2 * u_c / u_max)
    return u_c


@njit(cache=True, _nrt=False)
def limit_of(sat, i: int) -> float:
    """Actuator ``i``'s limit (N m) in saturation record ``sat`` (one entry: the same for all)."""
    lim = sat.u_max
    return lim[i] if lim.shape[0] > 1 else lim[0]


@njit(cache=True, _nrt=False)
def saturate_of(sat, i: int, u_c: float) -> float:
    """Applied input of actuator ``i`` for command ``u_c`` under saturation record ``sat``."""
    return saturate(sat.kind, limit_of(sat, i), u_c)
