"""Hostile packets through real loopback sockets: no number, tick or forgery makes the device push.

The emulator runs in a thread with a person who does not push.  The host's valid
plan asks for no force (K = 0, u_ff = 0), and every hostile packet carries a
command that would push hard if it were acted on, so any robot force in a State
packet means a hostile packet got through.  Drops are counted exactly by reason.
"""

from __future__ import annotations

import math
import secrets
import socket
import struct
import threading
import time

import numpy as np
import pytest

from assistlab.app.bridge import protocol as P
from assistlab.app.bridge.auth import seal, session_key
from assistlab.app.bridge.client import DeviceClient
from assistlab.app.bridge.emulator import Emulator
from assistlab.models.basics.errors import InputError

KEY = secrets.token_bytes(32)


class Still:
    def force(self, k, x, y, vx, vy):
        return (0.0, 0.0)


def start(key=None, host="127.0.0.1", sessions=1):
    emu = Emulator(lambda i: (Still(), 10**6), (0.0, 0.0), (1.0, 1.0), key=key, host=host)
    thread = threading.Thread(target=emu.run, kwargs={"sessions": sessions, "max_seconds": 20.0}, daemon=True)
    thread.start()
    return emu, thread


@pytest.fixture
def emulator():
    emu, thread = start()
    yield emu
    thread.join(25)
    emu.close()


@pytest.fixture
def keyed():
    emu, thread = start(KEY)
    yield emu
    thread.join(25)
    emu.close()


@pytest.fixture
def keyed_twice():
    emu, thread = start(KEY, sessions=2)
    yield emu
    thread.join(25)
    emu.close()


class Recording(DeviceClient):
    """A host whose sent datagrams a sniffer on the link recorded."""

    def _send(self, data):
        self.__dict__.setdefault("sent", []).append(data)
        super()._send(data)


def drain(client, seconds):
    states = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        states += client.poll(wait=0.002)
    return states


def push_rows(n=P.TABLE_ROWS):
    rows = np.zeros((n, P.ROW_FLOATS))
    rows[:, 12] = -50.0          # K = 0, u_ff = -50 N: u_r = +50 N in x wherever the handle is
    return rows


def table_bytes(token, seq, start_tick, rows, segment=0, key=None):
    """A Table packet built field by field (struct, not encode_table): any tick and any numbers."""
    body = np.zeros((P.TABLE_ROWS, P.ROW_FLOATS), dtype="<f8")
    body[:len(rows)] = rows
    head = struct.pack("<IHHII q I I", P.MAGIC, P.PROTOCOL_VERSION, P.KIND_TABLE, token, seq, start_tick,
                       len(rows), segment)
    return seal(head + body.tobytes(), key)


def open_session(client, seconds=0.05):
    client.connect()
    client.send_table(0, np.zeros((P.TABLE_ROWS, P.ROW_FLOATS)))      # the valid plan: no force
    return drain(client, seconds)


def no_force(states):
    return bool(states) and all(s.f_robot == (0.0, 0.0) and all(map(math.isfinite, (*s.pos, *s.vel)))
                                for s in states)


