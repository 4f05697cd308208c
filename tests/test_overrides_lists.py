"""``--set`` into list entries: ``controller.joints[1].k1``, ``plant.K.0``, ``trigger.actuators[*].eps_s``.

Config building only (no simulation): each override is checked against the
same scenario edited by hand in its nested dict, the independent reference.
"""

from __future__ import annotations

import copy
import tomllib

import pytest

from flexjoint.cli import main
from flexjoint.config import apply_overrides, config_from_dict
from flexjoint.controllers import ETABTC
from flexjoint.errors import ConfigError
from flexjoint.presets import preset_dict
from flexjoint.scenario import load_scenario


def _cfg(preset: str, *sets: str):
    return load_scenario(preset=preset, overrides=list(sets))


def _by_hand(preset: str, edit) -> object:
    data = copy.deepcopy(preset_dict(preset))
    edit(data)
    return config_from_dict(data)


def test_dotted_and_bracket_index_are_the_same_entry_counted_from_zero():
    def edit(d):
        d["controller"]["joints"][1]["k1"] = 5.0

    want = _by_hand("two-link-etabtc", edit)
    for key in ("controller.joints.1.k1", "controller.joints[1].k1", " controller . joints [1] . k1"):
        assert _cfg("two-link-etabtc", f"{key}=5") == want
    base = _cfg("two-link-etabtc")
    assert want.controller.joints[0] == base.controller.joints[0]  # joint 1 untouched
    assert want.controller.joints[1].k1 == 5.0 != base.controller.joints[1].k1


#: A float key of each single-joint kind the robot presets use in their arrays of tables.
KEY = {"etabtc": "k1", "mixed": "eps_s", "sines": "offset"}


@pytest.mark.parametrize("preset", ["two-link-etabtc", "two-link-model-event", "two-link-etabtc-periodic"])
def test_each_entry_of_each_list_of_tables_alone(preset):
    """Every entry of every ``[[section.list]]``: one float key changed there, nothing else."""
    base = _cfg(preset)
    data = preset_dict(preset)
    lists = [(sec, name) for sec in ("controller", "reference", "trigger")
             for name, v in data.get(sec, {}).items() if isinstance(v, list) and v and isinstance(v[0], dict)]
    assert lists  # the robot presets have arrays of tables
    for sec, name in lists:
        comps = getattr(getattr(base, sec), name)
        key = KEY[comps[0].NAME]
        for i in range(base.n_joints):
            new = getattr(comps[i], key) + 0.5
            got = getattr(getattr(_cfg(preset, f"{sec}.{name}.{i}.{key}={new!r}"), sec), name)
            assert getattr(got[i], key) == new
            for j in range(base.n_joints):
                if j != i:
                    assert got[j] == comps[j]
            assert len(got) == len(comps)


def test_all_entries_form():
    cfg = _cfg("two-link-etabtc", "controller.joints[*].k2=3", "trigger.actuators.*.eps_z=0.2")
    base = _cfg("two-link-etabtc")
    assert [c.k2 for c in cfg.controller.joints] == [3.0, 3.0]
    assert [c.k1 for c in cfg.controller.joints] == [c.k1 for c in base.controller.joints]
    assert [a.eps_z for a in cfg.trigger.actuators] == [0.2, 0.2]
    assert _cfg("two-link-model", "plant.K[*]=50").plant.K == (50.0, 50.0)


def test_one_table_for_every_joint_is_written_out_when_one_entry_is_named():
    """two-link-model-event has one ``[[trigger.actuators]]`` table, used for both actuators."""
    def edit(d):
        d["trigger"]["actuators"] = [{"kind": "mixed"}, {"kind": "mixed", "eps_s": 2.0}]

    assert len(preset_dict("two-link-model-event")["trigger"]["actuators"]) == 1
    cfg = _cfg("two-link-model-event", "trigger.actuators.1.eps_s=2")
    assert cfg == _by_hand("two-link-model-event", edit)
    assert cfg.trigger.actuators[0] == _cfg("two-link-model-event").trigger.actuators[0]
    # entry 0 is joint 1's alone too; all entries (*) keep the one table
    d = apply_overrides(preset_dict("two-link-model-event"), ["trigger.actuators.0.eps_s=2"])
    assert d["trigger"]["actuators"] == [{"kind": "mixed", "eps_s": 2}, {"kind": "mixed"}]
    d = apply_overrides(preset_dict("two-link-model-event"), ["trigger.actuators[*].eps_s=2"])
    assert d["trigger"]["actuators"] == [{"kind": "mixed", "eps_s": 2}]
    # the single-table form [controller.joints] (a table, not an array) is a list of one
    data = preset_dict("two-link-etabtc")
    data["controller"]["joints"] = data["controller"]["joints"][0]
    cfg = config_from_dict(apply_overrides(data, ["controller.joints.1.k1=9"]))
    assert [c.k1 for c in cfg.controller.joints] == [6.27, 9.0]


def test_per_joint_numbers_given_as_one_or_left_out():
    base = _cfg("two-link-pd-gravity")
    assert "fc" not in preset_dict("two-link-pd-gravity")["plant"]  # the model's default for both joints
    cfg = _cfg("two-link-pd-gravity", "plant.fc.1=0.25")
    assert cfg.plant.fc == (base.plant.fc[0], 0.25)
    cfg = _cfg("two-link-pd-gravity", "plant.K=120", "plant.K[0]=80")
    assert cfg.plant.K == (80.0, 120.0)
    cfg = _cfg("two-link-model-event", "saturation.u_max[0]=20")
    assert cfg.saturation.u_max == (20.0, 15.0)
    cfg = _cfg("ur5-model", "plant.K.5=123")
    assert cfg.plant.K[5] == 123.0 and cfg.plant.K[:5] == _cfg("ur5-model").plant.K[:5]


