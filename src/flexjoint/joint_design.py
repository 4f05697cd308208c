"""The single-link design rule applied per joint: ``flexjoint design`` on a robot of ``n`` joints.

Decentralised ETABTC (:mod:`flexjoint.controllers.decentralised`) runs one
single-joint ETABTC per joint, and treats the coupling through the links as
part of that joint's unknown dynamics. This module gives every joint the
constants that :func:`flexjoint.robot_design.design` (the single-link rule,
docs/robot.md) chooses for a *single-link equivalent* of that joint, built from
the robot's own time scales along the scenario's reference (docs/multijoint.md,
"The per-joint design rule"):

* link inertia ``M L^2`` (``L = 1``), by ``inertia``: ``"free"`` (default)
  the smallest ``1 / (M^-1)_jj(q_d(t))`` along the reference, the inertia
  joint ``j``'s spring moves when the other links are free (the fastest
  spring mode it can see); ``"held"`` the largest diagonal entry
  ``M_jj(q_d(t))``, the inertia it moves when the other links are held (the
  slowest). On the two-link arm the two differ 8x for each joint (the links
  are strongly coupled); on both shipped robots ``"free"`` did better
  (docs/multijoint.md);
* gravity ``M g L``: the largest ``|g_j(q_d(t))|`` along the reference (the
  gravity torque bound, N m), as ``g = max |g_j| / max M_jj``; the rule's
  linearisation then carries a gravity stiffness of that size;
* ``K_j``, ``J_j``, ``B_j`` and the link viscous friction ``fv_j``: the
  joint's own;
* the operating point: the pose ``q0`` of the reference's offsets, its
  static torque ``tau0 = g(q0)`` (N m), the rotor angle ``theta0 = q0 +
  tau0/K`` that holds it. Each joint's law runs about it (the decentralised
  controller's ``q0``, ``theta0``, ``u0``,
  :mod:`flexjoint.controllers.decentralised`): ETABTC's virtual controls
  (28), (43) command rotor angles near zero, so without it a joint whose
  reference sits far from 0 or whose spring carries a large static torque
  starts with a rotor error of that size (on the two-link preset's plant the
  designed loop then diverged within 0.2 s);
* the actuator: what is left for the law, ``u_max_j - |tau0_j|``;
* the reference: joint ``j``'s sums of sines about 0 (the same amplitudes,
  frequencies and phases: the motion about the operating point);
* the torque scale: the rule scales its torque-like constants by ``c``, the
  plant's peak exact inverse-dynamics torque over the anchor's. Here the
  torque is the one the joint's law has to produce, ``max |u_j - tau0_j|``,
  from the *robot's* exact inverse dynamics along ``q_d`` (q is a flat output,
  :func:`flexjoint.robots.elastic.flat_inputs`; it includes the coupling);
  the equivalent's own peak differs, so its torque-like constants are
  rescaled by the ratio (:func:`flexjoint.robot_design.torque_scaled`).

The design answers from these numbers alone (no simulation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .config import Config, dumps_config
from .controllers.decentralised import Decentralised
from .errors import ConfigError, check_choice
from .feasibility import inverse_dynamics_along
from .io import write_text_atomic
from .plant import Friction, PlantParams
from .reference import PerJoint, SumOfSines
from .robot_design import KNOWLEDGE, DesignRule, design, design_scenario, torque_scaled
from .robots.elastic import flat_inputs, rigid_terms
from .saturation import Saturation
from .triggers.actuators import PerActuator

__all__ = ["JointScales", "JointDesign", "joint_scales", "equivalent_scenario",
           "design_joints", "N_POINTS", "INERTIAS"]

#: Points of the grid over ``[0, t_end]`` on which the reference's time scales are taken.
#: 2001 points (10 ms at 20 s) resolve the peaks of sines of a few rad/s to about 1e-4 relative.
N_POINTS = 2001


@dataclass(frozen=True)
class JointScales:
    """One joint's numbers along the reference (the inputs of its single-link equivalent).

    Attributes
    ----------
    inertia, inertia_min : float
        Largest and smallest ``M_jj(q_d(t))``, kg m^2.
    apparent, apparent_min : float
        Largest and smallest ``1 / (M^-1)_jj(q_d(t))``, kg m^2: the inertia joint
        ``j``'s spring moves when the other links are free (``M_jj`` when they are held).
    gravity : float
        Largest ``|g_j(q_d(t))|``, N m.
    q0, tau0 : float
        The operating point: joint angle of the reference's offset (rad) and the
        static torque ``g_j(q0)`` there (N m).
    peak_torque : float
        Largest ``|u_j|`` of the robot's exact inverse dynamics along ``q_d``, N m.
    peak_law_torque : float
        Largest ``|u_j - tau0|``: what the joint's law has to add to ``u0``, N m.
    K, J, B, fv : float
        Stiffness (N m/rad), rotor inertia (kg m^2), rotor damping and link
        viscous friction (N m s/rad) of the joint.
    u_max : float
        The actuator's limit, N m.
    """

    inertia: float
    inertia_min: float
    apparent: float
    apparent_min: float
    gravity: float
    q0: float
    tau0: float
    peak_torque: float
    peak_law_torque: float
    K: float
    J: float
    B: float
    fv: float
    u_max: float

    @property
    def spring_frequency(self) -> float:
        """``sqrt(K / max M_jj)``, rad/s: the slowest link-spring mode of the joint."""
        return math.sqrt(self.K / self.inertia)

    @property
    def theta0(self) -> float:
        """Rotor angle that holds the static torque at the operating point, ``q0 + tau0/K``, rad."""
        return self.q0 + self.tau0 / self.K

    @property
    def u_law(self) -> float:
        """Torque left to the joint's law about the operating point, ``u_max - |tau0|``, N m."""
        return self.u_max - abs(self.tau0)

    @property
    def rotor_time_constant(self) -> float:
        """``J / B``, s (``inf`` without rotor damping)."""
        return self.J / self.B if self.B > 0.0 else math.inf


