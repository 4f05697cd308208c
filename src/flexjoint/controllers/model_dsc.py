"""Model-based DSC (backstepping with first-order filters) on a nominal plant model.

The comparison scheme of the paper's Section IV, reference [30], needs "the
norm parts of plant": it is a backstepping design that cancels the known
nominal dynamics. This module is that kind of design on the paper's own
coordinates and filters, so that the comparison isolates what model
knowledge buys (not the internals of [30], which the paper does not print).

With the nominal parameters ``(M, L, g, K, J, B, F)``, ``psi_1 = K/(M L^2)``,
``f2(x1, x2) = -(K x1 + F(x2))/(M L^2) - g sin(x1)/L`` and
``f4(x) = -(B x4 + K (x3 - x1))/J`` of (9):

* coordinates (13) ``z1 = x1 - y_d``, (14) ``z_i = x_i - chi_i``;
* DSC filters (15) ``tau chi_i' + chi_i = alpha_{i-1}``, ``i = 2, 3, 4``;
* virtual controls

  - (17) ``alpha_1 = -k1 z1 + y_d'``,
  - ``alpha_2 = (-k2 z2 - z1 + chi_2' - f2(x1, x2)) / psi_1``  (cancels (23)),
  - ``alpha_3 = -k3 z3 + chi_3' - psi_1 z2``                   (cancels (37)),

* control ``u = J (-k4 z4 + chi_4' - f4(x) - z3)``               (cancels (47)).

With the exact model, no saturation and ``theta_i = chi_{i+1} - alpha_i``,
the error system is ``z1' = -k1 z1 + z2 + theta_1``,
``z2' = -k2 z2 - z1 + psi_1 (z3 + theta_2)``,
``z3' = -k3 z3 - psi_1 z2 + z4 + theta_3``, ``z4' = -k4 z4 - z3``: the cross
terms cancel in ``V = sum z_i^2 / 2`` and the errors settle to a
neighbourhood of size ``O(tau)`` set by the filter errors ``theta_i``
(``theta_i' = -theta_i/tau - alpha_i'``).

Gains and sample period. ``u`` contains ``-(J k4 - B) x4`` (the ``B x4`` of
``-J f4`` cancels the rotor damping), a proportional gain
``G = J k4 - B`` on the rotor speed. Under a zero-order hold of period
``T_s`` the rotor speed loop alone is stable only for
``-B < G < B (1 + a)/(1 - a)``, ``a = exp(-B T_s/J)``: with the paper
plant, ``0 < k4 < 2.66e3`` at ``T_s = 1 ms`` and ``k4 < 2.06e4`` at
``T_s = 0.1 ms``. The defaults (``k1..k4 = 5, 20, 60, 200`` 1/s,
``tau = 2 ms``) order the loops from slow to fast, ``G = -0.4 N m s/rad`` is
well inside that interval, and ``1/tau = 500 1/s`` is faster than every
loop; docs/compare.md gives the measured tracking at both
sample periods. They assume ``sim.controller_integration = "joint"``; with
``"sampled"`` (step API, MuJoCo) ``chi_i'`` is a derivative of held
samples and ``tau`` should be at least ``10 T_s`` (measured in
docs/compare.md).

``xing_tanh`` replaces ``u`` by Xing et al.'s modified law
:func:`flexjoint.controllers.xing.xing_tanh_law` with ``alpha = u`` and
``z = z4`` (for the relative and switching trigger rules).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numba import njit

from ..errors import ConfigError, check_divisor, check_positive
from ..plant import PlantParams, friction_of, spring_factor
from ..records import make_record
from ..registry import CONTROLLERS
from .base import ControllerBase
from .etabtc import FILTER_INITS, FINIT_STATE, FINIT_ZERO
from .xing import check_xing, xing_tanh_law

__all__ = ["ModelDSC", "model_dsc_eval", "model_dsc_init"]


@dataclass(frozen=True)
class ModelDSC(ControllerBase):
    """Model-based DSC with nominal-model cancellation (module docstring).

    Parameters
    ----------
    k1, k2, k3, k4 : float
        Error-coordinate gains, 1/s (> 0). Defaults 5, 20, 60, 200.
    tau : float
        DSC filter time constant of (15), s (> 0). Default 0.002.
    filter_init : {"alpha", "state", "zero"}
        ``chi_i(0) = alpha_{i-1}(0)`` (paper), ``x_i(0)``, or 0.
    nominal : PlantParams or None
        Model the controller cancels; ``None`` uses the true plant.
    xing_tanh : bool
        Apply Xing et al.'s modified law to ``u`` (default off).
    xing_delta, xing_m1, xing_eps : float
        Its ``delta`` in [0, 1), ``m1_bar`` (N m, > 0) and ``eps`` (> 0).
    """

    NAME: ClassVar[str] = "model_dsc"
    STATE_NAMES: ClassVar[tuple[str, ...]] = ("chi2", "chi3", "chi4")
    DIAG_NAMES: ClassVar[tuple[str, ...]] = (
        "z2", "z3", "z4", "alpha1", "alpha2", "alpha3", "u_law",
    )
    N_MEM: ClassVar[int] = 1
    CHOICES: ClassVar[dict[str, tuple[str, ...]]] = {"filter_init": FILTER_INITS}

    k1: float = 5.0
    k2: float = 20.0
    k3: float = 60.0
    k4: float = 200.0
    tau: float = 0.002
    filter_init: str = "alpha"
    nominal: PlantParams | None = None
    xing_tanh: bool = False
    xing_delta: float = 0.1
    xing_m1: float = 0.05
    xing_eps: float = 0.01

    def __post_init__(self) -> None:
        for name in ("k1", "k2", "k3", "k4", "tau"):
            object.__setattr__(self, name, check_positive(f"controller.{name}", getattr(self, name)))
        check_divisor("controller.tau", self.tau, "tau")  # (15) filters divide by tau
        self.check_choices()
        if self.nominal is not None and not isinstance(self.nominal, PlantParams):
            raise ConfigError("controller.nominal", "must be a plant parameter table")
        check_xing(self)

    def record(self, plant: PlantParams | None = None) -> Any:
        """The fields by name; ``nominal`` the record of the model (the true plant if none)."""
        return make_record(self, nominal=(self.nominal or plant or PlantParams()).record())


@njit(cache=True)
def model_dsc_eval(p, t, x, yd, xc, mem, at_sample, dxc, diag) -> float:
    """Model-based DSC law (module docstring); writes ``chi'`` into ``dxc``."""
    k1, k2, k3, k4, tau = p.k1, p.k2, p.k3, p.k4, p.tau
    n = p.nominal
    M, L, g, K, J, B = n.M, n.L, n.g, n.K, n.J, n.B
    I_l = M * L * L
    psi1 = K / I_l                                   # psi_1 = K/(M L^2), (9)
    chi2, chi3, chi4 = xc[0], xc[1], xc[2]
    F = friction_of(n.friction, x[1])
    f2 = -(K * x[0] + F) / I_l - g * math.sin(x[0]) / L     # f2(x1, x2) of (9), nominal
    f4 = -(B * x[3] + spring_factor(n) * K * (x[2] - x[0])) / J      # f4(x) of (9), nominal

    z1 = x[0] - yd[0]                                # (13)
    a1 = -k1 * z1 + yd[1]                            # (17) virtual control alpha_1
    chi2d = (a1 - chi2) / tau                        # (15)
    z2 = x[1] - chi2                                 # (14)
    a2 = (-k2 * z2 - z1 + chi2d - f2) / psi1         # alpha_2: cancels psi_1 x3 + f2 - chi2' of (23)
    chi3d = (a2 - chi3) / tau                        # (15)
    z3 = x[2] - chi3                                 # (14)
    a3 = -k3 * z3 + chi3d - psi1 * z2                # alpha_3: cancels x4 - chi3' of (37)
    chi4d = (a3 - chi4) / tau                        # (15)
    z4 = x[3] - chi4                                 # (14)
    u = J * (-k4 * z4 + chi4d - f4 - z3)             # control: cancels psi_2 u + f4 - chi4' of (47)
    u_law = u
    if p.xing_tanh:
        u = xing_tanh_law(u, z4, p.xing_delta, p.xing_m1, p.xing_eps)

    dxc[0] = chi2d
    dxc[1] = chi3d
    dxc[2] = chi4d
    diag[0] = z2
    diag[1] = z3
    diag[2] = z4
    diag[3] = a1
    diag[4] = a2
    diag[5] = a3
    diag[6] = u_law
    return u


