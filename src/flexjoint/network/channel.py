"""The channel between controller and actuator: the ``[network]`` section and its parts.

Event-triggered control saves transmissions; this module says what happens
to each transmission. One model serves the in-engine loop
(the engine's one hybrid loop, :func:`flexjoint.sim.engine.run_kernel`), the Python hybrid loop of
the other plant back-ends (MuJoCo, :func:`flexjoint.sim.loop.hybrid_loop`, which calls the same
compiled :func:`channel_sensor` and :func:`channel_command`) and the UDP loop (``flexjoint hil``),
so all three drop and delay the same packets:

* **Draws keyed by sequence number.** Transmission ``s`` (the ``s``-th
  command the trigger sends, ``s = 0`` the initial one) is lost when
  ``draws.lost[s]`` and otherwise arrives ``draws.delay[s]`` seconds after it
  was sent. The arrays are drawn once, before the run, from
  ``numpy.random.default_rng([sim.seed, network.seed, stream])``
  (:func:`command_draws`, :func:`sensor_draws`), so whoever sends packet ``s``
  (the compiled loop or the UDP sender) gives it the same fate. Row ``s`` of
  the uniform draws belongs to transmission ``s`` whatever the horizon.
* **Delay** = ``delay`` + jitter, jitter uniform on ``[0, jitter]`` or
  exponential with mean ``jitter``.
* **Loss**: Bernoulli with probability ``loss``, or Gilbert-Elliott: a
  two-state Markov chain over transmissions that starts good, moves
  good -> bad with ``p_good_bad`` and bad -> good with ``p_bad_good`` before
  each transmission, and loses a packet with ``loss`` (good) or ``loss_bad``
  (bad).
* **The actuator reads its inbox at the sample instants.** A packet that
  arrives in ``(t_{j-1}, t_j]`` takes effect at sample ``j``
  (``lag = ceil(delay / T_s)`` samples after it was sent, zero delay: at the
  sample it was sent). Packets due at the same sample are taken in order of
  arrival (then sequence number).
* **Sequence numbers**: the actuator applies a packet only if it is newer
  than the one it holds (:func:`seq_accept`); older ones are late (dropped
  and counted), equal ones duplicates.
* **Payload**: the command as float64, float32 or quantised to ``bits``
  bits over ``[-u_max, u_max]`` (:func:`wire_value`).
* **Timeout**: after ``timeout`` s (``> 0``; 0 is off) without an applied
  packet the actuator ``hold``\\ s its command, applies ``zero``, or lets it
  ``decay`` as ``u_c exp(-(quiet - timeout)/decay_tau)`` (:func:`actuator_output`).
* **Sensor channel** (measurements to the controller) with its own
  ``sensor_delay``, ``sensor_jitter`` (same kind) and Bernoulli
  ``sensor_loss``; the controller uses the newest measurement it has. The
  first measurement (sample 0) is always delivered: the controller
  initialises from it.

The trigger runs on the controller's side and has no acknowledgements: it
compares with the command it last *sent*, not with what the actuator holds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np
from numba import njit

from ..errors import ConfigError, check_choice, check_nonnegative, check_positive, check_range
from .packet import FLOAT32, FLOAT64, QUANTISED, dequantise, packet_size, quantise

__all__ = [
    "Network",
    "ChannelDraws",
    "command_draws",
    "sensor_draws",
    "ACTUATOR",
    "QUEUE",
    "new_actuator",
    "new_queue",
    "seq_accept",
    "actuator_apply",
    "actuator_output",
    "queue_push",
    "queue_pop_due",
    "wire_value",
    "channel_metrics",
    "channel_results",
    "channel_setup",
    "channel_sensor",
    "channel_command",
    "NetRecord",
    "ChannelState",
    "CHANNEL_METRICS",
    "POLICIES",
    "PAYLOADS",
    "APPLIED",
    "LATE",
    "DUPLICATE",
]

JITTER_KINDS = ("uniform", "exponential")
LOSS_MODELS = ("bernoulli", "gilbert_elliott")
PAYLOADS = ("float64", "float32", "quantised")
POLICIES = ("hold", "zero", "decay")
_PAYLOAD_CODE = {"float64": FLOAT64, "float32": FLOAT32, "quantised": QUANTISED}
#: Stream tags of the channel's generators (beside the measurement noise's own).
_COMMAND_STREAM, _SENSOR_STREAM = 1, 2

#: The channel metrics, in ``metrics.json`` order.
CHANNEL_METRICS = (
    "packets_sent",
    "packets_delivered",
    "packets_lost",
    "packets_late",
    "packets_pending",
    "bytes_sent",
    "max_command_age_s",
    "timeout_s_total",
)


@dataclass(frozen=True)
class Network:
    """The ``[network]`` section: the channel between controller and actuator.

    Off unless ``enabled`` or any other field differs from its default
    (:attr:`active`); off, every result is what it was without the section.

    Parameters
    ----------
    enabled : bool
        Run through the channel (and report its metrics) even when ideal.
    delay : float
        Fixed one-way delay of a command, s (>= 0).
    jitter : float
        Random extra delay, s (>= 0): the width of a uniform draw or the mean
        of an exponential one.
    jitter_kind : {"uniform", "exponential"}
        Distribution of the jitter.
    loss : float
        Loss probability of a command, in [0, 1] (in the good state for
        Gilbert-Elliott).
    loss_model : {"bernoulli", "gilbert_elliott"}
        Independent losses, or bursts.
    p_good_bad, p_bad_good : float
        Gilbert-Elliott transition probabilities per transmission, in [0, 1].
    loss_bad : float
        Gilbert-Elliott loss probability in the bad state, in [0, 1].
    payload : {"float64", "float32", "quantised"}
        How the command is sent.
    bits : int
        Bits of a quantised command, 2..32, over ``[-saturation.u_max, u_max]``.
    timeout : float
        Seconds without an applied packet after which the actuator follows
        ``policy`` (> 0), or 0: never.
    policy : {"hold", "zero", "decay"}
        What the actuator applies after the timeout.
    decay_tau : float
        Time constant of the ``decay`` policy, s (> 0).
    sensor_delay, sensor_jitter : float
        Delay and jitter (same kind) of the measurements, s (>= 0).
    sensor_loss : float
        Bernoulli loss probability of a measurement, in [0, 1].
    seed : int
        Seed of the channel draws beside ``sim.seed`` (>= 0).
    """

    enabled: bool = False
    delay: float = 0.0
    jitter: float = 0.0
    jitter_kind: str = "uniform"
    loss: float = 0.0
    loss_model: str = "bernoulli"
    p_good_bad: float = 0.0
    p_bad_good: float = 1.0
    loss_bad: float = 1.0
    payload: str = "float64"
    bits: int = 16
    timeout: float = 0.0
    policy: str = "hold"
    decay_tau: float = 0.05
    sensor_delay: float = 0.0
    sensor_jitter: float = 0.0
    sensor_loss: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.enabled, bool):
            raise ConfigError("network.enabled", f"must be true or false (got {self.enabled!r})")
        for name in ("delay", "jitter", "timeout", "sensor_delay", "sensor_jitter"):
            v = check_nonnegative(f"network.{name}", getattr(self, name))
            if v > 3600.0:
                raise ConfigError(f"network.{name}", f"must be at most 3600 s (got {v!r})")
            object.__setattr__(self, name, v)
        for name in ("loss", "p_good_bad", "p_bad_good", "loss_bad", "sensor_loss"):
            object.__setattr__(self, name, check_range(f"network.{name}", getattr(self, name), 0.0, 1.0))
        check_choice("network.jitter_kind", self.jitter_kind, JITTER_KINDS)
        check_choice("network.loss_model", self.loss_model, LOSS_MODELS)
        check_choice("network.payload", self.payload, PAYLOADS)
        check_choice("network.policy", self.policy, POLICIES)
        if isinstance(self.bits, bool) or not isinstance(self.bits, int) or not 2 <= self.bits <= 32:
            raise ConfigError("network.bits", f"must be an integer in 2..32 (got {self.bits!r})")
        object.__setattr__(self, "decay_tau", check_positive("network.decay_tau", self.decay_tau))
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed < 2**63:
            raise ConfigError("network.seed", f"must be an integer in [0, 2**63) (got {self.seed!r})")

    @property
    def active(self) -> bool:
        """Whether runs go through the channel (``enabled`` or any non-default field)."""
        if self.enabled:
            return True
        default = Network()
        return any(getattr(self, f.name) != getattr(default, f.name) for f in fields(self))

    @property
    def sensor_active(self) -> bool:
        """Whether the measurements go through their own channel."""
        return self.sensor_delay > 0.0 or self.sensor_jitter > 0.0 or self.sensor_loss > 0.0

    @property
    def payload_code(self) -> int:
        """Wire encoding of the command (:mod:`flexjoint.network.packet` codes)."""
        return _PAYLOAD_CODE[self.payload]

    @property
    def policy_code(self) -> int:
        """Index of ``policy`` in :data:`POLICIES`."""
        return POLICIES.index(self.policy)

    def command_bytes(self) -> int:
        """Bytes on the wire of one command packet."""
        return packet_size(self.payload_code, 1, self.bits)


class ChannelDraws(NamedTuple):
    """The fate of each transmission, indexed by its sequence number.

    Attributes
    ----------
    lost : ndarray of bool, shape (n,)
    delay : ndarray of float, shape (n,)
        One-way delay, s.
    lag : ndarray of int64, shape (n,)
        Samples between sending and taking effect, ``ceil(delay / T_s)``.
    """

    lost: np.ndarray
    delay: np.ndarray
    lag: np.ndarray

    @property
    def capacity(self) -> int:
        """Size of a queue that can hold every packet in flight at once."""
        return int(self.lag.max(initial=0)) + 2


@njit(cache=True)
def _gilbert_elliott(u_state, u_loss, p_gb, p_bg, loss_good, loss_bad, lost):
    bad = False
    for s in range(u_state.shape[0]):
        if bad:
            if u_state[s] < p_bg:
                bad = False
        elif u_state[s] < p_gb:
            bad = True
        lost[s] = u_loss[s] < (loss_bad if bad else loss_good)


def _draws(
    n: int, T_s: float, stream: int, seed: tuple[int, int], delay: float, jitter: float, kind: str,
    loss: float, ge: tuple[float, float, float] | None,
) -> ChannelDraws:
    rng = np.random.default_rng([seed[0], seed[1], stream])
    u = rng.random((n, 3))  # row s: transmission s (a longer run extends, never reshuffles)
    u_loss, u_state, u_jit = u[:, 0], u[:, 1], u[:, 2]
    if ge is None:
        lost = u_loss < loss
    else:
        lost = np.zeros(n, dtype=np.bool_)
        _gilbert_elliott(u_state, u_loss, ge[0], ge[1], loss, ge[2], lost)
    if kind == "uniform":
        d = delay + jitter * u_jit
    else:
        d = delay - jitter * np.log1p(-u_jit)  # exponential, mean jitter
    lag = np.maximum(np.ceil(d / T_s - 1e-9), 0.0).astype(np.int64)
    return ChannelDraws(lost, d, lag)


def command_draws(net: Network, seed: int, n: int, T_s: float) -> ChannelDraws:
    """Fates of command transmissions ``0..n-1``.

    Parameters
    ----------
    net : Network
        The channel.
    seed : int
        ``sim.seed``.
    n : int
        Number of transmissions to draw (at most one per sample: ``n_samples + 1``).
    T_s : float
        Sample period, s (``m h``, the engine's clock).
    """
    ge = (net.p_good_bad, net.p_bad_good, net.loss_bad) if net.loss_model == "gilbert_elliott" else None
    return _draws(n, T_s, _COMMAND_STREAM, (seed, net.seed), net.delay, net.jitter, net.jitter_kind,
                  net.loss, ge)


def sensor_draws(net: Network, seed: int, n: int, T_s: float) -> ChannelDraws:
    """Fates of the measurements of samples ``0..n-1`` (sample 0 always arrives at once)."""
    d = _draws(n, T_s, _SENSOR_STREAM, (seed, net.seed), net.sensor_delay, net.sensor_jitter,
               net.jitter_kind, net.sensor_loss, None)
    d.lost[0] = False
    d.delay[0] = 0.0
    d.lag[0] = 0
    return d


# ---------------------------------------------------------------------------
# compiled parts shared by the in-engine loop and the UDP nodes
# ---------------------------------------------------------------------------
#: State of a receiver that keeps the newest packet (the actuator, or the controller's
#: measurement inbox): held value, its sequence number (-1: none yet), when it was sent
#: and when it was applied, and its counters.
ACTUATOR = np.dtype(
    [
        ("u", np.float64),
        ("seq", np.int64),
        ("t_send", np.float64),
        ("t_rx", np.float64),
        ("delivered", np.int64),
        ("late", np.int64),
        ("duplicate", np.int64),
        ("timeout_samples", np.int64),
        ("max_age", np.float64),
    ]
)
#: One packet in flight: sequence number, sample at which it takes effect, arrival time
#: (s, the order within a sample), value (a command, N m) and send time (s).
QUEUE = np.dtype(
    [("seq", np.int64), ("due", np.int64), ("arrival", np.float64), ("value", np.float64),
     ("t_send", np.float64)]
)
APPLIED, LATE, DUPLICATE = 0, 1, 2


def new_actuator() -> np.ndarray:
    """A receiver record holding nothing (``seq = -1``, value 0)."""
    st = np.zeros(1, dtype=ACTUATOR)
    st[0]["seq"] = -1
    return st


def new_queue(capacity: int) -> tuple[np.ndarray, np.ndarray]:
    """An empty queue of packets in flight: ``(entries, count)``."""
    return np.zeros(max(capacity, 1), dtype=QUEUE), np.zeros(1, dtype=np.int64)


@njit(cache=True)
def seq_accept(st, seq, t_send, t_now):
    """Take packet ``seq`` if newer than the one held; ``APPLIED``, ``LATE`` or ``DUPLICATE``."""
    r = st[0]
    if seq == r.seq:
        r.duplicate += 1
        return DUPLICATE
    if seq < r.seq:
        r.late += 1
        return LATE
    r.seq = seq
    r.t_send = t_send
    r.t_rx = t_now
    r.delivered += 1
    return APPLIED


@njit(cache=True)
def actuator_apply(st, seq, u, t_send, t_now):
    """A command packet reaches the actuator at ``t_now``: :func:`seq_accept`, then hold ``u``."""
    code = seq_accept(st, seq, t_send, t_now)
    if code == APPLIED:
        st[0].u = u
    return code


@njit(cache=True)
def actuator_output(st, t_now, timeout, policy, tau):
    """The command the actuator applies over the sample starting at ``t_now`` (N m).

    Updates the command age and the count of samples spent past the timeout.
    ``policy``: index in :data:`POLICIES` (hold, zero, decay).
    """
    r = st[0]
    if r.seq >= 0:
        age = t_now - r.t_send
        if age > r.max_age:
            r.max_age = age
    u = r.u
    if timeout > 0.0:
        quiet = t_now - r.t_rx
        if quiet >= timeout - 1e-12:
            r.timeout_samples += 1
            if policy == 1:
                u = 0.0
            elif policy == 2:
                over = quiet - timeout
                u = r.u * math.exp(-(over if over > 0.0 else 0.0) / tau)
    return u


@njit(cache=True)
def queue_push(q, count, seq, due, arrival, value, t_send):
    """Put a packet in flight (the queue is sized by :attr:`ChannelDraws.capacity`)."""
    i = count[0]
    q[i].seq = seq
    q[i].due = due
    q[i].arrival = arrival
    q[i].value = value
    q[i].t_send = t_send
    count[0] = i + 1


@njit(cache=True)
def queue_pop_due(q, count, k, out):
    """Move the packets due at or before sample ``k`` into ``out``, in arrival order; return how many."""
    n = count[0]
    m = 0
    keep = 0
    for i in range(n):
        if q[i].due <= k:
            # insertion by (arrival, seq)
            j = m
            while j > 0 and (
                out[j - 1].arrival > q[i].arrival
                or (out[j - 1].arrival == q[i].arrival and out[j - 1].seq > q[i].seq)
            ):
                out[j] = out[j - 1]
                j -= 1
            out[j] = q[i]
            m += 1
        else:
            q[keep] = q[i]
            keep += 1
    count[0] = keep
    return m


@njit(cache=True)
def wire_value(u, payload, u_max, bits):
    """The command as the actuator receives it after the payload encoding (N m)."""
    if payload == 2:  # FLOAT32
        return float(np.float32(u))
    if payload == 3:  # QUANTISED
        return dequantise(quantise(u, u_max, bits), u_max, bits)
    return u


class NetRecord(NamedTuple):
    """The channel's parameters for the compiled loop (from :class:`Network` and the scenario)."""

    active: bool  # False: a loop skips the channel (an ideal wire, no counters)
    sensor: bool
    payload: int
    bits: int
    u_max: float  # N m, range of a quantised command
    timeout: float  # s, 0: never
    policy: int  # index in POLICIES
    tau: float  # s


class ChannelState(NamedTuple):
    """Everything the channel carries through one run: the draws, the packets in flight, the
    actuator and the controller's measurement inbox, and the counters ``[sent, lost, -, sensor lost]``."""

    c_lost: np.ndarray
    c_delay: np.ndarray
    c_lag: np.ndarray
    cq: np.ndarray
    cq_n: np.ndarray
    c_due: np.ndarray
    act: np.ndarray
    s_lost: np.ndarray
    s_delay: np.ndarray
    s_lag: np.ndarray
    sq: np.ndarray
    sq_n: np.ndarray
    s_due: np.ndarray
    s_hist: np.ndarray
    s_held: np.ndarray
    s_act: np.ndarray
    counters: np.ndarray


def channel_setup(net: Network, seed: int, n_samples: int, T_s: float, u_max: float,
                  nx: int = 4) -> tuple[NetRecord, ChannelState]:
    """The record and the fresh state of a run of ``n_samples`` samples through ``net``.

    An inactive ``net`` gets a record with ``active = False`` and a minimal state
    (a loop does not touch it), so that the channel can cost nothing when off.
    """
    if not net.active:
        n_samples = 0
    cd = command_draws(net, seed, n_samples + 1, T_s)
    if net.sensor_active:
        sd = sensor_draws(net, seed, n_samples + 1, T_s)
    else:
        sd = ChannelDraws(np.zeros(1, dtype=np.bool_), np.zeros(1), np.zeros(1, dtype=np.int64))
    cq, cq_n = new_queue(cd.capacity)
    sq, sq_n = new_queue(sd.capacity)
    rec = NetRecord(net.active, net.sensor_active, net.payload_code, net.bits, float(u_max), net.timeout,
                    net.policy_code, net.decay_tau)
    st = ChannelState(
        cd.lost, cd.delay, cd.lag, cq, cq_n, np.zeros_like(cq), new_actuator(),
        sd.lost, sd.delay, sd.lag, sq, sq_n, np.zeros_like(sq), np.zeros((sd.capacity, nx)),
        np.zeros(nx), new_actuator(), np.zeros(4, dtype=np.int64),
    )
    return rec, st


@njit(cache=True)
def channel_sensor(net, ch, k, t, xm):
    """Sensor -> controller at sample ``k``: ``xm`` (this sample's measurement) becomes the newest
    measurement that has arrived."""
    if not net.sensor:
        return
    nx = xm.shape[0]
    cap = ch.s_hist.shape[0]
    if ch.s_lost[k]:
        ch.counters[3] += 1
    else:
        slot = k % cap
        for j in range(nx):
            ch.s_hist[slot, j] = xm[j]
        queue_push(ch.sq, ch.sq_n, k, k + ch.s_lag[k], t + ch.s_delay[k], 0.0, t)
    nd = queue_pop_due(ch.sq, ch.sq_n, k, ch.s_due)
    for i in range(nd):
        if seq_accept(ch.s_act, ch.s_due[i].seq, ch.s_due[i].t_send, t) == APPLIED:
            slot = ch.s_due[i].seq % cap  # still this packet's: at most cap - 1 samples in flight
            for j in range(nx):
                ch.s_held[j] = ch.s_hist[slot, j]
    for j in range(nx):  # the newest measurement that has arrived (sample 0 always has)
        xm[j] = ch.s_held[j]


@njit(cache=True)
def channel_command(net, ch, k, t, cause, u_cmd):
    """Trigger -> actuator at sample ``k``: send ``u_cmd`` if ``cause``, deliver what is due, and
    return the command the actuator applies over the sample (N m)."""
    if cause != 0:
        s = ch.counters[0]
        ch.counters[0] = s + 1
        if ch.c_lost[s]:
            ch.counters[1] += 1
        else:
            queue_push(ch.cq, ch.cq_n, s, k + ch.c_lag[s], t + ch.c_delay[s],
                       wire_value(u_cmd, net.payload, net.u_max, net.bits), t)
    nd = queue_pop_due(ch.cq, ch.cq_n, k, ch.c_due)
    for i in range(nd):
        actuator_apply(ch.act, ch.c_due[i].seq, ch.c_due[i].value, ch.c_due[i].t_send, t)
    return actuator_output(ch.act, t, net.timeout, net.policy, net.tau)


def channel_metrics(
    sent: int, lost: int, pending: int, act: np.ndarray, n_bytes: int, T_s: float,
) -> dict[str, float]:
    """The channel metrics (:data:`CHANNEL_METRICS`) from the counters of one run."""
    r = act[0]
    return {
        "packets_sent": int(sent),
        "packets_delivered": int(r["delivered"]),
        "packets_lost": int(lost),
        "packets_late": int(r["late"] + r["duplicate"]),
        "packets_pending": int(pending),
        "bytes_sent": int(n_bytes),
        "max_command_age_s": float(r["max_age"]) if r["seq"] >= 0 else math.nan,
        "timeout_s_total": float(r["timeout_samples"] * T_s),
    }


def channel_results(net: Network, ch: ChannelState, T_s: float) -> dict[str, float]:
    """The channel metrics of a finished run (:func:`channel_metrics`, plus the sensor's)."""
    sent, lost = int(ch.counters[0]), int(ch.counters[1])
    out = channel_metrics(sent, lost, int(ch.cq_n[0]), ch.act, sent * net.command_bytes(), T_s)
    if net.sensor_active:
        out["sensor_packets_lost"] = int(ch.counters[3])
        out["sensor_packets_late"] = int(ch.s_act[0]["late"] + ch.s_act[0]["duplicate"])
    return out
