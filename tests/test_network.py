"""The network: wire format, channel model, in-engine channel, and the UDP loop (flexjoint hil)."""

from __future__ import annotations

import math
import random
import socket
import struct
import zlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import flexjoint as fj
from flexjoint.cli import main as cli_main
from flexjoint.errors import ConfigError
from flexjoint.network import packet as P
from flexjoint.network.channel import (
    Network,
    actuator_apply,
    actuator_output,
    command_draws,
    new_actuator,
    sensor_draws,
)
from flexjoint.network.endpoint import Endpoint
from flexjoint.network.hil import run_hil
from flexjoint.saturation import saturate
from flexjoint.sim.engine import rk4_plant_step
from flexjoint.sim.simulate import initial_state, noise_matrix
from flexjoint.stepper import ControllerRuntime

# ---------------------------------------------------------------------------
# packet format
# ---------------------------------------------------------------------------
finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@st.composite
def packets(draw):
    enc = draw(st.sampled_from([P.NONE, P.FLOAT64, P.FLOAT32, P.QUANTISED]))
    n = 0 if enc == P.NONE else draw(st.integers(0, 40))
    bits = draw(st.integers(2, 32)) if enc == P.QUANTISED else 0
    u_max = draw(st.floats(1e-3, 1e3)) if enc == P.QUANTISED else 0.0
    if enc == P.FLOAT32:
        vals = draw(st.lists(st.floats(width=32, allow_nan=False, allow_infinity=False), min_size=n,
                             max_size=n))
    elif enc == P.QUANTISED:
        vals = draw(st.lists(st.floats(-u_max, u_max), min_size=n, max_size=n))
    else:
        vals = draw(st.lists(finite, min_size=n, max_size=n))
    return P.Packet(
        draw(st.sampled_from(sorted(P.TYPES))), draw(st.integers(0, 2**64 - 1)), draw(finite),
        tuple(vals), draw(st.integers(0, 2**32 - 1)), enc, bits, u_max,
        draw(st.sampled_from([0, P.END_OF_ROUND])), draw(st.integers(0, 2**32 - 1)),
    )


@settings(max_examples=300, deadline=None)
@given(packets())
def test_packet_round_trip(pkt):
    data = P.encode(pkt)
    assert len(data) == P.packet_size(pkt.encoding, len(pkt.values), pkt.bits)
    back = P.decode(data)
    if pkt.encoding == P.QUANTISED:
        # each value within half a quantisation step of what was sent
        step = 2 * pkt.u_max / ((1 << pkt.bits) - 1)
        assert all(abs(a - b) <= 0.5 * step * (1 + 1e-9) + 1e-12 * pkt.u_max
                   for a, b in zip(back.values, pkt.values, strict=True))
        assert back == P.Packet(**{**pkt.__dict__, "values": back.values})
    else:
        assert back == pkt  # float32 values are float32-representable: exact


@settings(max_examples=100, deadline=None)
@given(packets(), st.data())
def test_packet_every_truncation_and_bit_flip_is_rejected(pkt, data):
    raw = P.encode(pkt)
    cut = data.draw(st.integers(0, len(raw) - 1))
    with pytest.raises(P.PacketError) as e:
        P.decode(raw[:cut])
    assert e.value.reason in ("truncated", "bad_checksum", "bad_magic", "wrong_version")
    pos = data.draw(st.integers(0, len(raw) - 1))
    bit = data.draw(st.integers(0, 7))
    flipped = bytearray(raw)
    flipped[pos] ^= 1 << bit
    with pytest.raises(P.PacketError) as e:
        P.decode(bytes(flipped))  # CRC32 detects every single-bit error
    assert e.value.reason in ("bad_checksum", "bad_magic", "wrong_version")


def _recrc(body: bytes) -> bytes:
    return body + struct.pack("<I", zlib.crc32(body))


def test_packet_reasons():
    raw = P.encode(P.Packet(P.COMMAND, 7, 0.25, (1.5,), 9, P.FLOAT64))
    body = raw[:-4]
    cases = {
        "wrong_version": _recrc(body[:2] + bytes([2]) + body[3:]),
        "bad_magic": _recrc(b"XY" + body[2:]),
        "bad_checksum": body + b"\0\0\0\0",
        "bad_type": _recrc(body[:3] + bytes([99]) + body[4:]),
        "bad_encoding": _recrc(body[:4] + bytes([7]) + body[5:]),
        "oversized": _recrc(body + b"\0" * 8),
        "truncated": raw[:10],
        "bad_value": _recrc(body[:24] + struct.pack("<d", math.nan) + body[32:]),
    }
    for reason, data in cases.items():
        with pytest.raises(P.PacketError) as e:
            P.decode(data)
        assert e.value.reason == reason, (reason, e.value)
    with pytest.raises(P.PacketError, match="bad_value"):
        P.encode(P.Packet(P.COMMAND, 0, 0.0, (math.inf,), 0, P.FLOAT64))
    with pytest.raises(P.PacketError, match="bad_encoding"):
        P.encode(P.Packet(P.COMMAND, 0, 0.0, (1.0,), 0, P.QUANTISED, 40, 1.0))


