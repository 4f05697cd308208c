"""Vector baselines for robots with several joints, the robot presets and MuJoCo as the plant, end to end."""

from __future__ import annotations

import numpy as np
import pytest

import flexjoint as fj
from flexjoint.config import apply_overrides, config_from_dict
from flexjoint.errors import ConfigError
from flexjoint.presets import list_presets, preset_dict

ROBOT_PRESETS = ("two-link-etabtc", "two-link-etabtc-periodic", "two-link-pd-gravity",
                 "two-link-pd-gravity-p2p", "two-link-model", "two-link-model-event", "ur5-model",
                 "ur5-etabtc")


def _cfg(preset: str, **over) -> fj.Config:
    return config_from_dict(apply_overrides(preset_dict(preset), over))


@pytest.mark.parametrize("name", ROBOT_PRESETS)
def test_robot_presets_load(name):
    assert name in list_presets()
    cfg = _cfg(name)
    assert cfg.n_joints == (6 if name.startswith("ur5") else 2)
    assert cfg.plant.NAME == ("urdf" if name.startswith("ur5") else "two-link")


def test_computed_torque_exact_model_tracks_to_the_hold_error(tmp_path):
    """Exact model, start on the reference, no noise: only the zero-order hold perturbs the loop."""
    res = fj.simulate(_cfg("two-link-model", **{"sim.t_end": 2.0}))
    # the saved folder has the per-joint figures and reads back with the same per-joint arrays
    res.save(tmp_path / "run")
    for stem in ("joints_tracking", "joints_error", "joints_input", "joints_updates"):
        assert (tmp_path / "run" / f"{stem}.png").stat().st_size > 10_000
    back = fj.load_result(tmp_path / "run")
    np.testing.assert_array_equal(back.u, res.u)
    assert res.ok
    assert res.z1.shape == (len(res.t), 2)
    assert np.max(np.abs(res.z1)) < 1e-4  # measured 1.2e-5 rad
    # the inverse-dynamics torque is what the law applies on the reference (feedback ~ 0)
    n = 2
    yd0 = res.yd[0]
    _, u_ref = res.config.plant.inverse_dynamics(yd0)
    np.testing.assert_allclose(res.u_hat[0], u_ref, rtol=1e-9, atol=1e-9)
    assert res.x.shape[1] == 4 * n


def test_computed_torque_with_trigger_54_per_actuator_sends_far_fewer_updates():
    """The paper's (54) per actuator on the exact-model law: bounded, close to the periodic run."""
    periodic = fj.simulate(_cfg("two-link-model", **{"sim.t_end": 1.0}))
    event = fj.simulate(_cfg("two-link-model-event", **{"sim.t_end": 1.0}))
    assert periodic.ok and event.ok
    per_actuator = [event.metrics[f"updates_j{j}"] for j in (1, 2)]
    assert sum(per_actuator) == event.metrics["updates"]
    # every actuator decides alone: its updates are its own events, far fewer than the samples
    assert all(0 < u < 0.1 * len(event.t) for u in per_actuator)  # measured 23 / 18 of 1001
    assert np.count_nonzero(event.cause) == event.metrics["updates"]
    assert np.max(np.abs(event.z1)) < 0.01  # measured 2.7e-3 rad (periodic: 1.1e-5)
    assert np.max(np.abs(event.z1)) > 10 * np.max(np.abs(periodic.z1))  # the held command costs accuracy


def test_compare_and_montecarlo_fit_one_joint_kinds_to_the_arm():
    """compare: one-joint laws per joint, single-actuator rules per actuator; Monte Carlo: per-joint draws."""
    from flexjoint.compare import build_specs, scenario_for
    from flexjoint.jobs.montecarlo import default_dists, draw_overrides, parse_dist

    base = _cfg("two-link-model-event")
    same = scenario_for(base, "computed-torque-flat", "mixed")
    assert same.controller == base.controller and same.trigger == base.trigger  # the base's tuning kept
    other = scenario_for(base, "etabtc", "relative")
    assert other.controller.NAME == "decentralised" and len(other.controller.joints) == 2
    assert other.trigger.NAME == "per-actuator"
    assert [r.NAME for r in other.trigger.actuators] == ["relative", "relative"]
    specs = build_specs(base, [("computed-torque-flat", "mixed")], sweep_points=3)
    assert [s.role for s in specs] == ["run", "sweep", "sweep"]  # no one-joint frontier
    a = [r.a for r in specs[1].config.trigger.actuators]
    assert a[0] == a[1] == pytest.approx(0.25 * base.trigger.actuators[0].a)
    data = apply_overrides(preset_dict("two-link-model-event"), {})
    dists = default_dists(0.1)[:3] + [parse_dist("plant.fv=rel:0.5", data)]
    draw = draw_overrides(base, dists, seed=7)
    for key, nominal in (("plant.K", base.plant.K), ("plant.fv", base.plant.fv)):
        ratios = np.array(draw[key]) / np.array(nominal)
        assert len(ratios) == 2 and ratios[0] != ratios[1]  # each joint drawn alone
        assert np.all(np.abs(ratios - 1.0) <= (0.1 if key == "plant.K" else 0.5))
    assert draw == draw_overrides(base, dists, seed=7)


