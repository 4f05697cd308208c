"""The compiled engine with plants of several joints.

The independent reference: ``plant.kind = "independent-links"`` is ``n``
uncoupled copies of the single-link plant, so a decentralised controller with
per-actuator triggers on it must give, joint by joint, exactly the single-link
run of that joint's own scenario (states, inputs, causes, controller states,
diagnostics, metrics), bit for bit. A vector trigger on identical joints must
give the single-link run too. The step API and the Python hybrid loop
(sim/loop.py) must reproduce the engine for several joints as they do for one.
"""

from __future__ import annotations

import subprocess
import sys
import tomllib

import numpy as np
import pytest

import flexjoint as fj
from flexjoint.config import config_from_dict, config_to_dict, dumps_config
from flexjoint.errors import ConfigError
from flexjoint.plants.independent import IndependentLinks
from flexjoint.registry import PLANTS, TRIGGERS
from flexjoint.sim.engine import rk4_plant_step
from flexjoint.sim.loop import hybrid_loop
from flexjoint.sim.simulate import initial_state, noise_matrix
from flexjoint.stepper import ControllerRuntime

T_END = 0.3


def _strip(table: dict, *keys: str) -> dict:
    return {k: v for k, v in table.items() if k not in keys}


def _single(overrides: dict | None = None, preset: str = "paper-tuned-v1", t_end: float = T_END) -> fj.Config:
    return fj.load_preset(preset, {"sim.t_end": t_end, **(overrides or {})})


def _multi(singles: list[fj.Config], trigger: dict | None = None, **top) -> fj.Config:
    """The independent-links scenario whose joint ``i`` is single-link scenario ``singles[i]``."""
    ds = [config_to_dict(c) for c in singles]
    d0 = ds[0]
    data = {
        "name": "multi",
        "plant": {"kind": "independent-links", "links": [_strip(d["plant"], "kind", "backend") for d in ds]},
        "saturation": d0["saturation"],
        "reference": {"kind": "per-joint", "joints": [d["reference"] for d in ds]},
        "controller": {"kind": "decentralised", "joints": [d["controller"] for d in ds]},
        "trigger": trigger or {"kind": "per-actuator", "actuators": [d["trigger"] for d in ds]},
        "sim": _strip(d0["sim"], "x0"),
        **top,
    }
    return config_from_dict(data)


def _assert_joint_equals(res: fj.SimResult, i: int, single: fj.SimResult) -> None:
    n = res.n_joints
    assert res.status == single.status
    assert np.array_equal(res.x[:, i::n], single.x), "plant states"
    assert np.array_equal(res.yd[:, i], single.yd), "reference"
    for name in ("u_hat", "u_c", "u", "cause"):
        assert np.array_equal(getattr(res, name)[:, i], getattr(single, name)), name
    # joint i's columns are those named j<i+1>.<name> (the joints' laws may differ in size)
    xc_cols = [k for k, name in enumerate(res.xc_names) if name.startswith(f"j{i + 1}.")]
    assert np.array_equal(res.xc[:, xc_cols], single.xc), "controller states"
    diag_cols = [k for k, name in enumerate(res.diag_names) if name.startswith(f"j{i + 1}.")]
    assert np.array_equal(res.diag[:, diag_cols], single.diag), "diagnostics"
    for key, value in single.metrics.items():
        got = res.metrics[f"{key}_j{i + 1}"]
        assert got == value or (got != got and value != value), key