def test_quantiser_levels_and_clipping():
    for bits in (2, 8, 16, 32):
        top = (1 << bits) - 1
        assert P.quantise(-2.2, 2.2, bits) == 0 and P.quantise(2.2, 2.2, bits) == top
        assert P.quantise(5.0, 2.2, bits) == top and P.quantise(-5.0, 2.2, bits) == 0
        assert P.dequantise(0, 2.2, bits) == -2.2
        assert abs(P.dequantise(top, 2.2, bits) - 2.2) < 1e-15
    # 2 bits over [-1, 1]: levels -1, -1/3, 1/3, 1
    assert [P.dequantise(P.quantise(u, 1.0, 2), 1.0, 2) for u in (-0.9, -0.2, 0.1, 0.7)] == pytest.approx(
        [-1, -1 / 3, 1 / 3, 1])


# ---------------------------------------------------------------------------
# channel model
# ---------------------------------------------------------------------------
def test_network_section_off_by_default_and_validated():
    cfg = fj.load_preset("pd-v1")
    assert not cfg.network.active and "network" not in fj.config_to_dict(cfg)
    on = cfg.with_overrides({"network.loss": 0.2, "sim.controller_integration": "sampled"})
    assert on.network.active and fj.config_to_dict(on)["network"]["loss"] == 0.2
    bad = {
        "network.loss": 1.5, "network.delay": -1.0, "network.payload": "int8", "network.bits": 1,
        "network.policy": "brake", "network.decay_tau": 0.0, "network.jitter_kind": "normal",
        "network.bogus": 1,
    }
    for key, value in bad.items():
        with pytest.raises(ConfigError) as e:
            cfg.with_overrides({key: value, "sim.controller_integration": "sampled"})
        assert e.value.field == key
    with pytest.raises(ConfigError, match="sampled"):
        cfg.with_overrides({"network.loss": 0.1, "sim.controller_integration": "joint"})


def test_draws_deterministic_keyed_and_distributed():
    net = Network(loss=0.2, delay=0.003, jitter=0.002)
    a = command_draws(net, 5, 200_000, 1e-3)
    b = command_draws(net, 5, 1000, 1e-3)
    # keyed by sequence number: a shorter run sees the same first fates
    assert np.array_equal(a.lost[:1000], b.lost) and np.array_equal(a.delay[:1000], b.delay)
    assert abs(a.lost.mean() - 0.2) < 4 * math.sqrt(0.2 * 0.8 / a.lost.size)
    assert a.delay.min() >= 0.003 and a.delay.max() <= 0.005
    assert abs(a.delay.mean() - 0.004) < 1e-5
    assert np.array_equal(a.lag, np.ceil(a.delay / 1e-3 - 1e-9).astype(int))
    assert not np.array_equal(command_draws(net, 6, 1000, 1e-3).lost, b.lost)
    ex = command_draws(Network(jitter=0.002, jitter_kind="exponential"), 1, 200_000, 1e-3)
    assert abs(ex.delay.mean() - 0.002) < 4 * 0.002 / math.sqrt(ex.delay.size)
    s = sensor_draws(Network(sensor_loss=1.0, sensor_delay=0.01), 1, 10, 1e-3)
    assert not s.lost[0] and s.lag[0] == 0 and s.lost[1:].all()


def test_gilbert_elliott_stationary_loss_and_bursts():
    p, r, lb, lg = 0.02, 0.25, 0.9, 0.01
    net = Network(loss_model="gilbert_elliott", p_good_bad=p, p_bad_good=r, loss_bad=lb, loss=lg)
    lost = command_draws(net, 3, 400_000, 1e-3).lost
    pi_bad = p / (p + r)  # stationary probability of the bad state
    expect = pi_bad * lb + (1 - pi_bad) * lg
    assert abs(lost.mean() - expect) < 0.005
    # bursts: a loss is followed by a loss far more often than the mean rate
    after = lost[1:][lost[:-1]].mean()
    assert after > 3 * expect


def test_actuator_sequence_numbers_and_timeout_policies():
    a = new_actuator()
    assert actuator_apply(a, 3, 1.0, 0.0, 0.01) == 0
    assert actuator_apply(a, 2, 9.0, 0.0, 0.02) == 1  # older: late
    assert actuator_apply(a, 3, 9.0, 0.0, 0.02) == 2  # same: duplicate
    assert a[0]["u"] == 1.0 and a[0]["late"] == 1 and a[0]["duplicate"] == 1
    assert actuator_output(a, 0.05, 0.1, 0, 0.05) == 1.0  # before the timeout
    assert actuator_output(a, 0.2, 0.1, 0, 0.05) == 1.0  # hold
    assert actuator_output(a, 0.2, 0.1, 1, 0.05) == 0.0  # zero
    assert actuator_output(a, 0.21, 0.1, 2, 0.05) == pytest.approx(math.exp(-0.1 / 0.05))  # decay
    assert a[0]["timeout_samples"] == 3 and a[0]["max_age"] == pytest.approx(0.21)


