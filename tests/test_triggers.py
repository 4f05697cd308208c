"""The classic trigger rules (fixed, relative, switching, send-on-delta).

The compiled checks are driven directly on random command sequences with
the engine's hold logic and compared with an independent Python statement of
each rule; hand-worked sequences pin the arithmetic; a short closed loop
checks that the engine's recorded events are exactly where the rule says.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import flexjoint as fj
from flexjoint.config import config_from_dict
from flexjoint.errors import ConfigError
from flexjoint.triggers import (
    TRIGGERS,
    FixedThreshold,
    RelativeThreshold,
    SendOnDelta,
    SwitchingThreshold,
)
from flexjoint.triggers.base import INITIAL, INTERNAL, NONE, TriggerInput
from flexjoint.triggers.fixed import fixed_check
from flexjoint.triggers.relative import relative_check
from flexjoint.triggers.send_on_delta import send_on_delta_check
from flexjoint.triggers.switching import switching_check

CHECKS = {
    "fixed": fixed_check,
    "relative": relative_check,
    "switching": switching_check,
    "send_on_delta": send_on_delta_check,
}


def sat(u: float, u_max: float) -> float:
    return max(-u_max, min(u_max, u))


def condition(rule, u_hat: float, held: float, u_max: float) -> bool:
    """Independent statement of each rule's condition (before the guard)."""
    if rule.compare == "applied":
        w, u = sat(u_hat, u_max), sat(held, u_max)
    else:
        w, u = u_hat, held
    e = abs(u - w)
    if isinstance(rule, FixedThreshold):
        return e >= rule.m
    if isinstance(rule, RelativeThreshold):
        return e >= rule.delta * abs(u) + rule.m1
    if isinstance(rule, SwitchingThreshold):
        return e >= (rule.delta * abs(u) + rule.m1 if abs(u) < rule.D else rule.m)
    if isinstance(rule, SendOnDelta):
        return abs(w - u) >= rule.delta          # u = the last value sent
    raise AssertionError(rule)


def drive(rule, u_hats, T_s=1e-3, u_max=2.2):
    """Run the compiled check over ``u_hats`` with the engine's hold; return causes, helds."""
    check = CHECKS[rule.NAME]
    p = rule.record()
    ts = np.zeros(rule.N_STATE)
    held = 0.0
    causes, helds, states = [], [], []
    for k, w in enumerate(u_hats):
        t = k * T_s
        c = check(p, ts, TriggerInput(k == 0, k, t, w, held, sat(w, u_max), sat(held, u_max), 0.0, T_s))
        if c != NONE:
            held = w
        causes.append(int(c))
        helds.append(held)
        states.append(ts.copy())
    return causes, helds, states


# ---------------------------------------------------------------------------
# hypothesis: fires when and only when the condition holds (and the guard allows)
# ---------------------------------------------------------------------------
compares = st.sampled_from(["command", "applied"])
guards = st.sampled_from([0.0, 0.0, 0.002, 0.0105])
thr = st.floats(1e-3, 1.0)

rules = st.one_of(
    st.builds(FixedThreshold, m=thr, compare=compares, min_inter_event=guards),
    st.builds(RelativeThreshold, delta=st.floats(0.0, 0.95), m1=thr, compare=compares,
              min_inter_event=guards),
    st.builds(SwitchingThreshold, delta=st.floats(0.0, 0.95), m1=thr, m=thr,
              D=st.floats(0.1, 3.0), compare=compares, min_inter_event=guards),
    st.builds(SendOnDelta, delta=thr, compare=compares, min_inter_event=guards),
)
steps = st.lists(st.floats(-0.5, 0.5), min_size=2, max_size=120)


