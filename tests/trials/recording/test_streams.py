"""Rerun streams opened per trial without leaks (assistlab.trials.recording.streams, rerun-sdk 0.41).

rerun's own path (``save(path, default_blueprint=...)``) leaves 2 threads and about 1 MB per
recording behind (measured: 60 recordings, 5 -> 245 threads, 125 after rerun's cleanup); the
kept blueprint stream must write the same blueprint store without that.
"""

import contextlib
import ctypes
import gc
import multiprocessing
import os
import re
import sys
from pathlib import Path

import pytest
import rerun as rr

from assistlab.trials.loop import run_trial
from assistlab.trials.recording.layout import default_blueprint
from assistlab.trials.recording.reader import read_recording
from assistlab.trials.recording.writer import Recorder


@pytest.fixture(autouse=True)
def strict():
    rr.set_strict_mode(True)
    yield


def _blank_ids(value):
    """Nested lists with every 16-byte id (a list of 16 ints) replaced by "ID"."""
    if isinstance(value, list):
        if len(value) == 16 and all(isinstance(v, int) for v in value):
            return "ID"
        return [_blank_ids(v) for v in value]
    if isinstance(value, dict):
        return {k: _blank_ids(v) for k, v in value.items()}
    return value


def _blueprint_store(path):
    """The blueprint store of a .rrd as sorted (entity, column, values) with view ids blanked."""
    reader = rr.chunk.RrdReader(path)
    (store,) = reader.blueprints()
    uuid_re = re.compile(r"[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}")
    rows = []
    for chunk in reader.stream(store=store):
        if chunk.entity_path.startswith("/__properties"):
            continue   # the store's start time
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if name.startswith("rerun.controls") or name in ("blueprint", "log_time"):
                continue   # row ids and timelines
            values = uuid_re.sub("ID", str(_blank_ids(batch.column(name).to_pylist())))
            rows.append((uuid_re.sub("ID", chunk.entity_path), name, values, chunk.is_static))
    return sorted(rows)


def test_stored_blueprint_writes_the_same_blueprint_store(tmp_path):
    """The Recorder sends the blueprint as stored chunks through one kept blueprint stream;
    every file must hold what rerun's own path (``save(path, default_blueprint=Blueprint)``) writes."""
    for window in (False, True):
        ours = tmp_path / f"ours-{window}.rrd"
        for _ in range(2):   # the kept stream must give every recording its own copy
            rec = Recorder(ours)
            rec.window_view = window
            run_trial("none", seed=1, time_limit=0.05, record=rec)
        theirs = tmp_path / f"theirs-{window}.rrd"
        stream = rr.RecordingStream("assistlab", recording_id=f"theirs-{window}")
        stream.save(theirs, default_blueprint=default_blueprint(window=window))
        stream.disconnect()
        expected = _blueprint_store(theirs)
        assert len(expected) > 20 and any("/signals/gain/pos" in r[2] for r in expected)
        assert _blueprint_store(ours) == expected


def _threads() -> int:
    return len(os.listdir("/proc/self/task"))


def _rss_mb() -> float:
    """Resident memory, MB, after handing freed heap back to the system (glibc keeps it otherwise:
    even unrecorded trials grow the RSS by ~3 MB each until then)."""
    gc.collect()
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="counts threads through /proc")
def test_many_recorded_trials_leave_no_threads_or_memory_behind(tmp_path):
    """50 recorded trials of one study: the thread count stays where it was after the first two, and
    the resident memory grows by less than 0.75 MB a trial (measured: 0.3-0.4 MB a recording that
    Rerun keeps, with or without a blueprint; rerun's own path: +2 threads and ~1.5 MB a recording)."""
    run_trial("none", seed=1, time_limit=0.3, record=Recorder(tmp_path / "warm.rrd", app_id="assistlab-leak"))
    run_trial("none", seed=1, time_limit=0.3, record=Recorder(tmp_path / "warm2.rrd", app_id="assistlab-leak"))
    threads, rss = _threads(), _rss_mb()
    for i in range(50):
        run_trial("none", seed=i, time_limit=0.3, record=Recorder(tmp_path / f"{i}.rrd", app_id="assistlab-leak"))
    assert _threads() <= threads
    assert _rss_mb() - rss < 0.75 * 50
    assert read_recording(tmp_path / "49.rrd").complete


def _record_in_fork(folder, conn):
    path = folder / "child.rrd"
    run_trial("none", seed=2, time_limit=0.2, record=Recorder(path))
    conn.send(read_recording(path).complete)
    conn.close()


@pytest.mark.skipif(sys.platform != "linux", reason="fork start method")
def test_a_forked_child_records_with_streams_of_its_own(tmp_path):
    """A child forked after the parent made its blueprint streams records through its own (the
    parent's cannot be flushed there), and the parent keeps recording after the child has gone."""
    run_trial("none", seed=1, time_limit=0.2, record=Recorder(tmp_path / "parent.rrd"))
    # a bare forked Process, not a Pool: Pool.terminate() can deadlock on its queue's lock in a
    # worker forked from a process with threads (it hung once for 12 minutes here)
    ctx = multiprocessing.get_context("fork")
    parent_end, child_end = ctx.Pipe(duplex=False)
    child = ctx.Process(target=_record_in_fork, args=(tmp_path, child_end))
    child.start()
    try:
        assert parent_end.poll(120), "the forked child did not finish its recording within 120 s"
        assert parent_end.recv()
    finally:
        child.join(10)
        if child.is_alive():
            child.kill()
            child.join()
    assert child.exitcode == 0
    run_trial("none", seed=3, time_limit=0.2, record=Recorder(tmp_path / "again.rrd"))
    assert read_recording(tmp_path / "again.rrd").complete