# ---------------------------------------------------------------------------
# bit for bit against single-link runs
# ---------------------------------------------------------------------------
def test_decentralised_etabtc_per_actuator_reproduces_each_single_link_run():
    """Two different links, references and ETABTC gains, trigger (54) per actuator."""
    a = _single()
    b = _single({"plant.K": 3.0, "plant.M": 0.3, "reference.offset": 0.1, "controller.k1": 7.0,
                 "trigger.eps_s": 0.2})
    ra, rb = fj.simulate(a), fj.simulate(b)
    res = fj.simulate(_multi([a, b]))
    assert res.ok and res.n_joints == 2 and res.x.shape[1] == 8
    _assert_joint_equals(res, 0, ra)
    _assert_joint_equals(res, 1, rb)
    # independent decisions: the actuators' update instants differ, each transmission counts once
    assert not np.array_equal(res.cause[:, 0] != 0, res.cause[:, 1] != 0)
    assert res.metrics["updates"] == ra.metrics["updates"] + rb.metrics["updates"]
    assert res.metrics["rms_z1"] == max(ra.metrics["rms_z1"], rb.metrics["rms_z1"])
    assert res.metrics["iae_z1"] == ra.metrics["iae_z1"] + rb.metrics["iae_z1"]
    assert res.xc_names[0].startswith("j1.") and res.xc_names[-1].startswith("j2.")
    assert res.diag_names == tuple(f"j{i}.{n}" for i in (1, 2) for n in a.controller.DIAG_NAMES)


def test_vector_trigger_on_identical_joints_equals_the_single_link_run():
    a = _single()
    ra = fj.simulate(a)
    d = config_to_dict(a)
    res = fj.simulate(_multi([a, a], trigger={"kind": "vector", "rule": d["trigger"]}))
    _assert_joint_equals(res, 0, ra)
    _assert_joint_equals(res, 1, ra)
    assert res.metrics["updates"] == ra.metrics["updates"]  # one transmission updates both


def test_vector_trigger_sends_every_actuator_at_each_transmission():
    a = _single()
    b = _single({"plant.K": 3.0, "reference.offset": 0.1})
    d = config_to_dict(a)
    vec = fj.simulate(_multi([a, b], trigger={"kind": "vector", "rule": d["trigger"]}))
    per = fj.simulate(_multi([a, b]))
    fired = vec.cause != 0
    assert np.array_equal(fired[:, 0], fired[:, 1])  # the same instants for both actuators
    tx = int(fired[:, 0].sum())
    assert vec.metrics["updates"] == tx == vec.metrics["updates_j1"] == vec.metrics["updates_j2"]
    rows = np.flatnonzero(fired[:, 0])
    assert np.array_equal(vec.u_c[rows], vec.u_hat[rows])  # every actuator took its u_hat
    # one transmission serves both joints, and resets the rule that did not fire: not fewer than
    # half the busier joint's own count (here 21 against 2 and 21), not more than both together
    assert tx > max(per.metrics["updates_j1"], per.metrics["updates_j2"]) // 2
    assert vec.metrics["updates"] <= per.metrics["updates"]


def test_mixed_kinds_per_joint_reproduce_each_single_link_run():
    """Joint 1: ETABTC with trigger (54); joint 2: PD + gravity, periodic (another link and reference).

    The composites then hold records of different types (a heterogeneous tuple, looped over with
    ``literal_unroll``); each joint must still be exactly its own single-link run. (The single-link
    runs are combinations the golden tests compile too.)
    """
    a = _single()
    b = _single({"controller.kind": "pd_gravity", "trigger.kind": "periodic", "plant.M": 0.3,
                 "reference.offset": 0.1})
    ra, rb = fj.simulate(a), fj.simulate(b)
    cfg = _multi([a, b])
    assert [c.NAME for c in cfg.controller.joints] == ["etabtc", "pd_gravity"]
    assert [r.NAME for r in cfg.trigger.actuators] == ["mixed", "periodic"]
    res = fj.simulate(cfg)
    assert res.ok
    assert res.xc.shape[1] == ra.xc.shape[1] + rb.xc.shape[1] != 2 * ra.xc.shape[1]
    _assert_joint_equals(res, 0, ra)
    _assert_joint_equals(res, 1, rb)
    assert res.metrics["updates_j2"] == rb.metrics["updates"] == b.sim.n_samples  # periodic
    assert res.metrics["updates"] == ra.metrics["updates"] + rb.metrics["updates"]
    # the step API (through the Python hybrid loop) on the same mixed records: the engine's numbers
    loop = hybrid_loop(cfg, _Links(cfg), ControllerRuntime(cfg), initial_state(cfg) + noise_matrix(cfg)[0],
                       advance=True)
    for name in ("x", "xc", "u_hat", "u_c", "cause", "diag"):
        assert np.array_equal(getattr(loop, name), getattr(res, name)), name


