"""A recording survives the trial's faults: an exception, Ctrl-C, SIGKILL, a file cut short."""

import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
from recording_helpers import FailingHuman

from assistlab.trials.cli.main import main
from assistlab.trials.loop import run_trial
from assistlab.trials.recording.layout import CHUNK_STEPS
from assistlab.trials.recording.reader import read_recording
from assistlab.trials.recording.writer import Recorder

TESTS = Path(__file__).resolve().parents[2]
ROOT = TESTS.parent
LOG_KEYS = ("t", "pos", "vel", "force_human", "force_robot")


@pytest.fixture(autouse=True)
def strict():
    rr.set_strict_mode(True)
    yield


@pytest.mark.parametrize("error", [RuntimeError("sensor failure"), KeyboardInterrupt()],
                         ids=["exception", "ctrl-c"])
def test_interrupted_trial_keeps_rows_and_says_incomplete(tmp_path, error, capsys):
    stop = CHUNK_STEPS + 517          # inside a chunk: the rows after the last chunk count too
    path = tmp_path / "trial.rrd"
    with pytest.raises(type(error)):
        run_trial("none", human=FailingHuman(stop, error), seed=0, record=Recorder(path))
    full = run_trial("none", human=FailingHuman(-1, error), seed=0).log
    assert full["t"].shape[0] > stop
    rec = read_recording(path)
    assert rec.status == "interrupted" and not rec.complete and rec.footer
    assert rec.rows == stop
    log = rec.trial_log()
    for key in LOG_KEYS:
        assert np.array_equal(log[key], full[key][:stop]), key
    assert main(["review", "--summary", str(path)]) == 0
    out = capsys.readouterr().out
    assert "INCOMPLETE" in out and "interrupted" in out and f"rows        {stop} " in out


KILLED = textwrap.dedent("""
    import os, signal, sys, time
    sys.path.insert(0, {tests!r})
    from recording_helpers import FailingHuman
    from assistlab.trials.loop import run_trial
    from assistlab.trials.recording.writer import Recorder

    class Killed(FailingHuman):
        def force(self, k, x, y, vx, vy):
            if k == self.stop:
                time.sleep(0.5)   # a crash comes later than the last chunk's write, as a rule
                os.kill(os.getpid(), signal.SIGKILL)
            return super().force(k, x, y, vx, vy)

    run_trial("none", human=Killed({stop}, None), seed=0, record=Recorder({path!r}, chunk_steps={chunk}))
""")


@pytest.mark.slow
@pytest.mark.parametrize("chunk", [CHUNK_STEPS, 250], ids=["headless-chunks", "real-time-chunks"])
def test_killed_process_leaves_a_readable_incomplete_recording(tmp_path, chunk):
    """SIGKILL in the middle of a trial: the file has no footer and still says running, and holds
    exactly the rows of the chunks written before the kill, bit for bit."""
    stop = CHUNK_STEPS + 1317     # after the first headless chunk, inside the next one of either size
    path = tmp_path / "trial.rrd"
    script = KILLED.format(tests=str(TESTS), stop=stop, path=str(path), chunk=chunk)
    proc = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, timeout=120)
    assert proc.returncode == -signal.SIGKILL, proc.stderr.decode()[-2000:]
    rec = read_recording(path)
    assert not rec.footer and rec.status == "running" and not rec.complete
    assert rec.rows == stop // chunk * chunk    # every chunk before the kill, nothing after
    full = run_trial("none", human=FailingHuman(-1, None), seed=0).log
    log = rec.trial_log()
    for key in LOG_KEYS:
        assert np.array_equal(log[key], full[key][:rec.rows]), key


def test_truncated_file_reads_up_to_the_last_whole_message(tmp_path):
    path = tmp_path / "trial.rrd"
    result = run_trial("none", seed=2, record=Recorder(path))
    data = path.read_bytes()
    cut = tmp_path / "cut.rrd"
    cut.write_bytes(data[: len(data) // 2])
    rec = read_recording(cut)
    assert rec.ignored_bytes > 0 and not rec.complete
    assert 0 < rec.rows < result.log["t"].shape[0]
    assert np.array_equal(rec.trial_log()["pos"], result.log["pos"][:rec.rows])
    assert cut.stat().st_size == len(data) // 2        # the file itself is left alone
