"""flexjoint.robot_design and flexjoint.suite: the design rule, the random family, the suite job."""

from __future__ import annotations

import numpy as np
import pytest

from flexjoint import load_preset, simulate
from flexjoint.cli import main
from flexjoint.errors import ConfigError
from flexjoint.robot_design import design
from flexjoint.suite import load_suite, meets_targets, random_plants, suite_job, suite_plants


def _scaled_paper(c: float) -> list[str]:
    return [f"plant.M={0.25 * c}", f"plant.K={2.0 * c}", f"plant.J={0.001 * c}", f"plant.B={0.6 * c}",
            f"plant.friction.c={0.1 * c}", f"saturation.u_max={2.2 * c}"]


def test_rule_on_paper_plant_recovers_the_anchor_loops():
    """On the paper's plant the scan picks the anchor's loop rates; gains by hand from them."""
    cfg = load_preset("paper-tuned-v1")
    d, rule = design(cfg, "exact")
    assert rule.c == pytest.approx(1.0, rel=1e-12)
    assert rule.loops.rates == (5.95, 0.264, 12.0, 6.2, 952.0)
    k4 = 0.001 * 952.0 - 0.6                      # J w4 - B
    k3 = 6.2 * (k4 + 0.6) / k4                    # omega3 (k4 + B)/k4
    c = d.controller
    assert (c.k1, c.k2, c.tau2) == (5.95, 12.0, 0.264)
    assert c.k4 == pytest.approx(k4, rel=1e-12) and c.k3 == pytest.approx(k3, rel=1e-12)
    assert c.k3 == pytest.approx(16.8, rel=0.01) and c.k4 == pytest.approx(0.352, rel=1e-9)  # paper-tuned-v1
    assert d.trigger.min_inter_event == pytest.approx(20.0 / 500, rel=1e-3)


@pytest.mark.parametrize(
    ("J", "B", "w3", "w4", "k3", "k4"),
    [
        (0.01, 0.5, 20.0, 300.0, 20.0 * 3.0 / 2.5, 2.5),        # w4 = 300 > 1.2 B/J = 60
        (0.001, 0.6, 6.2, 30.0, 6.2 * 0.72 / 0.12, 0.12),       # w4 raised to 1.2 B/J = 720
        (2.0, 0.0, 2.0, 100.0, 2.0, 200.0),                     # no rotor damping: k3 = omega3
    ],
)
def test_loop_gains_hand_computed(J, B, w3, w4, k3, k4):
    from flexjoint.plant import PlantParams
    from flexjoint.robot_design import loop_gains

    g = loop_gains(PlantParams(J=J, B=B), 3.0, 0.5, 12.0, w3, w4)
    assert g[:2] == (3.0, 12.0) and g[4] == 0.5
    assert g[2] == pytest.approx(k3, rel=1e-12) and g[3] == pytest.approx(k4, rel=1e-12)


def test_linear_model_matches_the_simulated_controller():
    """Horizontal plant, no friction, adaptive terms off, no saturation, update every step:
    the closed loop is linear, and the package's simulation must follow closed_loop_matrix."""
    from scipy.signal import lsim

    from flexjoint.plant import PlantParams
    from flexjoint.robot_design import closed_loop_matrix, loop_gains

    sets = ["plant.g=0.0", "plant.friction.kind='none'", "saturation.kind='none'", "trigger.kind='periodic'",
            "sim.sample_period=1e-4", "sim.controller_integration='joint'", "sim.t_end=3.0",
            "controller.sigma1=1e-12", "controller.sigma2=1e-12", "controller.sigma3=1e-12"]
    pl = PlantParams(g=0.0)
    g = loop_gains(pl, 5.95, 0.264, 12.0, 6.2, 952.0)
    sets += [f"controller.{k}={v!r}" for k, v in zip(("k1", "k2", "k3", "k4", "tau2", "tau3", "tau4"), g,
                                                     strict=True)]
    sets += [f"controller.tau={g[4]!r}", "controller.filter_init='state'"]
    res = simulate(load_preset("paper-tuned-v1", sets))
    A = closed_loop_matrix(pl, g)
    Bm = np.zeros((7, 2))
    Bm[4] = (g[0] / g[4], 1.0 / g[4])
    t = res.t
    r = np.column_stack([res.yd[:, 0], res.yd[:, 1]])
    _, y, _ = lsim((A, Bm, np.eye(7)[:1], np.zeros((1, 2))), r, t)
    assert res.status == "ok"
    np.testing.assert_allclose(res.x[:, 0], y, atol=2e-3 * np.abs(y).max())


