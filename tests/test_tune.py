"""Tuning: penalties, determinism, robust evaluation, and the CLI's best.toml preset."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

import flexjoint as fj
from flexjoint.cli import main
from flexjoint.config import load_config
from flexjoint.errors import ConfigError
from flexjoint.jobs import LocalExecutor, default_dists, draw_overrides, parse_constraint, run_seed
from flexjoint.jobs.figures import pareto_mask
from flexjoint.jobs.tune import (
    PENALTY_CONSTRAINT,
    PENALTY_DIVERGED,
    penalised,
    tune,
)
from flexjoint.metrics import METRIC_NAMES

SHORT = ["sim.t_end=0.5", "sim.sample_period=1e-3"]


def cfg():
    return fj.load_preset("pd-v1", SHORT)


def row(status="ok", t_end=0.5, **m):
    base = {k: 0.1 for k in METRIC_NAMES} | {"updates": 10, "max_abs_u": 1.0}
    return {"status": status, "t_end": t_end, "error": None, **base, **m}


def test_constraint_parsing():
    c = parse_constraint("rms_z1<=0.02")
    assert (c.metric, c.op, c.value) == ("rms_z1", "<=", 0.02)
    assert c.violation(0.01) == 0.0 and c.violation(0.03) == pytest.approx(0.5)
    assert c.violation(math.nan) == 1.0
    assert parse_constraint(" updates >= 5 ").violation(4) == pytest.approx(0.2)
    for bad in ("rms_z1<0.02", "nope<=1", "rms_z1<=x", "rms_z1<=inf"):
        with pytest.raises(ConfigError, match="--constraint"):
            parse_constraint(bad)


def test_penalty_orders_feasible_infeasible_diverged_error():
    cons = [parse_constraint("rms_z1<=0.2")]
    feas = penalised([row(rms_z1=0.15)], "rms_z1", cons, 2.2, 0.5)
    viol = penalised([row(rms_z1=0.3)], "rms_z1", cons, 2.2, 0.5)
    sat = penalised([row(max_abs_u=3.0)], "rms_z1", cons, 2.2, 0.5)  # u beyond u_max
    late = penalised([row(status="diverged", t_end=0.4)], "rms_z1", cons, 2.2, 0.5)
    early = penalised([row(status="diverged", t_end=0.1)], "rms_z1", cons, 2.2, 0.5)
    err = penalised([row(status="error", t_end=None, error="boom")], "rms_z1", cons, 2.2, 0.5)
    assert feas["F"] == 0.15 and feas["feasible"]
    assert viol["F"] == pytest.approx(PENALTY_CONSTRAINT * 1.5) and not viol["feasible"]
    assert sat["F"] > PENALTY_CONSTRAINT
    assert feas["F"] < viol["F"] < late["F"] < early["F"] < err["F"]
    assert late["F"] == pytest.approx(PENALTY_DIVERGED * (2 - 0.8))
    # robust: mean objective, worst-case constraint, any diverged draw diverges
    two = penalised([row(rms_z1=0.1), row(rms_z1=0.25)], "rms_z1", cons, 2.2, 0.5)
    assert two["objective"] == pytest.approx(0.175) and not two["feasible"]
    one_diverged = penalised([row(), row(status="diverged")], "rms_z1", [], 2.2, 0.5)
    assert one_diverged["status"] == "diverged"


def test_pareto_mask_against_brute_force():
    rng = np.random.default_rng(0)
    a, b = rng.integers(0, 8, 60).astype(float), rng.random(60)
    keep = pareto_mask(a, b)
    for i in range(60):
        dominated = any(a[j] <= a[i] and b[j] <= b[i] and (a[j] < a[i] or b[j] < b[i])
                        for j in range(60))
        assert keep[i] == (not dominated)


def test_tune_is_deterministic_and_improves_on_the_start():
    params = ["controller.kp=1:40", "controller.kd=0:3"]
    with LocalExecutor(1) as ex:
        r1 = tune(cfg(), params, ex, objective="rms_z1", budget=24, seed=5, progress=False)
        r2 = tune(cfg(), params, ex, objective="rms_z1", budget=24, seed=5, progress=False)
    pd.testing.assert_frame_equal(r1.history, r2.history, check_exact=True)
    assert r1.n_evaluations <= 24 + 1 and r1.history["role"].iloc[0] == "start"
    assert r1.best_eval["F"] < r1.start_eval["F"]
    h = r1.history
    assert ((h["controller.kp"] >= 1) & (h["controller.kp"] <= 40)).all()
    # the best history row is what simulate gives for the best config
    res = fj.simulate(r1.best_config)
    assert res.metrics["rms_z1"] == r1.best_eval["rms_z1"]


def test_robust_objective_is_the_mean_over_common_draws():
    with LocalExecutor(1) as ex:
        r = tune(cfg(), ["controller.kp=2:20"], ex, objective="rms_z1", budget=10, robust=3,
                 spread=0.2, seed=8, popsize=5, progress=False)
    unique = int((~r.history["cached"]).sum())
    assert r.n_simulations == 3 * unique
    best = r.best_eval
    vals = []
    for j in range(3):
        s = run_seed(8, j)
        ov = {**draw_overrides(cfg(), default_dists(0.2), s),
              "controller.kp": best["controller.kp"], "sim.seed": s}
        vals.append(fj.simulate(cfg().with_overrides(ov)).metrics["rms_z1"])
    assert best["objective"] == pytest.approx(np.mean(vals), rel=0, abs=1e-15)


def test_integer_parameters_stay_integers():
    with LocalExecutor(1) as ex:
        r = tune(cfg(), ["trigger.every=1:6"], ex, objective="updates", budget=10, popsize=5,
                 seed=2, progress=False)
    ev = r.history["trigger.every"].to_numpy()
    assert np.all(ev == np.round(ev)) and r.best["trigger.every"] == 6
    assert r.best_eval["updates"] == math.ceil(500 / 6)


def test_bad_tune_input():
    with LocalExecutor(1) as ex:
        for kwargs, field in (
            ({"params": ["controller.kp=1:2:3"]}, "--param"),
            ({"params": ["controller.kp=3:1"]}, "--param"),
            ({"params": ["controller.zz=1:2"]}, "--param"),
            ({"params": ["controller.kp=1:2"], "budget": 3}, "--budget"),
            ({"params": ["controller.kp=1:2"], "objective": "speed"}, "--objective"),
        ):
            params = kwargs.pop("params")
            with pytest.raises(ConfigError) as ei:
                tune(cfg(), params, ex, progress=False, **kwargs)
            assert ei.value.field.startswith(field)


def test_cli_tune_writes_a_preset_that_simulate_runs(tmp_path, capsys):
    out = tmp_path / "t"
    argv = ["tune", "--preset", "pd-v1", *sum((["--set", s] for s in SHORT), []),
            "--param", "controller.kp=1:40", "--param", "controller.kd=0:3",
            "--objective", "rms_z1", "--constraint", "max_abs_uc<=2.5", "--budget", "20",
            "--seed", "3", "--out", str(out), "--workers", "1", "--no-progress"]
    assert main(argv) == 0
    assert {"best.toml", "history.parquet", "history.csv", "tune.json", "figures"} <= {
        p.name for p in out.iterdir()}
    hist = pd.read_parquet(out / "history.parquet")
    assert len(pd.read_csv(out / "history.csv")) == len(hist)
    summary = json.loads((out / "tune.json").read_text())
    assert summary["best_eval"]["F"] < summary["start_eval"]["F"]
    best = fj.config_from_dict(load_config(out / "best.toml"))
    assert best.controller.kp == summary["best"]["controller.kp"]
    assert best.sim.t_end == 0.5  # a complete config, base overrides included
    capsys.readouterr()
    assert main(["simulate", str(out / "best.toml"), "--out", str(tmp_path / "s"),
                 "--no-figures"]) == 0
    got = json.loads((tmp_path / "s" / "metrics.json").read_text())["runs"][0]
    assert got["rms_z1"] == summary["best_eval"]["rms_z1"]
    assert got["max_abs_uc"] <= 2.5


def test_tune_rejects_a_key_without_a_start_value_and_keeps_best_inside_the_box(tmp_path):
    import subprocess
    import sys

    out = subprocess.run(
        [sys.executable, "-m", "flexjoint", "tune", "--preset", "model-dsc-v1", "--set", "sim.t_end=0.1",
         "--param", "controller.nominal.M=0.2:0.3", "--budget", "10", "--seed", "0",
         "--out", str(tmp_path / "t"), "--no-progress"],
        capture_output=True, text=True, timeout=120,
    )
    assert out.returncode == 2 and "controller.nominal.M" in out.stderr
    assert "Traceback" not in out.stderr and len(out.stderr.strip().splitlines()) == 1


def test_best_stays_inside_the_param_box_when_the_start_is_outside_and_better(tmp_path):
    """pd-v1's kp = 5 tracks better than any kp in [0.1, 0.2], but lies outside the box."""
    import subprocess
    import sys
    import tomllib

    out = tmp_path / "t"
    run = subprocess.run(
        [sys.executable, "-m", "flexjoint", "tune", "--preset", "pd-v1", "--set", "sim.t_end=0.5",
         "--param", "controller.kp=0.1:0.2", "--budget", "10", "--seed", "0", "--workers", "1",
         "--out", str(out), "--no-progress"],
        capture_output=True, text=True, timeout=300,
    )
    assert run.returncode == 0, run.stderr
    kp = tomllib.loads((out / "best.toml").read_text())["controller"]["kp"]
    assert 0.1 <= kp <= 0.2


