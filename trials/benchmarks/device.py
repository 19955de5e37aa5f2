"""The device bridge (issue 17 item 6): loopback round trip, the emulator's 1 kHz jitter, effort through the bridge.

One emulator child process (``assistlab device emulate``, person ``leader``,
seed 0) serves one session per condition; the controller is risk-neutral (b)
on the demo's task model (:func:`assistlab.trials.env.defaults.default_reference`).
For table mode and direct mode, with no proxy and through
:class:`assistlab.app.bridge.faults.FaultProxy` (5 ms and 20 ms one-way delay,
each +U(0, 1 ms) jitter; 20 ms with 5 % loss each way), the human effort
(mean |u_h|, from the emulator's complete log) and the RMS error to the
person's intention are divided by the same trial's in process (``run_trial``).
Target (issue 17): table mode within 5 % of in process at 20 ms and 5 % loss;
direct mode is reported without a target.  Round trip: host packet sent ->
first state acknowledging it (includes the wait for the device's next tick,
up to 1 ms).  Jitter: gaps between the emulator's ticks on the wall clock, and
each tick's lateness against ``t0 + k dt``; watchdog trips per trial are
reported too, since on a loaded machine a stalled host trips the 20 ms watchdog.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import numpy as np

from assistlab.app.bridge.faults import FaultProxy
from assistlab.app.bridge.process import EmulatorProcess
from assistlab.app.track import Track
from assistlab.app.world import DT
from assistlab.trials.benchmarks import Row
from assistlab.trials.device_trial import run_device_trial
from assistlab.trials.loop import run_trial, trial_person

TITLE = "device bridge: loopback RTT, 1 kHz jitter, effort through the bridge vs in process (delay, loss)"
CONTROLLER = "b"
SEED = 0
TARGET_TABLE = 0.05
CONDITIONS = (("no proxy", None), ("5 ms", {"delay": 0.005, "jitter": 0.001}),
              ("20 ms", {"delay": 0.020, "jitter": 0.001}),
              ("20 ms + 5 % loss", {"delay": 0.020, "jitter": 0.001, "loss": 0.05}))


def _intent_rms(pos, intended) -> float:
    n = min(len(pos), len(intended))
    return float(np.sqrt(np.mean(np.sum((pos[:n] - intended[:n]) ** 2, axis=1))))


def _effort(fh) -> float:
    return float(np.linalg.norm(fh[:-1], axis=1).mean())


def run(quick: bool = False) -> list[Row]:
    # here, not at the top: assistlab.trials.env imports gymnasium, an optional extra
    from assistlab.trials.env.defaults import default_reference

    ref = default_reference()
    limit = 4.0 if quick else None
    inproc = run_trial(CONTROLLER, human="leader", reference=ref, seed=SEED, time_limit=limit)
    intended = trial_person("leader", Track(), SEED, DT, None, limit)[0].intended_pos
    base_effort = _effort(inproc.log["force_human"])
    base_intent = _intent_rms(inproc.log["pos"], intended)
    conditions = CONDITIONS[::3] if quick else CONDITIONS
    rows, rtts, gaps, late = [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        emu = EmulatorProcess(Path(tmp), *(["--time-limit", str(limit)] if limit else []))
        try:
            for mode in ("table", "direct"):
                for label, faults in conditions:
                    proxy = FaultProxy(emu.address, seed=SEED, **faults) if faults else None
                    try:
                        result = run_device_trial(CONTROLLER, address=proxy.address if proxy else emu.address,
                                                  reference=ref, mode=mode)
                        line = emu.wait_for("trial ended", 30)
                    finally:
                        if proxy is not None:
                            proxy.close()
                    d = np.load(emu.log_of(line))
                    info = json.loads(str(d["info"]))
                    effort = _effort(d["force_human"]) / base_effort
                    intent = _intent_rms(d["pos"], intended) / base_intent
                    trips = info["counts"]["watchdog_trips"] + info["counts"]["table_empty_trips"]
                    if faults is None:
                        rtts += [result.link["rtt_p50"], result.link["rtt_p99"]]
                        wall = d["wall"]
                        gaps.append(np.diff(wall))
                        lateness = (wall - wall[0]) - d["t"]
                        late.append(lateness - lateness.min())
                    ok = abs(effort - 1.0) <= TARGET_TABLE if (mode == "table" and label.endswith("loss")) else None
                    target = f"within {TARGET_TABLE:.0%} of 1" if ok is not None else ""
                    rows.append(Row(f"{mode} {label}: effort / in process", effort, "", target, ok))
                    rows.append(Row(f"{mode} {label}: intent error / in process", intent, ""))
                    rows.append(Row(f"{mode} {label}: watchdog trips", float(trips), "trips"))
        finally:
            emu.stop()
    g = np.concatenate(gaps) * 1e3
    lt = np.concatenate(late) * 1e3
    rows[:0] = [Row("loopback RTT p50 (table mode, median of trials)", float(np.median(rtts[0::2])) * 1e3, "ms"),
                Row("loopback RTT p99 (table mode, median of trials)", float(np.median(rtts[1::2])) * 1e3, "ms"),
                Row("emulator tick gap p50", float(np.percentile(g, 50)), "ms"),
                Row("emulator tick gap p99", float(np.percentile(g, 99)), "ms"),
                Row("emulator tick gap max", float(g.max()), "ms"),
                Row("emulator tick lateness p99", float(np.percentile(lt, 99)), "ms")]
    return rows
