"""The robot plant kinds ``two-link`` and ``urdf``: records, validation, flat state, MuJoCo back-end plant."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from flexjoint.errors import ConfigError
from flexjoint.registry import PLANTS, plant_rhs
from flexjoint.robots import models
from flexjoint.robots.elastic import rhs as robot_rhs
from flexjoint.robots.elastic import rk4_step
from flexjoint.robots.plants import TwoLinkPlant, URDFPlant
from flexjoint.sim.engine import rk4_plant_step


def _rk4(plant, x0, u, h, steps):
    """Integrate the plant component through the engine's generic RK4 step (registry dispatch)."""
    r = plant.record()
    x = np.array(x0, dtype=float)
    k = [np.zeros_like(x) for _ in range(5)]
    for _ in range(steps):
        rk4_plant_step(r, x, np.asarray(u, dtype=float), h, *k)
    return x


@njit
def _dispatched_rhs(p, x, u, dx):
    """The right-hand side the engine compiles for the record ``p`` (registry dispatch)."""
    plant_rhs(p, x, u, dx)


def test_kinds_are_registered():
    assert PLANTS.lookup("two-link") is TwoLinkPlant
    assert PLANTS.lookup("urdf") is URDFPlant


@pytest.mark.parametrize("plant, robot", [(TwoLinkPlant(), models.two_link()), (URDFPlant(), models.ur5())])
def test_rhs_is_the_robot_layer(plant, robot):
    """The component's record and the engine's dispatch give the verified robot layer's RHS."""
    n = plant.n_joints
    assert plant.n_state == 4 * n and len(plant.state_names()) == 4 * n
    rng = np.random.default_rng(1)
    x, u = rng.uniform(-1, 1, 4 * n), rng.uniform(-2, 2, n)
    dx = np.zeros(4 * n)
    robot_rhs(robot.record(), x, u, dx)
    np.testing.assert_array_equal(plant.rhs_of(x, u), dx)
    # what the engine compiles: the registry's plant_rhs on the kind's own record type
    dy = np.zeros(4 * n)
    _dispatched_rhs(plant.record(), x, u, dy)
    np.testing.assert_array_equal(dy, dx)
    if n > 2:
        return  # the UR5 closed loop (its RK4 step included): the long check in test_multijoint_control
    # one RK4 step through the engine's rk4_plant_step against the robot layer's own
    h = 1e-3
    y = np.zeros(4 * n)
    rk4_step(robot.record(), x, u, h, y)
    np.testing.assert_allclose(_rk4(plant, x, u, h, 1), y, rtol=0, atol=1e-15)


def test_state_names():
    assert TwoLinkPlant().state_names() == ("q1", "q2", "q1_dot", "q2_dot", "theta1", "theta2",
                                            "theta1_dot", "theta2_dot")


