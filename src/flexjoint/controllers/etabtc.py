"""ETABTC: the paper's event-triggered adaptive neural DSC law, Section III.

The design in four steps (equation numbers are the paper's):

* coordinates (13) ``z1 = x1 - y_d`` and (14) ``z_i = x_i - chi_i``;
* DSC filters (15) ``tau chi_i' + chi_i = alpha_{i-1}``, ``i = 2, 3, 4``;
* virtual controls (17) ``alpha_1 = -k1 z1 + y_d'``,
  (28) ``alpha_2 = -k2 z2 - sigma1 rho1_hat z2 beta1^2``,
  (43) ``alpha_3 = -k3 z3 - sigma2 rho2_hat z3 beta2^2``;
* control law (52) ``u_hat = -k4 z4 - rho3_hat sigma3 z4 beta3^2``;
* bounding functions (26) ``beta1 = ||Psi(x1, x2)|| + |chi2' - z2^2 - theta2| + 1``,
  (40) ``beta2 = |z2| + |chi3' + theta3|``,
  (50) ``beta3 = ||Psi(x1..x4)|| + |chi4' + z3| + 1``;
* single-parameter adaptive laws (29) ``rho1' = sigma1 z2^2 beta1^2 - mu1 rho1``,
  (44) ``rho2' = sigma2 [rho2] z3^2 beta2^2 - mu2 rho2``,
  (53) ``rho3' = sigma3 z4^2 beta3^2 - mu3 rho3``.

Every choice the paper leaves open (docs/paper-notes.md) is a named field:

``theta_convention`` (item 5)
    ``"chi_minus_alpha"``: ``theta_i = chi_{i+1} - alpha_i`` as the paper
    defines theta_1 and theta_2 in the text (and "theta_4 = chi_4 - alpha_3",
    read as theta_3). ``"alpha_minus_chi"``: ``theta_i = alpha_i - chi_{i+1}``,
    the sign its derivations (25) and (39) actually use.
``algebraic_loop`` (item 6)
    beta_1 contains theta_2, which depends on alpha_2, which depends on beta_1
    (and likewise beta_2/theta_3/alpha_3). ``"lagged"``: use theta from the
    previous controller sample; ``"omit"``: drop the theta term;
    ``"solve"``: solve the scalar equation ``b = A + |C - c b^2|`` for its
    smallest root ``b >= A`` (the literal reading) and fall back to
    ``"lagged"`` where no root exists (counted in ``mem[2]`` and the
    ``loop_fallback`` diagnostic).
``rho2_law`` (item 7)
    ``"printed"``: (44) as printed, ``sigma2 rho2 z3^2 beta2^2 - mu2 rho2``
    (with ``rho2(0) = 0`` it stays 0 for ever); ``"consistent"``:
    ``sigma2 z3^2 beta2^2 - mu2 rho2``, the form of (29) and (53).
``rbf2_layout``, ``rbf4_layout`` (item 8)
    Centre layouts of the 2-D and 4-D bases, see :mod:`.rbf`.
``filter_init`` (item 9)
    ``"alpha"``: ``chi_i(0) = alpha_{i-1}(0)`` as printed; ``"state"``:
    ``chi_i(0) = x_i(0)`` (so ``z_i(0) = 0``); ``"zero"``: ``chi_i(0) = 0``.

Saturation-aware adaptation (not in the paper; option ``antiwindup``, docs/robot.md).
With ``du = sat(u_hat) - u_hat`` (the controller's own model of the limit
``aw_u_max``): ``"freeze"`` stops (29), (44), (53) while ``|u_hat| > aw_u_max``;
``"auxiliary"`` adds the state ``xi' = -aw_c xi + aw_gain du`` (an auxiliary
system driven by the saturation excess, after Karason and Annaswamy, IEEE TAC
39(11), 1994, doi:10.1109/9.333787) and uses ``z4 - xi`` in place of ``z4`` in
(52) and (53), so the velocity error the actuator cannot remove does not drive
the law or wind up ``rho3_hat``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numba import njit

from ..errors import ConfigError, check_divisor, check_nonnegative, check_positive
from ..plant import PlantParams
from ..records import make_record
from ..registry import CONTROLLERS
from .base import ControllerBase
from .rbf import RBF_LAYOUTS, diagonal_sums, rbf_centres, rbf_norm, rbf_norm_diagonal_sums
from .xing import check_xing, xing_tanh_law

__all__ = ["ETABTC", "etabtc_eval", "etabtc_init", "solve_beta"]

THETA_CONVENTIONS = ("chi_minus_alpha", "alpha_minus_chi")
LOOP_MODES = ("lagged", "omit", "solve")
RHO2_LAWS = ("printed", "consistent")
FILTER_INITS = ("alpha", "state", "zero")
ANTIWINDUP = ("none", "freeze", "auxiliary")

#: codes of the choices, as the record encodes them (:mod:`flexjoint.records`)
CHI_MINUS_ALPHA = THETA_CONVENTIONS.index("chi_minus_alpha")
LOOP_LAGGED, LOOP_OMIT, LOOP_SOLVE = (LOOP_MODES.index(m) for m in LOOP_MODES)
RHO2_PRINTED = RHO2_LAWS.index("printed")
FINIT_ALPHA, FINIT_STATE, FINIT_ZERO = (FILTER_INITS.index(m) for m in FILTER_INITS)
DIAGONAL = RBF_LAYOUTS.index("diagonal")
#: where the cache of the RBF norms starts in ``mem``, and the ``mem`` size that holds it
MEM_CACHE, N_MEM_CACHED = 3, 10
AW_NONE, AW_FREEZE, AW_AUXILIARY = (ANTIWINDUP.index(m) for m in ANTIWINDUP)


@dataclass(frozen=True)
class ETABTC(ControllerBase):
    """The paper's ETABTC control law (52) with virtual controls (17), (28), (43).

    Defaults are the paper's Section IV design constants.

    Parameters
    ----------
    k1, k2, k3, k4 : float
        Feedback gains of (17), (28), (43), (52) (> 0). Paper: 5, 35, 20, 3.
    tau : float
        DSC filter time constant of (15), s (> 0). Paper: 0.25.
    tau2, tau3, tau4 : float
        Optional per-filter time constants for chi_2, chi_3, chi_4, s (>= 0);
        0 (default) means ``tau``. The paper uses one ``tau`` for all three
        filters; separate constants are the usual DSC generalisation and let
        the outer filter be slower than the inner ones (docs/paper-notes.md, section 3.6).
    sigma1, mu1, sigma2, mu2, sigma3, mu3 : float
        Adaptive-law constants of (29), (44), (53) (sigma > 0, mu >= 0).
        Paper: 2, 0.2, 1, 0.5, 5, 2.
    rbf_nodes : int
        Nodes per RBF basis. Paper: 20.
    rbf_width : float
        Breadth ``omega`` of (11) (> 0). Paper: 1.
    rbf_lo, rbf_hi : float
        Box of the centres. Paper: [-2, 2].
    rbf2_layout, rbf4_layout : {"diagonal", "grid", "halton"}
        Centre layouts for ``Psi(x1, x2)`` and ``Psi(x1..x4)`` (docs/paper-notes.md, section 3.4).
    theta_convention : {"chi_minus_alpha", "alpha_minus_chi"}
        Sign of the filter errors (docs/paper-notes.md, section 3.1).
    algebraic_loop : {"lagged", "omit", "solve"}
        Resolution of the theta_2/theta_3 algebraic loop (docs/paper-notes.md, section 3.2).
    rho2_law : {"printed", "consistent"}
        Form of (44) (docs/paper-notes.md, section 3.3).
    filter_init : {"alpha", "state", "zero"}
        Initial filter states (docs/paper-notes.md, section 3.5).
    rho_hat0 : tuple of 3 float
        Initial estimates ``rho_i_hat(0)`` (>= 0). Paper: 0.
    xing_tanh : bool
        Replace (52) by Xing et al.'s modified law (IEEE TAC 62(4), 2017),
        ``u = -(1 + delta)(u_hat tanh(z4 u_hat/eps) + m1 tanh(z4 m1/eps))``
        (:func:`flexjoint.controllers.xing.xing_tanh_law`), which their proof
        needs with the relative and switching trigger rules. Default off (not
        in the paper).
    xing_delta, xing_m1, xing_eps : float
        Its ``delta`` in [0, 1), ``m1`` (N m, > 0) and ``eps`` (> 0).
    antiwindup : {"none", "freeze", "auxiliary"}
        Saturation-aware adaptation (module docstring). Default ``"none"`` (the paper).
    aw_u_max : float
        The actuator limit the controller assumes, N m (> 0 when ``antiwindup`` is on).
    aw_c : float
        Decay rate of the auxiliary state ``xi``, 1/s (> 0).
    aw_gain : float
        Gain of ``du`` in ``xi'``, 1/(kg m^2): a nominal ``1/J`` (> 0 for ``"auxiliary"``).
    """

    NAME: ClassVar[str] = "etabtc"
    STATE_NAMES: ClassVar[tuple[str, ...]] = (
        "chi2",
        "chi3",
        "chi4",
        "rho1_hat",
        "rho2_hat",
        "rho3_hat",
        "xi_aw",
    )
    DIAG_NAMES: ClassVar[tuple[str, ...]] = (
        "z2",
        "z3",
        "z4",
        "alpha1",
        "alpha2",
        "alpha3",
        "beta1",
        "beta2",
        "beta3",
        "theta2",
        "theta3",
        "loop_fallback",
        "u_law",
    )
    #: ``mem``: lagged theta_2, theta_3, the fallback count (``mem[0..2]``), then the cache of
    #: the RBF norms of the last measurement (``mem[3..9]``, :func:`_psi_norms`)
    N_MEM: ClassVar[int] = N_MEM_CACHED
    CHOICES: ClassVar[dict[str, tuple[str, ...]]] = {
        "rbf2_layout": RBF_LAYOUTS,
        "rbf4_layout": RBF_LAYOUTS,
        "theta_convention": THETA_CONVENTIONS,
        "algebraic_loop": LOOP_MODES,
        "rho2_law": RHO2_LAWS,
        "filter_init": FILTER_INITS,
        "antiwindup": ANTIWINDUP,
    }

    k1: float = 5.0
    k2: float = 35.0
    k3: float = 20.0
    k4: float = 3.0
    tau: float = 0.25
    tau2: float = 0.0
    tau3: float = 0.0
    tau4: float = 0.0
    sigma1: float = 2.0
    mu1: float = 0.2
    sigma2: float = 1.0
    mu2: float = 0.5
    sigma3: float = 5.0
    mu3: float = 2.0
    rbf_nodes: int = 20
    rbf_width: float = 1.0
    rbf_lo: float = -2.0
    rbf_hi: float = 2.0
    rbf2_layout: str = "diagonal"
    rbf4_layout: str = "diagonal"
    theta_convention: str = "chi_minus_alpha"
    algebraic_loop: str = "lagged"
    rho2_law: str = "printed"
    filter_init: str = "alpha"
    rho_hat0: tuple[float, float, float] = (0.0, 0.0, 0.0)
    xing_tanh: bool = False
    xing_delta: float = 0.1
    xing_m1: float = 0.05
    xing_eps: float = 0.01
    antiwindup: str = "none"
    aw_u_max: float = 0.0
    aw_c: float = 10.0
    aw_gain: float = 0.0

    def __post_init__(self) -> None:
        for name in ("k1", "k2", "k3", "k4", "tau", "sigma1", "sigma2", "sigma3", "rbf_width"):
            object.__setattr__(self, name, check_positive(f"controller.{name}", getattr(self, name)))
        for name in ("mu1", "mu2", "mu3", "tau2", "tau3", "tau4"):
            object.__setattr__(self, name, check_nonnegative(f"controller.{name}", getattr(self, name)))
        if (
            isinstance(self.rbf_nodes, bool)
            or not isinstance(self.rbf_nodes, int)
            or not 1 <= self.rbf_nodes <= 4096
        ):
            raise ConfigError(
                "controller.rbf_nodes", f"must be an integer in [1, 4096] (got {self.rbf_nodes!r})"
            )
        self.check_choices()
        r0 = tuple(self.rho_hat0)
        if len(r0) != 3:
            raise ConfigError("controller.rho_hat0", f"needs 3 values (got {len(r0)})")
        object.__setattr__(
            self,
            "rho_hat0",
            tuple(check_nonnegative(f"controller.rho_hat0[{i}]", v) for i, v in enumerate(r0)),
        )
        check_xing(self)
        # --- saturation-aware adaptation (issue 10) ---
        for name in ("aw_u_max", "aw_gain"):
            object.__setattr__(self, name, check_nonnegative(f"controller.{name}", getattr(self, name)))
        object.__setattr__(self, "aw_c", check_positive("controller.aw_c", self.aw_c))
        if self.antiwindup != "none" and not self.aw_u_max > 0.0:
            raise ConfigError("controller.aw_u_max", "must be > 0 (the actuator limit, N m) with antiwindup")
        if self.antiwindup == "auxiliary" and not self.aw_gain > 0.0:
            raise ConfigError("controller.aw_gain", "must be > 0 (a nominal 1/J) with antiwindup = auxiliary")
        # --- end saturation-aware adaptation ---
        if not self.rbf_hi > self.rbf_lo:
            raise ConfigError("controller.rbf_hi", f"must be > rbf_lo={self.rbf_lo} (got {self.rbf_hi})")
        # derived quantities the compiled law divides by: (15) filters, (11) breadth, node spacing
        for name in ("tau", "tau2", "tau3", "tau4"):
            if getattr(self, name) > 0.0:
                check_divisor(f"controller.{name}", getattr(self, name), name)
        check_divisor("controller.rbf_width", self.rbf_width * self.rbf_width, "rbf_width^2")
        if self.rbf_nodes > 1:
            spacing = (self.rbf_hi - self.rbf_lo) / (self.rbf_nodes - 1)
            check_divisor("controller.rbf_hi", spacing, "node spacing (rbf_hi - rbf_lo)/(rbf_nodes - 1)")

    def record(self, plant: PlantParams | None = None) -> Any:
        """The fields by name, plus the flat centres ``c2`` (2-D basis) and ``c4`` (4-D basis)."""
        c2 = rbf_centres(self.rbf2_layout, self.rbf_nodes, 2, self.rbf_lo, self.rbf_hi)
        c4 = rbf_centres(self.rbf4_layout, self.rbf_nodes, 4, self.rbf_lo, self.rbf_hi)
        return make_record(self, c2=np.ascontiguousarray(c2.ravel()), c4=np.ascontiguousarray(c4.ravel()))


@njit(cache=True, error_model="numpy")
def solve_beta(A: float, C: float, c: float):
    """Smallest root ``b >= A`` of ``b = A + |C - c b^2|``; returns ``(b, found)``.

    The implicit form of (26) and (40) once theta is written through alpha.
    A root need not exist (for ``c != 0`` the right side grows like ``b^2``);
    ``found`` is false then.
    """
    if c == 0.0:
        return A + abs(C), True
    best = math.inf
    # branch C - c b^2 >= 0:  c b^2 + b - (A + C) = 0
    # branch C - c b^2 <  0:  c b^2 - b + (A - C) = 0
    for branch in range(2):
        bb = 1.0 if branch == 0 else -1.0
        cc = -(A + C) if branch == 0 else (A - C)
        disc = bb * bb - 4.0 * c * cc
        if disc < 0.0:
            continue
        sq = math.sqrt(disc)
        q = -0.5 * (bb + (sq if bb >= 0.0 else -sq))
        for k in range(2):
            if k == 0:
                r = q / c
            else:
                if q == 0.0:
                    continue
                r = cc / q
            if r < A or r >= best:
                continue
            inner = C - c * r * r
            if (branch == 0 and inner >= 0.0) or (branch == 1 and inner < 0.0):
                if abs(r - A - abs(inner)) <= 1e-9 * (1.0 + abs(r)):
                    best = r
    if best == math.inf:
        return A, False
    return best, True


@njit(cache=True, inline="always")
def _psi_norm(x, centres, dim, layout, lo, hi, width) -> float:
    """``||Psi(x[0:dim])||`` of (11): the fast form for the diagonal layout, else the direct sum.

    Inlined, and the diagonal form gets scalars only: no array crosses a compiled call
    there (numba counts the references of each array argument of a call, docs/performance.md).
    """
    n = centres.shape[0] // dim
    if layout == DIAGONAL:
        s1, s2 = diagonal_sums(x, dim)
        return rbf_norm_diagonal_sums(s1, s2, n, dim, lo, hi, width)
    return rbf_norm(x, centres, n, dim, width)


@njit(cache=True, inline="always")
def _psi_norms(p, x, mem):
    """``(||Psi(x1, x2)||, ||Psi(x1..x4)||)`` of (11), from the cache in ``mem`` when ``x`` is the same.

    Both norms depend on the measurement ``x[0:4]`` only, which a sampled controller
    holds over its sample: the sample's evaluation and the four RK4 stages of
    :func:`flexjoint.sim.engine.advance_controller` see the same ``x``. The norms
    of the last ``x`` are kept in ``mem[MEM_CACHE:]`` (a flag, the four entries of
    ``x``, the two norms) and reused when all four entries compare equal: the same
    values the same arithmetic would give again, so nothing changes but the time.
    A ``mem`` shorter than :data:`N_MEM` (a caller with the three entries of the
    lagged thetas) computes both norms every time.
    """
    lo, hi, width = p.rbf_lo, p.rbf_hi, p.rbf_width  # centre box and breadth of (11)
    cache = mem.shape[0] >= N_MEM_CACHED
    c = MEM_CACHE
    if (cache and mem[c] == 1.0 and mem[c + 1] == x[0] and mem[c + 2] == x[1] and mem[c + 3] == x[2]
            and mem[c + 4] == x[3]):
        return mem[c + 5], mem[c + 6]
    # the dimensions as np.intp, not literals: numba compiles a callee once per literal argument
    # (here both RBF norms twice), the same arithmetic either way
    n2 = _psi_norm(x, p.c2, np.intp(2), p.rbf2_layout, lo, hi, width)
    n4 = _psi_norm(x, p.c4, np.intp(4), p.rbf4_layout, lo, hi, width)
    if cache:
        mem[c] = 1.0
        mem[c + 1] = x[0]
        mem[c + 2] = x[1]
        mem[c + 3] = x[2]
        mem[c + 4] = x[3]
        mem[c + 5] = n2
        mem[c + 6] = n4
    return n2, n4


# Inlined into its callers: the call goes straight to the one compiled law, _etabtc, which
# etabtc_init calls too (with the lagged loop mode), so the law is typed, lowered and optimised
# once, not again inlined into the init (docs/performance.md, "First call").
@njit(cache=True, inline="always", error_model="numpy", _nrt=False)
def etabtc_eval(p, t, x, yd, xc, mem, at_sample, dxc, diag) -> float:
    """Evaluate (13)-(53) at one instant; write ``xc'`` into ``dxc``; return ``u_hat`` (52)."""
    return _etabtc(p, p.algebraic_loop, t, x, yd, xc, mem, at_sample, dxc, diag)