# ---------------------------------------------------------------------------
# in-engine channel against an independent loop (step API + plain-Python actuator)
# ---------------------------------------------------------------------------
def reference_loop(cfg):
    """The channel written out in plain Python around the step API (no shared channel code)."""
    sim, net, sat = cfg.sim, cfg.network, cfg.saturation
    m, h, n = sim.steps_per_sample, sim.h, sim.n_samples
    T = m * h
    rng = np.random.default_rng([sim.seed, net.seed, 1])
    u = rng.random((n + 1, 3))
    ul, uj = u[:, 0], u[:, 2]
    assert net.loss_model == "bernoulli" and net.jitter_kind == "uniform" and not net.sensor_active
    lost = ul < net.loss
    delay = net.delay + net.jitter * uj
    rt = ControllerRuntime(cfg)
    x = initial_state(cfg).copy()
    noise = noise_matrix(cfg)
    rt.reset(x + noise[0])
    p = cfg.plant.record()
    w = [np.zeros(x.shape[0]) for _ in range(5)]
    flight = []  # (due sample, arrival time, seq, value, t_send)
    held_seq, held_u, t_send_h, t_rx = -1, 0.0, 0.0, 0.0
    tx = lost_n = late = quiet_n = 0
    age = 0.0
    xs, ucs = [], []
    for k in range(n + 1):
        t = k * m * h
        xs.append(x.copy())
        if k < n:
            _, u_c, cause = rt.step_raw(x + (noise[k] if noise.shape[0] > 1 else noise[0]))
            if cause:
                s, tx = tx, tx + 1
                if lost[s]:
                    lost_n += 1
                else:
                    v = float(u_c)
                    if net.payload == "float32":
                        v = float(np.float32(v))
                    elif net.payload == "quantised":
                        lv = 2**net.bits - 1
                        q = math.floor((min(max(v, -sat.u_max), sat.u_max) + sat.u_max) / (2 * sat.u_max)
                                       * lv + 0.5)
                        v = q / lv * (2 * sat.u_max) - sat.u_max
                    lag = max(math.ceil(delay[s] / T - 1e-9), 0)
                    flight.append((k + lag, t + delay[s], s, v, t))
        due = sorted((f for f in flight if f[0] <= k), key=lambda f: (f[1], f[2]))
        flight = [f for f in flight if f[0] > k]
        for _, _, s, v, ts in due:
            if s > held_seq:
                held_seq, held_u, t_send_h, t_rx = s, v, ts, t
            else:
                late += 1
        u_c = held_u
        if held_seq >= 0:
            age = max(age, t - t_send_h)
        if net.timeout > 0 and t - t_rx >= net.timeout - 1e-12:
            quiet_n += 1
            if net.policy == "zero":
                u_c = 0.0
            elif net.policy == "decay":
                u_c = held_u * math.exp(-max(t - t_rx - net.timeout, 0.0) / net.decay_tau)
        ucs.append(u_c)
        if k == n:
            break
        u = saturate(sat.code, sat.u_max, u_c)
        for _ in range(m):
            rk4_plant_step(p, x, u, h, *w)
    counts = {"packets_sent": tx, "packets_lost": lost_n, "packets_late": late, "max_command_age_s": age,
              "timeout_s_total": quiet_n * T}
    return np.array(xs), np.array(ucs), counts


NET_CASES = [
    ("pd-v1", {"sim.t_end": 0.5, "trigger.every": 3, "network.loss": 0.3, "network.delay": 0.0025,
               "network.jitter": 0.004}),
    ("paper-tuned-v1", {"sim.t_end": 0.6, "network.loss": 0.2, "network.delay": 0.005,
                        "network.payload": "quantised", "network.bits": 6}),
    ("pd-v1", {"sim.t_end": 0.4, "network.loss": 0.5, "network.payload": "float32", "network.timeout": 0.003,
               "network.policy": "decay", "network.decay_tau": 0.004, "noise.std": [1e-3, 1e-2, 0, 0]}),
    ("pd-v1", {"sim.t_end": 0.4, "network.loss": 0.6, "network.timeout": 0.002, "network.policy": "zero"}),
]


