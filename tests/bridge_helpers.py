"""Loopback helpers for the device-bridge tests: the emulator as a child process, a fault-injecting UDP proxy.

Everything binds to 127.0.0.1.  Every wait is bounded.
"""

from __future__ import annotations

import heapq
import os
import queue
import random
import re
import select
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

from assistlab.app.track import Track
from assistlab.app.world import DT
from assistlab.models.reference import Reference
from assistlab.trials.humans import intended_trajectory, profile_params


def leader_reference(duration: float = 12.0) -> Reference:
    """The leader's intended path at a pace of ``duration`` s (the leader takes 12 s: 10 s makes the robot pull),
    constant covariances (pos 5 mm, vel 2 cm/s, force 2 N)."""
    T = int(round(duration / DT)) + 1
    pos, vel, _ = intended_trajectory(Track(), profile_params("leader", duration=duration), T, DT)
    cov = np.tile(np.diag([25e-6, 25e-6, 4e-4, 4e-4]), (T, 1, 1))
    fcov = np.tile(4.0 * np.eye(2), (T, 1, 1))
    return Reference(t=np.arange(T) * DT, dt=DT, mean=np.column_stack([pos, vel]), cov=cov,
                     force_mean=np.zeros((T, 2)), force_cov=fcov, source="leader-reference")


class EmulatorProcess:
    """``assistlab device emulate`` in a child process; its stdout lines are collected in a thread."""

    def __init__(self, log_dir: Path, *args: str, ready: float = 60.0):
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen([sys.executable, "-m", "assistlab.trials.cli", "device", "emulate", "--port", "0",
                                      "--log", str(log_dir), *args], stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True, env=env)
        self.lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()
        line = self.wait_for(r"listening on udp://", ready)
        host, port = re.search(r"udp://([\d.]+):(\d+)", line).groups()
        self.address = (host, int(port))

    def _read(self):
        for line in self.proc.stdout:
            self.lines.put(line.rstrip("\n"))

    def wait_for(self, pattern: str, timeout: float) -> str:
        """The first line (from now on) matching ``pattern``; AssertionError after ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise AssertionError(f"the emulator did not print /{pattern}/ within {timeout} s; it printed {self.seen}")
            try:
                line = self.lines.get(timeout=min(left, 0.5))
            except queue.Empty:
                if self.proc.poll() is not None:
                    raise AssertionError(f"the emulator exited ({self.proc.returncode}): {self.seen}") from None
                continue
            self.seen.append(line)
            if re.search(pattern, line):
                return line

    def log_of(self, line: str) -> Path:
        return Path(re.search(r"log (\S+\.npz)", line).group(1))

    def stop(self):
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)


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
