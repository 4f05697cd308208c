"""Print the verification numbers of the multi-joint plant (the quantities tests/test_robots.py bounds).

* max relative difference to Pinocchio of M(q), C(q, q') q', g(q), forward dynamics (20 random states);
* max |q - q_MuJoCo| and |theta - theta_MuJoCo| over 5 s open loop;
* max |q - q_d| over 20 s under the exact inverse-dynamics input (u(t_k) held over each h).

The measuring functions are the ones tests/test_robots.py asserts bounds on (it imports them from
here), so the printed numbers are the tested quantities.

Usage::

    .venv/bin/python benchmarks/verify_multijoint.py
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pinocchio as pin

from flexjoint.robots import models
from flexjoint.robots.elastic import flat_inputs, rhs, rigid_terms, simulate_open_loop
from flexjoint.robots.mjcf import to_mjcf

#: Link offsets of the flat references: about the hanging configuration (two-link q1 = -pi/2; UR5
#: upper arm down), where the open-loop error dynamics are damped (docs/multijoint.md).
FLAT_OFFSETS = {"two-link": (-math.pi / 2, 0.0), "ur5": (0.0, math.pi / 2, 0.0, 0.0, 0.0, 0.0)}


def cases():
    return {
        "two-link": (models.two_link(), models.TWO_LINK_ARM.to_urdf(), (0.0, -9.81, 0.0)),
        "ur5": (models.ur5(), models.ur5_urdf_path().read_text(), (0.0, 0.0, -9.81)),
    }


def rel(a, b):
    """Largest absolute difference of ``a`` and ``b`` relative to the largest magnitude of ``b``."""
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(np.max(np.abs(b)), 1e-300))


def pin_model(urdf: str, gravity):
    """Pinocchio's model (its own URDF parser) with ``gravity`` (m/s^2), and its data."""
    model = pin.buildModelFromXML(urdf)
    model.gravity.linear[:] = gravity
    return model, model.createData()


def pinocchio_errors(robot, urdf, gravity, states: int = 20, seed: int = 7) -> np.ndarray:
    """Max relative differences to Pinocchio over random states: ``[M, C q', g, q'']``.

    ``q''`` is the forward dynamics through the elastic RHS (link torque
    ``K (theta - q) - F(q')``) against ``pin.aba``.
    """
    model, data = pin_model(urdf, gravity)
    r, n = robot.record(), robot.n
    rng = np.random.default_rng(seed)
    zero = np.zeros(n)
    worst = np.zeros(4)
    for _ in range(states):
        q, v, tau = rng.uniform(-math.pi, math.pi, n), rng.uniform(-3, 3, n), rng.uniform(-20, 20, n)
        mass, bias, grav = np.zeros((n, n)), np.zeros(n), np.zeros(n)
        rigid_terms(r, q, v, mass, bias)
        rigid_terms(r, q, zero, np.zeros((n, n)), grav)
        m_ref = pin.crba(model, data, q)
        m_ref = np.triu(m_ref) + np.triu(m_ref, 1).T
        g_ref = pin.computeGeneralizedGravity(model, data, q)
        c_ref = pin.nonLinearEffects(model, data, q, v) - g_ref
        x = np.concatenate([q, v, q + tau / np.array(robot.joints.stiffness), np.zeros(n)])
        dx = np.zeros(4 * n)
        rhs(r, x, np.zeros(n), dx)
        a_ref = pin.aba(model, data, q, v, tau - np.array(robot.joints.link_viscous) * v)
        worst = np.maximum(
            worst, [rel(mass, m_ref), rel(bias - grav, c_ref), rel(grav, g_ref), rel(dx[n : 2 * n], a_ref)]
        )
    return worst


def open_loop_case(n: int, h: float = 1e-4, sub: int = 10, t_end: float = 5.0):
    """Initial state ``(4 n,)`` and held inputs ``(samples, n)`` (N m) of the MuJoCo comparison."""
    samples = int(round(t_end / (h * sub)))
    t = np.arange(samples) * h * sub
    u = np.array([(0.5 + 0.2 * i) * np.sin((1.0 + 0.3 * i) * t) for i in range(n)]).T.copy()
    x0 = np.zeros(4 * n)
    x0[:n] = np.linspace(0.1, 0.4, n)
    x0[2 * n : 3 * n] = x0[:n] + 0.02
    return x0, u


