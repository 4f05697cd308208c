"""ETABTC constants for a user's plant, by how much the user knows (``flexjoint design``).

Three knowledge levels (docs/robot.md):

``none``
    One fixed parameter set for the whole class: ``paper-tuned-v1``'s
    controller and trigger, unchanged (the literal reading of "no a priori
    knowledge of the plant").
``rough`` / ``exact``
    The *similarity rule* below applied to nominal plant values (``rough``:
    values known within about +-50 %; ``exact``: the true values; the rule is
    the same, only its inputs differ).

The similarity rule is anchored on ``paper-tuned-v1`` (the design that works
on the paper's plant) and transfers it by the one exact invariance of the
closed loop: multiplying every torque-like plant parameter (``M L^2``,
``M g L``, ``K``, ``J``, ``B``) and ``u_max`` by ``c`` leaves the angle
trajectories unchanged if every torque-like controller constant is scaled by
``c`` too. In the ETABTC law these are

* ``k4`` in (52) (N m per rad/s): ``k4 = c k4_0``;
* ``rho3_hat sigma3`` in (52): with (53) ``rho3_hat`` scales like
  ``sigma3``, so ``sigma3 = sqrt(c) sigma3_0``;
* the trigger (54): ``eps_s`` compares torques (``eps_s = c eps_s_0``) and
  ``u0 = a/(int |s| dt + a1)`` stays dimensionless if ``a`` and ``a1`` (N m s)
  scale by ``c``.

``k1``, ``k2``, ``k3``, the filter constants, ``sigma1``, ``sigma2`` and the
sample period act on angles and speeds only and keep the anchor's values
(the reference ``y_d`` is fixed, so time is not rescaled). ``c`` is the
ratio of the plant's peak exact inverse-dynamics torque along ``y_d`` to the
anchor's (2.054 N m): the torque the loop actually has to produce. A plant
that is not a torque-scaled copy of the paper's (another spring frequency,
inertia ratio or rotor time constant) gets the same rule; how far that
carries is measured on the suite (``flexjoint suite``, REPRODUCTION.md),
not assumed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numba import njit

from .cliargs import scenario_from_args
from .config import Config, dumps_config
from .errors import ConfigError, check_choice
from .feasibility import check, inverse_dynamics_along
from .io import write_text_atomic
from .plant import PlantParams

__all__ = [
    "KNOWLEDGE",
    "ANCHOR",
    "DesignRule",
    "LoopChoice",
    "design",
    "torque_scale",
    "torque_scaled",
    "loop_gains",
    "closed_loop_matrix",
    "choose_loops",
    "saturated_tail_error",
]

KNOWLEDGE = ("none", "rough", "exact")
#: The preset the rule is anchored on.
ANCHOR = "paper-tuned-v1"


def torque_scale(cfg: Config, nominal: PlantParams | None = None) -> float:
    """``c``: peak inverse-dynamics torque of ``nominal`` (default ``cfg.plant``) over the anchor's."""
    from .presets import load_preset

    anchor = load_preset(ANCHOR)
    p = cfg if nominal is None else cfg.replace(plant=nominal)
    _, u, _, _ = inverse_dynamics_along(p)
    _, u0, _, _ = inverse_dynamics_along(anchor.replace(reference=cfg.reference, sim=cfg.sim))
    return float(abs(u).max() / abs(u0).max())


