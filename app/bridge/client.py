"""assistlab's side of the bridge: the handshake, table mode and direct mode.

:class:`DeviceClient` speaks :mod:`assistlab.app.bridge.protocol` to one
device; :class:`TablePlanner` turns a planned controller plugin into table rows
for any ticks.  A trial runner (:func:`assistlab.trials.device_trial.run_device_trial`)
drives both; :meth:`DeviceClient.send_plan` splits a plan into one-frame Table packets.

Table rows from a plan (the same numbers the in-process loop uses):

* a time-indexed plan: row k is ``K[k]`` (``K_hold_`` from ``T-1`` on),
  ``mean[min(k, T-1)]`` and ``u_ff[k]`` (zero from ``T-1`` on), exactly as
  :meth:`assistlab.controllers.base.Controller._force_ff` indexes them;
* a phase-aware plan (:mod:`assistlab.controllers.phase_plan`): the host feeds
  each received state to the plugin's own 1 kHz law (the trial runner's stepping
  kernel, :meth:`assistlab.trials.kernel.Kernel.receive`; its estimator updates at
  100 Hz from those states) and sends the plan it would apply from the last
  update on, ``K`` and ``u_ff`` held, ``mean(k) = [p(tau_k), p'(tau_k) r]`` with
  ``tau_k = tau + r (k - k_update) dt``: the receding-horizon plan moves with the
  estimated phase each time a table is sent.  The host sees each state a round
  trip late and may miss some: an estimator update whose tick was lost waits for
  the next received tick of the 100 Hz grid, and an estimator that observes the
  force (from consecutive velocities) then uses the last received one.
"""

from __future__ import annotations

import secrets
import select
import socket
import time
from dataclasses import dataclass, field

import numpy as np

from assistlab.app.bridge import protocol as P
from assistlab.app.bridge.auth import require_loopback_without_key, session_key, verify
from assistlab.app.bridge.safety import WATCHDOG_TIMEOUT
from assistlab.app.device import ROBOT_FORCE_MAX
from assistlab.models.basics.errors import InputError
from assistlab.models.plant import DT

#: why a received packet was dropped (as the device's reasons, assistlab.app.bridge.emulator.DROP_REASONS)
DROPS = ("malformed", "version", "range", "foreign", "token", "auth", "unexpected")
HELLO_REASONS = {P.HELLO_VERSION: "protocol version", P.HELLO_DT: "dt", P.HELLO_UNITS: "units",
                 P.HELLO_BUSY: "busy with another session", P.HELLO_ROWS: "table rows", P.HELLO_MODE: "mode"}


def route_source(address) -> str:
    """The local IPv4 address the kernel's routing table sends datagrams to ``address`` from.

    A UDP socket's ``connect`` sends nothing; it picks the route and its source address
    (``ip route get HOST`` says the same): 127.0.0.1 for a device on loopback, the lab
    interface's address for ``192.168.1.20``.  InputError when no route reaches it.
    """
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        probe.connect(address)
        return probe.getsockname()[0]
    except OSError as exc:
        raise InputError(f"no route to the device udp://{address[0]}:{address[1]}: {exc.strerror}") from None
    finally:
        probe.close()


def parse_address(text: str) -> tuple[str, int]:
    """``udp://HOST:PORT`` -> ``(host, port)``; InputError otherwise."""
    if not isinstance(text, str) or not text.startswith("udp://"):
        raise InputError(f"device address must look like udp://HOST:PORT, got {text!r}")
    host, sep, port = text[len("udp://"):].rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise InputError(f"device address must look like udp://HOST:PORT (port 1-65535), got {text!r}")
    return host, int(port)


@dataclass
class LinkStats:
    """What the host saw of the link."""

    states: int = 0            #: state packets received (valid, once each)
    lost: int = 0              #: device packets not (yet) received: gaps in the device's seq
    late: int = 0              #: state packets that arrived after a newer one (logged, not acted on)
    duplicates: int = 0        #: device packets received twice (dropped)
    drops: dict = field(default_factory=lambda: dict.fromkeys(DROPS, 0))
    rtt: list = field(default_factory=list)     #: s, host packet sent -> first state acknowledging it
    sent: int = 0