def test_an_entry_of_plant_links():
    data = {"plant": {"kind": "independent-links", "links": [{"K": 10.0}, {"K": 20.0, "J": 0.3}]}}
    got = apply_overrides(data, ["plant.links[1].K=25", "plant.links.0.B=0.7"])
    want = copy.deepcopy(data)
    want["plant"]["links"][1]["K"] = 25.0
    want["plant"]["links"][0]["B"] = 0.7
    assert got == want and data["plant"]["links"][1]["K"] == 20.0  # the input is not touched
    with pytest.raises(ConfigError) as err:
        apply_overrides(data, ["plant.links[2].K=1"])
    assert err.value.field == "plant.links[2]" and "indices 0 to 1" in err.value.message


def test_nested_list_inside_an_entry():
    cfg = _cfg("two-link-model-event", "reference.joints[1].amplitudes.0=0.5")
    base = _cfg("two-link-model-event")
    assert cfg.reference.joints[1].amplitudes == (0.5, *base.reference.joints[1].amplitudes[1:])
    assert cfg.reference.joints[0] == base.reference.joints[0]


def test_changed_kind_of_an_entry_drops_its_keys():
    cfg = _cfg("two-link-etabtc", "trigger.actuators[*].kind=relative", "trigger.actuators[1].delta=0.3")
    assert [a.NAME for a in cfg.trigger.actuators] == ["relative", "relative"]
    fresh = _cfg("two-link-etabtc", "trigger.kind=per-actuator", "trigger.actuators=[{kind='relative'}]")
    assert cfg.trigger.actuators[0] == fresh.trigger.actuators[0]
    assert cfg.trigger.actuators[1].delta == 0.3
    # a composite chosen by --set, its list filled in from the defaults
    cfg = _cfg("paper-v1", "plant.kind=two-link", "saturation.u_max=30", "reference.kind=per-joint",
               "controller.kind=decentralised", "controller.joints.1.k1=3", "trigger.kind=per-actuator")
    assert [c.k1 for c in cfg.controller.joints] == [ETABTC().k1, 3.0]


def test_input_dict_untouched():
    data = preset_dict("two-link-model-event")
    before = repr(data)
    apply_overrides(data, ["trigger.actuators.1.eps_s=2", "plant.K[*]=3", "controller.kp_link=1"])
    assert repr(data) == before


BAD = [
    ("controller.joints.5.k1=1", "two-link-etabtc", "controller.joints[5]", "indices 0 to 1 (counted from 0"),
    ("trigger.actuators[2].eps_s=1", "two-link-model-event", "trigger.actuators[2]",
     "one table, used for all 2 joints"),
    ("controller.joints.k1=1", "two-link-etabtc", "controller.joints", "controller.joints[0].k1"),
    ("controller.joints.0.k1=1", "two-link-model-event", "controller.joints", "unknown key; allowed: kp_"),
    ("plant.K.0=1", "paper-v1", "plant.K", "not a list"),
    ("plant.friction[0]=1", "paper-v1", "plant.friction", "is a table, not a list"),
    ("plant[0]=1", "paper-v1", "plant", "section"),
    ("plant.K[x]=1", "paper-v1", "plant.K[x]", "counted from 0"),
    ("plant.K[-1]=1", "two-link-model", "plant.K[-1]", "counted from 0"),
    ("plant.K.0.x=1", "two-link-model", "plant.K[0].x", "plant.K[0] is 100.0, not a table"),
    ("controller.joints[0].k1=-1", "two-link-etabtc", "controller.joints[0].k1", "must be > 0"),
    ("controller.joints[1].nope=1", "two-link-etabtc", "controller.joints[1].nope", "unknown key"),
]


def test_one_entry_can_change_its_kind():
    """An entry's kind may differ from the others' (composites mix kinds): the rest stay as they were."""
    base = _cfg("two-link-etabtc")
    cfg = _cfg("two-link-etabtc", "trigger.actuators[1].kind=relative")
    assert [r.NAME for r in cfg.trigger.actuators] == [base.trigger.actuators[0].NAME, "relative"]
    assert cfg.trigger.actuators[0] == base.trigger.actuators[0]


@pytest.mark.parametrize(("setting", "preset", "field", "text"), BAD, ids=[b[0] for b in BAD])
def test_bad_entry_overrides_are_one_line_errors(setting, preset, field, text):
    with pytest.raises(ConfigError) as err:
        _cfg(preset, setting)
    assert err.value.field == field, str(err.value)
    assert text in err.value.message, err.value.message
    assert "\n" not in str(err.value)


def test_cli_exit_2_one_line_and_show_config(tmp_path, capsys):
    out = tmp_path / "o"
    argv = ["simulate", "--preset", "two-link-etabtc", "--set", "controller.joints.2.k1=5", "--out", str(out)]
    rc = main(argv)
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["flexjoint: error: controller.joints[2]: no such entry: controller.joints has 2 entries, "
                   "indices 0 to 1 (counted from 0: joint 1 is controller.joints[0])"]
    assert not out.exists()
    assert main(["show-config", "two-link-etabtc", "--set", "controller.joints.1.k1=5"]) == 0
    shown = tomllib.loads(capsys.readouterr().out)
    assert [j["k1"] for j in shown["controller"]["joints"]] == [6.27, 5.0]
