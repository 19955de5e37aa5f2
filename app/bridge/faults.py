"""A fault-injecting UDP proxy on loopback, for the bridge's tests and benchmark.

:class:`FaultProxy` sits between one host and one device and, per packet and in
both directions, drops it, delays it (a fixed delay plus uniform jitter, which
reorders packets spaced closer than the jitter) or delivers it twice, from a
seeded random stream.  It binds to 127.0.0.1 only.
"""

from __future__ import annotations

import heapq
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
                 duplicate: float = 0.0, seed: int = 0):
        self.device = device
        self.loss, self.delay, self.jitter, self.duplicate = loss, delay, jitter, duplicate
        self.rng = random.Random(seed)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.address = self.sock.getsockname()
        self.client = None
        self.counts = {"forwarded": 0, "lost": 0, "duplicated": 0}
        self._heap: list = []
        self._n = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _schedule(self, data, dest, now):
        if self.rng.random() < self.loss:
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
