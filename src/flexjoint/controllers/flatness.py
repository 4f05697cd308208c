"""Flatness-based tracking: inverse-dynamics feedforward plus state feedback.

The plant is flat in ``q``. With a nominal model, the reference
``y_d, ..., y_d''''`` gives the torque and the state that keep the link on
``y_d`` (:func:`flexjoint.plant.inverse_dynamics`)::

    (u_ff, x_ref) = inverse_dynamics(nominal, y_d .. y_d''''),
    u = u_ff + K_x (x_ref - x),         x = [q, q', q_m, q_m'].

``K_x`` (N m per rad, N m s per rad) is designed when the controller is
built: by default LQR on the nominal model linearised at the origin
(:meth:`flexjoint.plant.PlantParams.linearize`), ``A' P + P A - P B R^-1 B' P
+ Q = 0``, ``K_x = R^-1 B' P`` (:func:`scipy.linalg.solve_continuous_are`),
with ``Q = diag(q_weights)``, ``R = r_weight``. With ``design_period > 0``
the design is the discrete LQR of the zero-order-hold model at that period
(:func:`scipy.linalg.solve_discrete_are`), which accounts for the hold
explicitly. ``gains`` (4 values) sets ``K_x`` directly instead.

Defaults ``q_weights = (400, 1, 0, 0)``, ``r_weight = 1``: a link-angle
weight of 400 rad^-2 against 1 (N m)^-2. On the paper plant this gives
``K_x = (6.39, 4.76, 5.08, 0.0084)`` and closed-loop poles
``-3.0 +- 6.2j, -5.8, -597`` 1/s (open loop: ``-0.6 +- 3.9j, -2.2, -597``):
the link loop is damped and made faster, the rotor pole is left alone and
the rotor-speed gain stays small (:meth:`Flatness.gain_vector` returns the
gains). A proportional gain ``G`` on the rotor speed
is ZOH-stable only for ``G < B (1 + a)/(1 - a)``, ``a = exp(-B T_s/J)``
(2.06 N m s/rad at ``T_s = 1 ms`` on the paper plant), so the defaults are
usable up to ``T_s`` of a few ms; use ``design_period = T_s`` beyond.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numba import njit

from ..errors import ConfigError, check_finite, check_nonnegative, check_positive
from ..plant import PlantParams, inverse_dynamics
from ..records import make_record
from ..registry import CONTROLLERS
from .base import ControllerBase

__all__ = ["Flatness", "flatness_eval", "lqr_gains"]


def lqr_gains(
    plant: PlantParams, q_weights: tuple[float, ...], r_weight: float, design_period: float = 0.0
) -> np.ndarray:
    """LQR state-feedback gains ``K_x`` (shape (4,)) for the linearised plant.

    Parameters
    ----------
    plant : PlantParams
        Model linearised at the origin.
    q_weights : 4 floats
        Diagonal of ``Q`` (>= 0).
    r_weight : float
        ``R`` (> 0).
    design_period : float
        0: continuous-time LQR; > 0: discrete LQR of the ZOH model at this period, s.

    Raises
    ------
    ValueError
        When the gains found do not stabilise the model they were designed for
        (a closed-loop eigenvalue with a real part >= 0, or of modulus >= 1 for the
        discrete design): the Riccati solvers can return such gains without an
        error for extreme weights (e.g. ``q_weights[0] = 1e300`` gave ``(0, 0,
        -500, 0)``).
    """
    # heavy import (scipy.linalg, 0.3-0.4 s: the whole of `import flexjoint` otherwise needs no
    # scipy; only the design of an LQR gain does), see flexjoint.cliargs
    from scipy.linalg import expm, solve_continuous_are, solve_discrete_are

    A, Bu = plant.linearize(0.0)
    Q = np.diag(np.asarray(q_weights, dtype=float))
    R = np.array([[float(r_weight)]])
    if design_period <= 0.0:
        P = solve_continuous_are(A, Bu, Q, R)
        k = np.linalg.solve(R, Bu.T @ P).ravel()
        _check_stabilising(np.linalg.eigvals(A - Bu @ k[None, :]).real, 0.0, "real part")
        return k
    # exact ZOH discretisation via the augmented matrix exponential
    n = A.shape[0]
    Maug = np.zeros((n + 1, n + 1))
    Maug[:n, :n] = A
    Maug[:n, n:] = Bu
    E = expm(Maug * design_period)
    Ad, Bd = E[:n, :n], E[:n, n:]
    Qd = Q * design_period
    Rd = R * design_period
    P = solve_discrete_are(Ad, Bd, Qd, Rd)
    k = np.linalg.solve(Rd + Bd.T @ P @ Bd, Bd.T @ P @ Ad).ravel()
    _check_stabilising(np.abs(np.linalg.eigvals(Ad - Bd @ k[None, :])), 1.0, "modulus")
    return k


def _check_stabilising(values: np.ndarray, limit: float, what: str) -> None:
    """Raise ValueError unless every closed-loop eigenvalue's ``what`` is finite and below ``limit``."""
    worst = float(np.max(values)) if np.all(np.isfinite(values)) else math.inf
    if not worst < limit:
        raise ValueError(f"the gains found do not stabilise the linearised plant (largest "
                         f"closed-loop eigenvalue {what} {worst:.3g}, needs < {limit:g})")