def test_per_joint_reference_of_mixed_kinds_evaluates_each_joint_by_its_own_kind():
    """A sum of sines for joint 1 and a smooth step for joint 2: each row is that kind's own value."""
    from flexjoint.reference import (
        N_DERIV,
        PerJoint,
        SmoothStep,
        per_joint_eval,
        sines_eval,
        smooth_step_eval,
    )

    sines = _single().reference
    step = SmoothStep()
    rec = PerJoint(joints=(sines, step)).record()
    yd, one = np.zeros((2, N_DERIV)), np.zeros(N_DERIV)
    for t in (0.0, 0.37, 1.5, 4.2):
        per_joint_eval(rec, t, yd)
        sines_eval(sines.record(), t, one)
        assert np.array_equal(yd[0], one)
        smooth_step_eval(step.record(), t, one)
        assert np.array_equal(yd[1], one)
    assert not np.array_equal(yd[0], yd[1])


SINGLE_RULES = sorted(n for n in TRIGGERS if getattr(TRIGGERS[n], "ACTUATORS", 1) == 1
                      and TRIGGERS[n].__module__.startswith("flexjoint.triggers."))


# Every rule in ``make test``: the built-in rules share one record type (flexjoint.triggers.bank),
# so the six cases compile one per-actuator engine and one single-link engine between them (with
# an empty cache 23.6 s for the six, as for mixed and periodic alone; before the bank each rule
# compiled two engines and four rules ran only in ``make test-long``).
@pytest.mark.parametrize("rule", SINGLE_RULES)
def test_every_rule_per_actuator_reproduces_single_link_runs(rule):
    """Each rule kind per actuator (own state, own decision, own saturation limit in its input)."""
    over = {"trigger.kind": rule, "trigger.compare": "applied"} if rule != "periodic" else \
        {"trigger.kind": rule, "trigger.every": 3}
    a = _single({**over, "saturation.u_max": 1.5}, t_end=0.2)
    b = _single({**over, "plant.K": 3.0, "saturation.u_max": 0.8, "reference.offset": 0.1}, t_end=0.2)
    ra, rb = fj.simulate(a), fj.simulate(b)
    m = _multi([a, b], saturation={"kind": "hard", "u_max": [1.5, 0.8]})
    res = fj.simulate(m)
    _assert_joint_equals(res, 0, ra)
    _assert_joint_equals(res, 1, rb)
    assert res.metrics["updates"] == ra.metrics["updates"] + rb.metrics["updates"]


def test_record_every_counts_every_actuator_update():
    a = _single({"sim.record_every": 7})
    b = _single({"sim.record_every": 7, "plant.K": 3.0})
    ra, rb = fj.simulate(a), fj.simulate(b)
    res = fj.simulate(_multi([a, b]))
    assert res.metrics["updates_j1"] == ra.metrics["updates"]
    assert res.metrics["updates_j2"] == rb.metrics["updates"]
    assert res.metrics["updates"] == ra.metrics["updates"] + rb.metrics["updates"]


# ---------------------------------------------------------------------------
# the step API and the Python hybrid loop for several joints
# ---------------------------------------------------------------------------
class _Links:
    """A Python-side back-end of sim/loop.py: the compiled independent-links plant, one sample a call."""

    def __init__(self, cfg: fj.Config) -> None:
        self.p = cfg.plant.record()
        self.x = initial_state(cfg).copy()
        self.h, self.m = cfg.sim.h, cfg.sim.steps_per_sample
        self.w = [np.zeros(self.x.shape[0]) for _ in range(5)]
        self.inputs: list[np.ndarray] = []

    def state(self) -> np.ndarray:
        return self.x.copy()

    def advance(self, u, k, rt):
        assert isinstance(u, np.ndarray) and u.shape == (2,)  # the vector input of the protocol
        self.inputs.append(u.copy())
        for _ in range(self.m):
            rk4_plant_step(self.p, self.x, u, self.h, *self.w)
        return -1, -1