def test_numbers_out_of_range_and_ticks_past_int64_are_dropped_and_the_device_runs_on(emulator):
    client = DeviceClient(emulator.address)
    before = open_session(client)
    tok, dev = client.token, emulator.address
    hostile_range, hostile_malformed = [], []
    for col, value in [(0, 1e308), (3, -1e308), (0, P.GAIN_POS_MAX * 1.01), (2, P.GAIN_VEL_MAX * 1.01),
                       (8, 1e308), (8, 1e300), (9, -1.0), (10, 1e308), (11, -P.SPEED_MAX * 1.5),
                       (12, 1e308), (13, -P.FORCE_BOUND * 2)]:
        rows = push_rows()
        rows[3, col] = value                                # one number of one row out of its range
        hostile_range.append(rows)
    for col, value in [(0, math.nan), (8, math.inf), (12, -math.inf)]:
        rows = push_rows()
        rows[0, col] = value
        hostile_malformed.append(rows)
    seq = client.seq + 10
    packets = []
    for rows in hostile_range + hostile_malformed:
        seq += 1
        packets.append(table_bytes(tok, seq, 0, rows))
    ticks = [2**63, 2**64 - 1, 2**63 - 1, P.MAX_TICK + 1]    # read as int64: -2^63, -1, past MAX_TICK
    for t in ticks:
        seq += 1
        packets.append(table_bytes(tok, seq, t % 2**64 - (2**64 if t % 2**64 >= 2**63 else 0), push_rows()))
    for f in [(1e308, 0.0), (0.0, -P.FORCE_BOUND * 1.001)]:   # direct-mode forces out of range (any mode)
        seq += 1
        packets.append(struct.pack("<IHHII q 2d", P.MAGIC, P.PROTOCOL_VERSION, P.KIND_FORCE, tok, seq, 0, *f)
                       + bytes(32))
    for data in packets:
        client.sock.sendto(data, dev)
    client.seq = seq
    client.send_table(0, np.zeros((P.TABLE_ROWS, P.ROW_FLOATS)))      # the host goes on: still no force
    after = drain(client, 0.2)
    n_range = len(hostile_range) + len(ticks) + 2
    assert emulator.drops == {"malformed": len(hostile_malformed), "version": 0, "range": n_range, "foreign": 0,
                              "token": 0, "auth": 0, "stale": 0, "unexpected": 0}
    assert no_force(before + after) and after[-1].tick > before[-1].tick        # alive, and pushing nowhere
    assert after[-1].dropped == len(packets)
    assert emulator.safety.counts.nonfinite == 0 and emulator.table.end <= P.MAX_TICK
    client.stop()
    drain(client, 0.05)
    client.close()


def test_at_its_range_a_table_is_taken_and_the_force_clipped(emulator):
    """The bounds are inclusive: gains at the stability limit are a valid (if violent) plan, clipped to 60 N."""
    client = DeviceClient(emulator.address)
    open_session(client)
    rows = np.zeros((P.PLAN_ROWS, P.ROW_FLOATS))
    rows[:, 0] = rows[:, 5] = P.GAIN_POS_MAX
    rows[:, 8], rows[:, 9] = P.TABLE_RANGES[1, 8], P.TABLE_RANGES[0, 9]    # the mean at two corners of the box
    client.send_plan(0, rows)
    states = [s for s in drain(client, 0.1) if s.tick > 0]
    assert emulator.drops["range"] == 0
    forced = [s for s in states if s.f_robot != (0.0, 0.0)]
    assert forced and all(math.hypot(*s.f_robot) <= 60.0 + 1e-9 for s in forced)
    commanded = [s for s in forced if not s.status & P.STATUS_RAMPING]    # (the plan runs out at tick 132)
    assert commanded and all(s.status & P.STATUS_FORCE_LIMIT for s in commanded)
    client.stop()
    drain(client, 0.05)
    client.close()


def test_the_stability_bounds_of_the_gains(tmp_path):
    """Eq. (3) on one axis under u = -Kp x - Kd v: at Kp = 4 M/dt^2 or Kd = 4 M/dt no gain keeps the loop stable."""
    from assistlab.models.plant import DAMPING, DT, MASS, discrete_model

    A, B = discrete_model()
    a, b = A[[0, 2]][:, [0, 2]], B[[0, 2]][:, [0]]

    def radius(kp, kd):
        return max(abs(np.linalg.eigvals(a - b @ np.array([[kp, kd]]))))

    grid = np.linspace(0.0, 1.0, 201)
    assert min(radius(P.GAIN_POS_MAX, kd) for kd in grid * 2 * P.GAIN_VEL_MAX) >= 1.0 - 1e-9
    assert min(radius(kp, P.GAIN_VEL_MAX - DAMPING) for kp in grid * 2 * P.GAIN_POS_MAX) >= 1.0 - 1e-9
    assert radius(0.5 * P.GAIN_POS_MAX, 0.5 * P.GAIN_VEL_MAX) < 1.0      # inside, a stable loop exists
    assert radius(316.0, 118.0) < 1.0                                    # the plugins' largest gains (demo task)
    assert P.SPEED_MAX > (100.0 + 60.0) / DAMPING and (MASS, DT) == (40.0, 1e-3)