@pytest.mark.parametrize("name, over", NET_CASES)
def test_in_engine_channel_matches_independent_loop(name, over):
    cfg = fj.load_preset(name, {**over, "sim.controller_integration": "sampled"})
    res = fj.simulate(cfg)
    xs, ucs, counts = reference_loop(cfg)
    n = res.x.shape[0]
    assert res.status == "ok" and n == xs.shape[0]
    assert np.array_equal(res.x, xs) and np.array_equal(res.u_c, ucs)
    for key, v in counts.items():
        assert res.metrics[key] == v, key
    m = res.metrics
    assert m["packets_sent"] == m["updates"] > 0
    assert m["packets_sent"] == m["packets_delivered"] + m["packets_lost"] + m["packets_late"] + m[
        "packets_pending"]
    assert m["bytes_sent"] == m["packets_sent"] * cfg.network.command_bytes()
    # the cases exercise what they are about
    assert m["packets_lost"] > 0
    assert (m["timeout_s_total"] > 0) == ("network.timeout" in over)
    assert (m["packets_late"] > 0) == ("network.jitter" in over)


#: feedforward-v1 (feed-forward law, periodic trigger) compiles nothing of its own: its engine with
#: the channel is the one feedforward-mixed compiles in the test below (the built-in rules share
#: one record type, flexjoint.triggers.bank; before, it was make test-long's, about 8 s)
@pytest.mark.parametrize("name", ["pd-v1", "paper-tuned-v1", "feedforward-v1"])
def test_ideal_channel_is_the_engine(name):
    cfg = fj.load_preset(name, {"sim.t_end": 0.5, "sim.controller_integration": "sampled"})
    a = fj.simulate(cfg)
    b = fj.simulate(cfg.with_overrides({"network.enabled": True}))
    for f in ("x", "xc", "u_hat", "u_c", "u", "cause", "diag"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), f
    assert b.metrics["packets_delivered"] == b.metrics["packets_sent"] == a.metrics["updates"]


#: the single-actuator kinds (the channel carries one actuator; composites and vector laws need n > 1)
ONE_ACTUATOR_TRIGGERS = sorted(k for k, c in fj.TRIGGERS.items()
                               if fj.TRIGGERS.has(c, "check") and getattr(c, "ACTUATORS", 1) == 1)
ONE_JOINT_CONTROLLERS = sorted(k for k, c in fj.CONTROLLERS.items() if fj.CONTROLLERS.has(c, "eval"))


#: every controller and every trigger, each exactly once: the channel acts on the held command
#: after the trigger (engine.run_kernel), whatever produced it, so pairing them covers every kind
#: without compiling all 36 combinations (each compiles the engine twice, ~10-20 s). The pairs are
#: chosen so that each one's run without the network is a combination other tests compile anyway
#: (etabtc-switching: test_golden; linear_dsc-relative, flatness-periodic: test_baselines;
#: model_dsc-fixed: test_compare; pd_gravity-send_on_delta: test_triggers; feedforward-mixed:
#: test_golden); only the runs with the channel are this file's own.
PAIRS = [("etabtc", "switching"), ("feedforward", "mixed"), ("flatness", "periodic"),
         ("linear_dsc", "relative"), ("model_dsc", "fixed"), ("pd_gravity", "send_on_delta")]


def test_the_pairs_cover_every_one_joint_kind_once():
    assert sorted(c for c, _ in PAIRS) == ONE_JOINT_CONTROLLERS
    assert sorted(t for _, t in PAIRS) == ONE_ACTUATOR_TRIGGERS


@pytest.mark.parametrize("ctrl, trigger", PAIRS)
def test_every_controller_and_trigger_through_an_ideal_and_a_lossy_channel(ctrl, trigger):
    over = {"sim.t_end": 0.05, "sim.sample_period": 1e-3, "sim.controller_integration": "sampled",
            "controller.kind": ctrl, "trigger.kind": trigger}
    cfg = fj.load_preset("paper-v1", over)
    a = fj.simulate(cfg)
    b = fj.simulate(cfg.with_overrides({"network.enabled": True}))
    # the ideal channel is the engine: every recorded signal bit for bit, every packet delivered
    for f in ("x", "xc", "u_hat", "u_c", "u", "cause", "diag"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), f
    assert b.metrics["packets_delivered"] == b.metrics["packets_sent"] == a.metrics["updates"]
    c = fj.simulate(cfg.with_overrides({"network.loss": 0.5, "network.delay": 0.002}))
    m = c.metrics
    assert m["packets_sent"] == m["updates"] > 0 and m["packets_lost"] > 0
    assert m["packets_sent"] == m["packets_delivered"] + m["packets_lost"] + m["packets_late"] \
        + m["packets_pending"]
    assert not np.array_equal(c.u_c, a.u_c)  # losses and delay change what the actuator holds