@settings(max_examples=150, deadline=None)
@given(rule=rules, incs=steps, u0=st.floats(-3.0, 3.0))
def test_fires_iff_condition_and_guard(rule, incs, u0):
    T_s, u_max = 1e-3, 2.2
    u_hats = list(u0 + np.cumsum(incs))
    causes, helds, _ = drive(rule, u_hats, T_s, u_max)
    assert causes[0] == INITIAL
    held, t_last = u_hats[0], 0.0
    for k in range(1, len(u_hats)):
        t = k * T_s
        expect = condition(rule, u_hats[k], held, u_max) and (
            t - t_last >= rule.min_inter_event - 1e-12
        )
        assert causes[k] == (INTERNAL if expect else NONE), (k, u_hats[k], held)
        if expect:
            held, t_last = u_hats[k], t
        assert helds[k] == held


@settings(max_examples=100, deadline=None)
@given(rule=rules, incs=steps, u0=st.floats(-3.0, 3.0))
def test_guard_holds_and_update_resets_error(rule, incs, u0):
    T_s, u_max = 1e-3, 2.2
    u_hats = list(u0 + np.cumsum(incs))
    causes, _, _ = drive(rule, u_hats, T_s, u_max)
    times = np.flatnonzero(causes) * T_s
    if rule.min_inter_event > 0 and times.size > 1:
        assert np.diff(times).min() >= rule.min_inter_event - 1e-9
    # after every update the held command equals the law's output: no error left, so the
    # same rule, asked again with the same output once the guard has passed, does not fire
    check, p = CHECKS[rule.NAME], rule.record()
    causes, helds, states = drive(rule, u_hats, T_s, u_max)
    for k in np.flatnonzero(causes):
        ts = states[k].copy()
        w = u_hats[k]
        assert helds[k] == w
        t_next = k * T_s + rule.min_inter_event + T_s
        c = check(p, ts, TriggerInput(False, k + 1, t_next, w, w, sat(w, u_max), sat(w, u_max), 0.0, T_s))
        assert c == NONE


@settings(max_examples=60, deadline=None)
@given(delta=thr, incs=steps, u0=st.floats(-3.0, 3.0), compare=compares)
def test_send_on_delta_remembers_what_it_sent(delta, incs, u0, compare):
    """Its own record of the last value sent equals the engine's held command."""
    rule = SendOnDelta(delta=delta, compare=compare)
    u_hats = list(u0 + np.cumsum(incs))
    _, helds, states = drive(rule, u_hats)
    expect = sat(helds[-1], 2.2) if compare == "applied" else helds[-1]
    assert states[-1][1] == expect


@settings(max_examples=60, deadline=None)
@given(m=thr, incs=steps, u0=st.floats(-3.0, 3.0), compare=compares)
def test_send_on_delta_and_fixed_agree(m, incs, u0, compare):
    """The stated equivalence: send-on-delta(delta) fires where fixed(m = delta) fires."""
    u_hats = list(u0 + np.cumsum(incs))
    a, _, _ = drive(SendOnDelta(delta=m, compare=compare), u_hats)
    b, _, _ = drive(FixedThreshold(m=m, compare=compare), u_hats)
    assert a == b