class DeviceClient:
    """One session with a device.

    Parameters
    ----------
    address : (str, int)
    mode : {"table", "direct"}
    dt, force_max, timeout : float
        What the hello asks for: s, N, s.
    bind : str or (str, int), optional
        The local address (default: the source address of the route to the device,
        :func:`route_source`, any port).
    key : bytes, optional
        The pre-shared key (:func:`assistlab.app.bridge.auth.load_key`): every packet is
        authenticated.  Without one, only a device on a loopback address is reached.
    max_tick : int
        State packets naming a later tick are dropped (``range``): a host that keeps ticks
        in a buffer grows it no further.
    clock : callable
    """

    def __init__(self, address, *, mode: str = "table", dt: float = DT, force_max: float = ROBOT_FORCE_MAX,
                 timeout: float = WATCHDOG_TIMEOUT, bind=None, key: bytes | None = None,
                 max_tick: int = P.MAX_TICK, clock=time.monotonic):
        if mode not in ("table", "direct"):
            raise InputError(f"device mode must be table or direct, got {mode!r}")
        try:
            self.address = (socket.gethostbyname(address[0]), int(address[1]))
        except OSError:
            raise InputError(f"device udp://{address[0]}:{address[1]}: unknown host") from None
        require_loopback_without_key(self.address[0], key, "device")
        if bind is None:
            bind = (route_source(self.address), 0)
        elif isinstance(bind, str):
            bind = (bind, 0)
        self.key = key
        self.skey = None           # the session key, once the device's HelloAck names its nonce
        self.max_tick = int(max_tick)
        self.mode = mode
        self.dt, self.force_max, self.timeout = float(dt), float(force_max), float(timeout)
        self.clock = clock
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)
        try:
            self.sock.bind(bind)
        except OSError as exc:
            self.sock.close()
            raise InputError(f"cannot bind {bind[0]}:{bind[1]} for the device link: {exc.strerror}") from None
        self.sock.setblocking(False)
        self.token = secrets.randbits(32) or 1
        self.seq = secrets.randbelow(1 << 30)
        self.stats = LinkStats()
        self.ack: P.HelloAck | None = None
        self._device_seq = None
        self._sent_at: dict[int, float] = {}
        self._acked = self.seq

    def _send(self, data: bytes) -> None:
        try:
            self.sock.sendto(data, self.address)
        except OSError:      # the device's port is closed: the session's silence will say so
            pass
        self.stats.sent += 1

    def _next(self) -> int:
        self.seq += 1
        self._sent_at[self.seq] = self.clock()
        if len(self._sent_at) > 4096:
            for s in sorted(self._sent_at)[:2048]:
                del self._sent_at[s]
        return self.seq

    def connect(self, wait: float = 3.0) -> P.HelloAck:
        """Handshake: send the hello every 50 ms until the device accepts (at most ``wait`` s).

        A device busy with another session is asked again until ``wait`` runs out (it may be
        closing the last one); any other refusal raises at once.
        """
        mode = P.MODE_TABLE if self.mode == "table" else P.MODE_DIRECT
        deadline = self.clock() + wait
        hello_seq = self._next()
        busy = False
        while self.clock() < deadline:
            self._send(P.encode_hello(self.token, hello_seq, self.dt, self.force_max, self.timeout, mode, key=self.key))
            end = min(self.clock() + 0.05, deadline)
            while self.clock() < end:
                for pkt, _ in self._packets(0.005):
                    if isinstance(pkt, P.HelloAck) and pkt.token == self.token:
                        if pkt.result == P.HELLO_BUSY:
                            busy = True       # the device may be closing its last session: ask again
                            continue
                        if pkt.result != P.HELLO_OK:
                            raise InputError(f"device udp://{self.address[0]}:{self.address[1]} refused the "
                                             f"session: {HELLO_REASONS.get(pkt.result, pkt.result)}")
                        self.ack = pkt
                        if self.key is not None:
                            self.skey = session_key(self.key, self.token, pkt.nonce)
                        self._device_seq = pkt.seq
                        self._seen, self._span = {pkt.seq}, 1
                        return pkt
        if busy:
            raise InputError(f"device udp://{self.address[0]}:{self.address[1]} refused the session: "
                             f"{HELLO_REASONS[P.HELLO_BUSY]} (waited {wait:g} s)")
        hint = ("; a device without this key, or with another, drops the hello" if self.key is not None
                else "; a device with a key drops an unauthenticated hello")
        raise InputError(f"no device answers at udp://{self.address[0]}:{self.address[1]} (waited {wait:g} s{hint})")

    def _packets(self, wait: float = 0.0):
        if wait > 0:
            select.select([self.sock], [], [], wait)
        while True:
            try:
                data, addr = self.sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                continue
            if addr != self.address:
                self.stats.drops["foreign"] += 1
                continue
            try:
                pkt = P.decode(data)
            except P.Malformed as exc:
                self.stats.drops[exc.reason] += 1
                continue
            if P.header(data)[2] in P.HOST_KINDS:
                self.stats.drops["unexpected"] += 1
                continue
            if not verify(data, self.key if isinstance(pkt, P.HelloAck) else self.skey):
                self.stats.drops["auth"] += 1
                continue
            if isinstance(pkt, P.State) and pkt.tick > self.max_tick:
                self.stats.drops["range"] += 1
                continue
            yield pkt, addr

    def poll(self, wait: float = 0.0) -> list[P.State]:
        """The state packets received, in arrival order (each once; late ones are counted)."""
        out = []
        now = None
        for pkt, _ in self._packets(wait):
            if pkt.token != self.token:
                self.stats.drops["token"] += 1
                continue
            # the device numbers every packet it sends us (states and acks): what never arrives is lost
            d = (pkt.seq - self._device_seq) & 0xFFFFFFFF
            if pkt.seq in self._seen:
                self.stats.duplicates += 1
                continue
            self._seen.add(pkt.seq)
            if d >= 1 << 31:
                self.stats.late += 1          # older than one already received: logged, never acted on
            else:
                self._device_seq = pkt.seq
                self._span += d
            self.stats.lost = self._span - len(self._seen)
            if not isinstance(pkt, P.State):
                continue
            self.stats.states += 1
            if pkt.ack_seq != self._acked and ((pkt.ack_seq - self._acked) & 0xFFFFFFFF) < 1 << 31:
                self._acked = pkt.ack_seq
                sent = self._sent_at.pop(pkt.ack_seq, None)
                if sent is not None:
                    now = self.clock() if now is None else now
                    self.stats.rtt.append(now - sent)
            out.append(pkt)
        return out

    def send_table(self, start_tick: int, rows: np.ndarray, segment: int = 0) -> None:
        """One Table packet: rows (1..TABLE_ROWS, 14) from ``start_tick`` on, segment ``segment`` of its plan."""
        self._send(P.encode_table(self.token, self._next(), start_tick, rows, segment, key=self.skey))

    def send_plan(self, start_tick: int, rows: np.ndarray) -> None:
        """A plan of up to ``PLAN_ROWS`` rows as consecutive Table packets of ``TABLE_ROWS`` rows, back to
        back (each fits one Ethernet frame; the device joins them, in any order)."""
        if not 1 <= rows.shape[0] <= P.PLAN_ROWS:
            raise ValueError(f"a plan has 1..{P.PLAN_ROWS} rows, got {rows.shape[0]}")
        for i, j in enumerate(range(0, rows.shape[0], P.TABLE_ROWS)):
            self.send_table(start_tick + j, rows[j:j + P.TABLE_ROWS], segment=i)

    def send_force(self, tick: int, force) -> None:
        self._send(P.encode_force(self.token, self._next(), tick, force, key=self.skey))

    def stop(self, reason: int = 0, copies: int = 3) -> None:
        """End the session; sent ``copies`` times (each its own seq): a lost Stop would hold the
        device for its session timeout."""
        for _ in range(copies):
            self._send(P.encode_stop(self.token, self._next(), reason, key=self.skey))

    def close(self) -> None:
        self.sock.close()


class TablePlanner:
    """Table rows of a planned controller plugin (module docstring).

    Parameters
    ----------
    ctrl : assistlab.controllers.Controller
        Planned (``plan`` called).
    dt : float
    """

    def __init__(self, ctrl, dt: float = DT):
        self.ctrl = ctrl
        self.dt = float(dt)
        #: the phase-aware law whose rows these are (None for a law by time)
        self.pf = ctrl.phase_force_
        law = ctrl.time_law()
        #: whether the rows move while the trial runs (a law with state: a phase estimate, adaptive-risk):
        #: they are then re-sent right after each of the law's 10 ms updates
        self.moves = law is None
        # a law by the tick alone: its tables, made once; one that moves gives its rows as they stand
        self._segment = ctrl.segment if law is None else law.segment

    def rows(self, k0: int, n: int) -> np.ndarray:
        """Rows ``(n, 14)`` for ticks ``k0 .. k0 + n - 1`` (:meth:`Controller.segment <assistlab.controllers.Controller.segment>`)."""
        K, mean, ff = self._segment(k0, n)
        out = np.empty((n, P.ROW_FLOATS))
        out[:, :8] = K.reshape(n, 8)
        out[:, 8:12] = mean
        out[:, 12:14] = ff
        return out