def test_sensor_channel_delays_the_measurement():
    # a sensor delay of exactly d samples: the controller sees x(t - d T_s) (and x(0) before)
    cfg = fj.load_preset("pd-v1", {"sim.t_end": 0.05, "sim.controller_integration": "sampled",
                                   "network.sensor_delay": 0.003, "sim.sample_period": 1e-3})
    res = fj.simulate(cfg)
    rt = ControllerRuntime(cfg)
    rt.reset(res.x[0])
    for k in range(res.x.shape[0] - 1):
        u_hat = rt.step_raw(res.x[max(k - 3, 0)])[0]
        assert u_hat == res.u_hat[k]
    assert res.metrics["sensor_packets_lost"] == 0


# ---------------------------------------------------------------------------
# the UDP loop
# ---------------------------------------------------------------------------
def test_hil_lockstep_equals_simulate_ideal_channel():
    cfg = fj.load_preset("paper-tuned-v1", {"sim.t_end": 1.0})
    ref = fj.simulate(cfg)
    hr = run_hil(cfg, "lockstep", idle=20.0)
    res = hr.result
    assert hr.hil["status"] == "ok" and res.status == "ok"
    assert np.abs(res.x - ref.x).max() <= 1e-12
    assert np.array_equal(res.u_c, ref.u_c) and np.array_equal(res.cause, ref.cause)
    assert np.array_equal(res.u_hat, ref.u_hat) and np.array_equal(res.yd, ref.yd)
    assert np.array_equal(res.xc, ref.xc) and np.array_equal(res.diag, ref.diag)
    assert hr.hil["command_packets_received"] == ref.metrics["updates"] == hr.hil["updates"]
    wire = hr.hil["controller"]["wire"]
    assert wire["sent_packets"]["command"] == ref.metrics["updates"]
    assert hr.hil["plant"]["wire"]["sent_packets"]["measurement"] == cfg.sim.n_samples + 1


def test_hil_lockstep_drops_the_same_packets_as_the_engine():
    over = {"sim.t_end": 1.0, "network.loss": 0.2, "network.delay": 0.005, "network.jitter": 0.004,
            "network.sensor_delay": 0.001, "network.sensor_loss": 0.1}
    cfg = fj.load_preset("paper-tuned-v1", over)
    ref = fj.simulate(cfg)
    hr = run_hil(cfg, "lockstep", idle=20.0)
    res = hr.result
    assert np.abs(res.x - ref.x).max() <= 1e-12 and np.array_equal(res.u_c, ref.u_c)
    for key in ("packets_sent", "packets_delivered", "packets_lost", "packets_late", "packets_pending",
                "bytes_sent", "max_command_age_s", "timeout_s_total", "sensor_packets_lost",
                "sensor_packets_late"):
        assert res.metrics[key] == ref.metrics[key], key
    assert ref.metrics["packets_lost"] > 0
    assert hr.hil["command_packets_received"] == ref.metrics["packets_sent"] - ref.metrics["packets_lost"] \
        - ref.metrics["packets_pending"]


def _junk(rng: random.Random, session: int, kind: int) -> list[bytes]:
    """Bad datagrams of every kind; none of them may be taken."""
    good = P.encode(P.Packet(kind, 10**9, 0.0, (1.0,) if kind != P.SYNC else (), session,
                             P.FLOAT64 if kind != P.SYNC else P.NONE))
    out = []
    for i in range(1200):
        c = i % 8
        if c == 0:
            out.append(bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 120))))
        elif c == 1:
            out.append(good[: rng.randint(0, len(good) - 1)])
        elif c == 2:
            b = good[:2] + bytes([rng.choice([0, 2, 7, 255])]) + good[3:-4]
            out.append(_recrc(b))
        elif c == 3:
            b = bytearray(good)
            b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
            out.append(bytes(b))
        elif c == 4:  # valid packet of another session
            out.append(P.encode(P.Packet(kind, i, 0.0, (), session ^ 0x5A5A, P.NONE)))
        elif c == 5:
            out.append(_recrc(good[:-4] + b"\0" * rng.randint(1, 9)))
        elif c == 6:
            out.append(b"")
        else:
            out.append(_recrc(good[:3] + bytes([rng.choice([0, 6, 200])]) + good[4:-4]))
    return out


def test_endpoint_fuzz_never_takes_a_bad_packet():
    rng = random.Random(1)
    for accepts in ({P.HELLO, P.COMMAND, P.SYNC, P.BYE}, {P.MEASUREMENT, P.SYNC, P.BYE}):
        ep = Endpoint(77, accepts)
        try:
            junk = _junk(rng, 77, P.COMMAND)
            for d in junk:
                assert ep.accept(d, ("127.0.0.1", 1)) is None
            assert ep.counters()["rejected_total"] == len(junk) >= 1000
            assert set(ep.rejected) <= set(P.REASONS) | {"wrong_session"}
        finally:
            ep.close()


