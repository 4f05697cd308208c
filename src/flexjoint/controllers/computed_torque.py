"""Model-based tracking for robots with elastic joints: computed torque on the links, flat rotor feedforward.

The baseline in the role the paper's [30] plays for one link: a law that
knows the (nominal) model. It is a two-level cascade on the reduced model
``M(q) q'' + C(q, q') q' + g(q) + F(q') = K (theta - q)``,
``J theta'' + B theta' + K (theta - q) = u``:

1. *Reference side* (q is a flat output; :func:`flexjoint.robots.elastic.flat_inverse_dynamics`):
   from ``q_d, .., q_d''''`` the rotor trajectory ``theta_r, theta_r', theta_r''``
   that keeps the links exactly on ``q_d``.
2. *Link loop* (computed torque, Spong, Hutchinson and Vidyasagar, *Robot
   Modeling and Control*, Wiley 2006, Sec. 8.3, on the measured link state)::

       a       = q_d'' + Kd_l (q_d' - q') + Kp_l (q_d - q)                       (CT.1)
       tau_d   = M(q) a + C(q, q') q' + g(q) + F(q')                             (CT.2)
       theta_d = q + K^-1 tau_d             (rotor angle whose spring gives tau_d) (CT.3)

3. *Rotor loop* (the spring torque is asked for as ``K (theta_d - q)``, the
   rotor's inertia and damping are fed forward along ``theta_r``)::

       u = tau_d + J theta_r'' + B theta_r' + Kp_m (theta_d - theta) + Kd_m (theta_r' - theta')   (CT.4)

Substituting (CT.4) into the rotor equation gives, with ``e = theta - theta_d``,
``J (theta'' - theta_r'') + (B + Kd_m)(theta' - theta_r') + (K + Kp_m) e = 0``,
and the link equation becomes ``q'' = a + M^-1 K e``: when the rotor loop
is fast against the link loop (stiff joints; singular-perturbation argument,
Spong 1987) ``e -> 0`` and the link error obeys ``e_q'' + Kd_l e_q' + Kp_l e_q = 0``.
On the reference (``q = q_d``, ``theta = theta_r``) every feedback term is
zero and ``u`` is the exact inverse-dynamics torque, so with the exact model,
a start on the reference and no noise the law tracks to the error of the
sample-and-hold alone (tested).

``kind = "computed-torque-flat"``. Gains are one number or one per joint.
Nominal-model mismatch: ``nominal_K``, ``nominal_J``, ``nominal_mass``
(:mod:`flexjoint.controllers.robot_model`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numba import njit

from ..records import make_record
from ..registry import CONTROLLERS
from ..robots.elastic import _friction, flat_inverse_dynamics, rigid_terms
from .base import ControllerBase
from .robot_model import Gain, check_gain, check_scales, gains_per_joint, nominal_robot

__all__ = ["ComputedTorqueFlat", "computed_torque_eval"]


@dataclass(frozen=True)
class ComputedTorqueFlat(ControllerBase):
    """Computed torque on the links plus flat rotor feedforward (module docstring).

    Parameters
    ----------
    kp_link : float or tuple of float
        ``Kp_l`` of (CT.1), 1/s^2 (>= 0). Default 100.
    kd_link : float or tuple of float
        ``Kd_l`` of (CT.1), 1/s (>= 0). Default 20.
    kp_rotor : float or tuple of float
        ``Kp_m`` of (CT.4), N m/rad (>= 0). Default 100.
    kd_rotor : float or tuple of float
        ``Kd_m`` of (CT.4), N m s/rad (>= 0). Default 2.
    nominal_K, nominal_J, nominal_mass : float
        Factors (> 0) on the true plant's ``K``, ``J`` and link masses for the
        controller's model. Default 1 (exact model).

    Diagnostics: ``u_ff_norm`` = ``||u_r||_2``, the inverse-dynamics torque of
    the reference (N m); ``rotor_error_norm`` = ``||theta_d - theta||_2`` (rad).
    """

    NAME: ClassVar[str] = "computed-torque-flat"
    DIAG_NAMES: ClassVar[tuple[str, ...]] = ("u_ff_norm", "rotor_error_norm")

    kp_link: Gain = 100.0
    kd_link: Gain = 20.0
    kp_rotor: Gain = 100.0
    kd_rotor: Gain = 2.0
    nominal_K: float = 1.0
    nominal_J: float = 1.0
    nominal_mass: float = 1.0

    def __post_init__(self) -> None:
        for name in ("kp_link", "kd_link", "kp_rotor", "kd_rotor"):
            object.__setattr__(self, name, check_gain(f"controller.{name}", getattr(self, name)))
        check_scales(self)

    def record(self, plant: Any = None) -> Any:
        """Gains per joint, the nominal model's record and scratch (``plant``: the true robot plant)."""
        nom = nominal_robot(self, plant)
        n = nom.n_joints
        gains = {name: gains_per_joint(f"controller.{name}", getattr(self, name), n)
                 for name in ("kp_link", "kd_link", "kp_rotor", "kd_rotor")}
        return make_record(
            self, **gains, nominal=nom.record(),
            w_d=np.zeros((5, n)), w_xr=np.zeros(4 * n), w_ur=np.zeros(n),
            w_q=np.zeros(n), w_v=np.zeros(n), w_a=np.zeros(n),
            w_M=np.zeros((n, n)), w_bias=np.zeros(n),
        )


