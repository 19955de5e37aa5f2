"""A fault-injecting UDP proxy on loopback, for the bridge's tests and benchmark.

:class:`FaultProxy` sits between one host and one device and, per packet and in
both directions, drops it, delays it (a fixed delay plus uniform jitter, which
reorders packets spaced closer than the jitter) or delivers it twice, from a
seeded random stream.  It binds to 127.0.0.1 only.

With ``mtu`` it models a link of that MTU (loopback's is 65536): a datagram
larger than one frame travels as ``ceil((size + 8) / ((mtu - 20) // 8 * 8))``
IPv4 fragments (an 8-byte UDP and a 20-byte IP header; fragment payloads are
multiples of 8 bytes), each lost with probability ``loss``, and the datagram is
lost when any of them is (IP discards an incomplete reassembly).  A 14 368-byte
Table is 10 fragments at MTU 1500, so 5 % frame loss loses 40 % of the tables.
"""

from __future__ import annotations

import heapq
import math
import random
import select
import socket
import threading
import time


class FaultProxy:
    """A UDP proxy between one client and a device with seeded loss, delay, jitter and duplicates.

    Each packet, in either direction, is dropped with probability ``loss``, else
    delivered after ``delay + U(0, jitter)`` s (so packets reorder when the
    jitter exceeds their spacing), and delivered twice with probability ``duplicate``.
    """

    def __init__(self, device, *, loss: float = 0.0, delay: float = 0.0, jitter: float = 0.0,
                 duplicate: float = 0.0, seed: int = 0, mtu: int | None = None):
        if mtu is not None and mtu < 68:
            raise ValueError(f"an IPv4 MTU is at least 68 bytes, got {mtu}")
        self.device = device
        self.loss, self.delay, self.jitter, self.duplicate = loss, delay, jitter, duplicate
        self.mtu = mtu
        self.rng = random.Random(seed)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.address = self.sock.getsockname()
        self.client = None
        self.counts = {"forwarded": 0, "lost": 0, "duplicated": 0, "fragmented": 0}
        self._heap: list = []
        self._n = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def fragments(self, size: int) -> int:
        """IPv4 fragments of a UDP datagram of ``size`` payload bytes on this link (1 without ``mtu``)."""
        if self.mtu is None:
            return 1
        return max(1, math.ceil((size + 8) / ((self.mtu - 20) // 8 * 8)))

    def _schedule(self, data, dest, now):
        frags = self.fragments(len(data))
        if frags > 1:
            self.counts["fragmented"] += 1
        if any(self.rng.random() < self.loss for _ in range(frags)):
            self.counts["lost"] += 1
            return
        copies = 2 if self.rng.random() < self.duplicate else 1
        self.counts["duplicated"] += copies - 1
        for _ in range(copies):
            self._n += 1
            heapq.heappush(self._heap, (now + self.delay + self.rng.uniform(0.0, self.jitter), self._n, data, dest))

    def _run(self):
        while not self._stop.is_set():
            wait = 0.05 if not self._heap else max(0.0, self._heap[0][0] - time.monotonic())
            if select.select([self.sock], [], [], wait)[0]:
                while True:
                    try:
                        data, addr = self.sock.recvfrom(65536)
                    except BlockingIOError:
                        break
                    now = time.monotonic()
                    if addr == self.device:
                        if self.client is not None:
                            self._schedule(data, self.client, now)
                    else:
                        self.client = addr
                        self._schedule(data, self.device, now)
            now = time.monotonic()
            while self._heap and self._heap[0][0] <= now:
                _, _, data, dest = heapq.heappop(self._heap)
                try:
                    self.sock.sendto(data, dest)
                    self.counts["forwarded"] += 1
                except OSError:
                    pass

    def close(self):
        self._stop.set()
        self._thread.join(5)
        self.sock.close()