def keyed_session(emu):
    client = DeviceClient(emu.address, key=KEY)
    states = open_session(client)
    assert client.skey is not None and states and emu.drops["auth"] == 0
    return client, states


def test_forged_tampered_replayed_and_reordered_packets_are_dropped_and_counted(keyed):
    client, before = keyed_session(keyed)
    tok, dev, skey = client.token, keyed.address, client.skey
    # a valid plan of 11 segments that pushes nowhere; its bytes are recorded for the replay below
    base = client.seq + 1
    zero = np.zeros((P.TABLE_ROWS, P.ROW_FLOATS))
    recorded = [table_bytes(tok, base + j, 12 * j, zero, segment=j, key=skey) for j in range(P.PLAN_SEGMENTS)]
    for data in recorded:
        client.sock.sendto(data, dev)
    client.seq = base + P.PLAN_SEGMENTS - 1
    drain(client, 0.03)
    seq = client.seq
    other = secrets.token_bytes(32)
    good = table_bytes(tok, seq + 1, 0, push_rows(), key=skey)
    flipped_mac = bytearray(good)
    flipped_mac[-1] ^= 1
    tampered = bytearray(good)
    tampered[P.TABLE_HEAD.size + 12 * 8 + 7] ^= 0x80      # u_ff[0] of row 0 changes sign, the tag stays
    hostile = {
        "auth": [table_bytes(tok, seq + 1, 0, push_rows(), key=other),        # forged: another key
                 table_bytes(tok, seq + 2, 0, push_rows(), key=KEY),           # the pre-shared key, not the session's
                 table_bytes(tok, seq + 3, 0, push_rows()),                    # unauthenticated
                 bytes(flipped_mac), bytes(tampered),
                 seal(P.encode_force(tok, seq + 4, 0, (50.0, 0.0))[:-32], other)],
        "stale": [recorded[0], recorded[5],                                     # replayed, exact bytes, newest plan's
                  table_bytes(tok, base - 1, 0, push_rows(), segment=0, key=skey),   # reordered beyond the window
                  table_bytes(tok, base - 3, 0, push_rows(), segment=2, key=skey)],  # an older plan's segment
    }
    for data in hostile["auth"] + hostile["stale"]:
        client.sock.sendto(data, dev)
    client.send_table(0, zero)           # the real host goes on
    after = drain(client, 0.2)
    assert keyed.drops == {"malformed": 0, "version": 0, "range": 0, "foreign": 0, "token": 0,
                           "auth": len(hostile["auth"]), "stale": len(hostile["stale"]), "unexpected": 0}
    assert no_force(before + after) and client.stats.drops["auth"] == 0
    client.stop()
    drain(client, 0.05)
    client.close()


def test_a_spoofed_host_cannot_push_and_a_replayed_session_applies_nothing(keyed_twice):
    """A sniffer knows the token and spoofs the host's address: without the key its packets are dropped.  Replaying
    the whole recorded session later (its Hello and tables) opens a session whose key none of them carries."""
    emu = keyed_twice
    client = Recording(emu.address, key=KEY)
    open_session(client)
    client.send_plan(0, push_rows(P.PLAN_ROWS))            # the genuine host pushes: recorded on the wire
    pushed = [s for s in drain(client, 0.1) if s.f_robot != (0.0, 0.0)]
    assert pushed and emu.drops["auth"] == 0
    forged = [table_bytes(client.token, client.seq + 1 + j, 0, push_rows(), key=session_key(KEY, client.token, 1))
              for j in range(5)]
    client.send_plan(0, np.zeros((P.PLAN_ROWS, P.ROW_FLOATS)))   # the host stops pushing
    drain(client, 0.1)
    for data in forged:
        client.sock.sendto(data, emu.address)          # the host's own address and token, a made-up session key
    client.seq += len(forged)
    client.send_plan(0, np.zeros((P.PLAN_ROWS, P.ROW_FLOATS)))
    assert no_force(drain(client, 0.15)[5:]) and emu.drops["auth"] == len(forged)
    client.stop()
    drain(client, 0.05)
    client.close()
    rogue = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rogue.bind(("127.0.0.1", 0))
    rogue.settimeout(2.0)
    hello, *recorded = client.sent
    deadline = time.monotonic() + 5.0
    while emu.sessions < 2 and time.monotonic() < deadline:      # the replayed hello opens a second session...
        rogue.sendto(hello, emu.address)
        time.sleep(0.05)
    tables = [d for d in recorded if P.header(d)[2] == P.KIND_TABLE]
    for data in tables:                                          # ...whose key no recorded packet carries
        rogue.sendto(data, emu.address)
    time.sleep(0.1)
    assert emu.sessions == 2 and not emu.started and emu.tick == 0 and len(tables) == 34    # 11 of them pushing
    assert emu.drops["auth"] == len(forged) + len(tables)
    rogue.close()