# _nrt=False: no reference counting of the array arguments (nothing is allocated here), which
# was about a third of an evaluation; error_model="numpy": no ZeroDivisionError branches (every
# divisor is checked by the config: tau2..tau4, the node spacing). docs/performance.md, "Monte Carlo"
@njit(cache=True, error_model="numpy", _nrt=False)
def _etabtc(p, loop, t, x, yd, xc, mem, at_sample, dxc, diag) -> float:
    """:func:`etabtc_eval` with the algebraic-loop mode ``loop`` given (init evaluates it lagged).

    ``loop`` is a runtime ``int64`` like the record's ``algebraic_loop`` (a literal would
    compile a second copy of the law).
    """
    k1, k2, k3, k4 = p.k1, p.k2, p.k3, p.k4
    # per-filter time constants, 0 meaning tau (docs/paper-notes.md, section 3.6)
    tau2 = p.tau2 if p.tau2 > 0.0 else p.tau
    tau3 = p.tau3 if p.tau3 > 0.0 else p.tau
    tau4 = p.tau4 if p.tau4 > 0.0 else p.tau
    s1, m1, s2, m2, s3, m3 = p.sigma1, p.mu1, p.sigma2, p.mu2, p.sigma3, p.mu3
    # sign of theta (docs/paper-notes.md, section 3.1)
    sg = 1.0 if p.theta_convention == CHI_MINUS_ALPHA else -1.0
    chi2, chi3, chi4, r1, r2, r3 = xc[0], xc[1], xc[2], xc[3], xc[4], xc[5]
    fallback = 0.0

    # Step 1
    z1 = x[0] - yd[0]  # (13)
    a1 = -k1 * z1 + yd[1]  # (17) virtual control alpha_1
    chi2d = (a1 - chi2) / tau2  # (15) filter for alpha_1

    # Step 2
    z2 = x[1] - chi2  # (14)
    psi2, psi4 = _psi_norms(p, x, mem)  # ||Psi(x1, x2)||, ||Psi(x1..x4)|| of (11)
    A1 = psi2 + 1.0  # ||Psi(x1, x2)|| + 1, (11)
    if loop == LOOP_LAGGED:  # lagged theta_2
        b1 = A1 + abs(chi2d - z2 * z2 - mem[0])
    elif loop == LOOP_OMIT:  # theta_2 omitted
        b1 = A1 + abs(chi2d - z2 * z2)
    else:  # solve (26) with theta_2 = sg (chi3 - alpha_2(beta1))
        b1, ok = solve_beta(A1, chi2d - z2 * z2 - sg * (chi3 + k2 * z2), sg * s1 * r1 * z2)
        if not ok:
            b1 = A1 + abs(chi2d - z2 * z2 - mem[0])
            fallback += 1.0
    # (26) beta_1 = ||Psi(x2)|| + |chi2' - z2^2 - theta_2| + 1 (above)
    a2 = -k2 * z2 - s1 * r1 * z2 * b1 * b1  # (28) virtual control alpha_2
    th2 = sg * (chi3 - a2)  # theta_2 (docs/paper-notes.md, section 3.1)
    chi3d = (a2 - chi3) / tau3  # (15) filter for alpha_2
    r1d = s1 * z2 * z2 * b1 * b1 - m1 * r1  # (29) adaptive law rho1_hat

    # Step 3
    z3 = x[2] - chi3  # (14)
    if loop == LOOP_LAGGED:
        b2 = abs(z2) + abs(chi3d + mem[1])
    elif loop == LOOP_OMIT:
        b2 = abs(z2) + abs(chi3d)
    else:  # solve (40) with theta_3 = sg (chi4 - alpha_3(beta2))
        b2, ok = solve_beta(abs(z2), chi3d + sg * (chi4 + k3 * z3), -sg * s2 * r2 * z3)
        if not ok:
            b2 = abs(z2) + abs(chi3d + mem[1])
            fallback += 1.0
    # (40) beta_2 = |z2| + |chi3' + theta_3| (above)
    a3 = -k3 * z3 - s2 * r2 * z3 * b2 * b2  # (43) virtual control alpha_3
    th3 = sg * (chi4 - a3)  # theta_3 (docs/paper-notes.md, section 3.1)
    chi4d = (a3 - chi4) / tau4  # (15) filter for alpha_3
    if p.rho2_law == RHO2_PRINTED:
        r2d = s2 * r2 * z3 * z3 * b2 * b2 - m2 * r2  # (44) as printed
    else:
        r2d = s2 * z3 * z3 * b2 * b2 - m2 * r2  # (44) in the form of (29), (53)

    # Step 4
    z4 = x[3] - chi4  # (14)
    b3 = psi4 + abs(chi4d + z3) + 1.0  # (50) beta_3
    aw = p.antiwindup
    z4u = z4 - xc[6] if aw == AW_AUXILIARY else z4  # anti-windup "auxiliary": z4 - xi in (52), (53)
    u_hat = -k4 * z4u - r3 * s3 * z4u * b3 * b3  # (52) control law
    r3d = s3 * z4u * z4u * b3 * b3 - m3 * r3  # (53) adaptive law rho3_hat
    # --- saturation-aware adaptation (issue 10): du = sat(u_hat) - u_hat ---
    dxi = 0.0
    if aw != AW_NONE:
        um = p.aw_u_max
        du = (um if u_hat > um else (-um if u_hat < -um else u_hat)) - u_hat
        if aw == AW_FREEZE and du != 0.0:  # "freeze": no adaptation while saturated
            r1d = 0.0
            r2d = 0.0
            r3d = 0.0
        elif aw == AW_AUXILIARY:  # "auxiliary": xi' = -aw_c xi + aw_gain du
            dxi = -p.aw_c * xc[6] + p.aw_gain * du
    # --- end saturation-aware adaptation ---
    diag[12] = u_hat  # (52) before the optional modification below
    if p.xing_tanh:  # Xing et al.'s modified law around (52) (option, not in the paper)
        u_hat = xing_tanh_law(u_hat, z4, p.xing_delta, p.xing_m1, p.xing_eps)

    dxc[0] = chi2d
    dxc[1] = chi3d
    dxc[2] = chi4d
    dxc[3] = r1d
    dxc[4] = r2d
    dxc[5] = r3d
    dxc[6] = dxi
    if at_sample:
        mem[0] = th2
        mem[1] = th3
        mem[2] += fallback
    diag[0] = z2
    diag[1] = z3
    diag[2] = z4
    diag[3] = a1
    diag[4] = a2
    diag[5] = a3
    diag[6] = b1
    diag[7] = b2
    diag[8] = b3
    diag[9] = th2
    diag[10] = th3
    diag[11] = fallback
    return u_hat


