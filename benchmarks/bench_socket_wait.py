"""How long a short wait for a UDP datagram lasts: a socket timeout against ``select``.

Why the hil endpoints (``flexjoint.network.endpoint``) wait in ``select``: CPython
waits out a socket timeout with ``poll()`` in whole milliseconds, rounded up, so
a wait shorter than 1 ms lasts more than 1 ms, longer than a 1 kHz sample.
Nothing is ever sent to the socket, so every wait runs to its end.

    .venv/bin/python benchmarks/bench_socket_wait.py [--waits 200]
"""

from __future__ import annotations

import argparse
import os
import select
import socket
import time

import numpy as np


def _waits(sock: socket.socket, timeout: float, n: int, use_select: bool) -> np.ndarray:
    out = np.empty(n)
    for i in range(n):
        t = time.monotonic()
        if use_select:
            select.select([sock], [], [], timeout)
        else:
            try:
                sock.recvfrom(100)
            except TimeoutError:
                pass
        out[i] = time.monotonic() - t
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--waits", type=int, default=200, help="waits per row (default 200)")
    args = ap.parse_args()
    print(f"# {os.uname().machine}, {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}")
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    print("asked     socket timeout: median  p99      select: median  p99")
    for timeout in (1e-4, 3e-4, 5e-4):
        sock.settimeout(timeout)
        a = _waits(sock, timeout, args.waits, use_select=False)
        b = _waits(sock, timeout, args.waits, use_select=True)
        print(f"{timeout * 1e3:.1f} ms    {np.median(a) * 1e3:8.3f} ms {np.percentile(a, 99) * 1e3:7.3f} ms"
              f"   {np.median(b) * 1e3:8.3f} ms {np.percentile(b, 99) * 1e3:7.3f} ms")
    sock.close()


if __name__ == "__main__":
    main()