def test_rule_hand_computed_on_horizontal_plant():
    """g = 0, no friction: the inverse-dynamics torque is linear in the plant, peak by hand."""
    sets = ["plant.g=0.0", "plant.friction.kind='none'", "plant.M=2.0", "plant.K=50.0", "plant.J=0.01",
            "plant.B=0.5"]
    cfg = load_preset("paper-tuned-v1", sets)
    t = np.linspace(0, 20, 200_001)
    q = 0.5 * (np.sin(t) + np.sin(0.5 * t))
    qd = 0.5 * (np.cos(t) + 0.5 * np.cos(0.5 * t))
    qdd = -0.5 * (np.sin(t) + 0.25 * np.sin(0.5 * t))
    qddd = -0.5 * (np.cos(t) + 0.125 * np.cos(0.5 * t))
    q4 = 0.5 * (np.sin(t) + 0.0625 * np.sin(0.5 * t))
    I_l, K, J, B = 2.0, 50.0, 0.01, 0.5
    u = J * (qdd + I_l * q4 / K) + B * (qd + I_l * qddd / K) + I_l * qdd
    assert q.shape == u.shape
    _, rule = design(cfg, "rough")
    peak0 = load_preset("paper-tuned-v1")
    from flexjoint.feasibility import check

    assert rule.c == pytest.approx(np.abs(u).max() / check(peak0).peak_torque, rel=1e-3)


def test_torque_similarity_is_exact_in_simulation():
    """The rule's principle: a torque-scaled plant under the scaled design follows the same angles."""
    d0, r0 = design(load_preset("paper-tuned-v1"), "exact")
    d7, r7 = design(load_preset("paper-tuned-v1", _scaled_paper(7.0)), "exact")
    assert r7.loops.rates == r0.loops.rates
    ref = simulate(d0.with_overrides({"sim.t_end": 2.0}))
    res = simulate(d7.with_overrides({"sim.t_end": 2.0}))
    assert res.status == ref.status == "ok"
    np.testing.assert_allclose(res.z1, ref.z1, atol=1e-7)
    assert res.metrics["updates"] == ref.metrics["updates"]
    np.testing.assert_allclose(res.u, 7.0 * ref.u, rtol=1e-6, atol=1e-9)


def test_none_is_the_fixed_set_and_unknown_knowledge_is_an_error():
    cfg = load_preset("paper-tuned-v1", _scaled_paper(5.0))
    d, rule = design(cfg, "none")
    assert rule.c == 1.0 and d.controller == load_preset("paper-tuned-v1").controller
    with pytest.raises(ConfigError, match="--knowledge"):
        design(cfg, "psychic")


def test_random_family_bounds_and_determinism():
    spec = load_suite()
    a = random_plants(40, 3, spec)
    b = random_plants(60, 3, spec)
    assert [p.plant for p in a] == [p.plant for p in b[:40]]  # plant i does not depend on n
    assert [p.plant for p in random_plants(5, 4, spec)] != [p.plant for p in a[:5]]
    r = spec["random"]
    for p in a:
        I_l = p.link_inertia
        assert r["link_inertia"][0] <= I_l <= r["link_inertia"][1]
        assert r["spring_frequency"][0] <= p.spring_frequency <= r["spring_frequency"][1] * (1 + 1e-12)
        assert r["inertia_ratio"][0] <= p.inertia_ratio <= r["inertia_ratio"][1] * (1 + 1e-12)
        tr = p.plant.J / p.plant.B
        assert r["rotor_time_constant"][0] <= tr <= r["rotor_time_constant"][1] * (1 + 1e-12)
        assert p.plant.g in (0.0, 9.8)
        for k in ("M", "K", "J", "B"):
            assert 0.5 <= getattr(p.nominal, k) / getattr(p.plant, k) <= 1.5
    assert {p.plant.g for p in a} == {0.0, 9.8}
    spans = np.log10([p.link_inertia for p in a])
    assert spans.max() - spans.min() > 2.0  # orders of magnitude


def test_random_plants_feasible_by_construction():
    from flexjoint.config import Config
    from flexjoint.feasibility import check

    for p in random_plants(8, 11):
        rep = check(Config(plant=p.plant).with_overrides({"saturation.u_max": p.u_max}))
        assert rep.feasible
        assert rep.torque_margin == pytest.approx(1 - 1 / 1.5, abs=1e-6)


def test_published_sets_have_sources():
    for e in load_suite()["published"]:
        assert e["source"] and e["id"]
    pub = [p for p in suite_plants(0, 0) if not p.id.startswith("r")]
    assert pub and pub[0].id == "paper" and pub[0].u_max == 2.2


