"""The scipy reference path for robots with several joints (``simulate_reference`` on ``n > 1``).

The numpy two-link model is typed again from the arm's physical parameters,
so it checks the compiled closed form; the closed loop reuses the kinds of
``two-link-pd-gravity`` that test_multijoint_control.py already compiles
(engine and step API), over 0.2 s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

import flexjoint as fj
from flexjoint.errors import ConfigError
from flexjoint.robots.plants import TwoLinkPlant, URDFPlant
from flexjoint.scenario import load_scenario
from flexjoint.sim.scipy_reference import plant_model_np, simulate_reference


@pytest.mark.parametrize("plant", [TwoLinkPlant(K=(80.0, 60.0), J=(0.04, 0.03), B=(0.3, 0.2), fv=(0.05, 0.1),
                                                fc=(0.2, 0.1), eps=0.05, m2=1.3, lc1=0.4, i2=0.2),
                                   URDFPlant()], ids=["two-link", "ur5"])
def test_numpy_model_equals_the_compiled_rhs(plant):
    f = plant_model_np(plant)
    n = plant.n_joints
    rng = np.random.default_rng(11)
    for _ in range(10):
        x, u = rng.uniform(-1.5, 1.5, 4 * n), rng.uniform(-5, 5, n)
        dx = plant.rhs_of(x, u)
        np.testing.assert_allclose(f(x, u), dx, rtol=1e-12, atol=1e-12 * np.max(np.abs(dx)))


def test_two_link_closed_loop_agrees_with_the_engine():
    """Engine (RK4, h = 1e-4) vs scipy DOP853 (rtol 1e-11) between the same samples, 0.2 s.

    Measured (this scenario): max |x_engine - x_scipy| = 1.7e-13, max |u| difference 5.1e-12 N m.
    """
    cfg = load_scenario(preset="two-link-pd-gravity", overrides=["sim.t_end=0.2"])
    assert cfg.n_joints == 2
    eng, ref = fj.simulate(cfg), simulate_reference(cfg)
    assert eng.ok and ref.ok and ref.info["backend"] == "scipy-DOP853"
    assert ref.x.shape == eng.x.shape == (201, 8) and ref.u.shape == eng.u.shape == (201, 2)
    assert np.max(np.abs(eng.x[-1] - eng.x[0])) > 0.05  # the arm moves
    assert np.max(np.abs(eng.x - ref.x)) < 1e-10
    assert np.max(np.abs(eng.u - ref.u)) < 1e-9
    assert eng.metrics["updates"] == ref.metrics["updates"]
    assert ref.metrics["rms_z1"] == pytest.approx(eng.metrics["rms_z1"], rel=1e-9)
    # the comparison can fail: joint 2 a millionth stiffer in the reference only
    stiff = simulate_reference(cfg.with_overrides({"plant.K[1]": cfg.plant.K[1] * (1 + 1e-6)}))
    assert np.max(np.abs(eng.x - stiff.x)) > 100 * np.max(np.abs(eng.x - ref.x))


def test_a_plant_kind_without_a_numpy_model_is_refused():
    @dataclass(frozen=True)
    class Other:
        NAME = "other"

    with pytest.raises(ConfigError) as err:
        plant_model_np(Other())
    assert err.value.field == "plant.kind"
    assert "'other'" in err.value.message and "'two-link'" in err.value.message
