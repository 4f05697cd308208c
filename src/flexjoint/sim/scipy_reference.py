"""A slow, independent path for accuracy checks: the closed loop with ``scipy.integrate.solve_ivp``.

Two things live here:

:func:`simulate_reference`
    The hybrid loop of :func:`flexjoint.simulate` with the same sample,
    hold and trigger semantics, but the continuous part integrated by an
    adaptive high-order scipy method between controller samples, and the
    plant equations written again in plain numpy (:func:`plant_rhs_np`,
    not the compiled :func:`flexjoint.plant.single_link_rhs`; for several
    joints :func:`plant_model_np`, below). The loop and
    the sample logic (control law, trigger, hold) are the library's
    (:func:`flexjoint.sim.loop.hybrid_loop` and the step API): in
    ``"sampled"`` mode the runtime advances the controller states, in
    ``"joint"`` mode scipy integrates them together with the plant. It returns a
    :class:`~flexjoint.sim.result.SimResult` built like the engine's.

:func:`plant_model_np`
    The numpy right-hand side of each plant kind, for ``n`` joints too
    (Spong's reduced model, :mod:`flexjoint.robots.elastic`, state
    ``[q, q', theta, theta']`` of ``4 n`` entries): ``single-link`` and
    ``independent-links`` by (1)-(2) per link; ``two-link`` with ``M(q)``,
    ``C(q, q') q'`` and ``g(q)`` typed again from the arm's physical
    parameters (textbook closed form, not the compiled lumped constants);
    ``urdf`` with the elastic joints, friction and the solve for ``q''`` in
    numpy, but ``M(q)`` and ``C q' + g`` from the compiled CRBA/RNEA
    (:func:`flexjoint.robots.elastic.rigid_terms`, checked against Pinocchio
    in ``tests/test_robots.py``): no numpy RNEA is written here. Another
    plant kind is refused (``plant.kind``), never approximated.

:func:`user_pd_loop`
    The PD-plus-gravity loop of preset ``pd-v1`` written from scratch as a
    user would write it (numpy, scipy ``solve_ivp`` between samples, no
    flexjoint code in the loop): the baseline of ``benchmarks/bench_engine.py``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from ..config import Config
from ..controllers import PDGravity
from ..errors import ConfigError
from ..plant import PlantParams
from ..plants.independent import IndependentLinks
from ..reference import SumOfSines
from ..robots.elastic import rigid_terms
from ..robots.plants import RobotPlant, TwoLinkPlant, URDFPlant
from ..stepper import ControllerRuntime
from ..triggers import Periodic
from .loop import hybrid_loop
from .simulate import initial_state, noise_matrix

__all__ = ["plant_rhs_np", "plant_model_np", "simulate_reference", "user_pd_loop"]


def _friction_np(plant: PlantParams, v: float) -> float:
    """Link friction ``F(q')`` in N m, written independently of :mod:`flexjoint.plant`."""
    f = plant.friction
    if f.kind == "paper":  # Section IV: F = 0.1 cos(q')
        return f.c * math.cos(v)
    if f.kind == "viscous":
        return f.viscous * v
    if f.kind == "coulomb_viscous":
        return f.coulomb * math.tanh(v / f.eps) + f.viscous * v
    return 0.0


def plant_rhs_np(plant: PlantParams, x: np.ndarray, u: float) -> np.ndarray:
    """Plant state derivative from (1)-(2), plain numpy.

    ``M L^2 q'' = K (q_m - q) - M g L sin q - F(q')`` (1) and
    ``J q_m'' = u - B q_m' - s K (q_m - q)`` (2) with ``s = 1`` for the
    physical spring sign and ``s = -1`` for the literal ``paper-eq2``.

    Parameters
    ----------
    plant : PlantParams
        Physical parameters.
    x : ndarray, shape (4,)
        ``[q, q', q_m, q_m']``, rad and rad/s.
    u : float
        Applied torque, N m.

    Returns
    -------
    ndarray, shape (4,)
    """
    q, qd, qm, qmd = x[0], x[1], x[2], x[3]
    s = 1.0 if plant.spring_sign == "physical" else -1.0
    spring = plant.K * (qm - q)
    qdd = (spring - plant.M * plant.g * plant.L * math.sin(q) - _friction_np(plant, qd)) / (
        plant.M * plant.L**2
    )
    qmdd = (u - plant.B * qmd - s * spring) / plant.J
    return np.array([qd, qdd, qmd, qmdd])


def _two_link_rigid_np(p: TwoLinkPlant) -> Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """``(M(q), C(q, q') q' + g(q))`` of the two-link arm from its physical parameters, plain numpy.

    Centres of mass at ``lc1 (cos q1, sin q1)`` and ``l1 (cos q1, sin q1) + lc2
    (cos(q1 + q2), sin(q1 + q2))``, gravity along ``-y``; ``M`` from the link
    velocities, ``C q'`` by the Christoffel symbols of ``M``, ``g = dV/dq``.
    """
    m1, m2, l1, lc1, lc2, i1, i2, g0 = p.m1, p.m2, p.l1, p.lc1, p.lc2, p.i1, p.i2, p.g

    def terms(q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c2, s2 = math.cos(q[1]), math.sin(q[1])
        m22 = m2 * lc2**2 + i2
        m12 = m22 + m2 * l1 * lc2 * c2
        m11 = m1 * lc1**2 + i1 + m2 * (l1**2 + 2.0 * l1 * lc2 * c2) + m22
        d = -m2 * l1 * lc2 * s2  # dM11/dq2 / 2 = dM12/dq2
        coriolis = np.array([d * (2.0 * v[0] * v[1] + v[1] ** 2), -d * v[0] ** 2])
        c12 = math.cos(q[0] + q[1])
        gravity = np.array([(m1 * lc1 + m2 * l1) * g0 * math.cos(q[0]) + m2 * lc2 * g0 * c12,
                            m2 * lc2 * g0 * c12])
        return np.array([[m11, m12], [m12, m22]]), coriolis + gravity

    return terms


def _compiled_rigid(p: RobotPlant) -> Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """``(M(q), C(q, q') q' + g(q))`` of a chain from the compiled CRBA/RNEA (record built once)."""
    rec, n = p.robot().record(), p.n_joints

    def terms(q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        mass, bias = np.zeros((n, n)), np.zeros(n)
        rigid_terms(rec, np.ascontiguousarray(q), np.ascontiguousarray(v), mass, bias)
        return mass, bias

    return terms


def _elastic_robot_np(p: RobotPlant, rigid) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """Spong's reduced model in numpy around ``rigid(q, q') -> (M, C q' + g)``.

    ``M q'' + C q' + g + F(q') = K (theta - q)``, ``J theta'' + B theta' + K (theta - q) = u``,
    ``F_i = fv_i q_i' + fc_i tanh(q_i' / eps_i)``.
    """
    n = p.n_joints
    K, J, B = np.array(p.K), np.array(p.J), np.array(p.B)
    fv, fc, eps = np.array(p.fv), np.array(p.fc), np.array(p.eps)

    def f(x: np.ndarray, u: np.ndarray) -> np.ndarray:
        q, v, th, thd = x[:n], x[n:2 * n], x[2 * n:3 * n], x[3 * n:]
        spring = K * (th - q)
        mass, bias = rigid(q, v)
        qdd = np.linalg.solve(mass, spring - fv * v - fc * np.tanh(v / eps) - bias)
        return np.concatenate([v, qdd, thd, (np.asarray(u) - B * thd - spring) / J])

    return f


def _independent_np(p: IndependentLinks) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """Each link's (1)-(2) on its own states ``x[i::n]``."""
    n = p.n_joints

    def f(x: np.ndarray, u: np.ndarray) -> np.ndarray:
        dx = np.empty_like(x)
        for i, link in enumerate(p.links):
            dx[i::n] = plant_rhs_np(link, x[i::n], float(u[i]))
        return dx

    return f


#: The numpy model of each plant kind :func:`simulate_reference` integrates (by component class).
_MODELS: dict[type, Callable[[Any], Callable[[np.ndarray, Any], np.ndarray]]] = {
    PlantParams: lambda p: lambda x, u: plant_rhs_np(p, x, float(u)),
    IndependentLinks: _independent_np,
    TwoLinkPlant: lambda p: _elastic_robot_np(p, _two_link_rigid_np(p)),
    URDFPlant: lambda p: _elastic_robot_np(p, _compiled_rigid(p)),
}


def plant_model_np(plant: Any) -> Callable[[np.ndarray, Any], np.ndarray]:
    """The right-hand side ``f(x, u) -> x'`` of ``plant`` in numpy (module docstring).

    Parameters
    ----------
    plant : plant component
        ``single-link``, ``independent-links``, ``two-link`` or ``urdf``.

    Returns
    -------
    callable
        ``f(x, u)`` with ``x`` of ``plant.n_state`` entries (rad, rad/s) and
        ``u`` the ``n_joints`` applied torques (N m; a float for one joint).

    Raises
    ------
    ConfigError
        ``plant.kind``: a kind with no numpy model here.
    """
    make = _MODELS.get(type(plant))
    if make is None:
        kind = getattr(plant, "NAME", type(plant).__name__)
        have = ", ".join(repr(c.NAME) for c in _MODELS)
        raise ConfigError("plant.kind", f"simulate_reference has no numpy model of {kind!r} (it has: {have})")
    return make(plant)


class _ScipyPlant:
    """The plant of (1)-(2) in plain numpy, integrated by ``solve_ivp`` over each sample."""

    def __init__(self, cfg: Config, x0: np.ndarray, joint: bool, method: str, rtol: float,
                 atol: float) -> None:
        self.f, self.x, self.joint = plant_model_np(cfg.plant), x0.copy(), joint
        self.kw = {"method": method, "rtol": rtol, "atol": atol}
        self.T_s, self.m, self.h = cfg.sim.T_s, cfg.sim.steps_per_sample, cfg.sim.h
        self.bound = cfg.sim.divergence_bound
        self.noise = noise_matrix(cfg)

    def state(self) -> np.ndarray:
        return self.x.copy()

    def advance(self, u: float | np.ndarray, k: int, rt: ControllerRuntime) -> tuple[int, int]:
        t = k * self.m * self.h  # the engine's clock
        span = (t, t + self.T_s)
        nx = self.x.shape[0]
        if self.joint:
            nrow = self.noise[k] if self.noise.shape[0] > 1 else self.noise[0]

            def rhs(tt: float, y: np.ndarray) -> np.ndarray:
                dy = np.empty_like(y)
                dy[:nx] = self.f(y[:nx], u)
                if y.shape[0] > nx:
                    dy[nx:] = rt.derivative(tt, y[:nx] + nrow, y[nx:])
                return dy

            sol = solve_ivp(rhs, span, np.concatenate([self.x, rt.xc]), **self.kw)
            y = sol.y[:, -1]
            self.x[:] = y[:nx]
            rt.set_states(y[nx:])
        else:
            sol = solve_ivp(lambda _t, xx: self.f(xx, u), span, self.x, **self.kw)
            self.x[:] = sol.y[:, -1]
            y = np.concatenate([self.x, rt.xc])
        bad = np.flatnonzero(~(np.abs(y) <= self.bound))
        if not sol.success or bad.size:
            # detected at the end of the sample: the step index is the last one
            return (int(bad[0]) if bad.size else 0), self.m - 1
        return -1, -1


def simulate_reference(
    cfg: Config,
    *,
    method: str = "DOP853",
    rtol: float = 1e-11,
    atol: float = 1e-12,
    run_name: str | None = None,
):
    """Run the closed loop of ``cfg`` with scipy between controller samples.

    Same semantics as :func:`flexjoint.simulate` (module docstring) for the
    ``"analytic"`` plant of any kind :func:`plant_model_np` has (one joint or
    ``n``: the held input is then the ``n`` torques), through the same hybrid
    loop as the MuJoCo back-end
    (:func:`flexjoint.sim.loop.hybrid_loop`): measurement ``x + n_k`` at
    sample ``k``, first sample always updates, zero-order hold of
    ``sat(u_c)``, and the ``sim.controller_integration`` mode. Divergence (a
    non-finite value or one above ``sim.divergence_bound``) is detected at the
    end of each sample interval, so ``t_end`` of a diverged run has sample
    resolution (the engine resolves the step). In ``"joint"`` mode a control
    law whose state derivative switches (``antiwindup = "freeze"``) makes the
    adaptive step collapse where the switch chatters (``two-link-etabtc``: the
    fourth sample did not finish in three minutes; with ``antiwindup =
    "none"`` ten samples take about 0.3 s); use ``"sampled"`` there.

    Parameters
    ----------
    cfg : Config
        Scenario.
    method, rtol, atol
        Passed to :func:`scipy.integrate.solve_ivp` for each sample interval.
    run_name : str, optional
        Name of the run in ``metrics.json``.

    Returns
    -------
    SimResult

    Raises
    ------
    ConfigError
        ``cfg`` is not a Config, or its plant kind has no numpy model.
    """
    if not isinstance(cfg, Config):
        raise ConfigError("config", f"simulate_reference needs a Config (got {type(cfg).__name__})")
    joint = cfg.sim.controller_integration == "joint"
    x0 = initial_state(cfg)
    rt = ControllerRuntime(cfg)
    backend = _ScipyPlant(cfg, x0, joint, method, rtol, atol)
    res = hybrid_loop(cfg, backend, rt, x0 + noise_matrix(cfg)[0], advance=not joint, run_name=run_name)
    res.info["backend"] = f"scipy-{method}"
    return res


def user_pd_loop(
    cfg: Config,
    *,
    t_end: float | None = None,
    method: str = "RK45",
    rtol: float = 1e-8,
    atol: float = 1e-10,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The PD-plus-gravity loop written as a user would, with scipy between samples.

    Everything is plain Python here (plant, reference, PD law, saturation);
    nothing compiled from flexjoint runs in the loop. The scenario's values
    are read from ``cfg`` so that the result can be compared with
    :func:`flexjoint.simulate` (same equations, same sample and hold).

    Parameters
    ----------
    cfg : Config
        A ``pd_gravity`` controller with no nominal model, a ``periodic``
        trigger with ``every = 1``, a ``sines`` reference, no noise,
        ``x0_mode = "given"`` (preset ``pd-v1``).
    t_end : float, optional
        Horizon, s (default ``cfg.sim.t_end``); a whole number of samples.
    method, rtol, atol
        Passed to :func:`scipy.integrate.solve_ivp` for each sample interval.

    Returns
    -------
    t : ndarray, shape (n + 1,)
        Sample times, s.
    x : ndarray, shape (n + 1, 4)
        Plant state at the samples.
    u : ndarray, shape (n + 1,)
        Applied torque from each sample on, N m (last entry: the law at ``t_end``).
    """
    c = cfg.controller
    if not isinstance(c, PDGravity) or c.nominal is not None:
        raise ConfigError("controller.kind", "user_pd_loop needs 'pd_gravity' without a nominal model")
    if not isinstance(cfg.trigger, Periodic) or cfg.trigger.every != 1:
        raise ConfigError("trigger", "user_pd_loop needs kind = 'periodic' with every = 1")
    if not isinstance(cfg.reference, SumOfSines):
        raise ConfigError("reference.kind", "user_pd_loop needs kind = 'sines'")
    if cfg.noise.active or cfg.sim.x0_mode != "given":
        raise ConfigError("noise", "user_pd_loop needs no noise and sim.x0_mode = 'given'")
    p = cfg.plant
    M, L, g, K, J, B = p.M, p.L, p.g, p.K, p.J, p.B
    fc = p.friction.c if p.friction.kind == "paper" else 0.0
    if p.friction.kind not in ("paper", "none") or p.spring_sign != "physical":
        raise ConfigError("plant.friction.kind", "user_pd_loop needs 'paper' or 'none' friction")
    ref = cfg.reference
    A = np.array(ref.amplitudes)
    W = np.array(ref.omegas)
    PH = np.array(ref.phases)
    kp, kd, motor = c.kp, c.kd, c.error_on == "motor"
    sat, u_max = cfg.saturation.kind, cfg.saturation.u_max
    if sat == "erf":
        raise ConfigError("saturation.kind", "user_pd_loop supports 'hard' and 'none'")
    T_s = cfg.sim.sample_period
    horizon = cfg.sim.t_end if t_end is None else float(t_end)
    n = int(round(horizon / T_s))

    def rhs(t, x, u):
        q, qd, qm, qmd = x
        spring = K * (qm - q)
        return [
            qd,
            (spring - M * g * L * np.sin(q) - fc * np.cos(qd)) / (M * L * L),
            qmd,
            (u - B * qmd - spring) / J,
        ]

    def control(t, x):
        yd = ref.offset + np.sum(A * np.sin(W * t + PH))
        yd1 = np.sum(A * W * np.cos(W * t + PH))
        if motor:
            gd = M * g * L * np.sin(yd)
            qmd = yd + gd / K
            qmd1 = yd1 + M * g * L * np.cos(yd) * yd1 / K
            u = gd + kp * (qmd - x[2]) + kd * (qmd1 - x[3])
        else:
            u = M * g * L * np.sin(x[0]) + kp * (yd - x[0]) + kd * (yd1 - x[1])
        return min(max(u, -u_max), u_max) if sat == "hard" else u

    ts = np.arange(n + 1) * T_s
    xs = np.zeros((n + 1, 4))
    us = np.zeros(n + 1)
    x = np.array(cfg.sim.x0, dtype=float)
    for k in range(n):
        xs[k] = x
        u = control(ts[k], x)
        us[k] = u
        sol = solve_ivp(rhs, (ts[k], ts[k] + T_s), x, method=method, rtol=rtol, atol=atol, args=(u,))
        x = sol.y[:, -1]
    xs[n] = x
    us[n] = control(ts[n], x)
    return ts, xs, us
