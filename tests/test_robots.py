"""Multi-joint elastic robots, proven by independent means.

* Pinocchio (its own URDF parser and algorithms): ``M(q)``, ``C(q, q') q'``, ``g(q)``
  and the forward dynamics of the closed-form two-link arm and of the URDF
  chains (two-link URDF, UR5, two-link with a fixed payload link) at random
  states, to 1e-10 relative;
* MuJoCo (separate rotor bodies on the world, springs as fixed tendons with
  stiffness): the open-loop response over 5 s within 1e-6 rad;
* exact inverse dynamics (q flat output): the closed-form derivatives of the
  two-link torque equal the jet RNEA's; the resulting open-loop input keeps
  the link on ``q_d`` within 1e-4 rad over 20 s;
* energy conservation without friction, damping and input; RK4 order 4.

The measurements against Pinocchio, MuJoCo and the flat output are the functions of
benchmarks/verify_multijoint.py (which prints them for docs/multijoint.md); the tests bound them.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from flexjoint.errors import ConfigError
from flexjoint.robots import ElasticJoints, ElasticRobot, models, parse_urdf
from flexjoint.robots import chain as ch
from flexjoint.robots import twolink as tl
from flexjoint.robots.elastic import rhs, simulate_open_loop
from flexjoint.robots.mjcf import to_mjcf

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from verify_multijoint import (  # noqa: E402
    FLAT_OFFSETS,
    flat_error,
    mujoco_errors,
    pin_model,
    pinocchio_errors,
    rel,
    sines,
)

PAYLOAD = """
  <joint name="tip" type="fixed">
    <parent link="link2"/><child link="payload"/><origin xyz="2.0 0.1 0" rpy="0.3 -0.2 0.5"/>
  </joint>
  <link name="payload">
    <inertial><origin xyz="0.05 0.02 -0.01" rpy="0.1 0.2 0.3"/><mass value="0.7"/>
      <inertia ixx="0.01" ixy="0.001" ixz="0.0" iyy="0.02" iyz="0.002" izz="0.03"/></inertial>
  </link>
