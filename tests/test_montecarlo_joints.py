"""Monte Carlo on a robot: one result column per joint for the per-joint draws and the initial-state spread.

Runs ``two-link-model`` (the kinds test_multijoint_control.py already
compiles) for 0.2 s.
"""

from __future__ import annotations

import json
import shlex

import numpy as np
import pandas as pd
import pytest

from flexjoint.cli import main
from flexjoint.config import config_to_dict
from flexjoint.errors import ConfigError
from flexjoint.jobs import ResultStore
from flexjoint.jobs.design import config_leaves
from flexjoint.jobs.montecarlo import (
    default_dists,
    draw_overrides,
    montecarlo_job,
    parse_dist,
    with_default_dists,
)
from flexjoint.presets import preset_dict
from flexjoint.scenario import load_scenario
from flexjoint.sim.simulate import initial_state

SETS = ["sim.t_end=0.2"]


def test_per_joint_draws_have_one_column_per_joint_in_the_csv(tmp_path, capsys):
    out = tmp_path / "mc"
    argv = ["montecarlo", "--preset", "two-link-model", *sum((["--set", s] for s in SETS), []),
            "--n", "3", "--seed", "5", "--out", str(out), "--workers", "1", "--x0-spread", "0.01,0,0.02,0",
            "--no-progress", "--no-figures"]
    assert main(argv) == 0
    csv = pd.read_csv(out / "results.csv")
    df = ResultStore(out).load()  # the same rows, floats exact
    assert set(csv["status"]) == {"ok"}
    nominal = preset_dict("two-link-model")["plant"]
    base = load_scenario(preset="two-link-model", overrides=SETS)
    for key in ("K", "J", "B"):
        cols = [f"plant.{key}[{i}]" for i in range(2)]
        assert set(cols) <= set(csv.columns) and f"plant.{key}" not in csv.columns
        assert not csv[cols].isna().to_numpy().any()  # the CSV column is filled
        np.testing.assert_allclose(csv[cols].to_numpy(), df[cols].to_numpy(), rtol=1e-14)
        drawn = df[cols].to_numpy()
        assert np.all(np.abs(drawn / np.array(nominal[key]) - 1.0) <= 0.2)  # --spread 0.2
        assert len(np.unique(drawn)) == drawn.size  # each joint and run drawn alone
        for r in range(len(csv)):  # the columns are the values the run used (its overrides)
            assert list(drawn[r]) == json.loads(df["overrides"][r])[f"plant.{key}"]
    assert not csv[[f"sim.x0[{j}]" for j in range(8)]].isna().to_numpy().any()
    x0 = df[[f"sim.x0[{j}]" for j in range(8)]].to_numpy()
    # 4 half-widths are q, q', theta, theta' of every joint; x0_mode = reference: offsets about y_d(0)
    for r in range(len(df)):
        ov = json.loads(df["overrides"][r])
        drawn_plant = base.with_overrides({k: v for k, v in ov.items() if k.startswith("plant.")})
        off = x0[r] - initial_state(drawn_plant)
        half = np.array([0.01, 0.01, 0.0, 0.0, 0.02, 0.02, 0.0, 0.0])
        assert np.all(np.abs(off) <= half) and np.all(off[half == 0] == 0.0)
        assert np.all(off[half > 0] != 0.0)
    # a row replays: its overrides (lists per joint) go back through --set
    words = shlex.split(df["replay"][1])
    capsys.readouterr()
    assert main([*words[1:], "--out", str(tmp_path / "replay"), "--no-figures"]) == 0
    got = json.loads((tmp_path / "replay" / "metrics.json").read_text())["runs"][0]
    assert got["rms_z1"] == df["rms_z1"][1] and got["updates"] == df["updates"][1]


def test_x0_spread_of_the_wrong_length_is_bad_input():
    base = load_scenario(preset="two-link-model", overrides=SETS)
    with pytest.raises(ConfigError) as err:
        montecarlo_job(base, {"preset": "two-link-model"}, 2, 1, default_dists(0.1)[:3], [0.1] * 6)
    assert err.value.field == "--x0-spread" and "or 8 (one per state)" in err.value.message
    one = load_scenario(preset="paper-v1")
    job = montecarlo_job(one, {"preset": "paper-v1"}, 2, 1, default_dists(0.1), [0.1, 0, 0, 0])
    assert [c.name for c in job.columns] == ["plant.K", "plant.J", "plant.B", "plant.M",
                                             "sim.x0[0]", "sim.x0[1]", "sim.x0[2]", "sim.x0[3]"]


def test_dist_on_one_entry_draws_what_the_whole_list_draws_for_that_joint():
    """``--dist plant.K[1]=rel:f``: joint 2 alone, from the stream joint 2 has in a ``plant.K`` draw."""
    base = load_scenario(preset="two-link-model", overrides=SETS)
    data = config_to_dict(base)
    one = parse_dist("plant.K[1]=rel:0.2", data)
    whole = parse_dist("plant.K=rel:0.2", data)
    for seed in (3, 7):
        a, b = draw_overrides(base, [one], seed), draw_overrides(base, [whole], seed)
        assert list(a) == ["plant.K[1]"] and a["plant.K[1]"] == b["plant.K"][1] != base.plant.K[1]
        assert base.with_overrides(a).plant.K == (base.plant.K[0], a["plant.K[1]"])
    job = montecarlo_job(base, {"preset": "two-link-model"}, 2, 1, [one])
    assert [c.name for c in job.columns] == ["plant.K[1]"]
    etabtc = config_to_dict(load_scenario(preset="two-link-etabtc"))
    assert parse_dist("controller.joints.1.k1=rel:0.1", etabtc).key == "controller.joints[1].k1"
    # the dotted spelling is the same entry: same key, same stream, same column
    dotted = parse_dist("plant.K.1=rel:0.2", data)
    assert dotted == one and draw_overrides(base, [dotted], 3) == draw_overrides(base, [one], 3)
    # the entry replaces the default whole-list draw (the CLI's --spread), and both given is refused
    dists = with_default_dists([one], 0.2, config_leaves(data))
    assert [d.key for d in dists] == ["plant.J", "plant.B", "plant.K[1]"]
    with pytest.raises(ConfigError) as err:
        montecarlo_job(base, {"preset": "two-link-model"}, 2, 1, [whole, one])
    assert "plant.K and its entry plant.K[1] are both drawn" in err.value.message
    with pytest.raises(ConfigError) as err:
        parse_dist("plant.K[2]=rel:0.2", data)
    assert "indices 0 to 1 (counted from 0" in err.value.message