def test_hil_fuzzed_on_both_sides_still_equals_simulate():
    cfg = fj.load_preset("pd-v1", {"sim.t_end": 0.2, "sim.controller_integration": "sampled"})
    ref = fj.simulate(cfg)
    sent = {}

    def inject(plant_addr, ctrl_addr):
        rng = random.Random(7)
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sides = (("plant", plant_addr, P.COMMAND), ("controller", ctrl_addr, P.MEASUREMENT))
            for name, addr, kind in sides:
                junk = _junk(rng, 0, kind)  # session unknown to the fuzzer: foreign ones too
                for d in junk:
                    s.sendto(d, addr)
                sent[name] = len(junk)
        finally:
            s.close()

    hr = run_hil(cfg, "lockstep", idle=20.0, on_ready=inject)
    res = hr.result
    assert np.array_equal(res.x, ref.x) and np.array_equal(res.u_c, ref.u_c)
    assert hr.hil["plant"]["wire"]["rejected_total"] == sent["plant"] >= 1000
    assert hr.hil["controller"]["wire"]["rejected_total"] == sent["controller"] >= 1000


@pytest.mark.parametrize("policy", ["zero", "decay"])
def test_hil_controller_death_leaves_the_actuator_on_its_timeout_policy(policy):
    over = {"sim.t_end": 0.6, "sim.controller_integration": "sampled", "network.timeout": 0.05,
            "network.policy": policy, "network.decay_tau": 0.02}
    cfg = fj.load_preset("pd-v1", over)
    hr = run_hil(cfg, "lockstep", idle=1.0, die_after=200)
    res = hr.result
    assert hr.hil["status"] == "controller_lost" and res.x.shape[0] == cfg.sim.n_samples + 1
    t = res.t
    # its records died with it; the actuator knows when it last took a command (round 199)
    t_last = hr.hil["plant"]["last_command_applied_t_s"]
    assert t_last == pytest.approx(0.199)
    last = int(round(t_last / cfg.sim.sample_period))
    quiet = t - t[last]
    held = res.u_c[last]
    after = quiet >= 0.05 - 1e-12
    expect = 0.0 if policy == "zero" else held * np.exp(-(quiet[after] - 0.05) / 0.02)
    np.testing.assert_allclose(res.u_c[after], expect, rtol=1e-12, atol=0)
    assert abs(held) > 0
    assert res.metrics["timeout_s_total"] == pytest.approx(after.sum() * cfg.sim.sample_period)
    assert "controller_stderr" not in hr.hil or "Traceback" not in hr.hil["controller_stderr"]


def test_hil_realtime_runs_and_reports_timing():
    cfg = fj.load_preset("pd-v1", {"sim.t_end": 0.3, "sim.controller_integration": "sampled",
                                   "sim.sample_period": 1e-3, "network.loss": 0.2, "network.delay": 0.003,
                                   "network.jitter": 0.002})
    hr = run_hil(cfg, "realtime", idle=20.0)
    rt = hr.hil["realtime"]
    assert rt["ticks"] == cfg.sim.n_samples + 1
    assert set(rt["loop_period_s"]) == {"median", "p99", "max"} and rt["loop_period_s"]["median"] > 0
    assert 0 <= rt["deadline_misses"] <= rt["ticks"]
    # every command the trigger sent reached the actuator or is counted as in flight/late
    c = hr.hil["channel"]
    # the loss injected at the sender is the channel's draws, keyed by sequence number
    draws = command_draws(cfg.network, cfg.sim.seed, c["packets_sent"], 1e-3)
    assert c["packets_lost"] == int(draws.lost.sum()) > 0
    assert hr.hil["command_packets_received"] + hr.hil["command_packets_after_end"] + c["packets_pending"] \
        + c["packets_lost"] == c["packets_sent"] > 0
    assert c["packets_delivered"] + c["packets_late"] == hr.hil["command_packets_received"]


def test_hil_cli(tmp_path):
    out = tmp_path / "h"
    rc = cli_main(["hil", "--preset", "pd-v1", "--set", "sim.t_end=0.1", "--set",
                   "sim.controller_integration=sampled", "--mode", "lockstep", "--out", str(out),
                   "--no-figures"])
    assert rc == 0
    import json

    m = json.loads((out / "metrics.json").read_text())
    assert m["hil"]["command_packets_received"] == m["runs"][0]["updates"]
    back = fj.load_result(out)  # the folder reads back like a simulate folder
    assert back.metrics["updates"] == m["runs"][0]["updates"] and (out / "config.toml").is_file()
    # bad input: one line, exit 2, nothing written
    assert cli_main(["hil", "--preset", "pd-v1", "--mode", "lockstep", "--out", str(tmp_path / "x")]) == 2
    assert cli_main(["hil", "--preset", "pd-v1", "--mode", "fast", "--out", str(tmp_path / "x")]) == 2
    assert not (tmp_path / "x").exists()


