"""The recorder process (assistlab.trials.recording.service): recordings written beside the trial.

Real trials, a real recorder process, files read back with ``rerun.chunk``.
"""

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import rerun as rr

from assistlab.trials.humans import ScriptedHuman
from assistlab.trials.loop import run_trial
from assistlab.trials.recording import service as recorder_service
from assistlab.trials.recording.reader import read_recording
from assistlab.trials.recording.recorder import Recorder
from assistlab.trials.recording.service import SEGMENT_ROWS, RecordingError
from tests.test_recording import FailingHuman

LOG_KEYS = ("t", "pos", "vel", "force_human", "force_robot")
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def strict():
    rr.set_strict_mode(True)
    yield


def assert_same_log(path, log):
    back = read_recording(path).trial_log()
    for key in LOG_KEYS:
        assert np.array_equal(back[key], log[key]), key


def test_the_trial_process_runs_no_rerun_stream(tmp_path):
    """The trial's process only copies rows: rerun's threads live in the recorder process."""
    run_trial("none", seed=1, time_limit=0.2, record=Recorder(tmp_path / "a.rrd"))
    recorder = recorder_service.get()
    assert recorder.proc.poll() is None and recorder.proc.pid != os.getpid()
    assert recorder.ping()[1] > 1
    assert read_recording(tmp_path / "a.rrd").complete


def test_a_trial_longer_than_one_shared_segment_reads_back_bit_exact(tmp_path):
    """Rows past SEGMENT_ROWS go to a second shared file; the recording holds every row."""
    path = tmp_path / "long.rrd"
    result = run_trial("none", seed=4, human_params={"duration": 40.0}, record=Recorder(path))
    n = result.log["t"].shape[0]
    assert n > SEGMENT_ROWS + 1000
    rec = read_recording(path)
    assert rec.complete and rec.rows == n
    assert_same_log(path, result.log)
    # and the next, short trial reuses the files and is right too
    again = run_trial("none", seed=5, record=Recorder(tmp_path / "short.rrd"))
    assert_same_log(tmp_path / "short.rrd", again.log)


class _Meeting(FailingHuman):
    """The leader, who waits at step ``stop`` until the other trial's human has got there too."""

    def __init__(self, stop, barrier, seed):
        super().__init__(stop, None, seed=seed)
        self.barrier, self.leases = barrier, None

    def force(self, k, x, y, vx, vy):
        if k == self.stop:
            self.barrier.wait(30)
            self.leases = {t: tuple(lease.files()) for t, lease in recorder_service.get()._leases.items()}
            self.barrier.wait(30)
        return ScriptedHuman.force(self, k, x, y, vx, vy)


def test_recordings_in_two_threads_at_once_each_hold_their_own_trial(tmp_path):
    """A Dask worker runs tasks in threads: two recordings open at once must not share rows."""
    run_trial("none", seed=1, time_limit=0.5, record=Recorder(tmp_path / "warm.rrd"))   # a lease in the pool
    barrier = threading.Barrier(2)
    humans = {seed: _Meeting(2500, barrier, seed) for seed in (11, 12)}
    results = {}

    def trial(seed):
        results[seed] = run_trial("none", human=humans[seed], seed=seed,
                                  record=Recorder(tmp_path / f"{seed}.rrd", batch_steps=1000))

    threads = [threading.Thread(target=trial, args=(seed,)) for seed in humans]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    leases = humans[11].leases
    assert len(leases) == 2 and len(set(leases.values())) == 2     # both open, each with its own files
    assert not set.intersection(*(set(files) for files in leases.values()))
    assert not np.array_equal(results[11].log["pos"][:2000], results[12].log["pos"][:2000])
    for seed, result in results.items():
        assert read_recording(tmp_path / f"{seed}.rrd").complete
        assert_same_log(tmp_path / f"{seed}.rrd", result.log)