@dataclass(frozen=True)
class Flatness(ControllerBase):
    """Inverse-dynamics feedforward plus LQR state feedback (module docstring).

    Parameters
    ----------
    q_weights : 4 floats
        LQR state weights for ``[q, q', q_m, q_m']`` (>= 0). Default (400, 1, 0, 0).
    r_weight : float
        LQR input weight, (N m)^-2 (> 0). Default 1.
    design_period : float
        0 (default): continuous LQR; > 0: discrete LQR at this period, s.
    gains : tuple of float
        Empty (default): LQR; else exactly 4 gains ``K_x`` used as given.
    nominal : PlantParams or None
        Model for the feedforward and the design; ``None`` uses the true plant.
    """

    NAME: ClassVar[str] = "flatness"
    DIAG_NAMES: ClassVar[tuple[str, ...]] = ("u_ff", "q_ref", "q_dot_ref", "q_m_ref", "q_m_dot_ref")

    q_weights: tuple[float, ...] = (400.0, 1.0, 0.0, 0.0)
    r_weight: float = 1.0
    design_period: float = 0.0
    gains: tuple[float, ...] = ()
    nominal: PlantParams | None = None

    def __post_init__(self) -> None:
        qw = tuple(self.q_weights)
        if len(qw) != 4:
            raise ConfigError("controller.q_weights", f"needs 4 values (got {len(qw)})")
        object.__setattr__(
            self, "q_weights",
            tuple(check_nonnegative(f"controller.q_weights[{i}]", v) for i, v in enumerate(qw)),
        )
        object.__setattr__(self, "r_weight", check_positive("controller.r_weight", self.r_weight))
        object.__setattr__(
            self, "design_period", check_nonnegative("controller.design_period", self.design_period)
        )
        g = tuple(self.gains)
        if len(g) not in (0, 4):
            raise ConfigError("controller.gains", f"needs 0 (LQR) or 4 values (got {len(g)})")
        object.__setattr__(
            self, "gains", tuple(check_finite(f"controller.gains[{i}]", v) for i, v in enumerate(g))
        )
        if self.nominal is not None and not isinstance(self.nominal, PlantParams):
            raise ConfigError("controller.nominal", "must be a plant parameter table")

    def gain_vector(self, plant: PlantParams) -> np.ndarray:
        """The feedback gains ``K_x`` this controller uses with ``plant`` as the true plant."""
        if self.gains:
            return np.asarray(self.gains, dtype=float)
        try:
            # extreme values make the Riccati solvers overflow on the way to an error or a
            # non-finite result, both refused below with the field named: no RuntimeWarning
            with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                k = lqr_gains(self.nominal or plant, self.q_weights, self.r_weight,
                              self.design_period)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as err:
            k, why = None, str(err).splitlines()[0]
        else:
            why = "non-finite gains"
        if k is None or not np.all(np.isfinite(k)):
            which = "nominal" if self.nominal else "true"
            raise ConfigError(
                "controller.gains",
                f"the LQR design (q_weights, r_weight, design_period on the {which} plant) failed: "
                f"{why}; use less extreme values or give the 4 gains",
            )
        return k

    def record(self, plant: PlantParams | None = None) -> Any:
        """``gains``: the gains ``K_x`` used (given or designed); ``nominal``: the model's record."""
        plant = plant or PlantParams()
        return make_record(self, gains=self.gain_vector(plant), nominal=(self.nominal or plant).record())


@njit(cache=True)
def flatness_eval(p, t, x, yd, xc, mem, at_sample, dxc, diag) -> float:
    """``u = u_ff + K_x (x_ref - x)`` (module docstring)."""
    u_ff, q, q1, qm, qm1 = inverse_dynamics(p.nominal, yd)
    kx = p.gains
    u = u_ff + kx[0] * (q - x[0]) + kx[1] * (q1 - x[1]) + kx[2] * (qm - x[2]) + kx[3] * (qm1 - x[3])
    diag[0] = u_ff
    diag[1] = q
    diag[2] = q1
    diag[3] = qm
    diag[4] = qm1
    return u


CONTROLLERS.register(Flatness, eval=flatness_eval)