@njit(cache=True)
def model_dsc_init(p, t, x, yd, xc, mem) -> None:
    """Filter states at ``t = 0`` (``filter_init``)."""
    finit = p.filter_init
    if finit == FINIT_STATE:                                   # chi_i(0) = x_i(0)
        xc[0] = x[1]
        xc[1] = x[2]
        xc[2] = x[3]
        return
    xc[0] = 0.0
    xc[1] = 0.0
    xc[2] = 0.0
    if finit == FINIT_ZERO:
        return
    # chi_i(0) = alpha_{i-1}(0), in order: with chi_i = alpha_{i-1}, chi_i' = 0,
    # so each alpha is evaluated with the previous filters already at rest.
    dxc = np.zeros(N_STATES)
    diag = np.zeros(N_DIAG)
    xc[0] = -p.k1 * (x[0] - yd[0]) + yd[1]          # alpha_1(0), (17)
    model_dsc_eval(p, t, x, yd, xc, mem, False, dxc, diag)
    xc[1] = diag[4]                                   # alpha_2(0)
    model_dsc_eval(p, t, x, yd, xc, mem, False, dxc, diag)
    xc[2] = diag[5]                                   # alpha_3(0)


N_STATES = len(ModelDSC.STATE_NAMES)
N_DIAG = len(ModelDSC.DIAG_NAMES)
CONTROLLERS.register(ModelDSC, eval=model_dsc_eval, init=model_dsc_init)
