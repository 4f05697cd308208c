"""``flexjoint compare`` and the reference frontier."""

from __future__ import annotations

import json
import math
from dataclasses import fields, replace

import numpy as np
import pytest

import flexjoint as fj
from flexjoint.cli import build_parser, main
from flexjoint.compare import (
    COMPARE_CONTROLLERS,
    COMPARE_TRIGGERS,
    CompareResult,
    build_specs,
    run_compare,
    scenario_for,
    select_pairs,
    sweep_field,
)
from flexjoint.errors import ConfigError
from flexjoint.frontier import frontier_config, frontier_updates_at
from flexjoint.jobs.cli import _executor


def test_default_pairs_are_the_cross():
    pairs = select_pairs()
    assert pairs[: len(COMPARE_CONTROLLERS)] == [(c, "periodic") for c in COMPARE_CONTROLLERS]
    assert pairs[len(COMPARE_CONTROLLERS):] == [
        ("etabtc", t) for t in COMPARE_TRIGGERS if t != "periodic"
    ]
    assert len(set(pairs)) == len(pairs)
    assert select_pairs(["pd_gravity"], None) == [("pd_gravity", "periodic")]
    assert select_pairs(None, ["fixed"]) == [("etabtc", "fixed")]
    assert select_pairs(["pd_gravity", "flatness"], ["fixed", "relative"]) == [
        ("pd_gravity", "fixed"), ("pd_gravity", "relative"),
        ("flatness", "fixed"), ("flatness", "relative"),
    ]


@pytest.mark.parametrize("ctrls, trigs, field", [
    (["nope"], None, "--controllers"), (None, ["fixed", "fixed"], "--triggers"),
    ([], None, "--controllers"),
])
def test_bad_names_are_config_errors(ctrls, trigs, field):
    with pytest.raises(ConfigError) as exc:
        select_pairs(ctrls, trigs)
    assert exc.value.field == field


def test_scenario_keeps_same_kind_parameters():
    base = fj.load_preset("paper-v1")
    same = scenario_for(base, "etabtc", "mixed")
    assert same.controller is base.controller and same.trigger is base.trigger
    other = scenario_for(base, "model_dsc", "fixed")
    assert other.controller == fj.CONTROLLERS["model_dsc"]()
    assert (other.plant, other.sim, other.saturation) == (base.plant, base.sim, base.saturation)


def test_sweeps_scale_the_threshold():
    base = fj.load_preset("pd-v1", {"sim.t_end": 1.0})
    specs = build_specs(base, [("pd_gravity", "fixed")], sweep_points=5, frontier=False)
    m0 = fj.TRIGGERS["fixed"]().m
    values = sorted(s.config.trigger.m for s in specs if s.role == "sweep")
    assert values == pytest.approx([m0 / 4, m0 / 2, 2 * m0, 4 * m0])


def test_frontier_interpolates_in_log_log():
    # a power law updates = 10 / rms is a line in log-log: interpolation is exact
    rms = np.array([1e-4, 1e-3, 1e-2, 1e-1])
    upd = 10.0 / rms
    v, how = frontier_updates_at(3e-3, upd, rms)
    assert how == "interpolated" and v == pytest.approx(10.0 / 3e-3, rel=1e-12)
    assert frontier_updates_at(1.0, upd, rms) == (100.0, "below")
    assert frontier_updates_at(1e-5, upd, rms) == (1e5, "above")
    assert math.isnan(frontier_updates_at(1e-3, np.zeros(0), np.zeros(0))[0])


def test_frontier_config_is_open_loop_feedforward():
    base = fj.load_preset("paper-v1")
    cfg = frontier_config(base, 0.01)
    assert cfg.controller.NAME == "feedforward" and cfg.controller.nominal is None
    assert cfg.trigger.NAME == "send_on_delta" and cfg.trigger.delta == 0.01
    assert cfg.saturation.kind == "none" and cfg.sim.x0_mode == "reference"
    assert cfg.plant == base.plant and cfg.sim.t_end == base.sim.t_end