@njit(cache=True)
def computed_torque_eval(p, t, x, yd, xc, mem, at_sample, dxc, diag, u_hat) -> None:
    """(CT.1)-(CT.4) into ``u_hat`` (n,), N m; ``yd`` is (n, N_DERIV), ``x`` the measured state."""
    nom = p.nominal
    jt = nom.joints
    n = p.kp_link.shape[0]
    # reference side: theta_r, theta_r' and the inverse-dynamics torque u_r of q_d
    for k in range(5):
        for i in range(n):
            p.w_d[k, i] = yd[i, k]
    flat_inverse_dynamics(nom, p.w_d, p.w_xr, p.w_ur)
    for i in range(n):
        q, v = x[i], x[n + i]
        p.w_q[i] = q
        p.w_v[i] = v
        p.w_a[i] = yd[i, 2] + p.kd_link[i] * (yd[i, 1] - v) + p.kp_link[i] * (yd[i, 0] - q)  # (CT.1)
    rigid_terms(nom, p.w_q, p.w_v, p.w_M, p.w_bias)
    s_ff = 0.0
    s_e = 0.0
    for i in range(n):
        tau_d = p.w_bias[i] + _friction(jt, i, p.w_v[i])  # (CT.2)
        for j in range(n):
            tau_d += p.w_M[i, j] * p.w_a[j]
        k, B = jt.stiffness[i], jt.rotor_damping[i]
        theta_d = p.w_q[i] + tau_d / k  # (CT.3)
        th_r, th_r1 = p.w_xr[2 * n + i], p.w_xr[3 * n + i]
        # J theta_r'' from the rotor equation along the reference: u_r = J th_r'' + B th_r' + K (th_r - q_d)
        j_th_r2 = p.w_ur[i] - B * th_r1 - k * (th_r - yd[i, 0])
        e = theta_d - x[2 * n + i]
        # j_th_r2 + B th_r1 is u_r - K (th_r - q_d) in exact arithmetic (the rotor damping cancels);
        # it is kept as (CT.4) writes it, J theta_r'' + B theta_r': in floating point
        # (u_r - B th_r1 - ...) + B th_r1 need not equal u_r - ... (rounding), so the shorter
        # form could change the last bits of the golden results (tests/test_golden.py)
        u_hat[i] = (tau_d + j_th_r2 + B * th_r1 + p.kp_rotor[i] * e
                    + p.kd_rotor[i] * (th_r1 - x[3 * n + i]))  # (CT.4)
        s_ff += p.w_ur[i] * p.w_ur[i]
        s_e += e * e
    diag[0] = math.sqrt(s_ff)
    diag[1] = math.sqrt(s_e)


CONTROLLERS.register(ComputedTorqueFlat, eval_vec=computed_torque_eval)