@dataclass(frozen=True)
class JointDesign:
    """What the per-joint rule produced.

    Attributes
    ----------
    knowledge : str
        ``"none"``, ``"rough"`` or ``"exact"``.
    scales : tuple of JointScales
        Each joint's numbers.
    rules : tuple of DesignRule
        The single-link rule's output on each joint's equivalent.
    torque_ratios : tuple of float
        Each joint's peak robot torque over its equivalent's peak torque (1 for ``none``).
    """

    knowledge: str
    scales: tuple[JointScales, ...]
    rules: tuple[DesignRule, ...]
    torque_ratios: tuple[float, ...]


def _robot_plant(cfg: Config):
    pl = cfg.plant
    if not (hasattr(pl, "joint_plant") and hasattr(pl, "robot")):
        raise ConfigError("plant.kind", f"the per-joint design needs a robot plant kind (two-link, urdf); "
                                        f"got {pl.NAME!r}")
    return pl


def _sines(cfg: Config) -> tuple[SumOfSines, ...]:
    ref = cfg.reference
    if not isinstance(ref, PerJoint):
        raise ConfigError("reference.kind",
                          f"the per-joint design needs kind = 'per-joint' (got {ref.NAME!r})")
    for i, r in enumerate(ref.joints):
        if not isinstance(r, SumOfSines):
            raise ConfigError(f"reference.joints[{i}].kind",
                              f"the design rule needs a sines reference (got {r.NAME!r})")
    return tuple(ref.joints)


def _u_max(cfg: Config, n: int) -> tuple[float, ...]:
    sat = cfg.saturation
    if sat.kind == "none":
        raise ConfigError("saturation.kind", "the design rule needs an actuator limit u_max (got 'none')")
    um = sat.u_max
    return tuple(float(v) for v in um) if isinstance(um, tuple | list) else (float(um),) * n


def joint_scales(cfg: Config, n_points: int = N_POINTS) -> tuple[JointScales, ...]:
    """Every joint's inertia, gravity bound and peak inverse-dynamics torque along ``y_d``.

    Parameters
    ----------
    cfg : Config
        A scenario with a robot plant (``two-link``, ``urdf``) and a
        ``per-joint`` reference of sines.
    n_points : int
        Grid points over ``[0, sim.t_end]`` (>= 2).

    Returns
    -------
    tuple of JointScales
        One per joint, in joint order.
    """

    pl = _robot_plant(cfg)
    _sines(cfg)
    n = pl.n_joints
    u_max = _u_max(cfg, n)
    if isinstance(n_points, bool) or not isinstance(n_points, int) or n_points < 2:
        raise ConfigError("n_points", f"must be an integer >= 2 (got {n_points!r})")
    ts = np.linspace(0.0, cfg.sim.t_end, n_points)
    d = np.array([cfg.reference(t) for t in ts])  # (N, n, 5): q_d and its derivatives 1..4
    r = pl.robot().record()
    derivs = np.ascontiguousarray(d[:, :, :5].transpose(0, 2, 1))
    states, u = np.zeros((n_points, 4 * n)), np.zeros((n_points, n))
    flat_inputs(r, derivs, states, u)
    mdiag, grav, mapp = np.zeros((n_points, n)), np.zeros((n_points, n)), np.zeros((n_points, n))
    mass, bias, v0 = np.zeros((n, n)), np.zeros(n), np.zeros(n)
    for k in range(n_points):
        rigid_terms(r, np.ascontiguousarray(d[k, :, 0]), v0, mass, bias)  # bias at q' = 0: g(q)
        mdiag[k] = np.diag(mass)
        mapp[k] = 1.0 / np.diag(np.linalg.inv(mass))
        grav[k] = bias
    q0 = np.array([r_j.offset for r_j in cfg.reference.joints])
    rigid_terms(r, q0, v0, mass, bias)
    tau0 = bias.copy()
    if not (np.isfinite(u).all() and np.isfinite(mdiag).all() and np.isfinite(grav).all()):
        raise ConfigError("plant", "the exact inverse dynamics along the reference is not finite")
    return tuple(
        JointScales(inertia=float(mdiag[:, j].max()), inertia_min=float(mdiag[:, j].min()),
                    apparent=float(mapp[:, j].max()), apparent_min=float(mapp[:, j].min()),
                    gravity=float(np.abs(grav[:, j]).max()), q0=float(q0[j]), tau0=float(tau0[j]),
                    peak_torque=float(np.abs(u[:, j]).max()),
                    peak_law_torque=float(np.abs(u[:, j] - tau0[j]).max()),
                    K=float(pl.K[j]), J=float(pl.J[j]), B=float(pl.B[j]), fv=float(pl.fv[j]),
                    u_max=u_max[j])
        for j in range(n))