# ---------------------------------------------------------------------------
# hand-worked sequences
# ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    "rule, u_hats, T_s, expect",
    [
        # |e| = 0.3 < 0.5; 0.6 fires (held 0.6); 0.1; 0.6 fires (held 1.2); 0.2
        (FixedThreshold(m=0.5), [0, 0.3, 0.6, 0.7, 1.2, 1.0], 1e-3, [1, 0, 3, 0, 3, 0]),
        # thresholds 0.5|u|+0.1: 1.1 (e 0.9), 1.1 (e 1.2 fires), 1.7 (e 3.1 fires), 0.15 (e 0.1)
        (RelativeThreshold(delta=0.5, m1=0.1), [2, 2.9, 3.2, 0.1, 0.2], 1e-3, [1, 0, 3, 3, 0]),
        # |u|<1: 0.5|u|+0.1; |u|>=1: 0.3. held .5: e .3<.35, e .4 fires (held .9);
        # thr .55: e .3, e .5, e .6 fires (held 1.5 >= D); fixed .3: e .25, e .35 fires
        (SwitchingThreshold(delta=0.5, m1=0.1, m=0.3, D=1.0),
         [0.5, 0.8, 0.9, 1.2, 1.4, 1.5, 1.75, 1.85], 1e-3, [1, 0, 3, 0, 0, 3, 0, 3]),
        # sent 1.0: .2 no, .3 fires (sent 1.3), .4 fires (sent .9), .1 no
        (SendOnDelta(delta=0.25), [1.0, 1.2, 1.3, 0.9, 0.8], 1e-3, [1, 0, 3, 3, 0]),
        # guard 0.25 s at T_s = 0.1 s: errors are large at once, events at t = 0 and 0.3 only
        (FixedThreshold(m=0.1, min_inter_event=0.25), [0, 1, 2, 3, 4, 5], 0.1, [1, 0, 0, 3, 0, 0]),
        # compared after saturation (u_max 2.2): 3 -> 5 changes nothing applied; 0.2 does
        (FixedThreshold(m=0.5, compare="applied"), [3, 5, 2.0, 0.2], 1e-3, [1, 0, 0, 3]),
        # same sequence before saturation: 5 fires (e 2), 2.0 fires (e 3), 0.2 fires
        (FixedThreshold(m=0.5), [3, 5, 2.0, 0.2], 1e-3, [1, 3, 3, 3]),
    ],
)
def test_hand_worked(rule, u_hats, T_s, expect):
    causes, _, _ = drive(rule, [float(u) for u in u_hats], T_s)
    assert causes == expect


# ---------------------------------------------------------------------------
# validation and configuration
# ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kind, key, value",
    [
        ("fixed", "m", 0.0),
        ("fixed", "compare", "after"),
        ("fixed", "min_inter_event", -1.0),
        ("relative", "delta", 1.0),
        ("relative", "delta", -0.1),
        ("relative", "m1", 0.0),
        ("switching", "D", 0.0),
        ("switching", "m", -1.0),
        ("send_on_delta", "delta", 0.0),
    ],
)
def test_bad_parameters_name_the_key(kind, key, value):
    with pytest.raises(ConfigError) as exc:
        config_from_dict({"trigger": {"kind": kind, key: value}})
    assert exc.value.field == f"trigger.{key}"


def test_registered_with_unique_kinds():
    assert set(CHECKS) <= set(TRIGGERS)
    codes = [TRIGGERS[n].KIND for n in TRIGGERS]
    assert sorted(codes) == list(range(len(TRIGGERS)))
    assert all(TRIGGERS.code(n) == TRIGGERS[n].KIND for n in TRIGGERS)


# ---------------------------------------------------------------------------
# in the engine
# ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    "rule",
    [
        FixedThreshold(m=0.05),
        RelativeThreshold(delta=0.2, m1=0.02),
        SwitchingThreshold(delta=0.2, m1=0.02, m=0.1, D=1.0, min_inter_event=0.005),
        SendOnDelta(delta=0.05, compare="applied"),
    ],
)
def test_engine_events_are_where_the_rule_says(rule):
    # the paper's law (ETABTC): each rule with it is a combination test_golden compiles too (with
    # PD + gravity, pd-v1, two of the four were this test's own: ~17 s of compilation)
    cfg = fj.load_preset("paper-tuned-v1", {"sim.t_end": 2.0})
    res = fj.simulate(replace(cfg, trigger=rule))
    assert res.ok
    u_max = cfg.saturation.u_max
    held, t_last = res.u_hat[0], 0.0
    assert res.cause[0] == INITIAL
    n_events = 1
    for k in range(1, len(res.t) - 1):   # the last row records no decision
        fire = condition(rule, res.u_hat[k], held, u_max) and (
            res.t[k] - t_last >= rule.min_inter_event - 1e-12
        )
        assert (res.cause[k] != 0) == fire, k
        if fire:
            held, t_last = res.u_hat[k], res.t[k]
            n_events += 1
        assert res.u_c[k] == held
    assert res.metrics["updates"] == n_events
    assert 1 < n_events < len(res.t) - 1   # it does save updates, and it does update