def test_run_compare_matches_direct_simulation():
    base = fj.load_preset("pd-v1", {"sim.t_end": 1.0})
    res = run_compare(base, [("pd_gravity", "fixed"), ("model_dsc", "periodic")], workers=2,
                      sweep_points=3, progress=False)
    direct = fj.simulate(scenario_for(base, "model_dsc", "periodic"))
    entry = res.runs[1]
    assert entry["name"] == "model_dsc+periodic"
    assert entry["rms_z1"] == direct.metrics["rms_z1"]
    assert entry["updates"] == direct.metrics["updates"] == 1000
    assert len(res.sweeps) == 2 and len(res.frontier) > 5
    # the frontier's error falls as its updates rise
    u, r = res.frontier_curve()
    assert np.all(np.diff(u) > 0) and np.all(np.diff(r) < 0)


def test_cli_compare_writes_everything(tmp_path, capsys):
    out = tmp_path / "cmp"
    code = main([
        "compare", "--preset", "paper-v1", "--controllers", "model_dsc,linear_dsc",
        "--triggers", "fixed", "--t-end", "2", "--workers", "1", "--sweep-points", "3",
        "--no-progress", "--out", str(out),
    ])
    assert code == 0
    for name in ("metrics.json", "COMPARE.md", "config.toml", "pareto.png", "pareto.svg",
                 "overlay.png", "overlay.svg"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    data = json.loads((out / "metrics.json").read_text())
    assert [r["name"] for r in data["runs"]] == ["model_dsc+fixed", "linear_dsc+fixed"]
    for r in data["runs"]:
        assert r["status"] == "ok" and r["t_end"] == pytest.approx(2.0)
        for key in ("rms_z1", "updates", "max_abs_z1_tail", "update_causes", "rms_z1_tail"):
            assert key in r
    assert len(data["sweeps"]) == 4 and data["frontier"]
    md = (out / "COMPARE.md").read_text()
    assert "model_dsc+fixed" in md and "flexjoint compare --preset paper-v1" in md
    printed = capsys.readouterr().out
    assert "linear_dsc+fixed" in printed and "frontier updates" in printed


@pytest.mark.parametrize("args, field", [
    (["--controllers", "model_dsc,bogus"], "--controllers"),
    (["--t-end", "-1"], "--t-end"),
    (["--workers", "0"], "--workers"),
    (["--preset", "no-such-preset"], "preset"),
    (["--set", "trigger.m=0"], "trigger.m"),
])
def test_cli_compare_bad_input_exit_2(tmp_path, capsys, args, field):
    base = ["compare", "--preset", "pd-v1", "--out", str(tmp_path / "x")]
    if args[0] == "--preset":
        base = ["compare", "--out", str(tmp_path / "x")]
    if args[0] == "--set":
        base += ["--set", "trigger.kind=fixed"]
    code = main(base + args)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and field in err[0]
    assert not (tmp_path / "x").exists()


# ---------------------------------------------------------------------------
# equal terms (issue 9 items 13 and 14)
# ---------------------------------------------------------------------------
def test_rules_share_the_base_rules_guard_and_signal_by_default():
    base = fj.load_preset("paper-tuned-v1")
    assert (base.trigger.min_inter_event, base.trigger.compare) == (0.012, "applied")
    for rule in ("fixed", "relative", "switching", "send_on_delta"):
        trig = scenario_for(base, "etabtc", rule).trigger
        assert (trig.min_inter_event, trig.compare) == (0.012, "applied"), rule
        default = fj.TRIGGERS[rule]()
        assert scenario_for(base, "etabtc", rule, equal_terms=False).trigger == default
        # only the shared options change: the rule's own thresholds keep their defaults
        assert trig == replace(default, min_inter_event=0.012, compare="applied")
    # every pair runs at the base's sample period and integration (the [30] comparison)
    dsc = scenario_for(base, "model_dsc", "periodic")
    assert dsc.sim == base.sim and dsc.sim.sample_period == 1e-3


def test_sweeps_use_the_rule_classes_threshold_attribute():
    assert {t: sweep_field(t) for t in COMPARE_TRIGGERS} == {
        "periodic": None, "mixed": "a", "fixed": "m", "relative": "m1", "switching": "m1",
        "send_on_delta": "delta",
    }
    for name, cls in fj.TRIGGERS.items():
        f = sweep_field(name)
        assert f is None or f in {x.name for x in fields(cls)}, name


def _summary(name, trigger, updates, rms, tail_updates, tail_rms, **extra):
    return {"name": name, "controller": "etabtc", "trigger": trigger, "status": "ok",
            "updates": updates, "rms_z1": rms, "updates_tail": tail_updates,
            "rms_z1_tail": tail_rms, **extra}


def test_equal_rms_picks_the_fewest_updates_within_the_tolerance():
    base = fj.load_preset("paper-tuned-v1")
    runs = [_summary("etabtc+mixed", "mixed", 260, 0.0200, 116, 0.0080),
            _summary("etabtc+fixed", "fixed", 363, 0.0200, 175, 0.0079)]
    sweeps = [
        _summary("p1", "fixed", 250, 0.0201, 117, 0.0090, group="etabtc+fixed", param="m", value=0.2),
        _summary("p2", "fixed", 280, 0.0199, 125, 0.0080, group="etabtc+fixed", param="m", value=0.1),
        _summary("p3", "fixed", 100, 0.0300, 50, 0.0300, group="etabtc+fixed", param="m", value=0.4),
        _summary("q1", "mixed", 200, 0.0210, 100, 0.0081, group="etabtc+mixed", param="a", value=1.4),
    ]
    res = CompareResult(base=base, runs=runs, sweeps=sweeps, rms_tolerance=0.01)
    eq = {e["name"]: e for e in res.equal_rms()}
    # whole horizon: bound 0.0202; fixed's cheapest point inside it is m = 0.2 (250 updates)
    assert (eq["etabtc+fixed"]["updates"], eq["etabtc+fixed"]["threshold"]) == (250, 0.2)
    assert eq["etabtc+mixed"]["updates"] == 260 and eq["etabtc+mixed"]["threshold"] == 0.35
    assert eq["etabtc+fixed"]["ratio"] == pytest.approx(250 / 260)
    # tail: bound 0.00808; m = 0.1 (125) for fixed, a = 0.35 (116) for mixed (1.4 is above it)
    assert (eq["etabtc+fixed"]["updates_tail"], eq["etabtc+fixed"]["threshold_tail"]) == (125, 0.1)
    assert eq["etabtc+mixed"]["updates_tail"] == 116
    # no tolerance: nothing of fixed reaches 0.0200 except its own run (363) and m = 0.1 (280)
    strict = {e["name"]: e for e in replace(res, rms_tolerance=0.0).equal_rms()}
    assert strict["etabtc+fixed"]["updates"] == 280


def test_cli_compare_reports_equal_and_unequal_terms(tmp_path, capsys):
    common = ["compare", "--preset", "paper-tuned-v1", "--triggers", "mixed,fixed",
              "--t-end", "1", "--workers", "1", "--sweep-points", "3", "--no-frontier",
              "--no-progress"]
    assert main([*common, "--out", str(tmp_path / "eq")]) == 0
    md = (tmp_path / "eq" / "COMPARE.md").read_text()
    assert "Equal terms" in md and "`min_inter_event = 0.012`" in md
    assert "## Trigger rules at equal rms z1" in md
    data = json.loads((tmp_path / "eq" / "metrics.json").read_text())
    assert data["equal_terms"] is True and [e["name"] for e in data["equal_rms"]] == [
        "etabtc+mixed", "etabtc+fixed"]
    assert main([*common, "--unequal", "--out", str(tmp_path / "uneq")]) == 0
    md = (tmp_path / "uneq" / "COMPARE.md").read_text()
    assert "**Unequal terms**" in md and "--unequal" in md
    fixed = json.loads((tmp_path / "uneq" / "metrics.json").read_text())["runs"][1]
    assert fixed["name"] == "etabtc+fixed" and fixed["min_inter_event_s"] < 0.012
    capsys.readouterr()


def test_compare_runs_on_the_jobs_executors_with_the_same_numbers(tmp_path, capsys):
    import distributed  # a test dependency (make test installs it): no skip

    base = fj.load_preset("pd-v1", {"sim.t_end": 0.5})
    pairs = [("pd_gravity", "fixed")]
    local = run_compare(base, pairs, workers=1, sweep_points=3, frontier=False, progress=False)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  host="127.0.0.1", protocol="tcp", dashboard_address=":0") as c:
        out = tmp_path / "d"
        assert main(["compare", "--preset", "pd-v1", "--t-end", "0.5", "--controllers",
                     "pd_gravity", "--triggers", "fixed", "--sweep-points", "3", "--no-frontier",
                     "--no-progress", "--scheduler", c.scheduler_address, "--out", str(out)]) == 0
    data = json.loads((out / "metrics.json").read_text())
    for a, b in zip(data["runs"] + data["sweeps"], local.runs + local.sweeps, strict=True):
        assert (a["name"], a["updates"], a["rms_z1"]) == (b["name"], b["updates"], b["rms_z1"])
    assert "--scheduler" in (out / "COMPARE.md").read_text()
    # the default executor (threads of this process, 2 for the 4 runs here): every number the same
    threads = tmp_path / "t"
    assert main(["compare", "--preset", "pd-v1", "--t-end", "0.5", "--controllers", "pd_gravity",
                 "--triggers", "fixed", "--sweep-points", "3", "--no-frontier", "--no-progress",
                 "--out", str(threads)]) == 0
    assert "--threads" not in (threads / "COMPARE.md").read_text()  # the defaults are not echoed
    ex = _executor(build_parser().parse_args(["compare", "--out", "x"]), 2)
    assert (ex.threads, ex.workers) == (True, 2)
    ex = _executor(build_parser().parse_args(["compare", "--out", "x", "--workers", "2"]), 2)
    assert (ex.threads, ex.workers) == (False, 2)
    tdata = json.loads((threads / "metrics.json").read_text())
    for a, b in zip(tdata["runs"] + tdata["sweeps"], data["runs"] + data["sweeps"], strict=True):
        a, b = dict(a), dict(b)
        a.pop("wall_time_s", None), b.pop("wall_time_s", None)
        assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)
    capsys.readouterr()


