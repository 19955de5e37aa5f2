"""A device that vanishes, restarts or is killed mid-trial: the host ends the trial as interrupted, keeps its rows,
says so once.

The emulator runs in a thread with a person who does not push; it stops after
1 s and a new emulator takes over the same port (a restarted device: no session,
so the old host's packets are foreign to it).
"""

from __future__ import annotations

import signal
import threading

import numpy as np
import pytest

from assistlab.app.bridge.emulator import Emulator
from assistlab.app.bridge.process import EmulatorProcess
from assistlab.trials.device_trial import SILENCE, run_device_trial
from assistlab.trials.recording.reader import read_recording
from assistlab.trials.recording.writer import Recorder

pytestmark = pytest.mark.slow


class Still:
    def force(self, k, x, y, vx, vy):
        return (0.0, 0.0)


def emulator(port=0):
    return Emulator(lambda i: (Still(), 10**6), (0.0, 0.0), (1.0, 1.0), port=port)


def test_a_restarted_device_interrupts_the_trial(capsys, tmp_path):
    first = emulator()
    port = first.address[1]
    restarted = {}

    def device_side():
        first.run(max_seconds=1.0)
        first.close()
        restarted["emu"] = second = emulator(port)
        second.run(max_seconds=SILENCE + 1.5)
        second.close()

    thread = threading.Thread(target=device_side, daemon=True)
    thread.start()
    path = tmp_path / "trial.rrd"
    result = run_device_trial("none", address=("127.0.0.1", port), max_seconds=10.0,
                              record=Recorder(path, chunk_steps=200))
    thread.join(10)
    assert not result.complete and result.info["ended"] == "silent"
    assert len(result.log["t"]) > 300                        # what arrived in the first second is kept
    assert restarted["emu"].drops["foreign"] > 0             # the new device never acted on the old session
    lines = [ln for ln in capsys.readouterr().out.splitlines() if "interrupted" in ln]
    assert lines == [f"device trial interrupted: the device stopped answering for {SILENCE:g} s "
                     f"(kept {len(result.log['t'])} ticks; recording marked interrupted)"]
    back = read_recording(path)          # closed properly, every tick that arrived, marked interrupted
    assert back.status == "interrupted" and back.footer and not back.complete
    ticks = (result.log["t"] / 1e-3).round().astype(int)
    assert back.rows == ticks[-1] + 1
    np.testing.assert_array_equal(back.trial_log()["pos"][ticks], result.log["pos"])


def test_a_killed_device_interrupts_the_trial_and_the_recording_keeps_its_rows(tmp_path, capsys):
    emu = EmulatorProcess(tmp_path / "device", "--human", "leader", "--time-limit", "30")
    path = tmp_path / "trial.rrd"
    killer = threading.Timer(2.5, lambda: emu.proc.send_signal(signal.SIGKILL))   # mid-trial, no goodbye
    try:
        killer.start()
        result = run_device_trial("none", address=emu.address, max_seconds=20.0, connect_wait=10.0,
                                  record=Recorder(path, chunk_steps=500))
    finally:
        killer.cancel()
        emu.stop()
    assert not result.complete and result.info["ended"] == "silent"
    lines = [ln for ln in capsys.readouterr().out.splitlines() if "interrupted" in ln]
    assert len(lines) == 1 and "recording marked interrupted" in lines[0]
    back = read_recording(path)
    ticks = (result.log["t"] / 1e-3).round().astype(int)
    assert back.status == "interrupted" and back.rows == ticks[-1] + 1 > 500
    np.testing.assert_array_equal(back.trial_log()["vel"][ticks], result.log["vel"])