def test_hybrid_loop_and_step_api_reproduce_the_sampled_engine():
    sampled = {"sim.controller_integration": "sampled", "sim.sample_period": 1e-3}
    a = _single(sampled)
    b = _single({**sampled, "plant.K": 3.0, "reference.offset": 0.1})
    cfg = _multi([a, b])
    eng = fj.simulate(cfg)
    backend = _Links(cfg)
    rt = ControllerRuntime(cfg)
    loop = hybrid_loop(cfg, backend, rt, initial_state(cfg) + noise_matrix(cfg)[0], advance=True)
    for name in ("x", "xc", "yd", "u_hat", "u_c", "u", "cause", "diag"):
        assert np.array_equal(getattr(loop, name), getattr(eng, name)), name
    assert loop.metrics == eng.metrics
    # the step API alone: vector outputs, the engine's numbers
    rt = ControllerRuntime(cfg)
    rt.reset(eng.x[0])
    out = rt.step(eng.x[0])
    assert out.u_hat.shape == (2,) and out.cause == ("initial", "initial") and out.update
    assert np.array_equal(out.u_c, eng.u_c[0])
    for k in range(1, 50):
        u_hat, u_c, cause = rt.step_raw(eng.x[k])
        assert np.array_equal(u_hat, eng.u_hat[k]) and np.array_equal(u_c, eng.u_c[k])
        assert np.array_equal(cause, eng.cause[k])
    assert rt.n_actuators == 2


# ---------------------------------------------------------------------------
# configs: round trip, broadcast, results on disk
# ---------------------------------------------------------------------------
def test_one_table_is_broadcast_and_the_config_round_trips(tmp_path):
    cfg = config_from_dict({
        "plant": {"kind": "independent-links", "links": [{}, {"K": 3.0}, {}]},
        "reference": {"kind": "per-joint", "joints": [{"kind": "smooth_step", "amplitude": 0.3}]},
        "controller": {"kind": "decentralised", "joints": [{"kind": "pd_gravity", "kp": 4.0}]},
        "trigger": {"kind": "per-actuator", "actuators": [{"kind": "periodic", "every": 2}]},
        "saturation": {"u_max": 3.0},
        "sim": {"t_end": 0.05},
    })
    assert cfg.controller.n_joints == 3 and len(cfg.trigger.actuators) == 3
    assert cfg.reference.n_joints == 3 and cfg.sim.x0 == (0.0,) * 12
    d = config_to_dict(cfg)
    assert d["plant"]["kind"] == "independent-links"
    assert [j["kind"] for j in d["controller"]["joints"]] == ["pd_gravity"] * 3
    assert config_from_dict(d) == cfg
    text = dumps_config(cfg)
    assert config_from_dict(tomllib.loads(text)) == cfg
    res = fj.simulate(cfg)
    assert res.ok and res.u.shape == (res.t.shape[0], 3)
    assert res.metrics["updates_j1"] == int(np.count_nonzero(res.cause[:, 0]))
    out = res.save(tmp_path / "run", figures=False, fmt="both")
    back = fj.load_result(out)
    for name in ("x", "yd", "u_hat", "u_c", "u", "cause", "xc", "diag"):
        assert np.array_equal(getattr(back, name), getattr(res, name)), name
    assert back.metrics == {k: v for k, v in res.metrics.items()}
    cols = res.columns()
    for name in ("q1", "q3_dot", "theta2", "theta1_dot", "y_d1", "y_d2_ddot", "z1_j3", "u_hat1", "u_c2",
                 "u3", "update1", "cause3"):
        assert name in cols
    # sim.x0_mode = "reference": every link starts on its own reference (flat output, inverse dynamics)
    flat = initial_state(config_from_dict({**d, "sim": {**d["sim"], "x0_mode": "reference"}}))
    y0 = cfg.reference(0.0)
    for i, link in enumerate(cfg.plant.links):
        one = fj.Config(plant=link, reference=cfg.reference.joints[i], sim=fj.SimOptions(x0_mode="reference"))
        assert np.array_equal(flat[i::3], initial_state(one)) and flat[i] == y0[i, 0]
    # a diverging joint is named: joint 3's command is beyond the bound at the first sample
    d_bad = config_to_dict(cfg)
    d_bad["reference"]["joints"][2]["offset"] = 50.0
    d_bad["sim"]["divergence_bound"] = 100.0
    bad = fj.simulate(config_from_dict(d_bad))
    assert bad.status == "diverged" and bad.diverged_signal == "u_hat3" and bad.t_end == 0.0
    # a vector trigger round-trips too
    v = config_from_dict({**d, "trigger": {"kind": "vector", "rule": {"kind": "periodic", "every": 3}}})
    assert v.trigger.n_actuators == 3 and config_from_dict(config_to_dict(v)) == v


