"""The optional refinement of a design by a short, bounded tune (flexjoint.design_refine)."""

from __future__ import annotations

import pandas as pd
import pytest

import flexjoint as fj
from flexjoint.design_refine import REFINED_KEYS, SPAN, refine
from flexjoint.errors import ConfigError
from flexjoint.robot_design import design


@pytest.fixture(scope="module")
def designed():
    base = fj.load_preset("paper-tuned-v1", {"sim.t_end": 1.0})
    return design(base, "exact")[0]


def test_refinement_searches_around_the_rule_and_is_never_worse(designed):
    a = refine(designed, budget=10, seed=1, workers=1)
    b = refine(designed, budget=10, seed=1, workers=1)
    pd.testing.assert_frame_equal(a.result.history, b.result.history, check_exact=True)
    h = a.result.history
    for key in REFINED_KEYS:
        v = fj.config_to_dict(designed)
        for part in key.split("."):
            v = v[part]
        assert h[key].iloc[0] == v  # the rule's choice is the start
        assert ((h[key] >= v / SPAN) & (h[key] <= v * SPAN)).all()
    assert a.result.best_eval["F"] <= a.result.start_eval["F"]
    # the refined scenario runs to the metrics the search recorded for it (an independent run)
    res = fj.simulate(a.config)
    row = a.result.best_eval if a.improved else a.result.start_eval
    assert res.metrics["rms_z1"] == row["rms_z1"] and res.metrics["updates"] == row["updates"]
    assert a.config.name == designed.name
    assert a.config.plant == designed.plant and a.config.reference == designed.reference


def test_refinement_refuses_what_is_not_an_etabtc_design():
    with pytest.raises(ConfigError) as info:
        refine(fj.load_preset("pd-v1", {"sim.t_end": 0.1}), budget=10, workers=1)
    assert info.value.field == "--refine" and "ETABTC" in info.value.message


def test_cli_design_refine(tmp_path, capsys):
    from flexjoint.cli import main
    from flexjoint.config import config_from_dict, load_config

    out = tmp_path / "d.toml"
    args = ["design", "--preset", "paper-tuned-v1", "--set", "sim.t_end=1.0", "--knowledge", "exact",
            "--refine", "10", "--workers", "1", "--out", str(out)]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "refined by 11 runs" in text
    cfg = config_from_dict(load_config(out))
    assert cfg.controller.k1 > 0 and cfg.plant == fj.load_preset("paper-tuned-v1").plant
    bad = tmp_path / "e.toml"
    assert main([*args[:-4], "--knowledge", "rough", "--out", str(bad)]) == 2
    assert "--refine" in capsys.readouterr().err and not bad.exists()


@pytest.mark.parametrize("extra, field", [
    (["--refine", "5", "--knowledge", "exact"], "--refine"),
    (["--refine", "-1", "--knowledge", "exact"], "--refine"),
    (["--workers", "2"], "--workers"),
    (["--inertia", "held"], "--inertia"),
])
def test_cli_design_refuses_flags_that_would_be_ignored(tmp_path, capsys, extra, field):
    from flexjoint.cli import main

    out = tmp_path / "d.toml"
    assert main(["design", "--preset", "paper-tuned-v1", *extra, "--out", str(out)]) == 2
    assert field in capsys.readouterr().err and not out.exists()
