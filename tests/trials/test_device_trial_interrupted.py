"""A device that vanishes, restarts or is killed mid-trial: the host ends the trial as interrupted, keeps its rows,
says so once.

The emulator runs in a thread with a person who does not push; it stops once it
has served ``SERVED`` ticks of the trial and a new emulator takes over the same
port (a restarted device: no session, so the old host's packets are foreign to
it).  Both devices end on what happened, never on a wall time: on a loaded
machine the host may take a second or more to plan and open its recording
before the handshake, and a device stopped after a fixed second would have
served only a few ticks (or none) by then.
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

SERVED = 600      # ticks the first device runs before it vanishes
KILL_AT = 1000    # the tick whose state, once the host has it, gets the device process killed


class Still:
    def force(self, k, x, y, vx, vy):
        return (0.0, 0.0)


def emulator(port=0, on_frame=None):
    return Emulator(lambda i: (Still(), 10**6), (0.0, 0.0), (1.0, 1.0), port=port, on_frame=on_frame)


def test_a_restarted_device_interrupts_the_trial(capsys, tmp_path):
    # on_frame runs at least every 0.1 s of the 1 kHz loop: the device stops within ~100 ticks after SERVED
    first = emulator(on_frame=lambda emu: getattr(emu, "tick", 0) < SERVED)
    port = first.address[1]
    restarted = {}

    def device_side():
        first.run(max_seconds=30.0)      # the bound only matters if the host never comes
        first.close()
        restarted["emu"] = second = emulator(port)
        second.run(max_seconds=SILENCE + 1.5)
        second.close()

    thread = threading.Thread(target=device_side, daemon=True)
    thread.start()
    path = tmp_path / "trial.rrd"
    result = run_device_trial("none", address=("127.0.0.1", port), max_seconds=30.0,
                              record=Recorder(path, chunk_steps=200))
    thread.join(10)
    assert not thread.is_alive()
    assert not result.complete and result.info["ended"] == "silent"
    ticks = (result.log["t"] / 1e-3).round().astype(int)
    served = len(first.rows)
    assert served >= SERVED and ticks[-1] < served             # the host logged only ticks the device ran
    assert len(ticks) > SERVED // 2, (len(ticks), served)       # what arrived before it vanished is kept
    second = restarted["emu"]
    assert second.drops["foreign"] > 0 and second.sessions == 0  # the new device never acted on the old session
    lines = [ln for ln in capsys.readouterr().out.splitlines() if "interrupted" in ln]
    assert lines == [f"device trial interrupted: the device stopped answering for {SILENCE:g} s "
                     f"(kept {len(result.log['t'])} ticks; recording marked interrupted)"]
    back = read_recording(path)          # closed properly, every tick that arrived, marked interrupted
    assert back.status == "interrupted" and back.footer and not back.complete
    assert back.rows == ticks[-1] + 1
    np.testing.assert_array_equal(back.trial_log()["pos"][ticks], result.log["pos"])


def test_a_killed_device_interrupts_the_trial_and_the_recording_keeps_its_rows(tmp_path, capsys):
    emu = EmulatorProcess(tmp_path / "device", "--human", "leader", "--time-limit", "30")
    path = tmp_path / "trial.rrd"
    killed = []

    def kill_mid_trial(state):
        # mid-trial, no goodbye; on the host's own progress, not a wall time (the host may take
        # seconds to plan and open its recording on a loaded machine)
        if state.tick >= KILL_AT and not killed:
            emu.proc.send_signal(signal.SIGKILL)
            killed.append(state.tick)

    try:
        result = run_device_trial("none", address=emu.address, max_seconds=60.0, connect_wait=10.0,
                                  record=Recorder(path, chunk_steps=500), on_state=kill_mid_trial)
    finally:
        emu.stop()
    assert killed and emu.proc.returncode == -signal.SIGKILL
    assert not result.complete and result.info["ended"] == "silent"
    lines = [ln for ln in capsys.readouterr().out.splitlines() if "interrupted" in ln]
    assert len(lines) == 1 and "recording marked interrupted" in lines[0]
    back = read_recording(path)
    ticks = (result.log["t"] / 1e-3).round().astype(int)
    assert back.status == "interrupted" and back.rows == ticks[-1] + 1 and ticks[-1] >= KILL_AT
    np.testing.assert_array_equal(back.trial_log()["vel"][ticks], result.log["vel"])