@njit(cache=True)
def etabtc_init(p, t, x, yd, xc, mem) -> None:
    """Initial controller state: rho_hat_i(0) and the filters (docs/paper-notes.md, section 3.5)."""
    xc[3] = p.rho_hat0[0]
    xc[4] = p.rho_hat0[1]
    xc[5] = p.rho_hat0[2]
    xc[6] = 0.0  # anti-windup state xi(0) = 0
    mem[0] = 0.0
    mem[1] = 0.0
    mem[2] = 0.0
    if mem.shape[0] >= N_MEM_CACHED:
        mem[MEM_CACHE] = 0.0  # no cached RBF norms
    finit = p.filter_init
    if finit == FINIT_STATE:  # chi_i(0) = x_i(0): z_i(0) = 0
        xc[0] = x[1]
        xc[1] = x[2]
        xc[2] = x[3]
        return
    if finit == FINIT_ZERO:
        xc[0] = 0.0
        xc[1] = 0.0
        xc[2] = 0.0
        return
    # chi_i(0) = alpha_{i-1}(0), sequentially; with chi_{i+1}(0) = alpha_i(0),
    # theta_i(0) = 0, so the algebraic loop is void at t = 0.
    dxc = np.zeros(N_STATES)
    diag = np.zeros(N_DIAG)
    xc[0] = -p.k1 * (x[0] - yd[0]) + yd[1]  # alpha_1(0), (17)
    xc[1] = 0.0
    xc[2] = 0.0
    for i in range(2):
        # theta(0) = 0: evaluated lagged with mem = 0 (the runtime int64 and False, not literals:
        # the call shares the law compiled for etabtc_eval)
        _etabtc(p, np.int64(LOOP_LAGGED), t, x, yd, xc, mem, mem.shape[0] < 0, dxc, diag)
        if i == 0:
            xc[1] = diag[4]  # alpha_2(0), (28) with theta_2 = 0
        else:
            xc[2] = diag[5]  # alpha_3(0), (43) with theta_3 = 0
    mem[0] = 0.0
    mem[1] = 0.0


N_STATES = len(ETABTC.STATE_NAMES)
N_DIAG = len(ETABTC.DIAG_NAMES)
CONTROLLERS.register(ETABTC, eval=etabtc_eval, init=etabtc_init)