#: Which inertia the equivalent link gets (:class:`JointScales`): ``"held"`` the largest ``M_jj``,
#: ``"free"`` the smallest ``1 / (M^-1)_jj``.
INERTIAS = ("held", "free")


def equivalent_scenario(cfg: Config, j: int, s: JointScales, inertia: str = "free") -> Config:
    """Joint ``j``'s single-link equivalent (module docstring): the scenario the single-link rule sees.

    Plant ``M`` = the equivalent inertia of ``inertia`` (``"free"``, the default: the smallest
    ``1/(M^-1)_jj``; ``"held"``: the largest ``M_jj``), ``L = 1``, ``g = max |g_j| / M``, the joint's
    ``K``, ``J``, ``B`` and viscous link friction; its reference about 0; the
    actuator limit ``u_max - |tau0|``; ``cfg``'s sim options; the single-link
    defaults elsewhere.
    """
    ref = _sines(cfg)[j]
    if not s.u_law > 0.0:
        raise ConfigError(f"saturation.u_max[{j}]",
                          f"{s.u_max:.4g} N m does not hold the static torque {s.tau0:.4g} N m of "
                          f"joint {j + 1} at the reference's offsets")
    check_choice("--inertia", inertia, INERTIAS)
    m = s.inertia if inertia == "held" else s.apparent_min
    plant = PlantParams(M=m, L=1.0, g=s.gravity / m, K=s.K, J=s.J, B=s.B,
                        friction=Friction(kind="viscous", viscous=s.fv))
    return Config(name=f"{cfg.name}-joint{j + 1}", plant=plant,
                  saturation=Saturation(kind=cfg.saturation.kind, u_max=s.u_law),
                  reference=replace(ref, offset=0.0),
                  sim=replace(cfg.sim, x0=(0.0, 0.0, 0.0, 0.0), x0_mode="given"))


