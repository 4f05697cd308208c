"""One side of the UDP link: a loopback socket that counts every packet and byte.

:class:`Endpoint` sends :class:`~flexjoint.network.packet.Packet`\\ s and
receives datagrams; :meth:`Endpoint.accept` decodes one and drops it, counted
by reason, when it is malformed (:data:`~flexjoint.network.packet.REASONS`),
of another session (``wrong_session``), from an address other than the peer's
(``wrong_source``) or of a type this side does not take (``unexpected_type``).
Duplicates and late packets are dropped by the receivers' sequence-number
check (:func:`~flexjoint.network.channel.seq_accept`) and counted there.
Only 127.0.0.1 is used.
"""

from __future__ import annotations

import select
import socket
import time
from collections import Counter

from .packet import TYPES, Packet, PacketError, decode, encode

__all__ = ["Endpoint", "LOOPBACK", "stamp_us", "latency_s"]

LOOPBACK = "127.0.0.1"
_RCVBUF = 4 << 20


def stamp_us() -> int:
    """The monotonic clock in microseconds mod 2**32 (the packets' ``stamp_us``)."""
    return time.monotonic_ns() // 1000 & 0xFFFFFFFF


def latency_s(stamp: int) -> float:
    """Seconds since ``stamp`` (:func:`stamp_us` of the sender; same machine, same clock)."""
    return ((stamp_us() - stamp) & 0xFFFFFFFF) * 1e-6


class Endpoint:
    """A UDP socket bound to ``127.0.0.1`` with packet and byte counters.

    Parameters
    ----------
    session : int
        Session id the packets must carry (u32).
    accepts : set of int
        Packet types this side takes.
    port : int
        Port to bind (0: any free one).
    """

    def __init__(self, session: int, accepts: set[int], port: int = 0) -> None:
        self.session = session
        self.accepts = set(accepts)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, _RCVBUF)
            self.sock.bind((LOOPBACK, port))
        except OSError:
            self.sock.close()
            raise
        self.address = self.sock.getsockname()
        self.peer: tuple[str, int] | None = None
        self.sent: Counter[str] = Counter()
        self.sent_bytes: Counter[str] = Counter()
        self.received: Counter[str] = Counter()
        self.received_bytes = 0
        self.rejected: Counter[str] = Counter()

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()

    def send(self, pkt: Packet) -> int:
        """Send ``pkt`` to the peer; return the bytes sent."""
        data = encode(pkt)
        assert self.peer is not None
        self.sock.sendto(data, self.peer)
        name = TYPES[pkt.type]
        self.sent[name] += 1
        self.sent_bytes[name] += len(data)
        return len(data)

    def recv(self, timeout: float | None) -> tuple[bytes, tuple[str, int]] | None:
        """One datagram, waiting at most ``timeout`` s (0: do not wait); ``None`` if none came."""
        sock = self.sock
        # Waiting in select, not with a socket timeout: CPython waits out a socket timeout with
        # poll() in whole milliseconds, rounded up, so a 0.3 ms wait lasted 1.17 ms, against
        # 0.41 ms in select (benchmarks/bench_socket_wait.py), which made every realtime tick at
        # 1 kHz late. The socket itself stays blocking (sends never fail on a full buffer).
        end = None if timeout is None else time.monotonic() + timeout
        while True:
            if timeout is None or timeout > 0.0:
                left = None if end is None else max(end - time.monotonic(), 0.0)
                ready, _, _ = select.select([sock], [], [], left)
                if not ready:
                    return None
            try:
                data, addr = sock.recvfrom(65536, socket.MSG_DONTWAIT)
                break
            except BlockingIOError:  # nothing after all (a spurious wake-up): wait out the rest
                if timeout is not None and (timeout <= 0.0 or time.monotonic() >= end):
                    return None
        self.received_bytes += len(data)
        return data, addr

    def accept(self, data: bytes, addr: tuple[str, int]) -> Packet | None:
        """The packet in ``data``, or ``None`` when it is dropped (and counted)."""
        try:
            pkt = decode(data)
        except PacketError as err:
            self.rejected[err.reason] += 1
            return None
        if pkt.session != self.session:
            self.rejected["wrong_session"] += 1
            return None
        if self.peer is not None and addr != self.peer:
            self.rejected["wrong_source"] += 1
            return None
        if pkt.type not in self.accepts:
            self.rejected["unexpected_type"] += 1
            return None
        self.received[TYPES[pkt.type]] += 1
        return pkt

    def counters(self) -> dict[str, object]:
        """Packets and bytes sent by type, received by type, rejected by reason."""
        return {
            "sent_packets": dict(self.sent),
            "sent_bytes": dict(self.sent_bytes),
            "sent_packets_total": sum(self.sent.values()),
            "sent_bytes_total": sum(self.sent_bytes.values()),
            "received_packets": dict(self.received),
            "received_bytes_total": self.received_bytes,
            "rejected": dict(self.rejected),
            "rejected_total": sum(self.rejected.values()),
        }