def test_computed_torque_with_mismatch_is_worse_but_bounded():
    exact = fj.simulate(_cfg("two-link-model", **{"sim.t_end": 2.0}))
    off = fj.simulate(_cfg("two-link-model", **{"sim.t_end": 2.0, "controller.nominal_mass": 1.2,
                                                "controller.nominal_K": 0.9}))
    assert off.ok
    e_exact, e_off = np.max(np.abs(exact.z1)), np.max(np.abs(off.z1))
    assert e_off > 10 * e_exact
    assert e_off < 0.02


def test_pd_gravity_regulates_to_tomeis_equilibrium():
    """Constant set point from rest with relaxed springs: q -> q_d, theta -> q_d + K^-1 g(q_d)."""
    qd = np.array([-1.27, 0.2])
    ref = [{"kind": "sines", "offset": float(q), "amplitudes": [0.0], "omegas": [0.0]} for q in qd]
    cfg = _cfg("two-link-pd-gravity", **{"sim.t_end": 10.0, "sim.x0_mode": "given", "sim.x0": [0.0] * 8,
                                         "reference.joints": ref, "saturation.kind": "none"})
    res = fj.simulate(cfg)
    assert res.ok
    assert np.max(np.abs(res.z1[0])) > 1.0  # it starts far away
    x = res.x[-1]
    np.testing.assert_allclose(x[:2], qd, atol=2e-4)
    theta_d = qd + cfg.plant.gravity(qd) / np.array(cfg.plant.K)
    np.testing.assert_allclose(x[4:6], theta_d, atol=2e-4)
    assert np.max(np.abs(x[2:4])) < 2e-3 and np.max(np.abs(x[6:8])) < 2e-3


@pytest.mark.long  # compiling this closed loop takes 2 to 3 minutes (the chain's jets and dynamics)
def test_ur5_computed_torque_tracks():
    res = fj.simulate(_cfg("ur5-model", **{"sim.t_end": 0.5}))
    assert res.ok
    assert res.z1.shape[1] == 6
    assert np.max(np.abs(res.z1)) < 1e-3


def test_mujoco_closed_loop_agrees_with_the_engine():
    """The same closed loop with MuJoCo as the plant (RK4, same step) vs the compiled engine."""
    pytest.importorskip("mujoco")
    cfg = _cfg("two-link-pd-gravity", **{"sim.t_end": 1.0})
    ana = fj.simulate(cfg)
    mj = fj.simulate(cfg.with_overrides({"plant.backend": "mujoco"}))
    assert mj.info["backend"] == "mujoco" and mj.ok and ana.ok
    assert mj.x.shape == ana.x.shape
    assert np.max(np.abs(mj.x[:, :2] - ana.x[:, :2])) < 1e-9
    assert np.max(np.abs(mj.u - ana.u)) < 1e-6


def test_vector_laws_need_a_robot_plant_and_matching_gains():
    with pytest.raises(ConfigError):
        fj.simulate(config_from_dict({"controller": {"kind": "computed-torque-flat"}}))
    with pytest.raises(ConfigError) as err:
        fj.simulate(_cfg("two-link-pd-gravity", **{"controller.kp": [1.0, 2.0, 3.0]}))
    assert err.value.field == "controller.kp"
    with pytest.raises(ConfigError) as err:
        _cfg("two-link-model", **{"controller.nominal_J": 0.0})
    assert err.value.field == "controller.nominal_J"