# ---------------------------------------------------------------------------
# the rule bank: one compiled engine per controller for every built-in rule
# ---------------------------------------------------------------------------
def test_every_built_in_rule_has_the_same_engine_record_type():
    import numba

    from flexjoint.triggers import BANK_RULES, MixedTrigger, Periodic, engine_record

    rules = [k() for k in BANK_RULES] + [
        Periodic(every=3), MixedTrigger(eps_s=0.5, compare="applied", external_mode="rising"),
        SwitchingThreshold(delta=0.2, m1=0.02, m=0.1, D=1.0, min_inter_event=0.005)]
    assert set(BANK_RULES) == {TRIGGERS[n] for n in TRIGGERS
                               if TRIGGERS[n].ACTUATORS == 1 and TRIGGERS.has(TRIGGERS[n], "check")
                               and TRIGGERS[n].__module__.startswith("flexjoint.")}
    types = {numba.typeof(engine_record(r)) for r in rules}
    assert len(types) == 1, types
    # the active rule's own record (and nothing else of it) is what its check will read
    for r in rules:
        bank = engine_record(r)
        assert bank.rules[bank.active] == r.record()


def _rule_tables():
    """A trigger table of a random built-in rule: numbers as TOML gives them (ints or floats)."""
    import dataclasses

    from flexjoint.triggers import BANK_RULES

    def table(cls):
        fields = {}
        for f in dataclasses.fields(cls):
            if isinstance(f.default, str):
                fields[f.name] = st.sampled_from(cls.CHOICES[f.name])
            elif isinstance(f.default, int):
                fields[f.name] = st.integers(1, 50)
            else:  # a float field: TOML may write it as an integer
                fields[f.name] = st.one_of(st.floats(1e-6, 1e3), st.integers(0, 1000))
        return st.fixed_dictionaries({}, optional=fields).map(lambda d, k=cls.NAME: {"kind": k, **d})

    return st.one_of([table(cls) for cls in BANK_RULES])


@settings(max_examples=300, deadline=None)
@given(tbl=_rule_tables())
def test_any_valid_built_in_rule_table_gives_the_one_engine_record_type(tbl):
    """Whatever the parameters (a float written as an integer included), a valid built-in rule
    reaches the engine in the bank's one record type: no parameter value compiles another engine."""
    import numba

    from flexjoint.triggers import engine_record

    try:
        cfg = config_from_dict({"trigger": tbl})
    except ConfigError as err:
        assert err.field.startswith("trigger.")
        return
    assert numba.typeof(engine_record(cfg.trigger)) == numba.typeof(engine_record(fj.Periodic()))


def test_switching_rules_does_not_compile_another_engine():
    from flexjoint.sim.engine import run_kernel

    cfg = fj.load_preset("paper-tuned-v1", {"sim.t_end": 0.05})
    fj.simulate(cfg)  # compiled or loaded by many tests
    n = len(run_kernel.overloads)
    for rule in (fj.Periodic(), FixedThreshold(m=0.05), SendOnDelta(delta=0.05)):
        assert fj.simulate(replace(cfg, trigger=rule)).ok
    assert len(run_kernel.overloads) == n  # before the bank: one more signature per rule


def test_the_bank_is_not_a_trigger_kind():
    assert "rule-bank" not in TRIGGERS
    with pytest.raises(ConfigError) as exc:
        config_from_dict({"trigger": {"kind": "rule-bank"}})
    assert exc.value.field == "trigger.kind"
    # and its name is taken: no user rule can be registered under it

    @dataclass(frozen=True)
    class Impostor(FixedThreshold):
        NAME: ClassVar[str] = "rule-bank"

    with pytest.raises(ValueError, match="already registered by RuleBank"):
        TRIGGERS.register(Impostor, check=fixed_check)
    assert "rule-bank" not in TRIGGERS