def test_suite_job_ids_and_overrides():
    plants = suite_plants(2, 0)
    job = suite_job(["paper-tuned-v1", "rough"], plants, 1.0)
    assert [s.run_id for s in job.specs] == list(range(2 * len(plants)))
    assert job.specs[0].overrides["saturation"]["u_max"] == 2.2
    with pytest.raises(ConfigError, match="--design"):
        suite_job(["bogus"], plants, 1.0)
    assert not meets_targets({"status": "diverged"}, 1.0)
    assert meets_targets({"status": "ok", "rms_z1": 0.01, "max_abs_z1_tail": 0.01, "updates": 10,
                          "max_abs_u": 1.0}, 1.0)
    assert not meets_targets({"status": "ok", "rms_z1": 0.01, "max_abs_z1_tail": 0.01, "updates": 501,
                              "max_abs_u": 1.0}, 1.0)


def test_cli_design_then_simulate(tmp_path, capsys):
    out = tmp_path / "d.toml"
    sets = ["--set", "plant.M=0.5", "--set", "plant.K=4.0", "--set", "plant.J=0.002", "--set", "plant.B=1.2",
            "--set", "plant.friction.c=0.2", "--set", "saturation.u_max=4.4"]
    args = ["design", "--preset", "paper-tuned-v1", *sets, "--knowledge", "rough", "--out", str(out)]
    assert main(args) == 0
    assert "torque scale c = 2" in capsys.readouterr().out
    rc = main(["simulate", str(out), "--set", "sim.t_end=1.0", "--no-figures", "--out", str(tmp_path / "r")])
    assert rc == 0
    assert main(["design", "--preset", "paper-tuned-v1", "--out", str(tmp_path / "x.txt")]) == 2


def test_cli_suite_small_and_resume(tmp_path, capsys):
    args = ["suite", "--design", "paper-tuned-v1", "--design", "exact", "--n-random", "1", "--seed", "0",
            "--t-end", "0.5", "--workers", "1", "--no-progress", "--out", str(tmp_path / "s")]
    assert main(args) == 0
    text = (tmp_path / "s" / "SUITE.md").read_text()
    assert "| paper |" in text and "| r0000 |" in text and "| exact |" in text
    assert (tmp_path / "s" / "suite.png").stat().st_size > 1000
    capsys.readouterr()
    assert main([*args, "--resume"]) == 0
    n_runs = 2 * (len(load_suite()["published"]) + 1)  # (published sets + 1 random plant) x 2 designs
    assert f"(0 now, {n_runs} before)" in capsys.readouterr().out


def _scipy_saturated_tail(plant, gains, reference, u_max, hold, t_end, tail):
    """Independent reference of saturated_tail_error: the linear ODE integrated by scipy between
    the command updates, the reference continuous, the command saturated and held."""
    from scipy.integrate import solve_ivp

    from flexjoint.robot_design import closed_loop_matrix

    k4, t2 = gains[3], gains[4]
    A = closed_loop_matrix(plant, gains)
    A[3, 3] += k4 / plant.J
    A[3, 6] -= k4 / plant.J
    amp, w = np.asarray(reference.amplitudes), np.asarray(reference.omegas)

    def yd(t):
        return float((amp * np.sin(w * t)).sum()), float((amp * w * np.cos(w * t)).sum())

    x = np.zeros(7)
    worst = 0.0
    for i in range(int(round(t_end / hold))):
        u = min(max(k4 * (x[6] - x[3]), -u_max), u_max)

        def f(t, s, u=u):
            y, yd1 = yd(t)
            ds = A @ s
            ds[4] += gains[0] / t2 * y + yd1 / t2  # (17) with y_d and y_d' through the chi_2 filter
            ds[3] += u / plant.J
            return ds

        t0 = i * hold
        sol = solve_ivp(f, (t0, t0 + hold), x, rtol=1e-10, atol=1e-12, max_step=1e-3, dense_output=True)
        if t0 + hold > t_end - tail:
            for t in np.linspace(max(t0, t_end - tail), t0 + hold, 11):
                worst = max(worst, abs(sol.sol(t)[0] - yd(t)[0]))
        x = sol.y[:, -1]
    return worst


@pytest.mark.parametrize(("rates", "recovers"), [((5.95, 0.264, 12.0, 20.0, 100.0), False),
                                                 ((3.0, 0.5, 1.0, 60.0, 100.0), True)])