# ---------------------------------------------------------------------------
# the linear model of the DSC chain (adaptive terms off)
# ---------------------------------------------------------------------------
#: Filter constants of chi_3 and chi_4 (s): the anchor's, faster than every inner loop below.
TAU3, TAU4 = 0.00156, 0.000782
#: Candidate outer loops (k1 in 1/s, tau2 in s), gentle to fast; k1 tau2 stays about 1-2.
OUTER = ((2.0, 1.0), (3.0, 0.5), (5.95, 0.264), (10.0, 0.1), (20.0, 0.1), (40.0, 0.05))
#: Candidate k2 (s): rotor angle per unit link-speed error; 1/(k1 k2) is the static error fraction.
K2S = (0.3, 1.0, 3.0, 8.0, 12.0, 40.0, 100.0)
#: Candidate effective rotor-position loop rates omega3 = k3 k4/(k4 + B), 1/s.
OMEGA3 = (2.0, 6.2, 15.0, 40.0, 110.0)
#: Candidate rotor-velocity loop rates omega4 = (k4 + B)/J, 1/s (at least 1.2 B/J).
OMEGA4 = (20.0, 30.0, 100.0, 300.0, 952.0)
#: Candidate grids by name: ``"wide"`` (the four tuples above, 1050 candidates, the default) and
#: ``"compact"`` (the earlier 256: k1 <= 10 1/s, k2 1-40 s). The per-joint design of
#: :mod:`flexjoint.joint_design` uses ``"compact"``: with ``"wide"`` the UR5 per-joint design
#: (``flexjoint design --preset ur5-model --knowledge exact --inertia free``) ran 20 s with a worst
#: joint's rms z1 of 0.21 rad, against 0.031 rad with ``"compact"``.
GRIDS = {
    "wide": (OUTER, K2S, OMEGA3, OMEGA4),
    "compact": (((2.0, 1.0), (3.0, 0.5), (5.95, 0.264), (10.0, 0.1)), (1.0, 3.0, 12.0, 40.0),
                (2.0, 6.2, 20.0, 60.0), (30.0, 100.0, 300.0, 952.0)),
}
#: Predicted tracking error amplitude the rule aims at, rad.
ERR_GOAL = 0.015
#: Horizon and final window of the saturated, held linear loop from rest (s): it must have recovered.
SAT_T_END, SAT_TAIL = 6.0, 2.0


def loop_gains(plant: PlantParams, k1: float, tau2: float, k2: float, omega3: float,
               omega4: float) -> tuple[float, ...]:
    """``(k1, k2, k3, k4, tau2, tau3, tau4)`` from the loop rates (docs/robot.md).

    ``k4 = J w4 - B`` with ``w4 = max(omega4, 1.2 B/J)`` makes the rotor-velocity
    loop ``J q_m'' = -(k4 + B) q_m' + k4 chi_4`` run at ``w4``; its DC gain is
    ``k4/(k4 + B)``, so ``k3 = omega3 (k4 + B)/k4`` gives the rotor-position loop
    the rate ``omega3``.
    """
    J, B = plant.J, plant.B
    w4 = max(omega4, 1.2 * B / J)
    k4 = J * w4 - B
    k3 = omega3 * (k4 + B) / k4
    return (k1, k2, k3, k4, tau2, TAU3, TAU4)


def closed_loop_matrix(plant: PlantParams, gains: tuple[float, ...]) -> np.ndarray:
    """State matrix of the linearised closed loop, states ``[q, q', q_m, q_m', chi2, chi3, chi4]``.

    Plant (1)-(2) linearised at ``q = 0`` (friction slope 0); (15) filters,
    (17) ``alpha1 = -k1 z1 (+ y_d')``, (28) ``alpha2 = -k2 z2``, (43)
    ``alpha3 = -k3 z3``, (52) ``u = -k4 z4``: the adaptive terms off.
    """
    k1, k2, k3, k4, t2, t3, t4 = gains
    A_p, _ = plant.linearize(0.0)
    A = np.zeros((7, 7))
    A[:4, :4] = A_p
    J = plant.J
    A[3, 3] -= k4 / J
    A[3, 6] = k4 / J
    A[4, 0], A[4, 4] = -k1 / t2, -1.0 / t2
    A[5, 1], A[5, 4], A[5, 5] = -k2 / t3, k2 / t3, -1.0 / t3
    A[6, 2], A[6, 5], A[6, 6] = -k3 / t4, k3 / t4, -1.0 / t4
    return A