def test_hil_lockstep_diverges_where_simulate_does(tmp_path):
    over = ["sim.t_end=4", "network.loss=0.2", "network.delay=0.005"]
    ref = fj.load_preset("paper-tuned-v1", over)
    res = fj.simulate(ref)
    assert res.status == "diverged" and res.diverged_signal == "u_hat"
    out = tmp_path / "d"
    args = ["hil", "--preset", "paper-tuned-v1", "--mode", "lockstep", "--out", str(out), "--no-figures"]
    for o in over:
        args += ["--set", o]
    assert cli_main(args) == 3
    import json

    m = json.loads((out / "metrics.json").read_text())
    run = m["runs"][0]
    assert m["hil"]["status"] == "diverged" and run["status"] == "diverged"
    assert run["t_end"] == res.t_end and run["diverged_signal"] == "u_hat"
    for key in ("updates", "packets_sent", "packets_lost", "packets_delivered", "rms_z1"):
        assert run[key] == res.metrics[key], key


# ---------------------------------------------------------------------------
# MuJoCo as the plant process
# ---------------------------------------------------------------------------
def test_hil_lockstep_with_mujoco_equals_simulate_with_mujoco():
    pytest.importorskip("mujoco")
    cfg = fj.load_preset("paper-tuned-v1", {"sim.t_end": 1.0, "plant.backend": "mujoco"})
    ref = fj.simulate(cfg)  # the hybrid loop of flexjoint.sim.loop on the MuJoCo back-end
    hr = run_hil(cfg, "lockstep", idle=20.0)
    res = hr.result
    assert hr.hil["status"] == "ok" and res.status == "ok" and hr.hil["plant_backend"] == "mujoco"
    for name in ("x", "u_c", "u", "cause", "u_hat", "yd", "xc", "diag"):  # the same back-end: bit for bit
        assert np.array_equal(getattr(res, name), getattr(ref, name)), name
    assert res.info["backend"] == ref.info["backend"] == "mujoco"
    assert hr.hil["command_packets_received"] == ref.metrics["updates"] == hr.hil["updates"] > 0
    assert hr.hil["controller"]["wire"]["sent_packets"]["command"] == ref.metrics["updates"]
    assert hr.hil["plant"]["wire"]["sent_packets"]["measurement"] == cfg.sim.n_samples + 1
    # and it is MuJoCo, not the engine: the two physics differ (by far less than the backends'
    # documented open-loop agreement of 1e-4 rad, docs/verification.md)
    analytic = fj.simulate(cfg.with_overrides({"plant.backend": "analytic"}))
    d = np.abs(res.x - analytic.x).max()
    assert 0 < d < 1e-4


def test_hil_with_mujoco_diverges_where_simulate_does():
    pytest.importorskip("mujoco")
    # a spring so stiff that RK4 at h = 0.1 ms is unstable: MuJoCo warns, resets, and the run stops
    cfg = fj.load_preset("pd-v1", {"sim.t_end": 0.2, "plant.backend": "mujoco", "plant.K": 1e7})
    ref = fj.simulate(cfg)
    assert ref.status == "diverged" and ref.diverged_signal == "q_m_dot"
    hr = run_hil(cfg, "lockstep", idle=20.0)
    res = hr.result
    assert hr.hil["status"] == "diverged" and res.status == "diverged"
    assert res.t_end == ref.t_end and res.diverged_signal == ref.diverged_signal
    assert np.array_equal(res.x, ref.x) and np.array_equal(res.u_c, ref.u_c)
    # the plant told the controller that the run ended (it did not wait 20 s of silence)
    assert hr.hil["controller"]["status"] == "done"


def test_hil_realtime_with_mujoco_runs_and_counts_packets(tmp_path):
    pytest.importorskip("mujoco")
    out = tmp_path / "rt"
    rc = cli_main(["hil", "--preset", "pd-v1", "--set", "sim.t_end=0.3", "--set", "plant.backend=mujoco",
                   "--mode", "realtime", "--out", str(out), "--no-figures"])
    assert rc == 0
    import json

    m = json.loads((out / "metrics.json").read_text())
    h = m["hil"]
    assert h["plant_backend"] == "mujoco" and h["realtime"]["ticks"] == 301
    assert h["plant"]["wire"]["sent_packets"]["measurement"] == 301
    # every command the trigger sent reached the actuator, in the run or just after its end
    assert h["command_packets_received"] + h["command_packets_after_end"] == h["controller"]["packets_sent"] \
        == h["controller"]["wire"]["sent_packets"]["command"] > 0
    assert fj.load_result(out).metrics["rms_z1"] == m["runs"][0]["rms_z1"]


