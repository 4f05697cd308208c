"""Linear DSC: the paper's ETABTC structure with the adaptive terms switched off.

Same coordinates (13)-(14), filters (15) and virtual-control structure as
:mod:`.etabtc`, evaluated by the same compiled function
(:func:`flexjoint.controllers.etabtc.etabtc_eval`) on an ETABTC record with
``sigma1 = sigma2 = sigma3 = 0`` and ``rho_hat(0) = 0``, so that

* (17) ``alpha_1 = -k1 z1 + y_d'``,
* (28) ``alpha_2 = -k2 z2`` (the ``sigma1 rho1_hat z2 beta1^2`` term is 0),
* (43) ``alpha_3 = -k3 z3``,
* (52) ``u_hat = -k4 z4``,

and the adaptive laws (29), (44), (53) keep ``rho_hat = 0`` for ever
(``rho' = 0 - mu rho = 0``). No model is used: it is a cascade of
proportional loops on link angle, link speed, rotor angle and rotor speed,
with the DSC filters between them. It shows what ETABTC's adaptive terms add.

Gains and sample period. The innermost loop is a proportional gain ``k4``
(N m s/rad) on the rotor speed. Under a zero-order hold of period ``T_s``
it is stable only for ``k4 < B (1 + a)/(1 - a)``, ``a = exp(-B T_s/J)``:
2.06 at 1 ms, 20.0 at 0.1 ms on the paper plant. Each outer loop must be
slower than the loop it drives: the link-speed loop has rate ``psi_1 k2``
(``psi_1 = 8``), the rotor-angle loop ``k3``, the rotor-speed loop
``(k4 + B)/J``. The defaults ``k1, k2, k3, k4 = 4, 5, 60, 1.5`` give rates
4, 40, 60 and 2100 1/s, with ``tau = 1 ms``. Without a model nothing
cancels gravity and the spring: the link-speed loop must produce the whole
rotor angle ``x3 ~ -f2/psi_1`` (up to about 2 rad) from ``alpha_2 = -k2 z2``,
so the tracking error scales like ``1/(k1 k2)``. Higher gains do not help
under the 2.2 N m saturation: from ``x0 = 0`` the cascade then locks into a
saturated large-amplitude oscillation (measured: ``k1 = 6, k2 = 5`` or
``k1 = 5, k2 = 7`` end with the command saturated at almost every sample).
docs/compare.md gives the measured tracking.

``xing_tanh`` replaces ``u_hat`` by Xing et al.'s modified law
:func:`flexjoint.controllers.xing.xing_tanh_law` with ``alpha = -k4 z4``
and ``z = z4``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ..errors import check_divisor, check_positive
from ..plant import PlantParams
from ..registry import CONTROLLERS
from .base import ControllerBase
from .etabtc import ETABTC, FILTER_INITS, THETA_CONVENTIONS, etabtc_eval, etabtc_init
from .xing import check_xing

__all__ = ["LinearDSC", "linear_dsc_eval", "linear_dsc_init"]


@dataclass(frozen=True)
class LinearDSC(ControllerBase):
    """ETABTC's structure with ``sigma_i = 0``, ``rho_hat = 0`` (module docstring).

    Parameters
    ----------
    k1, k2, k3, k4 : float
        Gains of (17), (28), (43), (52) (> 0). Defaults 4, 5, 60, 1.5.
    tau : float
        DSC filter time constant of (15), s (> 0). Default 0.001.
    filter_init : {"alpha", "state", "zero"}
        Initial filter states, as in ETABTC.
    theta_convention : {"chi_minus_alpha", "alpha_minus_chi"}
        As in ETABTC; it only enters the (zero-weighted) beta terms.
    xing_tanh : bool
        Apply Xing et al.'s modified law to ``u_hat`` (default off).
    xing_delta, xing_m1, xing_eps : float
        Its ``delta`` in [0, 1), ``m1_bar`` (N m, > 0) and ``eps`` (> 0).
    """

    NAME: ClassVar[str] = "linear_dsc"
    STATE_NAMES: ClassVar[tuple[str, ...]] = ETABTC.STATE_NAMES
    DIAG_NAMES: ClassVar[tuple[str, ...]] = ETABTC.DIAG_NAMES
    N_MEM: ClassVar[int] = ETABTC.N_MEM
    CHOICES: ClassVar[dict[str, tuple[str, ...]]] = {
        "filter_init": FILTER_INITS, "theta_convention": THETA_CONVENTIONS,
    }

    k1: float = 4.0
    k2: float = 5.0
    k3: float = 60.0
    k4: float = 1.5
    tau: float = 0.001
    filter_init: str = "alpha"
    theta_convention: str = "chi_minus_alpha"
    xing_tanh: bool = False
    xing_delta: float = 0.1
    xing_m1: float = 0.05
    xing_eps: float = 0.01

    def __post_init__(self) -> None:
        for name in ("k1", "k2", "k3", "k4", "tau"):
            object.__setattr__(self, name, check_positive(f"controller.{name}", getattr(self, name)))
        check_divisor("controller.tau", self.tau, "tau")  # (15) filters divide by tau
        self.check_choices()
        check_xing(self)

    def etabtc(self) -> ETABTC:
        """The ETABTC component whose record (with the sigmas zeroed) this controller uses."""
        return ETABTC(
            k1=self.k1, k2=self.k2, k3=self.k3, k4=self.k4, tau=self.tau,
            filter_init=self.filter_init, theta_convention=self.theta_convention,
            algebraic_loop="omit", rbf_nodes=1, xing_tanh=self.xing_tanh,
            xing_delta=self.xing_delta, xing_m1=self.xing_m1, xing_eps=self.xing_eps,
        )

    def record(self, plant: PlantParams | None = None) -> Any:
        """ETABTC's record (Xing options included) with ``sigma_i = 0`` and ``rho_hat_i(0) = 0``."""
        return self.etabtc().record(plant)._replace(
            sigma1=0.0, sigma2=0.0, sigma3=0.0,  # (28), (43), (52) reduce to -k_i z_i
            rho_hat0=np.zeros(3),  # rho_hat(0) = 0: (29), (44), (53) keep rho_hat = 0
        )


# The equations are ETABTC's, evaluated on the record above: (17), (28), (43), (52) with the
# adaptive terms off, Xing's modification (if on) applied by etabtc_eval itself.
linear_dsc_eval = etabtc_eval
linear_dsc_init = etabtc_init
CONTROLLERS.register(LinearDSC, eval=linear_dsc_eval, init=linear_dsc_init)