def mujoco_run(robot, x0, u, h, sub):
    """The robot's MuJoCo model (rotor bodies, tendon springs) stepped ``sub`` times per input row.

    Returns the states ``(len(u) + 1, 4 n)`` in flexjoint's order, row 0 = ``x0``.
    """
    n = robot.n
    model = mujoco.MjModel.from_xml_string(to_mjcf(robot, h))
    data = mujoco.MjData(model)
    data.qpos[:n], data.qvel[:n] = x0[:n], x0[n : 2 * n]
    data.qpos[n:], data.qvel[n:] = x0[2 * n : 3 * n], x0[3 * n :]
    out = np.zeros((len(u) + 1, 4 * n))
    out[0] = x0
    for s in range(len(u)):
        data.ctrl[:] = u[s]
        mujoco.mj_step(model, data, nstep=sub)
        out[s + 1] = np.concatenate([data.qpos[:n], data.qvel[:n], data.qpos[n:], data.qvel[n:]])
    return out


def mujoco_errors(robot, h: float = 1e-4, sub: int = 10, t_end: float = 5.0) -> tuple[float, float, float]:
    """Open loop against MuJoCo: max ``|q - q_MJ|``, max ``|theta - theta_MJ|`` (rad), smallest link range."""
    n = robot.n
    x0, u = open_loop_case(n, h, sub, t_end)
    ours = np.zeros((len(u) + 1, 4 * n))
    simulate_open_loop(robot.record(), x0, u, h, sub, ours)
    ref = mujoco_run(robot, x0, u, h, sub)
    dq = float(np.max(np.abs(ours[:, :n] - ref[:, :n])))
    dth = float(np.max(np.abs(ours[:, 2 * n : 3 * n] - ref[:, 2 * n : 3 * n])))
    return dq, dth, float(np.min(np.ptp(ours[:, :n], axis=0)))


def sines(t, n, offset=None):
    """q_d_i = offset_i + sum_k A sin(w t + phi) (within +-0.65 rad of the offset), derivatives 0..4.

    Shape (N, 5, n).
    """
    t = np.asarray(t)[:, None]
    out = np.zeros((t.shape[0], 5, n))
    for i in range(n):
        for amp, w, ph in ((0.3, 0.8 + 0.1 * i, 0.2 * i), (0.15, 1.7 + 0.2 * i, 1.0 + i)):
            for k in range(5):
                out[:, k, i] += (amp * w**k * np.sin(w * t + ph + k * math.pi / 2))[:, 0]
        out[:, 0, i] += 0.2 * (i % 2) + (0.0 if offset is None else offset[i])
    return out


def flat_error(robot, offset, h: float = 1e-4, t_end: float = 20.0) -> tuple[float, float]:
    """The exact inverse-dynamics input driving the plant open loop (u(t_k) held over each ``h``).

    Returns max ``|q - q_d|`` (rad) over ``t_end`` and the largest ``|u|`` (N m) of the input.
    """
    n = robot.n
    steps = int(round(t_end / h))
    r = robot.record()
    d = sines(np.arange(steps + 1) * h, n, offset)
    states, inputs = np.zeros((steps + 1, 4 * n)), np.zeros((steps + 1, n))
    flat_inputs(r, d, states, inputs)
    traj = np.zeros((steps + 1, 4 * n))
    simulate_open_loop(r, states[0], inputs[:-1], h, 1, traj)
    return float(np.max(np.abs(traj[:, :n] - d[:, 0, :]))), float(np.max(np.abs(inputs)))


def main() -> None:
    for name, (robot, urdf, gravity) in cases().items():
        m, c, g, a = pinocchio_errors(robot, urdf, gravity)
        print(
            f"{name}: vs Pinocchio, max relative difference: M {m:.1e}, C q' {c:.1e}, g {g:.1e}, q'' {a:.1e}"
        )
        dq, dth, moved = mujoco_errors(robot)
        print(
            f"{name}: vs MuJoCo over 5 s: max |dq| {dq:.1e} rad, max |dtheta| {dth:.1e} rad "
            f"(smallest joint range {moved:.2f} rad)"
        )
        print(
            f"{name}: exact inverse dynamics, 20 s open loop: "
            f"max |q - q_d| = {flat_error(robot, FLAT_OFFSETS[name])[0]:.2e} rad"
        )


if __name__ == "__main__":
    main()