def _ref_columns(gains):
    b0 = np.zeros(7)
    b1 = np.zeros(7)
    b0[4] = gains[0] / gains[4]  # y_d through -k1 z1
    b1[4] = 1.0 / gains[4]  # y_d' in (17)
    return b0, b1


def predicted_error(A: np.ndarray, gains, reference) -> float:
    """Sum over the reference's sines of ``|H(j w) - 1| A_i``: the linear loop's tracking error bound, rad."""
    b0, b1 = _ref_columns(gains)
    tot = 0.0
    for amp, w in zip(reference.amplitudes, reference.omegas, strict=True):
        x = np.linalg.solve(1j * w * np.eye(7) - A, b0 + 1j * w * b1)
        tot += abs(x[0] - 1.0) * abs(amp)
    return float(tot)


def _predicted_errors(As: np.ndarray, gains, reference) -> np.ndarray:
    """:func:`predicted_error` of a stack of closed loops ``As`` (n, 7, 7) at once, rad."""
    n = As.shape[0]
    g = np.asarray(gains, dtype=float)
    b0 = np.zeros((n, 7))
    b1 = np.zeros((n, 7))
    b0[:, 4] = g[:, 0] / g[:, 4]
    b1[:, 4] = 1.0 / g[:, 4]
    tot = np.zeros(n)
    eye = np.eye(7)
    for amp, w in zip(reference.amplitudes, reference.omegas, strict=True):
        x = np.linalg.solve(1j * w * eye - As, (b0 + 1j * w * b1)[..., None])[..., 0]
        tot += np.abs(x[:, 0] - 1.0) * abs(amp)
    return tot


