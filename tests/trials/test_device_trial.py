"""Trials through the device bridge on loopback, against the same trial in process (wall clock: slow).

One emulator child process (``assistlab device emulate``, person ``leader``,
seed 0, 5 s trials) serves every test of the module, one session each.  The
expected numbers come from :func:`assistlab.trials.loop.run_trial` with the same
controller, person and seed.  The machine is shared: the emulator's 1 kHz loop
and this process stall at times; the tests say how often (the emulator's log
counts every watchdog trip) instead of assuming they do not.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from bridge_helpers import leader_reference

from assistlab.app.bridge import protocol as P
from assistlab.app.bridge.faults import FaultProxy
from assistlab.app.bridge.process import EmulatorProcess
from assistlab.app.bridge.safety import RAMP_TIME, WATCHDOG_TIMEOUT
from assistlab.models.plant import DT
from assistlab.trials.device_trial import run_device_trial
from assistlab.trials.loop import run_trial

pytestmark = pytest.mark.slow

LIMIT = 5.0   # s of trial


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    ref = leader_reference(10.0)     # ahead of the leader's 12 s: the robot pulls
    path = tmp_path_factory.mktemp("ref") / "reference.npz"
    ref.save(path)
    return ref, path


@pytest.fixture(scope="module")
def emulator(tmp_path_factory):
    emu = EmulatorProcess(tmp_path_factory.mktemp("emulator"), "--time-limit", str(LIMIT))
    yield emu
    emu.stop()


@pytest.fixture(scope="module")
def in_process(reference):
    return run_trial("lqr", human="leader", reference=reference[0], seed=0, time_limit=LIMIT)


def device_log(emu, line):
    d = np.load(emu.log_of(line))
    return {k: d[k] for k in d.files if k != "info"}, json.loads(str(d["info"]))


def effort(log):
    return float(np.linalg.norm(log["force_human"][:-1], axis=1).mean())


def test_table_mode_matches_the_in_process_trial(emulator, reference, in_process):
    result = run_device_trial("lqr", address=emulator.address, reference=reference[0])
    log, info = device_log(emulator, emulator.wait_for("trial ended", 15))
    expected = in_process.metrics["human_effort_mean"]
    trips = info["counts"]["watchdog_trips"] + info["counts"]["table_empty_trips"]
    print(f"effort in process {expected:.5f} N, device {effort(log):.5f} N, host {result.metrics['human_effort_mean']:.5f} N;"
          f" watchdog trips {trips}, rtt p50 {result.link['rtt_p50'] * 1e3:.2f} ms p99 {result.link['rtt_p99'] * 1e3:.2f} ms,"
          f" table margin min {result.link['table_margin_min']} ticks")
    assert len(log["t"]) == len(in_process.log["t"])        # the time limit, tick for tick
    assert effort(log) == pytest.approx(expected, rel=0.03)
    assert result.metrics["human_effort_mean"] == pytest.approx(expected, rel=0.03)
    assert np.max(np.abs(log["force_robot"])) > 5.0          # the robot did push
    if trips == 0:   # nothing stalled: the device computed what the in-process loop computes, to the bit
        np.testing.assert_array_equal(log["pos"], in_process.log["pos"])
        np.testing.assert_array_equal(log["force_robot"], in_process.log["force_robot"])
    else:            # each stall ramped the force down and back: the trajectory stays close
        assert np.max(np.abs(log["pos"] - in_process.log["pos"])) < 1e-3


def test_faults_on_the_link_are_survived_and_counted(emulator, reference, in_process):
    proxy = FaultProxy(emulator.address, loss=0.05, delay=0.005, jitter=0.002, duplicate=0.02, seed=1)
    try:
        result = run_device_trial("lqr", address=proxy.address, reference=reference[0])
        log, info = device_log(emulator, emulator.wait_for("trial ended", 15))
    finally:
        proxy.close()
    expected = in_process.metrics["human_effort_mean"]
    print(f"proxy {proxy.counts}; device drops {info['drops']}, trips {info['counts']}, "
          f"table segments dropped: {info['table_holes']} gaps, {info['table_past']} past; host link "
          f"{ {k: result.link[k] for k in ('lost', 'late', 'duplicates', 'rtt_p50', 'table_margin_min')} }; "
          f"effort {effort(log):.5f} vs {expected:.5f} N")
    assert proxy.counts["lost"] > 0 and proxy.counts["duplicated"] > 0
    assert info["drops"]["stale"] > 0                       # duplicates and reordered tables: dropped, counted
    assert result.link["lost"] > 0 and result.link["late"] > 0 and result.link["duplicates"] > 0
    assert len(log["t"]) == len(in_process.log["t"])
    assert effort(log) == pytest.approx(expected, rel=0.03)


def test_sigkill_of_the_host_brings_the_force_to_zero_within_timeout_plus_ramp(emulator, reference, tmp_path):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    host = subprocess.Popen([sys.executable, "-m", "assistlab.trials.cli", "device", "trial", "--device",
                             f"udp://{emulator.address[0]}:{emulator.address[1]}", "--controller", "lqr",
                             "--reference", str(reference[1]), "--out", str(tmp_path / "out")],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    try:
        emulator.wait_for("session .*: opened", 30)
        time.sleep(1.5)
        killed_at = time.monotonic()       # CLOCK_MONOTONIC: the emulator's log uses the same clock
        host.send_signal(signal.SIGKILL)
        host.wait(10)
    finally:
        if host.poll() is None:
            host.kill()
    log, info = device_log(emulator, emulator.wait_for("trial ended", 15))
    assert "host lost" in info["ended"]
    wall, fr = log["wall"], np.linalg.norm(log["force_robot"], axis=1)
    assert np.any(fr[wall < killed_at] > 1.0)                 # it was pushing
    # the device can only time its last packet's arrival: a packet sent before the kill but read
    # after it (the emulator stalled) counts, so the deadline is the later of the two
    deadline = max(info["last_rx"], killed_at) + WATCHDOG_TIMEOUT + RAMP_TIME
    after = wall >= deadline
    assert after.sum() > 500                                  # the log went on for a while after
    assert np.all(fr[after] == 0.0)
    ramp = (wall > info["last_rx"] + WATCHDOG_TIMEOUT) & ~after
    assert np.all(np.diff(fr[ramp]) <= 1e-12)                 # down, never up
    gaps = np.diff(wall)
    last_push = wall[np.flatnonzero(fr > 0.0)[-1]]            # the last tick with a nonzero force
    print(f"last packet read {1e3 * (killed_at - info['last_rx']):.1f} ms before the kill; last nonzero force "
          f"{1e3 * (last_push - info['last_rx']):.1f} ms after it (timeout + ramp = "
          f"{1e3 * (WATCHDOG_TIMEOUT + RAMP_TIME):g} ms); emulator tick gaps p50 "
          f"{1e3 * np.median(gaps):.2f} ms p99 {1e3 * np.percentile(gaps, 99):.2f} ms max {1e3 * gaps.max():.1f} ms")


def test_adaptive_risk_in_table_mode_reads_the_force_each_state_carries(emulator, reference):
    """adaptive-risk's theta follows the human force the device's sensor read (each State carries it); the
    table carries its rows (AdaptiveRisk.segment), so the device applies what the host's law applies."""
    result = run_device_trial("adaptive-risk", address=emulator.address, reference=reference[0])
    log, info = device_log(emulator, emulator.wait_for("trial ended", 15))
    alone = run_trial("adaptive-risk", human="leader", reference=reference[0], seed=0, time_limit=LIMIT)
    trips = info["counts"]["watchdog_trips"] + info["counts"]["table_empty_trips"]
    got = np.rint(result.log["t"] / DT).astype(int)
    theta, expected = result.log["theta"], alone.log["theta"][got]
    assert np.ptp(expected) > 0.05 and result.info["controller"] == "adaptive-risk"       # theta moved
    assert effort(log) == pytest.approx(alone.metrics["human_effort_mean"], rel=0.03)
    # where the device's force was the plan's (no watchdog, ramp or limit): -K (xi - mean) with the law's
    # gains, to within the slew the device holds between two tables (measured: 2.6 mN of 0.40 N RMS)
    xi = np.column_stack([result.log["pos"], result.log["vel"]])
    u = -np.einsum("nij,nj->ni", result.log["gains"], xi - result.log["ref_mean"])
    acting = (result.log["status"] & (P.STATUS_WATCHDOG | P.STATUS_TABLE_EMPTY | P.STATUS_FORCE_LIMIT
                                      | P.STATUS_RAMP_IN | P.STATUS_RAMPING)) == 0
    assert acting.mean() > 0.9
    assert np.max(np.abs(result.log["force_robot"] - u)[acting]) < 0.02 * np.sqrt(np.mean(u**2)) + 1e-3
    print(f"theta against in process: max {np.max(np.abs(theta - expected)) / np.ptp(expected):.2e} of its range; "
          f"watchdog trips {trips}; the device's force against the law's: max "
          f"{np.max(np.abs(result.log['force_robot'] - u)[acting]) * 1e3:.2f} mN of {np.sqrt(np.mean(u**2)):.2f} N RMS")
    if trips == 0:      # nothing stalled: the host's law saw the states the in-process loop saw, to rounding
        np.testing.assert_allclose(theta, expected, rtol=0, atol=1e-3 * np.ptp(expected))


