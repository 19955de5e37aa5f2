"""A device that vanishes or restarts mid-trial: the host ends the trial as interrupted, keeps its rows, says so once.

The emulator runs in a thread with a person who does not push; it stops after
1 s and a new emulator takes over the same port (a restarted device: no session,
so the old host's packets are foreign to it).
"""

from __future__ import annotations

import threading

import pytest

from assistlab.app.bridge.emulator import Emulator
from assistlab.trials.device_trial import SILENCE, run_device_trial

pytestmark = pytest.mark.slow


class Still:
    def force(self, k, x, y, vx, vy):
        return (0.0, 0.0)


def emulator(port=0):
    return Emulator(lambda i: (Still(), 10**6), (0.0, 0.0), (1.0, 1.0), port=port)


def test_a_restarted_device_interrupts_the_trial(capsys):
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
    result = run_device_trial("none", address=("127.0.0.1", port), max_seconds=10.0)
    thread.join(10)
    assert not result.complete and result.info["ended"] == "silent"
    assert len(result.log["t"]) > 300                        # what arrived in the first second is kept
    assert restarted["emu"].drops["foreign"] > 0             # the new device never acted on the old session
    lines = [ln for ln in capsys.readouterr().out.splitlines() if "interrupted" in ln]
    assert lines == [f"device trial interrupted: the device stopped answering for {SILENCE:g} s "
                     f"(kept {len(result.log['t'])} ticks)"]