def test_suite_penalty_counts_the_plants_that_miss_and_their_shortfall():
    from flexjoint.jobs.tune import suite_penalised

    good = row(rms_z1=0.01, max_abs_z1_tail=0.005, updates=100, max_abs_u=1.0)
    far = row(rms_z1=0.1, max_abs_z1_tail=0.005, updates=100, max_abs_u=1.0)     # rms 2x: capped at 1
    near = row(rms_z1=0.01, max_abs_z1_tail=0.025, updates=100, max_abs_u=1.0)   # tail 25 % over
    sat = row(rms_z1=0.01, max_abs_z1_tail=0.005, updates=100, max_abs_u=2.2)    # 10 % over its u_max
    gone = row(status="diverged", t_end=0.1)
    out = suite_penalised([good, far, near, sat, gone], [2.0] * 5)
    assert out["n_meets"] == 1 and out["n_diverged"] == 1 and not out["feasible"]
    assert out["F"] == pytest.approx(4 + (0 + 1 + 0.25 + 0.1 + 1) / 5)
    assert suite_penalised([good], [2.0])["F"] == 0.0
    assert suite_penalised([good], [0.5])["n_meets"] == 0  # each plant's own u_max


def test_suite_tuning_runs_each_candidate_on_the_same_suite_plants():
    from flexjoint.suite import meets_targets, random_plants

    base = fj.load_preset("pd-v1", ["sim.t_end=0.5"])
    with LocalExecutor(1) as ex:
        r = tune(base, ["controller.kp=2:40"], ex, budget=10, popsize=5, seed=3, progress=False,
                 suite_plants=3, suite_seed=4)
    assert r.settings["objective"] == "suite_misses" and r.settings["suite_plants"] == 3
    assert r.n_simulations == 3 * int((~r.history["cached"]).sum())
    best = r.best_eval
    meets, rms = 0, []
    for sp in random_plants(3, 4):  # what flexjoint suite runs: the plant, its u_max, the paper's y_d
        c = base.replace(plant=sp.plant, reference=fj.SumOfSines(amplitudes=(0.5, 0.5), omegas=(1.0, 0.5)),
                         saturation=base.saturation.__class__(kind=base.saturation.kind, u_max=sp.u_max))
        res = fj.simulate(c.with_overrides({"controller.kp": best["controller.kp"]}))
        meets += meets_targets({"status": res.status, **res.metrics}, sp.u_max)
        rms.append(res.metrics["rms_z1"])
    assert best["n_meets"] == meets and best["rms_z1"] == pytest.approx(np.mean(rms), rel=0, abs=1e-15)
    assert best["F"] <= r.start_eval["F"]
    with LocalExecutor(1) as ex:
        for kwargs, field in (({"robust": 2}, "--suite-plants"),
                              ({"constraints": ["rms_z1<=0.1"]}, "--constraint"),
                              ({"suite_plants": -1}, "--suite-plants")):
            kwargs = {"suite_plants": 2, **kwargs}
            with pytest.raises(ConfigError) as ei:
                tune(base, ["controller.kp=2:40"], ex, budget=10, popsize=5, progress=False, **kwargs)
            assert ei.value.field == field
        with pytest.raises(ConfigError) as ei:
            tune(base, ["plant.K=1:3"], ex, budget=10, popsize=5, progress=False, suite_plants=2)
        assert ei.value.field == "plant.K"


@pytest.mark.parametrize("extra, field", [
    (["--suite-plants", "2", "--objective", "updates"], "--objective"),
    (["--suite-plants", "2", "--spread", "0.3"], "--spread"),
    (["--suite-seed", "3"], "--suite-seed"),
])
def test_cli_refuses_flags_that_do_not_go_with_suite_plants(tmp_path, capsys, extra, field):
    code = main(["tune", "--preset", "pd-v1", "--param", "controller.kp=2:40", *extra,
                 "--seed", "0", "--out", str(tmp_path / "t")])
    assert code == 2 and field in capsys.readouterr().err
    assert not (tmp_path / "t").exists()


def test_suite_tuning_refuses_an_objective_in_the_library_too():
    with LocalExecutor(1) as ex, pytest.raises(ConfigError) as ei:
        tune(cfg(), ["controller.kp=2:40"], ex, objective="updates", budget=10, popsize=5,
             progress=False, suite_plants=2)
    assert ei.value.field == "--objective"