def test_single_link_config_names_its_plant_kind_and_keeps_its_defaults():
    cfg = fj.Config()
    d = config_to_dict(cfg)
    assert d["plant"]["kind"] == "single-link" and d["sim"]["x0"] == [0.0, 0.0, 0.0, 0.0]
    assert config_from_dict(d) == cfg
    assert isinstance(PLANTS.lookup("independent-links")(), IndependentLinks)


# ---------------------------------------------------------------------------
# errors: one line, naming the key
# ---------------------------------------------------------------------------
def _two(**sections) -> dict:
    base = {"plant": {"kind": "independent-links", "links": [{}, {}]},
            "reference": {"kind": "per-joint", "joints": [{}]},
            "controller": {"kind": "decentralised", "joints": [{"kind": "pd_gravity"}]},
            "trigger": {"kind": "per-actuator", "actuators": [{}]}}
    base.update(sections)
    return base


ERRORS = [
    ({"plant": {"kind": "three-link"}}, "plant.kind", None),
    (_two(controller={"kind": "decentralised", "joints": [{"kind": "nope"}]}), "controller.joints[0].kind",
     None),
    (_two(controller={"kind": "decentralised", "joints": [{}, {}, {}]}), "controller.joints", "1 or 2"),
    (_two(trigger={"kind": "per-actuator", "actuators": [{}, {}, {}]}), "trigger.actuators", "1 or 2"),
    (_two(trigger={"kind": "per-actuator", "actuators": [{"kind": "vector"}]}), "trigger.actuators[0].kind",
     "single-actuator"),
    (_two(reference={"kind": "per-joint", "joints": [{}, {}, {}]}), "reference.joints", "1 or 2"),
    (_two(saturation={"u_max": [1.0, 2.0, 3.0]}), "saturation.u_max", "1 or 2"),
    (_two(sim={"x0": [0.0, 0.0, 0.0, 0.1]}), "sim.x0", "needs 8"),
    (_two(noise={"std": [0.1, 0.0, 0.0, 0.0]}), "noise.std", "1 or 8"),
    (_two(trigger={"kind": "mixed"}), "trigger.kind", "per-actuator"),
    (_two(controller={"kind": "etabtc"}), "controller.kind", "decentralised"),
    (_two(reference={"kind": "sines"}), "reference.kind", "per-joint"),
    (_two(network={"enabled": True}, sim={"controller_integration": "sampled"}), "network", "one actuator"),
]


@pytest.mark.parametrize(("data", "key", "text"), ERRORS, ids=[e[1] for e in ERRORS])
def test_bad_multijoint_configs_are_one_line_errors(data, key, text):
    with pytest.raises(ConfigError) as err:
        config_from_dict(data)
    msg = str(err.value)
    assert "\n" not in msg
    assert err.value.field == key, msg
    if text:
        assert text in msg, msg


def test_cli_refuses_a_scalar_rule_for_two_actuators_in_one_line(tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(
        '[plant]\nkind = "independent-links"\n[[plant.links]]\n[[plant.links]]\n'
        '[reference]\nkind = "per-joint"\n[[reference.joints]]\n'
        '[controller]\nkind = "decentralised"\n[[controller.joints]]\nkind = "etabtc"\n'
        '[trigger]\nkind = "mixed"\n'
    )
    run = subprocess.run([sys.executable, "-m", "flexjoint", "simulate", str(cfg), "--out",
                          str(tmp_path / "out")], capture_output=True, text=True)
    assert run.returncode == 2
    lines = [ln for ln in run.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "trigger.kind" in lines[0] and "vector" in lines[0], run.stderr
    assert not (tmp_path / "out").exists()