def test_urdf_file_equals_closed_form(tmp_path):
    """The two-link arm written as URDF and read by kind 'urdf' (RNEA/CRBA) = the closed form."""
    two = TwoLinkPlant(K=(80.0, 60.0), J=0.04, B=(0.3, 0.2), fv=0.05)
    path = tmp_path / "arm.urdf"
    path.write_text(two.arm().to_urdf())
    chain = URDFPlant(model=str(path), gravity=(0.0, -two.g, 0.0), K=two.K, J=two.J, B=two.B, fv=two.fv)
    assert chain.n_joints == 2
    rng = np.random.default_rng(3)
    for _ in range(5):
        x, u = rng.uniform(-1, 1, 8), rng.uniform(-3, 3, 2)
        np.testing.assert_allclose(chain.rhs_of(x, u), two.rhs_of(x, u), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("plant", [TwoLinkPlant(fc=0.2, eps=0.05), URDFPlant()])
def test_flat_state_puts_the_links_on_the_reference(plant):
    """With the inverse-dynamics state and torque, the forward dynamics give q'' = q_d'' (q is flat)."""
    n = plant.n_joints
    rng = np.random.default_rng(5)
    yd = rng.uniform(-1, 1, (n, 5))
    x, u = plant.inverse_dynamics(yd)
    np.testing.assert_array_equal(plant.flat_state(yd), x)
    np.testing.assert_array_equal(x[:n], yd[:, 0])
    np.testing.assert_array_equal(x[n:2 * n], yd[:, 1])
    dx = plant.rhs_of(x, u)
    np.testing.assert_allclose(dx[n:2 * n], yd[:, 2], rtol=1e-9, atol=1e-9)
    # the spring carries the rigid-body torque: theta - q = K^-1 (M q'' + C q' + g + F)
    assert np.all(np.abs(x[2 * n:3 * n] - x[:n]) > 0)


def test_per_joint_values_and_defaults():
    p = TwoLinkPlant(K=50.0)
    assert p.K == (50.0, 50.0)
    assert p.J == models.TWO_LINK_JOINTS.rotor_inertia
    u = URDFPlant()
    assert u.K == models.UR5_JOINTS.stiffness and u.n_joints == 6
    lo, hi = u.joint_limits()
    assert lo.shape == (6,) and np.all(lo < hi)


def test_scaled_nominal_model():
    p = URDFPlant()
    s = p.scaled(K=1.1, J=0.5, mass=0.9)
    np.testing.assert_allclose(s.K, 1.1 * np.array(p.K))
    np.testing.assert_allclose(s.J, 0.5 * np.array(p.J))
    np.testing.assert_allclose(s.chain.mass, 0.9 * p.chain.mass)
    t = TwoLinkPlant().scaled(mass=2.0)
    assert t.m1 == 2.0 * TwoLinkPlant().m1 and t.i2 == 2.0 * TwoLinkPlant().i2
    # the gravity torque scales with the masses
    q = np.array([0.3, -0.2])
    np.testing.assert_allclose(t.gravity(q), 2.0 * TwoLinkPlant().gravity(q), rtol=1e-14)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"K": (1.0, 2.0, 3.0)}, "plant.K"),
        ({"J": 0.0}, "plant.J[0]"),
        ({"B": (-1.0, 0.0)}, "plant.B[0]"),
        ({"K": "stiff"}, "plant.K"),
        ({"m1": -1.0}, "plant.m1"),
        ({"eps": 1e-200}, "plant.eps[0]"),
    ],
)
def test_two_link_errors_name_the_field(kwargs, field):
    with pytest.raises(ConfigError) as err:
        TwoLinkPlant(**kwargs)
    assert err.value.field == field


def test_urdf_errors_name_the_field(tmp_path):
    with pytest.raises(ConfigError, match="plant.model"):
        URDFPlant(model=str(tmp_path / "missing.urdf"))
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot><joint")
    with pytest.raises(ConfigError) as err:
        URDFPlant(model=str(bad))
    assert err.value.field == "plant.model"
    with pytest.raises(ConfigError) as err:
        URDFPlant(K=(1.0, 2.0))
    assert err.value.field == "plant.K"
    with pytest.raises(ConfigError) as err:
        URDFPlant(gravity=(0.0, 0.0))
    assert err.value.field == "plant.gravity"


def test_mujoco_robot_backend_plant_matches_the_compiled_model():
    """The MuJoCo back-end plant (state layout, motors, springs) integrates as the compiled RK4."""
    pytest.importorskip("mujoco")
    from flexjoint.plants.mujoco_robots import RobotMujocoPlant, build_robot_model

    class _Rt:
        xc = np.zeros(0)

    for plant in (TwoLinkPlant(), URDFPlant()):
        n = plant.n_joints
        h, m = 1e-4, 10
        x0 = plant.flat_state(np.column_stack([np.linspace(-0.5, 0.5, n), np.zeros((n, 4))]))
        mjp = RobotMujocoPlant(build_robot_model(plant, h), n, x0, m, 1e6)
        np.testing.assert_array_equal(mjp.state(), x0)
        x = x0.copy()
        rng = np.random.default_rng(7)
        for k in range(50):  # 50 samples of 1 ms, a random held torque each
            u = rng.uniform(-1, 1, n)
            assert mjp.advance(u, k, _Rt()) == (-1, -1)
            x = _rk4(plant, x, u, h, m)
        assert np.max(np.abs(mjp.state() - x)) < 1e-9


def test_mujoco_refuses_coulomb_friction():
    pytest.importorskip("mujoco")
    from flexjoint.plants.mujoco_robots import build_robot_model

    with pytest.raises(ConfigError, match="plant.fc"):
        build_robot_model(TwoLinkPlant(fc=0.1), 1e-4)
