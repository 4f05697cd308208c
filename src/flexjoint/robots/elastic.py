"""Robots with elastic joints: Spong's reduced model, compiled RHS, RK4 and exact inverse dynamics.

With n joints, link positions ``q``, rotor positions ``theta`` (rotor angle
reflected through the gear, rad) and the physical spring sign (Spong 1987,
"Modeling and control of elastic joint robots", ASME J. Dyn. Syst. Meas.
Control 109(4), 310-319; the reduced model neglects the rotors' gyroscopic
coupling)::

    M(q) q'' + C(q, q') q' + g(q) + F(q') = K (theta - q)      (link side)
    J theta'' + B theta' + K (theta - q)  = u                   (rotor side)

with diagonal stiffness ``K``, rotor inertia ``J`` and rotor damping ``B``,
link friction per joint ``F_i(q_i') = fv_i q_i' + fc_i tanh(q_i'/eps_i)``.

**State order** (length ``4 n``): ``x = [q_1..q_n, q'_1..q'_n, theta_1..theta_n,
theta'_1..theta'_n]``; input ``u`` (length n), N m. For n = 1 this is the
single-link plant's ``[q, q_dot, q_m, q_m_dot]``.

The rigid-body part is a registered *kind*: ``"two-link"`` (closed form,
:mod:`flexjoint.robots.twolink`) or ``"chain"`` (RNEA/CRBA/ABA on a URDF chain,
:mod:`flexjoint.robots.chain`). :class:`ElasticRobot` is the component (a
frozen dataclass); :meth:`ElasticRobot.record` builds the typed record
:class:`RobotRecord` passed to the compiled functions ``rhs``, ``rk4_step``,
``simulate_open_loop`` and ``flat_inverse_dynamics``.

**Exact inverse dynamics (q is a flat output).** Given ``q_d(t)`` and its
derivatives up to order 4, ``tau_s = M q'' + C q' + g + F`` is the spring
torque, ``theta = q + K^-1 tau_s`` and
``u = J theta'' + B theta' + K (theta - q)``; ``theta''`` needs ``tau_s''``.
The derivatives of the rigid-body torque come in closed form for the
two-link arm and from the RNEA on jets (forward-mode differentiation in
time, exact to rounding) for chains.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numba import njit
from numba.core.errors import TypingError
from numba.extending import overload

from ..errors import ConfigError
from . import chain as _chain
from . import twolink as _twolink
from .chain import ChainRecord, chain_record
from .twolink import TwoLinkArm, TwoLinkRecord, twolink_record
from .urdf import Chain, parse_urdf

__all__ = [
    "ElasticJoints",
    "ElasticRobot",
    "RobotRecord",
    "RIGID_KINDS",
    "rhs",
    "rk4_step",
    "simulate_open_loop",
    "flat_inverse_dynamics",
    "flat_inputs",
    "rigid_terms",
    "state_names",
]

RIGID_KINDS = {"two-link": 0, "chain": 1}  # integer codes (reported in the record)

# compiled record type of each rigid-body kind: the compiled dispatch selects the
# implementation from the record's type when it compiles (no run-time branch)
RIGID_RECORDS = {"two-link": TwoLinkRecord, "chain": ChainRecord}


def _per_joint(field: str, value, n: int, *, positive: bool) -> tuple[float, ...]:
    vals = (value,) * n if isinstance(value, int | float) and not isinstance(value, bool) else tuple(value)
    if len(vals) != n:
        raise ConfigError(field, f"needs {n} values, one per joint (got {len(vals)})")
    out = []
    for i, v in enumerate(vals):
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise ConfigError(f"{field}[{i}]", f"must be a finite number (got {v!r})")
        if (positive and v <= 0.0) or v < 0.0:
            raise ConfigError(f"{field}[{i}]", f"must be {'> 0' if positive else '>= 0'} (got {v!r})")
        out.append(float(v))
    return tuple(out)


@dataclass(frozen=True)
class ElasticJoints:
    """Per-joint elasticity, rotor and friction parameters (SI units).

    Each field is a tuple with one value per joint (a scalar is broadcast by
    :meth:`broadcast`).

    Parameters
    ----------
    stiffness : tuple of float
        Joint stiffness ``K_i`` > 0, N m/rad.
    rotor_inertia : tuple of float
        Rotor inertia ``J_i`` > 0 reflected to the link side, kg m^2.
    rotor_damping : tuple of float
        Rotor viscous damping ``B_i`` >= 0, N m s/rad.
    link_viscous : tuple of float
        Link viscous friction ``fv_i`` >= 0, N m s/rad.
    link_coulomb : tuple of float
        Link smooth Coulomb level ``fc_i`` >= 0, N m.
    coulomb_eps : tuple of float
        Velocity scale of the ``tanh`` smoothing ``eps_i`` > 0, rad/s.
    """

    stiffness: tuple[float, ...]
    rotor_inertia: tuple[float, ...]
    rotor_damping: tuple[float, ...]
    link_viscous: tuple[float, ...]
    link_coulomb: tuple[float, ...]
    coulomb_eps: tuple[float, ...]

    @classmethod
    def broadcast(
        cls,
        n: int,
        stiffness=100.0,
        rotor_inertia=0.5,
        rotor_damping=1.0,
        link_viscous=0.0,
        link_coulomb=0.0,
        coulomb_eps=0.01,
    ) -> ElasticJoints:
        """Build with scalars broadcast to ``n`` joints; validates every value."""
        return cls(
            _per_joint("joints.stiffness", stiffness, n, positive=True),
            _per_joint("joints.rotor_inertia", rotor_inertia, n, positive=True),
            _per_joint("joints.rotor_damping", rotor_damping, n, positive=False),
            _per_joint("joints.link_viscous", link_viscous, n, positive=False),
            _per_joint("joints.link_coulomb", link_coulomb, n, positive=False),
            _per_joint("joints.coulomb_eps", coulomb_eps, n, positive=True),
        )

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.stiffness)


class ElasticRecord(NamedTuple):
    """Compiled record of :class:`ElasticJoints`; field names as in the dataclass."""

    stiffness: np.ndarray
    rotor_inertia: np.ndarray
    rotor_damping: np.ndarray
    link_viscous: np.ndarray
    link_coulomb: np.ndarray
    coulomb_eps: np.ndarray


class RobotRecord(NamedTuple):
    """Everything the compiled elastic-robot functions need.

    ``kind`` is the code from :data:`RIGID_KINDS`; ``rigid`` is the rigid-body
    record of that kind (its type, from :data:`RIGID_RECORDS`, selects the
    compiled implementation). ``w_*`` are scratch arrays.
    """

    kind: int
    n: int
    rigid: TwoLinkRecord | ChainRecord
    joints: ElasticRecord
    # scratch, one 1-D array each (no row views in the hot path)
    w_k1: np.ndarray  # (4n,) RK4 stage derivatives
    w_k2: np.ndarray
    w_k3: np.ndarray
    w_k4: np.ndarray
    w_x: np.ndarray  # (4n,) stage state
    w_y: np.ndarray  # (4n,) loop state
    w_x0: np.ndarray  # (4n,) step result
    w_q: np.ndarray  # (n,) link positions
    w_v: np.ndarray  # (n,) link velocities
    w_tau: np.ndarray  # (n,) link-side torque
    w_qdd: np.ndarray  # (n,) link accelerations
    w_d: np.ndarray  # (5, n) jets for the inverse dynamics
    w_t: np.ndarray  # (3, n) torque jets


@dataclass(frozen=True)
class ElasticRobot:
    """A robot with elastic joints: a rigid-body model plus :class:`ElasticJoints`.

    Parameters
    ----------
    kind : {"two-link", "chain"}
        Which rigid-body model.
    joints : ElasticJoints
        One entry per joint.
    arm : TwoLinkArm or None
        For ``kind="two-link"``.
    chain : Chain or None
        For ``kind="chain"`` (from :func:`~flexjoint.robots.urdf.parse_urdf`).
    gravity : tuple of 3 floats
        Gravity in the chain's base frame, m/s^2 (``kind="chain"`` only).
    """

    kind: str
    joints: ElasticJoints
    arm: TwoLinkArm | None = None
    chain: Chain | None = None
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)

    def __post_init__(self) -> None:
        if self.kind not in RIGID_KINDS:
            raise ConfigError("robot.kind", f"must be one of {tuple(RIGID_KINDS)} (got {self.kind!r})")
        if self.kind == "two-link" and self.arm is None:
            raise ConfigError("robot.arm", "kind 'two-link' needs a TwoLinkArm")
        if self.kind == "chain" and self.chain is None:
            raise ConfigError("robot.chain", "kind 'chain' needs a Chain (parse_urdf)")
        if self.joints.n != self.n:
            raise ConfigError("robot.joints", f"has {self.joints.n} joints, the rigid model {self.n}")

    @property
    def n(self) -> int:
        """Number of joints."""
        return 2 if self.kind == "two-link" else self.chain.n

    @classmethod
    def from_urdf(
        cls, path: str | Path, joints: ElasticJoints | None = None, gravity=(0.0, 0.0, -9.81), **kw
    ):
        """A chain robot from a URDF file; ``joints`` defaults to ``ElasticJoints.broadcast(n, **kw)``."""
        chain = parse_urdf(path)
        if joints is None:
            joints = ElasticJoints.broadcast(chain.n, **kw)
        return cls("chain", joints, chain=chain, gravity=tuple(float(g) for g in gravity))

    def record(self) -> RobotRecord:
        """The compiled record (fresh scratch arrays; one per thread)."""
        n = self.n
        j = self.joints
        rigid = (
            twolink_record(self.arm) if self.kind == "two-link" else chain_record(self.chain, self.gravity)
        )
        return RobotRecord(
            kind=RIGID_KINDS[self.kind],
            n=n,
            rigid=rigid,
            joints=ElasticRecord(*(np.array(getattr(j, f), dtype=np.float64) for f in ElasticRecord._fields)),
            w_k1=np.zeros(4 * n),
            w_k2=np.zeros(4 * n),
            w_k3=np.zeros(4 * n),
            w_k4=np.zeros(4 * n),
            w_x=np.zeros(4 * n),
            w_y=np.zeros(4 * n),
            w_x0=np.zeros(4 * n),
            w_q=np.zeros(n),
            w_v=np.zeros(n),
            w_tau=np.zeros(n),
            w_qdd=np.zeros(n),
            w_d=np.zeros((5, n)),
            w_t=np.zeros((3, n)),
        )


def state_names(n: int) -> tuple[str, ...]:
    """Names of the ``4 n`` state entries: ``q1.., q1_dot.., theta1.., theta1_dot..``."""
    return (
        tuple(f"q{i + 1}" for i in range(n))
        + tuple(f"q{i + 1}_dot" for i in range(n))
        + tuple(f"theta{i + 1}" for i in range(n))
        + tuple(f"theta{i + 1}_dot" for i in range(n))
    )


# ---------------------------------------------------------------------------
# compiled dispatch on the rigid-body kind
# ---------------------------------------------------------------------------
def _rigid_forward(rigid, q, v, tau, qdd):  # pragma: no cover - compiled through the overload
    raise NotImplementedError


def _rigid_terms(rigid, q, v, mass, bias):  # pragma: no cover
    raise NotImplementedError


def _rigid_torque_jet(rigid, d, tau):  # pragma: no cover
    raise NotImplementedError


def _rigid_gravity(rigid, q, out):  # pragma: no cover
    raise NotImplementedError


def _kind_of(rigid):
    cls = getattr(rigid, "instance_class", None)
    for name, rec in RIGID_RECORDS.items():
        if cls is rec:
            return name
    raise TypingError(f"unknown rigid-body record type {rigid}; known kinds: {tuple(RIGID_RECORDS)}")


# The rigid forward dynamics: two overloads, one per kind, each returning ``None`` for the other
# (numba then tries the next). The closed-form two-link kind is inlined: the call overhead
# dominates its cost. The chain kind inlines only a call: chain.forward_dynamics calls the compiled
# articulated-body algorithm (chain.articulated_body, not inlined) on the record's small
# ArticulatedRecord. Inlining the recursive algorithm itself into the RK4 step made the step slower
# (measured with the RNEA/CRBA path), and one overload with a cost-model callable deciding per call
# site made numba type the whole chain body again at every call site of every caller (compiling
# the UR5's RK4 step took 358 s against 47 s as two overloads, load 4, fresh cache).
@overload(_rigid_forward, inline="always")
def _ol_rigid_forward_closed_form(rigid, q, v, tau, qdd):
    if _kind_of(rigid) == "two-link":
        return lambda rigid, q, v, tau, qdd: _twolink.forward_dynamics(rigid, q, v, tau, qdd)
    return None


@overload(_rigid_forward, inline="always")
def _ol_rigid_forward_chain(rigid, q, v, tau, qdd):
    if _kind_of(rigid) == "chain":
        return lambda rigid, q, v, tau, qdd: _chain.forward_dynamics(rigid, q, v, tau, qdd)
    return None


@overload(_rigid_gravity)
def _ol_rigid_gravity(rigid, q, out):
    if _kind_of(rigid) == "two-link":
        return lambda rigid, q, out: _twolink.gravity_vector(rigid, q, out)
    return lambda rigid, q, out: _chain.bias_forces(rigid, q, rigid.p_zero, out)


@overload(_rigid_terms)
def _ol_rigid_terms(rigid, q, v, mass, bias):
    if _kind_of(rigid) == "two-link":

        def impl(rigid, q, v, mass, bias):
            _twolink.mass_matrix(rigid, q, mass)
            _twolink.bias_forces(rigid, q, v, bias)

        return impl

    def impl_chain(rigid, q, v, mass, bias):
        _chain.crba(rigid, q, mass)
        _chain.bias_forces(rigid, q, v, bias)

    return impl_chain


@overload(_rigid_torque_jet)
def _ol_rigid_torque_jet(rigid, d, tau):
    if _kind_of(rigid) == "two-link":
        return lambda rigid, d, tau: _twolink.rigid_torque_jet(rigid, d, tau)
    return lambda rigid, d, tau: _chain.rnea_jet(rigid, d[0:3], d[1:4], d[2:5], 2, True, tau)


@njit(cache=True)
def rigid_terms(r, q, v, mass, bias):
    """``M(q)`` into ``mass`` (n, n) and ``C(q, q') q' + g(q)`` into ``bias`` (n,)."""
    _rigid_terms(r.rigid, q, v, mass, bias)


@njit(cache=True, inline="always")
def _friction(j, i, v):
    fc = j.link_coulomb[i]
    if fc == 0.0:
        return j.link_viscous[i] * v
    return j.link_viscous[i] * v + fc * math.tanh(v / j.coulomb_eps[i])


@njit(cache=True, inline="always")
def rhs(r, x, u, dx):
    """Right-hand side ``dx = f(x, u)`` of the elastic-joint robot.

    Parameters
    ----------
    r : RobotRecord
    x : ndarray, shape (4n,)
        State ``[q, q', theta, theta']`` (rad, rad/s).
    u : ndarray, shape (n,)
        Rotor torques after saturation, N m.
    dx : ndarray, shape (4n,)
        Output derivative.
    """
    n = r.n
    j = r.joints
    q, v, tau, qdd = r.w_q, r.w_v, r.w_tau, r.w_qdd
    for i in range(n):
        q[i] = x[i]
        v[i] = x[n + i]
        thd = x[3 * n + i]
        spring = j.stiffness[i] * (x[2 * n + i] - q[i])
        tau[i] = spring - _friction(j, i, v[i])  # link side: M q'' + C q' + g = K (theta - q) - F
        dx[i] = v[i]
        dx[2 * n + i] = thd
        dx[3 * n + i] = (u[i] - j.rotor_damping[i] * thd - spring) / j.rotor_inertia[i]
    _rigid_forward(r.rigid, q, v, tau, qdd)
    for i in range(n):
        dx[n + i] = qdd[i]


@njit(cache=True, inline="always")
def rk4_step(r, x, u, h, out):
    """One classical Runge-Kutta step of length ``h`` (s) with ``u`` held; result in ``out``.

    The robot layer's own step, for :func:`simulate_open_loop` and the robot
    tests (tests/test_robots.py, tests/test_multijoint_plants.py), on a
    :class:`RobotRecord` with its scratch arrays ``w_k1..w_k4``, ``w_x``.
    The engine's :func:`flexjoint.sim.engine.rk4_plant_step` is the same
    arithmetic (its result equals this one, test_multijoint_plants) but stays
    a second function: it calls the plant registry's ``plant_rhs``, which
    knows the plant kinds' records (a ``"two-link"`` or ``"urdf"`` plant's
    record type, not :class:`RobotRecord`), and the engine imports this
    module through those kinds, so calling it from here would be an import
    cycle; sharing one step through an ``rhs`` passed as a function argument
    would change what numba compiles and caches for every plant kind.
    """
    m = x.shape[0]
    k1, k2, k3, k4 = r.w_k1, r.w_k2, r.w_k3, r.w_k4
    xs = r.w_x
    rhs(r, x, u, k1)
    for i in range(m):
        xs[i] = x[i] + 0.5 * h * k1[i]
    rhs(r, xs, u, k2)
    for i in range(m):
        xs[i] = x[i] + 0.5 * h * k2[i]
    rhs(r, xs, u, k3)
    for i in range(m):
        xs[i] = x[i] + h * k3[i]
    rhs(r, xs, u, k4)
    for i in range(m):
        out[i] = x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@njit(cache=True)
def simulate_open_loop(r, x0, u_samples, h, steps_per_sample, traj):
    """Integrate with a zero-order-held input sequence.

    Parameters
    ----------
    r : RobotRecord
    x0 : ndarray, shape (4n,)
    u_samples : ndarray, shape (N, n)
        Input held over each sample period ``steps_per_sample * h``, N m.
    h : float
        RK4 step, s.
    steps_per_sample : int
    traj : ndarray, shape (N + 1, 4n)
        Output: the state at every sample instant (row 0 = ``x0``).
    """
    m = x0.shape[0]
    x, y = r.w_y, r.w_x0
    for i in range(m):
        x[i] = x0[i]
        traj[0, i] = x0[i]
    for s in range(u_samples.shape[0]):
        u = u_samples[s]
        for _ in range(steps_per_sample):
            rk4_step(r, x, u, h, y)
            for i in range(m):
                x[i] = y[i]
        for i in range(m):
            traj[s + 1, i] = x[i]


@njit(cache=True)
def flat_inverse_dynamics(r, d, x, u):
    """Exact inverse dynamics along a link trajectory (q is a flat output).

    Parameters
    ----------
    r : RobotRecord
    d : ndarray, shape (5, n)
        ``q_d`` and its time derivatives 1..4 (rad/s^k).
    x : ndarray, shape (4n,)
        Output: the matching state ``[q, q', theta, theta']``.
    u : ndarray, shape (n,)
        Output: the rotor torque, N m.
    """
    n = r.n
    j = r.joints
    tau = r.w_t
    _rigid_torque_jet(r.rigid, d, tau)
    for i in range(n):
        v, a, jk = d[1, i], d[2, i], d[3, i]
        # friction jets F, F', F'' of F(v) = fv v + fc tanh(v/eps)
        fv, fc, eps = j.link_viscous[i], j.link_coulomb[i], j.coulomb_eps[i]
        th_ = math.tanh(v / eps)
        sech2 = 1.0 - th_ * th_
        df = fv + fc * sech2 / eps
        ddf = -2.0 * fc * sech2 * th_ / (eps * eps)
        f0 = fv * v + fc * th_
        f1 = df * a
        f2 = df * jk + ddf * a * a
        k = j.stiffness[i]
        th0 = d[0, i] + (tau[0, i] + f0) / k
        th1 = d[1, i] + (tau[1, i] + f1) / k
        th2 = d[2, i] + (tau[2, i] + f2) / k
        x[i] = d[0, i]
        x[n + i] = d[1, i]
        x[2 * n + i] = th0
        x[3 * n + i] = th1
        u[i] = j.rotor_inertia[i] * th2 + j.rotor_damping[i] * th1 + k * (th0 - d[0, i])


@njit(cache=True)
def flat_inputs(r, derivs, states, inputs):
    """:func:`flat_inverse_dynamics` at many instants.

    Parameters
    ----------
    r : RobotRecord
    derivs : ndarray, shape (N, 5, n)
        ``q_d`` and its derivatives 1..4 at each instant.
    states : ndarray, shape (N, 4n)
        Output: the matching states.
    inputs : ndarray, shape (N, n)
        Output: the matching rotor torques, N m.
    """
    for s in range(derivs.shape[0]):
        flat_inverse_dynamics(r, derivs[s], states[s], inputs[s])