def _zoh(A: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``Phi = e^{A dt}`` and ``Gamma = int_0^dt e^{A s} ds b`` (eigen-decomposition, ``expm`` fallback)."""
    lam, V = np.linalg.eig(A)
    if np.linalg.cond(V) < 1e8:
        z = lam * dt
        ez = np.exp(z)
        small = np.abs(z) < 1e-8
        phi1 = np.where(small, 1.0 + z / 2.0, (ez - 1.0) / np.where(small, 1.0, z))
        Vi = np.linalg.inv(V)
        Phi = (V * ez) @ Vi
        Gam = (V * (phi1 * dt)) @ (Vi @ b)
        return Phi.real, Gam.real
    from scipy.linalg import expm

    n = A.shape[0]
    m = b.shape[1]
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A * dt
    M[:n, n:] = b * dt
    E = expm(M)
    return E[:n, :n], E[:n, n:]


def held_loop_radius(plant: PlantParams, gains, hold: float) -> float:
    """Spectral radius of the loop when ``u`` is held for ``hold`` s between updates (periodic model)."""
    k4 = gains[3]
    A = closed_loop_matrix(plant, gains)
    A[3, 3] += k4 / plant.J
    A[3, 6] -= k4 / plant.J
    b = np.zeros((7, 1))
    b[3, 0] = 1.0 / plant.J
    Phi, Gam = _zoh(A, b, hold)
    K = np.zeros(7)
    K[3], K[6] = -k4, k4
    return float(np.abs(np.linalg.eigvals(Phi + np.outer(Gam[:, 0], K))).max())


def predicted_peak_command(plant: PlantParams, gains, reference, t_end: float = 3.0,
                           dt: float = 4e-3) -> float:
    """Peak ``|u|`` of the linear loop from rest along ``y_d`` over ``[0, t_end]``, N m (no saturation)."""
    A = closed_loop_matrix(plant, gains)
    b0, b1 = _ref_columns(gains)
    Ad, Bd = _zoh(A, np.column_stack([b0, b1]), dt)
    t = np.arange(0.0, t_end, dt)
    amp, w, ph = (np.asarray(v, dtype=float)[:, None] for v in
                  (reference.amplitudes, reference.omegas, reference.phases))
    r = np.column_stack([reference.offset + (amp * np.sin(w * t + ph)).sum(0),
                         (amp * w * np.cos(w * t + ph)).sum(0)])
    x = np.zeros(7)
    k4 = gains[3]
    peak = 0.0
    for k in range(t.shape[0]):
        peak = max(peak, abs(k4 * (x[6] - x[3])))
        x = Ad @ x + Bd @ r[k]
    return peak


@njit(cache=True)
def _held_saturated_run(Ad, Bd, r, every, k4, u_max, i_tail):
    """Max ``|q - y_d|`` from step ``i_tail`` on, ``u = sat(k4 (chi4 - q_m'))`` held for ``every`` steps."""
    n = Ad.shape[0]
    x = np.zeros(n)
    xn = np.zeros(n)
    u = 0.0
    worst = 0.0
    for k in range(r.shape[0]):
        if k % every == 0:
            u = min(max(k4 * (x[6] - x[3]), -u_max), u_max)
        if k >= i_tail:
            worst = max(worst, abs(x[0] - r[k, 0]))
        for i in range(n):
            acc = Bd[i, 0] * r[k, 0] + Bd[i, 1] * r[k, 1] + Bd[i, 2] * u
            for j in range(n):
                acc += Ad[i, j] * x[j]
            xn[i] = acc
        x[:] = xn
    return worst


def saturated_tail_error(plant: PlantParams, gains, reference, u_max: float, hold: float,
                         t_end: float = SAT_T_END, tail: float = SAT_TAIL, dt: float = 4e-3) -> float:
    """Tracking error the linear loop is left with once saturation and the hold have done their worst, rad.

    The linearised closed loop of :func:`closed_loop_matrix` from rest along ``y_d``,
    with the command ``u = sat(-k4 z4)`` (limit ``u_max``) updated only every
    ``hold`` s and held in between (the rule's update budget), the filters and the
    plant continuous: the largest ``|q - y_d|`` over the last ``tail`` s of
    ``t_end``. A loop whose start-up transient saturates the actuator but that
    recovers gives about its unsaturated error; one that falls into a saturated
    limit cycle gives an error of the order of the reference (rad).
    """
    k4 = gains[3]
    A = closed_loop_matrix(plant, gains)
    A[3, 3] += k4 / plant.J  # the command enters as an input, held
    A[3, 6] -= k4 / plant.J
    b0, b1 = _ref_columns(gains)
    bu = np.zeros(7)
    bu[3] = 1.0 / plant.J
    Ad, Bd = _zoh(A, np.column_stack([b0, b1, bu]), dt)
    t = np.arange(0.0, t_end, dt)
    amp, w, ph = (np.asarray(v, dtype=float)[:, None] for v in
                  (reference.amplitudes, reference.omegas, reference.phases))
    r = np.column_stack([reference.offset + (amp * np.sin(w * t + ph)).sum(0),
                         (amp * w * np.cos(w * t + ph)).sum(0)])
    every = max(1, int(round(hold / dt)))
    i_tail = int(round((t_end - tail) / dt))
    return float(_held_saturated_run(np.ascontiguousarray(Ad), np.ascontiguousarray(Bd), r, every,
                                     float(k4), float(u_max), i_tail))


@dataclass(frozen=True)
class LoopChoice:
    """The loop rates the rule chose and what the linear model predicts for them.

    ``saturated_error`` is :func:`saturated_tail_error` (rad); ``peak_command``
    the unsaturated loop's peak command from rest (N m, for information).
    """

    gains: tuple[float, ...]
    rates: tuple[float, ...]
    margin: float
    hold_radius: float
    error: float
    peak_command: float
    meets: bool
    saturated_error: float = math.nan


def choose_loops(plant: PlantParams, u_max: float, reference, hold: float, grid: str = "wide") -> LoopChoice:
    """Scan the candidate loop rates; keep the most accurate one the linear model accepts.

    The candidates are every combination of the ``grid``'s (:data:`GRIDS`)
    outer loops, ``k2``, ``omega3`` and ``omega4`` (``"wide"``: :data:`OUTER`,
    :data:`K2S`, :data:`OMEGA3`, :data:`OMEGA4`, 1050 candidates). Accepted: every closed-loop
    eigenvalue has real part below -0.2 1/s, the loop held over ``hold`` s has
    spectral radius <= 0.97, the predicted error is <= :data:`ERR_GOAL`, and the
    loop with its command saturated at ``u_max`` and held for ``hold`` s
    recovers from its start-up transient (:func:`saturated_tail_error` <=
    :data:`ERR_GOAL`). Candidates are tried most accurate first (the two
    eigenvalue tests of all of them at once, the two held-loop tests lazily);
    without an accepted one, the least-violating one (the largest of the two
    errors over :data:`ERR_GOAL`).
    """
    check_choice("grid", grid, tuple(GRIDS))
    outer, k2s, omega3s, omega4s = GRIDS[grid]
    cands = [(k1, tau2, k2, w3, w4) for k1, tau2 in outer for k2 in k2s for w3 in omega3s for w4 in omega4s]
    gains = [loop_gains(plant, *r) for r in cands]
    As = np.stack([closed_loop_matrix(plant, g) for g in gains])
    margins = -np.linalg.eigvals(As).real.max(axis=1)
    errs = _predicted_errors(As, gains, reference)
    i_least = int(np.argmax(margins))
    least = (float(errs[i_least]), float(margins[i_least]), gains[i_least], cands[i_least])
    stable = [(float(errs[i]), float(margins[i]), gains[i], cands[i]) for i in np.flatnonzero(margins > 0.2)]
    stable.sort(key=lambda c: c[0])  # most accurate first; check the expensive goals lazily
    best = None
    for err, margin, g, rates in stable:
        hr = held_loop_radius(plant, g, hold)
        if hr > 0.97:
            viol, es = 1e9 + hr, math.nan
        else:
            es = saturated_tail_error(plant, g, reference, u_max, hold)
            viol = max(err, es) / ERR_GOAL
            if viol <= 1.0:
                pk = predicted_peak_command(plant, g, reference)
                return LoopChoice(g, rates, margin, hr, err, pk, True, es)
        if best is None or viol < best[0]:
            best = (viol, (g, rates, margin, hr, err, es))
    if best is None:  # no candidate stable on the linear model: the least unstable one, flagged
        err, margin, g, rates = least
        return LoopChoice(g, rates, margin, math.nan, err, math.nan, False)
    g, rates, margin, hr, err, es = best[1]
    pk = predicted_peak_command(plant, g, reference) if math.isfinite(es) else math.nan
    return LoopChoice(g, rates, margin, hr, err, pk, False, es)


def torque_scaled(controller, trigger, c: float):
    """``(controller, trigger)`` with ETABTC's torque-like constants scaled for torques ``c`` times larger.

    The rule's similarity (docs/robot.md, section 2): ``sigma3`` scales like ``sqrt(c)``, trigger
    (54)'s ``eps_s``, ``a`` and ``a1`` like ``c``; ``k4`` is chosen from the loop rates, not here.
    The per-joint design (:mod:`flexjoint.joint_design`) applies the same laws per joint.
    """
    ctrl = replace(controller, sigma3=controller.sigma3 * math.sqrt(c))
    trig = replace(trigger, eps_s=trigger.eps_s * c, a=trigger.a * c, a1=trigger.a1 * c)
    return ctrl, trig


@dataclass(frozen=True)
class DesignRule:
    """The constants the rule produced (for the docs, tests and the written scenario).

    Attributes
    ----------
    knowledge : str
        ``"none"``, ``"rough"`` or ``"exact"``.
    c : float
        Torque scale (1 for ``none``).
    changes : dict
        Dotted config keys set on the anchor.
    loops : LoopChoice or None
        The loop choice (``rough``/``exact``).
    """

    knowledge: str
    c: float
    changes: dict
    loops: LoopChoice | None = None


#: Number of actuator updates the design budgets over the horizon (the issue's target).
UPDATE_BUDGET = 500
#: Adaptive gains of the rule: (29), (44), (53) kept but negligible (measured: larger ones diverge).
SIGMA_OFF = 1e-9


def design(
    cfg: Config, knowledge: str = "rough", nominal: PlantParams | None = None, antiwindup: str = "none",
    grid: str = "wide",
) -> tuple[Config, DesignRule]:
    """A complete ETABTC scenario for ``cfg``'s plant, reference and actuator.

    Parameters
    ----------
    cfg : Config
        The scenario whose ``plant`` holds the values the user knows (for
        ``rough`` these are the nominal values) and whose ``saturation``,
        ``reference`` and ``sim`` are kept.
    knowledge : {"none", "rough", "exact"}
        How much is known (module docstring).
    nominal : PlantParams, optional
        Plant values the rule uses instead of ``cfg.plant`` (the suite uses it
        to design from perturbed values while the scenario keeps the true plant).
    antiwindup : {"none", "freeze", "auxiliary"}
        Saturation-aware adaptation of ETABTC (:mod:`flexjoint.controllers.etabtc`):
        ``aw_u_max`` is ``saturation.u_max``, ``aw_gain`` the nominal ``1/J``,
        ``aw_c`` the nominal rotor-velocity loop rate ``(k4 + B)/J``.
    grid : {"wide", "compact"}
        The candidate loop rates :func:`choose_loops` scans (:data:`GRIDS`).

    Returns
    -------
    Config
        ``cfg`` with an ETABTC controller, trigger (54) and sample period.
    DesignRule
        What was set.
    """
    from .presets import load_preset
    from .reference import SumOfSines

    check_choice("--knowledge", knowledge, KNOWLEDGE)
    check_choice("--antiwindup", antiwindup, ("none", "freeze", "auxiliary"))
    if not isinstance(cfg, Config):
        raise ConfigError("config", f"design needs a Config (got {type(cfg).__name__})")
    anchor = load_preset(ANCHOR)
    ctrl, trig = anchor.controller, anchor.trigger
    nom = nominal or cfg.plant
    c = 1.0 if knowledge == "none" else torque_scale(cfg, nominal)
    if not (math.isfinite(c) and c > 0.0):
        raise ConfigError("plant", f"the peak inverse-dynamics torque along y_d is {c!r} times the anchor's")
    loops = None
    if knowledge != "none":
        if not isinstance(cfg.reference, SumOfSines):
            raise ConfigError("reference.kind", "the design rule needs a sines reference")
        hold = cfg.sim.t_end / UPDATE_BUDGET
        loops = choose_loops(nom, cfg.saturation.u_max, cfg.reference, hold, grid)
        k1, k2, k3, k4, tau2, tau3, tau4 = loops.gains
        ctrl = replace(ctrl, k1=k1, k2=k2, k3=k3, k4=k4, tau=tau2, tau2=tau2, tau3=tau3, tau4=tau4,
                       sigma1=SIGMA_OFF, sigma2=SIGMA_OFF, sigma3=SIGMA_OFF)
        ctrl, trig = torque_scaled(ctrl, trig, c)
        trig = replace(trig, min_inter_event=hold * 1.0001)
    if antiwindup != "none":
        ctrl = replace(ctrl, antiwindup=antiwindup, aw_u_max=cfg.saturation.u_max, aw_gain=1.0 / nom.J,
                       aw_c=(ctrl.k4 + nom.B) / nom.J)
    sim = replace(cfg.sim, sample_period=anchor.sim.sample_period, h=min(cfg.sim.h, anchor.sim.h),
                  controller_integration=anchor.sim.controller_integration)
    out = cfg.replace(controller=ctrl, trigger=trig, sim=sim,
                      description=f"ETABTC by flexjoint design --knowledge {knowledge}")
    keys = ("k1", "k2", "k3", "k4", "tau2", "tau3", "tau4", "sigma1", "sigma2", "sigma3")
    changes = {f"controller.{k}": getattr(ctrl, k) for k in keys}
    changes |= {f"trigger.{k}": getattr(trig, k) for k in ("eps_s", "a", "a1", "min_inter_event")}
    return out, DesignRule(knowledge, c, changes, loops)


# ---------------------------------------------------------------------------
# CLI: flexjoint design
# ---------------------------------------------------------------------------
def add_cli(subparsers) -> None:
    """Register ``flexjoint design``."""
    from .cliargs import add_scenario_args

    p = subparsers.add_parser(
        "design", help="write an ETABTC scenario for your plant (docs/robot.md)",
        description="From a scenario (preset or TOML) whose plant.* values describe your robot "
                    "(nominal values for --knowledge rough), write a complete runnable ETABTC scenario "
                    "(trigger (54)) to --out FILE.toml.")
    add_scenario_args(p)
    p.add_argument("--knowledge", default="rough", choices=KNOWLEDGE,
                   help="what you know of the plant (default rough)")
    p.add_argument("--antiwindup", default="none", choices=("none", "freeze", "auxiliary"),
                   help="saturation-aware adaptation (default none)")
    p.add_argument("--refine", type=int, default=0, metavar="N",
                   help="then refine the constants by a short tune of N closed-loop runs on the scenario "
                        "as given (--knowledge exact only; default 0: off; docs/robot.md)")
    p.add_argument("--workers", type=int, default=None, metavar="W",
                   help="local worker processes of --refine (default: every core)")
    p.add_argument("--out", required=True, metavar="FILE.toml", help="scenario file to write")
    p.set_defaults(handler=_cmd_design)


def design_scenario(args) -> Config:
    """The scenario ``flexjoint design`` starts from, after checking ``--out`` (one link or several)."""
    if not str(args.out).endswith(".toml"):
        raise ConfigError("--out", f"must be a .toml file name (got {args.out!r})")
    return scenario_from_args(args)


def _cmd_design(args, cfg: Config | None = None) -> int:
    out = args.out
    cfg = design_scenario(args) if cfg is None else cfg
    if isinstance(args.refine, bool) or args.refine < 0 or 0 < args.refine < 10:
        raise ConfigError("--refine", f"must be 0 (off) or a number of runs >= 10 (got {args.refine})")
    if args.refine and args.knowledge != "exact":
        raise ConfigError("--refine", f"needs --knowledge exact: it tunes on the plant as given (got "
                                      f"--knowledge {args.knowledge})")
    designed, rule = design(cfg, args.knowledge, antiwindup=args.antiwindup)
    print(f"design {rule.knowledge}: torque scale c = {rule.c:.4g}; "
          + ", ".join(f"{k} = {v:.4g}" for k, v in rule.changes.items()))
    if rule.loops is not None:
        lp = rule.loops
        print(f"linear model: margin {lp.margin:.3g} 1/s, held-loop radius {lp.hold_radius:.3f}, "
              f"predicted error {lp.error:.3g} rad, {lp.saturated_error:.3g} rad saturated and held, "
              f"peak command {lp.peak_command:.3g} N m"
              + ("" if lp.meets else " (no candidate met every goal: least-violating one kept)"))
    if args.refine:
        # the jobs machinery (process pool, scipy.optimize) only when --refine is asked for: design
        # itself stays a few-second command
        from .design_refine import refine

        ref = refine(designed, budget=args.refine, seed=0, workers=args.workers)
        s, b = ref.result.start_eval, ref.result.best_eval
        print(f"refined by {ref.result.n_evaluations} runs: rms_z1 {s['rms_z1']:.4g} -> "
              f"{b['rms_z1']:.4g} rad, tail {s['max_abs_z1_tail']:.4g} -> "
              f"{b['max_abs_z1_tail']:.4g} rad, updates {s['updates']:.0f} -> {b['updates']:.0f}; "
              + ("meets the suite's tail and update targets" if ref.meets else "still misses them"))
        designed = ref.config
    write_text_atomic(out, dumps_config(designed))
    rep = check(designed)
    print(f"check: {rep.verdict}")
    print(f"wrote {out}")
    return 0