def test_a_host_without_the_key_is_not_answered(keyed):
    for key, words in ((None, "a device with a key drops an unauthenticated hello"),
                       (secrets.token_bytes(32), "a device without this key, or with another, drops the hello")):
        host = DeviceClient(keyed.address, key=key)
        with pytest.raises(InputError, match=f"no device answers .*{words}"):
            host.connect(wait=0.3)
        host.close()
    assert keyed.drops["auth"] >= 2 and keyed.sessions == 0
    client = DeviceClient(keyed.address, key=KEY)      # the right key still opens it
    assert open_session(client)
    client.stop()
    drain(client, 0.05)
    client.close()


def test_after_a_watchdog_trip_the_next_table_ramps_the_force_back_in_over_50_ms(emulator):
    """Through the emulator: a host that pauses 150 ms trips the watchdog (or runs out of table); its next plan ramps
    in, each tick's force
    50 N min(1, (t - t_a) / 50 ms) on the device's own clock (t_a: the re-arming packet's arrival)."""
    client = DeviceClient(emulator.address)
    client.connect()
    for _ in range(5):
        client.send_plan(0, push_rows(P.PLAN_ROWS))
        drain(client, 0.01)
    drain(client, 0.15)                                     # silent: ramped out
    tick = max(s.tick for s in drain(client, 0.005) or [P.State(0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)])
    end = time.monotonic() + 0.15
    while time.monotonic() < end:
        client.send_plan(tick, push_rows(P.PLAN_ROWS))
        tick = max([tick] + [s.tick for s in drain(client, 0.01)])
    client.stop()
    drain(client, 0.05)
    client.close()
    events = emulator.safety.events
    assert events[0][1] == "armed" and events[1][1] in ("watchdog", "table empty") and events[2][1] == "armed"
    t_a = events[2][0]
    rows = [r for r in emulator.rows if r[0] > t_a]
    wall = np.array([r[0] for r in rows])
    fx = np.array([r[8] for r in rows])
    ramp_in = np.array([bool(int(r[10]) & P.STATUS_RAMP_IN) for r in rows])
    g = np.minimum(1.0, (wall - t_a) / 0.050)
    live = ~np.array([bool(int(r[10]) & (P.STATUS_WATCHDOG | P.STATUS_TABLE_EMPTY | P.STATUS_STOPPED)) for r in rows])
    np.testing.assert_allclose(fx[live], 50.0 * g[live], rtol=1e-12, atol=1e-12)
    assert np.array_equal(ramp_in[live], g[live] < 1.0) and ramp_in.sum() >= 20     # ~50 ticks (fewer if late)
    assert np.all(np.diff(fx[live][:ramp_in.sum() + 1]) >= 0)                          # monotone
    # the first tick after the re-arming packet comes when the device's thread runs: within 5 ms on an idle machine,
    # 5.7 ms seen on a loaded one; the force there is the ramp's at that time (above), from its first half
    assert fx[0] < 25.0 and wall[ramp_in][-1] - t_a < 0.050 and fx[live][ramp_in.sum()] == 50.0
    print(f"ramp in: {ramp_in.sum()} ticks from {fx[0]:.2f} N to 50 N, last at {1e3 * (wall[ramp_in][-1] - t_a):.1f} ms")