@pytest.mark.parametrize("periodic_on", [0, 1])
def test_per_actuator_rules_of_mixed_kinds_are_swept_and_compared_entry_by_entry(periodic_on):
    """Rule (54) on one actuator, periodic on the other: the sweep scales the rule that has a threshold."""
    from flexjoint.scenario import load_scenario

    base = load_scenario(preset="two-link-etabtc",
                         overrides=[f"trigger.actuators[{periodic_on}].kind=periodic"])
    mixed = base.trigger.actuators[1 - periodic_on]
    specs = build_specs(base, [("decentralised", "per-actuator")], sweep_points=3, frontier=False)
    assert [s.role for s in specs] == ["run", "sweep", "sweep"]
    for s in specs[1:]:
        rules = s.config.trigger.actuators
        assert rules[periodic_on] == base.trigger.actuators[periodic_on]  # no threshold: unchanged
        assert rules[1 - periodic_on].a == pytest.approx(s.value) != mixed.a
        assert s.param == "a"
    # one rule for every actuator: each keeps its own table where it is of that kind
    cfg = scenario_for(base, "decentralised", "mixed")
    assert cfg.trigger.actuators[1 - periodic_on] is mixed
    other = cfg.trigger.actuators[periodic_on]
    assert other.NAME == "mixed" and other.a == fj.TRIGGERS["mixed"]().a