class _KillRecorder(FailingHuman):
    """The leader, who kills the recorder process when asked for the force of step ``stop``."""

    def force(self, k, x, y, vx, vy):
        if k == self.stop:
            recorder = recorder_service.get()
            os.kill(recorder.proc.pid, signal.SIGKILL)
            recorder.proc.wait(10)
        return ScriptedHuman.force(self, k, x, y, vx, vy)


def test_a_dead_recorder_fails_the_trial_in_one_line_and_the_next_one_starts_afresh(tmp_path):
    with pytest.raises(RecordingError) as err:
        run_trial("none", human=_KillRecorder(3000, None), seed=0, record=Recorder(tmp_path / "dead.rrd",
                                                                              batch_steps=1000))
    message = str(err.value)
    assert "\n" not in message and "recorder process" in message and "dead.rrd" in message
    assert "-9" in message or "not answering" in message
    result = run_trial("none", seed=1, record=Recorder(tmp_path / "next.rrd"))
    assert read_recording(tmp_path / "next.rrd").complete
    assert_same_log(tmp_path / "next.rrd", result.log)


def test_a_recording_error_reaches_the_trial(tmp_path):
    """An error inside the recorder process (here: the file's folder disappears before it is
    opened there) comes back as RecordingError, not as a warning on the recorder's stderr."""
    folder = tmp_path / "gone"
    folder.mkdir()
    rec = Recorder(folder / "trial.rrd")
    recorder_service.get().ping()   # started, so that the open happens now
    folder.rmdir()
    with pytest.raises(RecordingError, match="trial.rrd"):
        run_trial("none", seed=1, time_limit=2.0, record=rec)
    # the recorder itself lives on
    run_trial("none", seed=1, time_limit=0.2, record=Recorder(tmp_path / "ok.rrd"))
    assert read_recording(tmp_path / "ok.rrd").complete


def test_no_shared_file_keeps_a_name_once_the_recorder_has_mapped_it(tmp_path):
    """The recorder unlinks each shared file as soon as it has mapped it: nothing can stay
    behind in /dev/shm, however the processes end; the files are still reused, by their mappings."""
    result = run_trial("none", seed=1, human_params={"duration": 40.0}, record=Recorder(tmp_path / "a.rrd"))
    recorder = recorder_service.get()
    files = [path for lease in recorder._free for path in lease.files()]
    assert files and all("assistlab-rec-" in f for f in files)
    assert not any(os.path.exists(f) for f in files)
    assert_same_log(tmp_path / "a.rrd", result.log)
    again = run_trial("none", seed=2, record=Recorder(tmp_path / "b.rrd"))
    assert_same_log(tmp_path / "b.rrd", again.log)


def _script(root, body: str) -> str:
    return f"import sys; sys.path.insert(0, {str(root)!r})\n" + body