def design_joints(cfg: Config, knowledge: str = "rough", antiwindup: str = "none",
                  n_points: int = N_POINTS, inertia: str = "free") -> tuple[Config, JointDesign]:
    """A complete decentralised ETABTC scenario for ``cfg``'s robot, each joint by the single-link rule.

    Parameters
    ----------
    cfg : Config
        The scenario: a robot plant (its values the ones the user knows), a
        ``per-joint`` sines reference, a saturation with ``u_max``; its plant,
        saturation and reference are kept.
    knowledge : {"none", "rough", "exact"}
        As for one link (:func:`flexjoint.robot_design.design`); ``none`` gives
        every joint the anchor's constants unchanged.
    antiwindup : {"none", "freeze", "auxiliary"}
        Passed to the single-link rule per joint (``aw_u_max`` the torque left to the law).
    n_points : int
        Grid of :func:`joint_scales`.
    inertia : {"held", "free"}
        The equivalent link's inertia (:data:`INERTIAS`).

    Returns
    -------
    Config
        ``cfg`` with ``controller.kind = "decentralised"`` (one ETABTC per
        joint), ``trigger.kind = "per-actuator"`` ((54) per actuator) and the
        rule's sample period and step.
    JointDesign
        The per-joint numbers and rules.
    """
    check_choice("--knowledge", knowledge, KNOWLEDGE)
    check_choice("--antiwindup", antiwindup, ("none", "freeze", "auxiliary"))
    check_choice("--inertia", inertia, INERTIAS)
    if not isinstance(cfg, Config):
        raise ConfigError("config", f"design needs a Config (got {type(cfg).__name__})")
    scales = joint_scales(cfg, n_points)
    ctrls, trigs, rules, ratios = [], [], [], []
    sim = None
    for j, s in enumerate(scales):
        eq = equivalent_scenario(cfg, j, s, inertia)
        # the single-link rule's earlier 256-point grid: the 1050-point one makes the UR5 design track
        # far worse (robot_design.GRIDS)
        out, rule = design(eq, knowledge, antiwindup=antiwindup, grid="compact")
        ctrl, trig = out.controller, out.trigger
        ratio = 1.0
        if knowledge != "none":
            _, u_eq, _, _ = inverse_dynamics_along(eq)
            ratio = s.peak_law_torque / float(np.abs(u_eq).max())
            if not (math.isfinite(ratio) and ratio > 0.0):
                raise ConfigError("plant", f"joint {j + 1}: peak torque ratio {ratio!r} to its equivalent")
            ctrl, trig = torque_scaled(ctrl, trig, ratio)
        ctrls.append(ctrl)
        trigs.append(trig)
        rules.append(rule)
        ratios.append(ratio)
        sim = out.sim
    assert sim is not None
    sim = replace(cfg.sim, h=sim.h, sample_period=sim.sample_period,
                  controller_integration=sim.controller_integration)
    designed = cfg.replace(
        controller=Decentralised(joints=tuple(ctrls), q0=tuple(s.q0 for s in scales),
                                 theta0=tuple(s.theta0 for s in scales), u0=tuple(s.tau0 for s in scales)),
        trigger=PerActuator(actuators=tuple(trigs)), sim=sim,
        description=f"decentralised ETABTC by flexjoint design --knowledge {knowledge} (per joint)")
    return designed, JointDesign(knowledge, scales, tuple(rules), tuple(ratios))


# ---------------------------------------------------------------------------
# CLI: flexjoint design on a robot of several joints
# ---------------------------------------------------------------------------
def add_cli_dispatch(subparsers) -> None:
    """Route ``flexjoint design`` on a plant of several joints to :func:`design_joints`.

    The ``design`` command is :mod:`flexjoint.robot_design`'s; this wraps its
    handler: a scenario with one joint goes to it unchanged, one with several
    joints to :func:`_cmd_design_joints` (same flags).
    """
    p = subparsers.choices["design"]
    single = p.get_default("handler")
    p.add_argument("--inertia", default=None, choices=INERTIAS,
                   help="robots of several joints: each joint's equivalent link inertia, the smallest "
                        "1/(M^-1)_jj (free, default) or the largest M_jj (held) along the reference "
                        "(docs/multijoint.md)")

    def handler(args) -> int:
        cfg = design_scenario(args)
        if args.workers is not None and not args.refine:
            raise ConfigError("--workers", "sets the processes of --refine; give --refine N too")
        if cfg.n_joints == 1:
            if args.inertia is not None:
                raise ConfigError("--inertia", "applies to robots of several joints (this plant has one)")
            return single(args, cfg)
        if args.refine:
            raise ConfigError("--refine", "refines a single-link design; a robot of several joints is "
                                          "designed per joint without it")
        args.inertia = args.inertia or "free"
        return _cmd_design_joints(args, cfg)

    p.set_defaults(handler=handler)


def _cmd_design_joints(args, cfg: Config) -> int:
    designed, jd = design_joints(cfg, args.knowledge, antiwindup=args.antiwindup, inertia=args.inertia)
    write_text_atomic(args.out, dumps_config(designed))
    print(f"design {jd.knowledge}, per joint ({len(jd.scales)} joints):")
    for j, (s, rule, ratio) in enumerate(zip(jd.scales, jd.rules, jd.torque_ratios, strict=True)):
        m = s.inertia if args.inertia == "held" else s.apparent_min
        print(f"joint {j + 1}: max M_jj {s.inertia:.4g} kg m^2, min 1/(M^-1)_jj {s.apparent_min:.4g} kg m^2, "
              f"sqrt(K/I) {math.sqrt(s.K / m):.4g} rad/s with I the {args.inertia} one, "
              f"J/B {s.rotor_time_constant:.4g} s, max |g_j| {s.gravity:.4g} N m, operating point "
              f"q0 {s.q0:.4g} rad, tau0 {s.tau0:.4g} N m, peak law torque {s.peak_law_torque:.4g} of "
              f"{s.u_law:.4g} N m; " + ", ".join(f"{k} = {v:.4g}" for k, v in rule.changes.items())
              + (f" (torque-like constants x {ratio:.4g})" if ratio != 1.0 else "")
              + ("" if rule.loops is None or rule.loops.meets
                 else " (linear model: no candidate met every goal)"))
    print(f"wrote {args.out}")
    return 0