def test_saturated_tail_error_against_scipy(rates, recovers):
    """A light, lightly damped horizontal rotor (suite plant r0023): with the fast loops the held,
    saturated linear loop falls into a limit cycle; with gentle ones it recovers. The rule's
    discrete check agrees with scipy's integration of the same loop."""
    from flexjoint.plant import Friction, PlantParams
    from flexjoint.reference import SumOfSines
    from flexjoint.robot_design import loop_gains, saturated_tail_error

    p = PlantParams(M=0.341, L=1.0, g=0.0, K=12.73, J=4.879e-4, B=4.975e-3, friction=Friction(kind="none"))
    ref = SumOfSines(amplitudes=(0.5, 0.5), omegas=(1.0, 0.5))
    g = loop_gains(p, *rates)
    e = saturated_tail_error(p, g, ref, 0.3033, 0.04, t_end=4.0, tail=1.0, dt=1e-3)
    e_ref = _scipy_saturated_tail(p, g, ref, 0.3033, 0.04, 4.0, 1.0)
    unsat = saturated_tail_error(p, g, ref, 1e6, 0.04, t_end=4.0, tail=1.0, dt=1e-3)
    assert e == pytest.approx(e_ref, rel=0.02)
    if recovers:  # left with about its unsaturated error (still settling at 4 s)
        assert e < 1.5 * unsat
    else:  # an error of the order of the reference, and it is the saturation, not the hold
        assert e > 0.5 and unsat < 0.05


# scipy evaluates the response through ss2tf, whose numerator has leading coefficients of
# round-off size here; it warns about them, and the 1e-9 agreement below is the check
@pytest.mark.filterwarnings("ignore::scipy.signal.BadCoefficients")
def test_batched_predicted_errors_against_scipy_frequency_response():
    """The scan's batched |H(jw) - 1| sum against scipy's frequency response of each closed loop."""
    from scipy.signal import freqresp

    from flexjoint.plant import PlantParams
    from flexjoint.reference import SumOfSines
    from flexjoint.robot_design import _predicted_errors, closed_loop_matrix, loop_gains

    pl = PlantParams(M=0.3, g=0.0, K=40.0, J=0.002, B=0.05)
    ref = SumOfSines(amplitudes=(0.5, 0.5), omegas=(1.0, 0.5))
    rates = [(40.0, 0.05, 100.0, 15.0, 20.0), (5.95, 0.264, 12.0, 6.2, 952.0), (2.0, 1.0, 0.3, 2.0, 30.0)]
    gains = [loop_gains(pl, *r) for r in rates]
    As = np.stack([closed_loop_matrix(pl, g) for g in gains])
    got = _predicted_errors(As, gains, ref)
    for A, g, e in zip(As, gains, got, strict=True):
        b = np.zeros((7, 2))
        b[4] = (g[0] / g[4], 1.0 / g[4])
        tot = 0.0
        for amp, w in zip(ref.amplitudes, ref.omegas, strict=True):
            # y_d = A sin(w t): input column 0 carries y_d, column 1 carries y_d' = j w y_d
            _, h0 = freqresp((A, b[:, :1], np.eye(7)[:1], np.zeros((1, 1))), w=[w])
            _, h1 = freqresp((A, b[:, 1:], np.eye(7)[:1], np.zeros((1, 1))), w=[w])
            tot += abs(h0[0] + 1j * w * h1[0] - 1.0) * amp
        assert e == pytest.approx(tot, rel=1e-9)


def test_wider_scan_picks_a_fast_loop_that_meets_every_goal():
    """Random plant r0003 (seed 0): the scan's choice, its gains by hand, and the goals it meets,
    each recomputed with the rule's public one-candidate functions."""
    from flexjoint.robot_design import (
        ERR_GOAL,
        closed_loop_matrix,
        held_loop_radius,
        predicted_error,
        saturated_tail_error,
    )
    from flexjoint.suite import _design_config

    sp = random_plants(4, 0)[3]
    cfg = _design_config("exact", sp, 20.0)  # the suite's scenario for this plant
    d, rule = design(cfg, "exact")
    lp = rule.loops
    assert lp.meets and lp.rates == (20.0, 0.1, 12.0, 2.0, 300.0)  # k1 = 20 1/s: not in the earlier grid
    J, B = sp.plant.J, sp.plant.B
    k4 = J * max(300.0, 1.2 * B / J) - B
    k3 = 2.0 * (k4 + B) / k4
    c = d.controller
    assert (c.k1, c.k2, c.tau2) == (20.0, 12.0, 0.1)
    assert c.k3 == pytest.approx(k3, rel=1e-12) and c.k4 == pytest.approx(k4, rel=1e-12)
    A = closed_loop_matrix(sp.plant, lp.gains)
    assert np.linalg.eigvals(A).real.max() < -0.2
    e = predicted_error(A, lp.gains, cfg.reference)
    assert e == pytest.approx(lp.error, rel=1e-9) and e <= ERR_GOAL
    assert held_loop_radius(sp.plant, lp.gains, 0.04) <= 0.97
    assert saturated_tail_error(sp.plant, lp.gains, cfg.reference, sp.u_max, 0.04) <= ERR_GOAL