#: a lossy, delayed, jittered channel with a timeout and a sensor channel (pd-v1, every third sample:
#: late packets and decays), and the issue's channel on the tuned preset; both kind sets are those
#: NET_CASES already compile (engine with the channel, step API)
MUJOCO_NET_CASES = [
    ("pd-v1", {"sim.t_end": 0.5, "trigger.every": 3, "network.loss": 0.3, "network.delay": 0.0025,
               "network.jitter": 0.004, "network.timeout": 0.003, "network.policy": "decay",
               "network.decay_tau": 0.004, "network.sensor_delay": 0.0015, "network.sensor_loss": 0.2,
               "sim.controller_integration": "sampled"}, 1e-9),
    ("paper-tuned-v1", {"sim.t_end": 1.0, "network.loss": 0.2, "network.delay": 0.005}, 1e-4),
]


@pytest.mark.parametrize("name, over, tol", MUJOCO_NET_CASES)
def test_mujoco_channel_drops_the_same_packets_as_the_engine(name, over, tol, tmp_path):
    """simulate with plant.backend = mujoco (the Python hybrid loop) runs the engine's channel."""
    pytest.importorskip("mujoco")
    cfg = fj.load_preset(name, over)
    ref = fj.simulate(cfg)  # the compiled engine, analytic plant
    # the MuJoCo run through the CLI, as a user runs it
    out = tmp_path / "mj"
    args = ["simulate", "--preset", name, "--set", "plant.backend=mujoco", "--out", str(out), "--no-figures"]
    for key, value in over.items():
        args += ["--set", f"{key}={value}"]
    assert cli_main(args) == 0
    res = fj.load_result(out)
    assert res.info.get("backend") == "mujoco" and res.status == ref.status == "ok"
    for key in ("packets_sent", "packets_delivered", "packets_lost", "packets_late", "packets_pending",
                "bytes_sent", "max_command_age_s", "timeout_s_total", "sensor_packets_lost",
                "sensor_packets_late"):
        assert (key in res.metrics) == (key in ref.metrics), key
        if key in ref.metrics:
            assert res.metrics[key] == ref.metrics[key], key
    # the same update instants (the trigger's transmissions) and the same arrival instants
    # (the samples at which the actuator's command changes: a packet applied, or its timeout decay)
    assert np.array_equal(res.cause, ref.cause)
    assert np.array_equal(np.flatnonzero(np.diff(res.u_c)), np.flatnonzero(np.diff(ref.u_c)))
    # the trajectories agree as the ideal-wire MuJoCo-vs-engine tests require (tests/test_mujoco.py for
    # pd-v1; the tuned preset's 1e-4 rad of test_hil_lockstep_with_mujoco_equals_simulate_with_mujoco)
    d = np.abs(res.x - ref.x).max()
    assert 0 < d < tol
    assert np.abs(res.u - ref.u).max() < tol and np.abs(res.u_hat - ref.u_hat).max() < tol
    # the cases exercise what they are about
    m = ref.metrics
    assert m["packets_lost"] > 0 and m["packets_sent"] == m["updates"]
    if "network.jitter" in over:
        assert m["packets_late"] > 0 and m["timeout_s_total"] > 0 and m["sensor_packets_lost"] > 0
    # and the channel matters: the MuJoCo run without it is another one, by far more than d
    ideal = fj.simulate(cfg.replace(backend="mujoco", network=Network()))
    assert "packets_sent" not in ideal.metrics
    assert np.abs(ideal.x - res.x).max() > 1e3 * d


def test_hil_lockstep_with_mujoco_drops_the_same_packets_as_simulate_with_mujoco():
    pytest.importorskip("mujoco")
    over = {"sim.t_end": 1.0, "plant.backend": "mujoco", "network.loss": 0.2, "network.delay": 0.005,
            "network.jitter": 0.004, "network.sensor_delay": 0.001, "network.sensor_loss": 0.1}
    cfg = fj.load_preset("paper-tuned-v1", over)
    ref = fj.simulate(cfg)  # the hybrid loop on the MuJoCo back-end, the engine's channel
    hr = run_hil(cfg, "lockstep", idle=20.0)  # loss and delay injected at the UDP sender
    res = hr.result
    assert hr.hil["status"] == "ok" and res.status == "ok" and hr.hil["plant_backend"] == "mujoco"
    for name in ("x", "u_c", "u", "cause", "u_hat", "xc"):  # the same back-end: bit for bit
        assert np.array_equal(getattr(res, name), getattr(ref, name)), name
    for key in ("packets_sent", "packets_delivered", "packets_lost", "packets_late", "packets_pending",
                "bytes_sent", "max_command_age_s", "timeout_s_total", "sensor_packets_lost",
                "sensor_packets_late"):
        assert res.metrics[key] == ref.metrics[key], key
    assert ref.metrics["packets_lost"] > 0 and ref.metrics["sensor_packets_lost"] > 0
    assert hr.hil["command_packets_received"] == ref.metrics["packets_sent"] - ref.metrics["packets_lost"] \
        - ref.metrics["packets_pending"]