def test_a_module_in_the_current_folder_does_not_shadow_the_recorders(tmp_path):
    """The recorder process is started with -P: a random.py where the user works must not
    replace the standard library's in it (it did: every recording failed)."""
    (tmp_path / "random.py").write_text("raise ImportError('the random.py of the current folder')\n")
    script = _script(ROOT, "from assistlab.trials.loop import run_trial\nfrom assistlab.trials.recording.recorder import Recorder\n"
                     "run_trial('none', seed=1, time_limit=0.5, record=Recorder('t.rrd'))\n")
    out = subprocess.run([sys.executable, "-P", "-c", script], cwd=tmp_path, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert read_recording(tmp_path / "t.rrd").complete


def test_a_stuck_recorder_is_replaced(tmp_path, monkeypatch):
    """A recorder that stops answering fails the trial after CLOSE_TIMEOUT, once; it is killed and
    the next trial gets a new one."""
    run_trial("none", seed=1, time_limit=0.2, record=Recorder(tmp_path / "warm.rrd"))
    stuck = recorder_service.get()
    monkeypatch.setattr(recorder_service, "CLOSE_TIMEOUT", 2.0)
    os.kill(stuck.proc.pid, signal.SIGSTOP)
    try:
        with pytest.raises(RecordingError, match="did not answer within 2 s"):
            run_trial("none", seed=1, time_limit=0.5, record=Recorder(tmp_path / "stuck.rrd"))
    finally:
        if stuck.proc.poll() is None:
            os.kill(stuck.proc.pid, signal.SIGCONT)
    assert stuck.broken and stuck.proc.wait(10) is not None
    result = run_trial("none", seed=2, time_limit=0.5, record=Recorder(tmp_path / "fresh.rrd"))
    assert recorder_service.get() is not stuck
    assert_same_log(tmp_path / "fresh.rrd", result.log)


@pytest.mark.skipif(not os.path.isdir("/proc/self/fdinfo"), reason="reads fd flags through /proc")
def test_the_recorders_socket_is_not_inherited_by_what_it_starts(tmp_path):
    """A viewer that the recorder starts (--live) must not hold its socket: the trial process
    would then not notice the recorder's death."""
    run_trial("none", seed=1, time_limit=0.2, record=Recorder(tmp_path / "a.rrd"))
    proc = recorder_service.get().proc
    fd = int(proc.args[4])
    flags = next(int(line.split()[1], 8) for line in open(f"/proc/{proc.pid}/fdinfo/{fd}")
                 if line.startswith("flags:"))
    assert flags & os.O_CLOEXEC


def test_no_room_for_shared_memory_is_one_line(tmp_path):
    """Where the shared files cannot get their blocks (full /dev/shm; here a file-size limit),
    the trial says so in one line: no SIGBUS at the first write."""
    script = _script(ROOT, "import resource, signal\n"
                     "signal.signal(signal.SIGXFSZ, signal.SIG_IGN)\n"
                     "resource.setrlimit(resource.RLIMIT_FSIZE, (100_000, 100_000))\n"
                     "from assistlab.trials.cli.main import main\n"
                     f"sys.exit(main(['trial', '--controller', 'none', '--time-limit', '0.5', "
                     f"'--out', {str(tmp_path / 'out')!r}]))\n")
    out = subprocess.run([sys.executable, "-P", "-c", script], capture_output=True, text=True, timeout=120)
    assert out.returncode == 1, out.stderr[-2000:]
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "recording failed: no room for" in lines[0] and "shared memory" in lines[0]


def test_threads_that_start_together_share_one_recorder():
    script = _script(ROOT, "import threading\nfrom assistlab.trials.recording import service as recorder_service\n"
                     "pids = []\n"
                     "def go(): pids.append(recorder_service.get().proc.pid)\n"
                     "ts = [threading.Thread(target=go) for _ in range(4)]\n"
                     "[t.start() for t in ts]; [t.join() for t in ts]\n"
                     "print(len(set(pids)))\n")
    out = subprocess.run([sys.executable, "-P", "-c", script], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["1"]


def test_a_stuck_recorder_does_not_block_the_trial_for_good(monkeypatch):
    """Once the socket's buffer is full, window frames are dropped and any other message
    fails after SEND_TIMEOUT (a stuck recorder used to block the trial's sends forever)."""
    monkeypatch.setattr(recorder_service, "SEND_TIMEOUT", 1.0)
    recorder_service.get()._break(kill=True)
    recorder = recorder_service.get()   # a new one, with the 1 s send timeout
    recorder.ping()
    os.kill(recorder.proc.pid, signal.SIGSTOP)
    try:
        frame = ("jpeg", 999, "/window/frame", 0, b"\0" * 40_000)   # no such recording: ignored
        sent = [recorder.send(frame, unless_full=True) for _ in range(40)]
        assert sent[0] and not sent[-1]
        t0 = time.monotonic()
        with pytest.raises(RecordingError, match="took no message for 1 s"):
            for _ in range(40):
                recorder.send(frame)
        assert time.monotonic() - t0 < 5
    finally:
        if recorder.proc.poll() is None:
            os.kill(recorder.proc.pid, signal.SIGCONT)
    assert recorder.broken and recorder.proc.wait(10) is not None
    assert recorder_service.get() is not recorder