def test_the_power_assist_in_direct_mode_answers_each_state_with_its_measured_force(emulator):
    """u_r = 0.5 u_h in direct mode: the device applies, at each tick, the answer to a state it sent before."""
    result = run_device_trial("amplify", address=emulator.address, mode="direct")
    log, _ = device_log(emulator, emulator.wait_for("trial ended", 15))
    assert result.complete and np.max(np.abs(log["force_robot"])) > 0.5
    fh, fr, status = log["force_human"], log["force_robot"], log["status"]
    acting = np.flatnonzero((status & (P.STATUS_WATCHDOG | P.STATUS_TABLE_EMPTY | P.STATUS_FORCE_LIMIT
                                       | P.STATUS_RAMP_IN | P.STATUS_RAMPING)) == 0)
    acting = acting[acting >= 50]
    assert len(acting) > 0.9 * len(fr)
    # each applied force is exactly half a human force the device measured 1-40 ticks before (0.5 x is exact)
    lags = [np.flatnonzero(np.all(fr[k] == 0.5 * fh[k - 40:k], axis=1)) for k in acting]
    assert all(len(j) > 0 for j in lags)


def test_the_intent_observer_in_table_mode_starts_from_the_force_sensed_at_tick_0(emulator, reference):
    """A phase law reading the intent observer goes in table mode (PhaseForce.segment carries it). The device's
    waiting states before its trial starts (tick 0, no force sensed: STATUS_WAITING) are answered but not kept, so
    the observer's first update reads the force the sensor read at tick 0, as in process."""
    params = {"phase": "path", "intent": "observer"}
    result = run_device_trial("c", address=emulator.address, reference=reference[0], controller_params=params)
    device_log(emulator, emulator.wait_for("trial ended", 15))
    alone = run_trial("c", human="leader", reference=reference[0], seed=0, time_limit=LIMIT, controller_params=params)
    assert result.complete and result.log["t"][0] == 0.0
    np.testing.assert_array_equal(result.log["intent_est"][0], alone.log["intent_est"][0])
    assert np.abs(alone.log["intent_est"][0]).max() > 0          # it read a force (a zero force leaves it at 0)