</robot>"""


def cases():
    arm_urdf = models.TWO_LINK_ARM.to_urdf()
    return {
        "two-link-closed-form": (models.two_link(), arm_urdf, (0.0, -9.81, 0.0)),
        "two-link-urdf": (
            ElasticRobot(
                "chain", models.TWO_LINK_JOINTS, chain=parse_urdf(arm_urdf), gravity=(0.0, -9.81, 0.0)
            ),
            arm_urdf,
            (0.0, -9.81, 0.0),
        ),
        "two-link-payload": (
            ElasticRobot(
                "chain",
                models.TWO_LINK_JOINTS,
                chain=parse_urdf(arm_urdf.replace("</robot>", PAYLOAD)),
                gravity=(0.0, -9.81, 0.0),
            ),
            arm_urdf.replace("</robot>", PAYLOAD),
            (0.0, -9.81, 0.0),
        ),
        "ur5": (models.ur5(), models.ur5_urdf_path().read_text(), (0.0, 0.0, -9.81)),
    }


@pytest.mark.parametrize("name", list(cases()))
def test_rigid_terms_against_pinocchio(name):
    # M, C q', g and the forward dynamics (link torque K (theta - q) - F(q')), 20 random states
    worst = pinocchio_errors(*cases()[name])
    assert np.all(worst < 1e-10), worst


def test_closed_form_pieces_against_pinocchio():
    p = tl.twolink_record(models.TWO_LINK_ARM)
    model, data = pin_model(models.TWO_LINK_ARM.to_urdf(), (0.0, -9.81, 0.0))
    rng = np.random.default_rng(3)
    for _ in range(10):
        q, v = rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 2)
        cv, g = np.zeros(2), np.zeros(2)
        tl.coriolis_vector(p, q, v, cv)
        tl.gravity_vector(p, q, g)
        g_ref = pin.computeGeneralizedGravity(model, data, q)
        assert rel(g, g_ref) < 1e-10
        assert rel(cv, pin.nonLinearEffects(model, data, q, v) - g_ref) < 1e-10


def test_chain_rnea_against_pinocchio_with_acceleration():
    model, data = pin_model(models.ur5_urdf_path().read_text(), (0.0, 0.0, -9.81))
    c = models.ur5().record().rigid
    rng = np.random.default_rng(11)
    for _ in range(10):
        q, v, a = (rng.uniform(-3, 3, 6) for _ in range(3))
        tau = np.zeros(6)
        ch.rnea(c, q, v, a, True, tau)
        assert rel(tau, pin.rnea(model, data, q, v, a)) < 1e-10


@pytest.mark.parametrize("name", ["ur5", "two-link-payload"])
def test_articulated_body_forward_dynamics(name):
    """The ABA equals M^-1 (tau - C q' - g) from the CRBA and RNEA and Pinocchio's ``pin.aba``."""
    robot, urdf, gravity = cases()[name]
    model, data = pin_model(urdf, gravity)
    c, n = robot.record().rigid, robot.n
    rng = np.random.default_rng(13)
    for _ in range(20):
        q, v, tau = rng.uniform(-math.pi, math.pi, n), rng.uniform(-3, 3, n), rng.uniform(-20, 20, n)
        qdd, mass, bias = np.zeros(n), np.zeros((n, n)), np.zeros(n)
        ch.forward_dynamics(c, q, v, tau, qdd)
        ch.crba(c, q, mass)
        ch.bias_forces(c, q, v, bias)
        assert rel(qdd, np.linalg.solve(mass, tau - bias)) < 1e-12
        assert rel(qdd, pin.aba(model, data, q, v, tau)) < 1e-10


def test_scalar_rnea_equals_the_jet_rnea_at_order_zero():
    """The simulation's hand-unrolled RNEA and the jet recursion are one algorithm (rows 0 agree)."""
    c = models.ur5().record().rigid
    rng = np.random.default_rng(12)
    for with_gravity in (True, False):
        for _ in range(5):
            q, v, a = (rng.uniform(-3, 3, 6) for _ in range(3))
            tau = np.zeros(6)
            ch.rnea(c, q, v, a, with_gravity, tau)
            jet = np.zeros((1, 6))
            ch.rnea_jet(c, q[None, :], v[None, :], a[None, :], 0, with_gravity, jet)
            assert rel(jet[0], tau) < 1e-13


def test_parser_rejects_what_it_cannot_model(tmp_path):
    bad = models.TWO_LINK_ARM.to_urdf().replace(
        'name="joint2" type="revolute"', 'name="joint2" type="prismatic"'
    )
    with pytest.raises(ConfigError, match=r"urdf.joint\[joint2\].type"):
        parse_urdf(bad)
    with pytest.raises(ConfigError, match="cannot read"):
        parse_urdf(tmp_path / "missing.urdf")
    with pytest.raises(ConfigError, match="not valid XML"):
        parse_urdf("<robot><link name='a'></robot>")
    with pytest.raises(ConfigError, match=r"joints.stiffness\[1\]"):
        ElasticJoints.broadcast(2, stiffness=(1.0, -1.0))
    with pytest.raises(ConfigError, match="robot.joints"):
        ElasticRobot("two-link", ElasticJoints.broadcast(3), arm=models.TWO_LINK_ARM)
    with pytest.raises(ConfigError, match="robot.kind"):
        ElasticRobot("scara", ElasticJoints.broadcast(2))


# ---------------------------------------------------------------------------
# MuJoCo: the same elastic robot built from rotor bodies and tendon springs
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("which", ["two-link", "ur5"])
def test_open_loop_against_mujoco(which):
    robot = models.two_link() if which == "two-link" else models.ur5()
    model = mujoco.MjModel.from_xml_string(to_mjcf(robot, 1e-4))
    assert model.nq == 2 * robot.n and model.ntendon == robot.n  # link and rotor hinges, n springs
    dq, dth, moved = mujoco_errors(robot, h=1e-4, sub=10, t_end=5.0)
    assert moved > 0.1  # the links really move
    assert dq < 1e-6
    assert dth < 1e-6


def test_mujoco_spring_sign_is_physical():
    """A wound-up rotor pulls the link towards it (K (theta - q) > 0 accelerates q)."""
    robot = models.two_link(arm=tl.TwoLinkArm(g0=0.0))
    model = mujoco.MjModel.from_xml_string(to_mjcf(robot))
    data = mujoco.MjData(model)
    data.qpos[2:] = [0.1, 0.0]  # theta1 = 0.1, q = 0
    mujoco.mj_forward(model, data)
    dx = np.zeros(8)
    rhs(robot.record(), np.array([0, 0, 0, 0, 0.1, 0, 0, 0.0]), np.zeros(2), dx)
    assert data.qacc[0] > 0 and dx[2] > 0
    assert abs(data.qacc[0] - dx[2]) < 1e-12 * abs(dx[2]) + 1e-12


# ---------------------------------------------------------------------------
# exact inverse dynamics with q as flat output
# ---------------------------------------------------------------------------
def test_two_link_closed_form_derivatives_equal_jet_rnea():
    p = tl.twolink_record(models.TWO_LINK_ARM)
    c = ch.chain_record(parse_urdf(models.TWO_LINK_ARM.to_urdf()), (0.0, -9.81, 0.0))
    d = sines(np.linspace(0.0, 7.0, 23), 2)
    for row in d:
        a, b = np.zeros((3, 2)), np.zeros((3, 2))
        tl.rigid_torque_jet(p, row, a)
        ch.rnea_jet(c, row[0:3], row[1:4], row[2:5], 2, True, b)
        for k in range(3):
            assert rel(a[k], b[k]) < 1e-10


def test_jet_derivatives_are_time_derivatives():
    """tau' and tau'' of the jet RNEA equal central differences of tau along q_d(t) (UR5)."""
    c = models.ur5().record().rigid
    t0, dt = 1.3, 1e-4
    d = sines(np.array([t0 - dt, t0, t0 + dt]), 6)
    taus = []
    for row in d:
        out = np.zeros((3, 6))
        ch.rnea_jet(c, row[0:3], row[1:4], row[2:5], 2, True, out)
        taus.append(out)
    fd1 = (taus[2][0] - taus[0][0]) / (2 * dt)
    fd2 = (taus[2][0] - 2 * taus[1][0] + taus[0][0]) / dt**2
    assert rel(taus[1][1], fd1) < 1e-6
    assert rel(taus[1][2], fd2) < 1e-4


@pytest.mark.parametrize("which", ["two-link", "ur5"])
def test_flat_inverse_dynamics_tracks_open_loop(which):
    robot = models.two_link() if which == "two-link" else models.ur5()
    if which == "two-link":  # exercise the smooth Coulomb term too
        j = models.TWO_LINK_JOINTS
        robot = models.two_link(
            joints=ElasticJoints.broadcast(
                2, j.stiffness, j.rotor_inertia, j.rotor_damping, j.link_viscous, 0.2, 0.05
            )
        )
    # about the hanging configuration (FLAT_OFFSETS): there the open-loop error dynamics are
    # damped; about the horizontal the two-link's grow (docs/multijoint.md)
    err, u_peak = flat_error(robot, FLAT_OFFSETS[which], h=1e-4, t_end=20.0)  # u(t_k) held over each h
    assert err <= 1e-4, err
    assert u_peak > 1.0  # a real, nonzero torque profile


# ---------------------------------------------------------------------------
# energy and integration order
# ---------------------------------------------------------------------------
def energy(robot, model, data, x):
    n = robot.n
    q, v, th, thd = x[:n], x[n : 2 * n], x[2 * n : 3 * n], x[3 * n :]
    j = robot.joints
    m_ = pin.crba(model, data, q)
    kin = 0.5 * v @ (np.triu(m_) + np.triu(m_, 1).T) @ v
    pot = pin.computePotentialEnergy(model, data, q)
    return (
        kin
        + pot
        + 0.5 * np.sum(np.array(j.rotor_inertia) * thd**2)
        + 0.5 * np.sum(np.array(j.stiffness) * (th - q) ** 2)
    )


@pytest.mark.parametrize("which", ["two-link", "ur5"])
def test_energy_is_conserved_without_friction_and_input(which):
    base = models.two_link() if which == "two-link" else models.ur5()
    n = base.n
    jt = ElasticJoints.broadcast(n, base.joints.stiffness, base.joints.rotor_inertia, 0.0, 0.0, 0.0)
    robot = ElasticRobot(base.kind, jt, arm=base.arm, chain=base.chain, gravity=base.gravity)
    urdf = models.TWO_LINK_ARM.to_urdf() if which == "two-link" else models.ur5_urdf_path().read_text()
    model, data = pin_model(urdf, (0.0, -9.81, 0.0) if which == "two-link" else (0.0, 0.0, -9.81))
    x0 = np.zeros(4 * n)
    x0[:n] = np.linspace(0.3, 0.9, n)
    x0[n : 2 * n] = 0.5
    x0[2 * n : 3 * n] = x0[:n] + 0.01
    h, samples = 1e-4, 200
    traj = np.zeros((samples + 1, 4 * n))
    simulate_open_loop(robot.record(), x0, np.zeros((samples, n)), h, 10, traj)  # 0.2 s
    e = np.array([energy(robot, model, data, x) for x in traj])
    swing = np.ptp([pin.computePotentialEnergy(model, data, x[:n]) for x in traj])
    assert swing > 1e-2  # energy really moves between kinetic and potential
    assert np.max(np.abs(e - e[0])) < 1e-8 * max(abs(e[0]), 1.0)


@pytest.mark.parametrize("which", ["two-link", "ur5"])
def test_rk4_is_fourth_order(which):
    robot = models.two_link() if which == "two-link" else models.ur5()
    n = robot.n
    r = robot.record()
    x0 = np.zeros(4 * n)
    x0[:n] = 0.4
    x0[2 * n : 3 * n] = 0.45
    u = np.full((1, n), 2.0)
    t_end = 0.2

    def final(h):
        steps = int(round(t_end / h))
        traj = np.zeros((2, 4 * n))
        simulate_open_loop(r, x0, u, h, steps, traj)
        return traj[1]

    h0 = 4e-3 if which == "two-link" else 1e-3
    ref = final(h0 / 32)
    e1, e2 = np.max(np.abs(final(h0) - ref)), np.max(np.abs(final(h0 / 2) - ref))
    order = math.log2(e1 / e2)
    assert 3.7 < order < 4.4, order
