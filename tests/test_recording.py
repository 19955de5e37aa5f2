"""Rerun recordings of trials: layout, bit-exact read-back, properties, faults.

Signals are read back with ``rerun.chunk`` directly (not through assistlab.trials.recording.reader)
and compared bit for bit with the arrays the trial loop returned.
"""

import json
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import rerun as rr

from assistlab.app.track import Track
from assistlab.app.world import DT
from assistlab.trials.benchmarks.recording import track_reference
from assistlab.trials.humans import ScriptedHuman, profile_params
from assistlab.trials.loop import EXTRA_TIME, run_trial
from assistlab.trials.recording.reader import read_recording
from assistlab.trials.recording.recorder import BATCH_STEPS, CHUNK_STEPS, Recorder

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def strict():
    rr.set_strict_mode(True)
    yield


@pytest.fixture(scope="module")
def reference():
    return track_reference()


def read_chunks(path):
    """entity -> list of (record batch, is_static), straight from rerun.chunk."""
    out = {}
    reader = rr.chunk.RrdReader(path)
    for chunk in reader.stream():
        out.setdefault(chunk.entity_path, []).append((chunk.to_record_batch(), chunk.is_static))
    return out


def signal_columns(batches):
    """Concatenate the temporal batches of one Scalars entity: ticks, sim_time (int ns), values (n, w)."""
    ticks, ns, values = [], [], []
    for batch, static in batches:
        if static:
            continue
        col = batch.column("Scalars:scalars")
        width = int(np.diff(col.offsets.to_numpy())[0])
        ticks.append(batch.column("tick").to_numpy())
        ns.append(batch.column("sim_time").cast("int64").to_numpy())
        values.append(col.values.to_numpy().reshape(-1, width))
    order = np.argsort(np.concatenate(ticks), kind="stable")
    return (np.concatenate(ticks)[order], np.concatenate(ns)[order], np.concatenate(values)[order])


@pytest.fixture(scope="module")
def assisted(tmp_path_factory, reference):
    rr.set_strict_mode(True)
    path = tmp_path_factory.mktemp("rec") / "trial.rrd"
    rec = Recorder(path, properties={"participant": "S07", "condition": "c", "trial_index": 4})
    result = run_trial("risk-averse", human="leader", reference=reference, seed=3, record=rec)
    return path, result, read_chunks(path)


def test_every_1khz_signal_reads_back_bit_exact(assisted, reference):
    path, result, chunks = assisted
    log = result.log
    n = log["t"].shape[0]
    K, mean = log["gains"], log["ref_mean"]
    idx = np.minimum(np.arange(n), reference.T - 1)
    var = np.diagonal(reference.cov[idx], axis1=1, axis2=2)
    fvar = np.diagonal(reference.force_cov[idx], axis1=1, axis2=2)
    _, lateral = Track().project(log["pos"])
    expected = {
        "/signals/pos": log["pos"], "/signals/vel": log["vel"],
        "/signals/force/human": log["force_human"], "/signals/force/robot": log["force_robot"],
        "/signals/error": lateral[:, None],
        "/signals/ref/pos": mean[:, :2], "/signals/ref/vel": mean[:, 2:],
        "/signals/gain/pos": np.stack([K[:, 0, 0], K[:, 1, 1], K[:, 0, 1], K[:, 1, 0]], axis=1),
        "/signals/gain/vel": np.stack([K[:, 0, 2], K[:, 1, 3], K[:, 0, 3], K[:, 1, 2]], axis=1),
        "/signals/var/pos": var[:, :2], "/signals/var/vel": var[:, 2:], "/signals/var/force": fvar,
    }
    assert sorted(e for e in chunks if e.startswith("/signals/")) == sorted(expected)
    for entity, want in expected.items():
        ticks, ns, values = signal_columns(chunks[entity])
        np.testing.assert_array_equal(ticks, np.arange(n), err_msg=entity)
        # integer nanoseconds: exactly tick * 1 ms, no float rounding
        np.testing.assert_array_equal(ns, np.arange(n, dtype=np.int64) * 1_000_000, err_msg=entity)
        assert values.dtype == np.float64
        assert values.shape == want.shape, entity
        assert np.array_equal(values, want), entity           # bit for bit


def test_trial_log_round_trip(assisted):
    path, result, _ = assisted
    back = read_recording(path).trial_log()
    assert sorted(back) == sorted(result.log)
    for key, value in result.log.items():
        assert back[key].dtype == value.dtype and np.array_equal(back[key], value), key


def test_static_scene_world_rate_blueprint_and_properties(assisted, reference):
    path, result, chunks = assisted
    for entity in ("/world/track", "/world/corridor", "/world/reference/mean", "/world/reference/tube"):
        assert entity in chunks and all(static for _, static in chunks[entity]), entity
    track = chunks["/world/track"][0][0].column("LineStrips2D:strips").to_pylist()[0]  # one row, one strip
    np.testing.assert_allclose(np.array(track)[0], Track().polyline(), atol=1e-7)  # float32 in the viewer
    n = result.log["t"].shape[0]
    for entity in ("/world/mass", "/world/force/human", "/world/force/robot"):
        rows = sum(b.num_rows for b, static in chunks[entity] if not static)
        assert abs(rows - n / 1000 * 60) < 0.05 * n / 1000 * 60, (entity, rows)   # about 60 Hz
    reader = rr.chunk.RrdReader(path)
    assert len(reader.blueprints()) == 1
    rec = read_recording(path)
    trial = rec.trial
    assert (trial["participant"], trial["condition"], trial["trial_index"]) == ("S07", "c", 4)
    assert trial["controller"] == "risk-averse" and trial["seed"] == 3
    assert trial["theta"] == result.info["theta"] < 0
    assert trial["status"] == "complete" and rec.complete and rec.footer
    assert rec.properties["metrics"]["duration"] == result.metrics["duration"]
    assert rec.info["human_params"] == json.loads(json.dumps(result.info["human_params"]))


def test_unassisted_trial_has_no_plan_signals(tmp_path):
    path = tmp_path / "none.rrd"
    result = run_trial("none", seed=1, record=Recorder(path))
    rec = read_recording(path)
    assert sorted(rec.signals) == ["/signals/error", "/signals/force/human", "/signals/force/robot",
                                   "/signals/pos", "/signals/vel"]
    assert "/world/reference/mean" not in rec.entities
    back = rec.trial_log()
    assert sorted(back) == sorted(result.log)
    assert all(np.array_equal(back[k], result.log[k]) for k in result.log)
    assert rec.rows == result.log["t"].shape[0] and rec.complete


class FailingHuman(ScriptedHuman):
    """The leader, who raises ``error`` when asked for the force of step ``stop``."""

    def __init__(self, stop, error, seed=5):
        track = Track()
        params = profile_params("leader")
        n = int(round((params.duration + EXTRA_TIME) / DT)) + 1
        super().__init__(params, track, n, np.random.SeedSequence(seed), DT)
        self.stop, self.error = stop, error

    def force(self, k, x, y, vx, vy):
        if k == self.stop:
            raise self.error
        return super().force(k, x, y, vx, vy)


@pytest.mark.parametrize("error", [RuntimeError("sensor failure"), KeyboardInterrupt()],
                         ids=["exception", "ctrl-c"])
def test_interrupted_trial_keeps_rows_and_says_incomplete(tmp_path, error, capsys):
    stop = 3 * CHUNK_STEPS + 517          # inside a chunk: the rows after the last chunk count too
    path = tmp_path / "trial.rrd"
    with pytest.raises(type(error)):
        run_trial("none", human=FailingHuman(stop, error), seed=0, record=Recorder(path))
    full = run_trial("none", human=FailingHuman(-1, error), seed=0).log
    rec = read_recording(path)
    assert rec.status == "interrupted" and not rec.complete
    assert rec.rows == stop
    log = rec.trial_log()
    for key in ("t", "pos", "vel", "force_human", "force_robot"):
        assert np.array_equal(log[key], full[key][:stop]), key
    from assistlab.trials.cli.main import main
    assert main(["review", "--summary", str(path)]) == 0
    out = capsys.readouterr().out
    assert "INCOMPLETE" in out and "interrupted" in out and f"rows        {stop} " in out


KILLED = textwrap.dedent("""
    import os, signal, sys, time
    sys.path.insert(0, {root!r})
    from tests.test_recording import FailingHuman
    from assistlab.trials.recording import service as recorder_service
    from assistlab.trials.loop import run_trial
    from assistlab.trials.recording.recorder import Recorder

    class Killed(FailingHuman):
        def force(self, k, x, y, vx, vy):
            if k == self.stop:
                time.sleep(1.0)       # a real-time trial spends 1 s per chunk; let the writer finish
                if {both!r}:
                    os.kill(recorder_service.get().proc.pid, signal.SIGKILL)
                os.kill(os.getpid(), signal.SIGKILL)
            return super().force(k, x, y, vx, vy)

    run_trial("none", human=Killed({stop}, None), seed=0, record=Recorder({path!r}, **{options!r}))
""")


@pytest.mark.parametrize("both", [False, True], ids=["trial-killed", "trial-and-recorder-killed"])
@pytest.mark.parametrize("options", [{}, {"batch_steps": 10**6, "max_wait": 0.0}],
                         ids=["batched", "real-time"])
def test_killed_process_leaves_a_readable_incomplete_recording(tmp_path, options, both):
    """Killed after the chunk at 5000 rows: rows handed over in batches of BATCH_STEPS (a fast
    scripted trial) or at every chunk (a real-time session) are all in the file.  The recorder process
    outlives a killed trial and closes the file as interrupted, with its footer; killed too
    (say by ``kill -9`` on both), it leaves the file without footer, still marked running."""
    stop = 5 * CHUNK_STEPS + 300
    path = tmp_path / "trial.rrd"
    shared = Path("/dev/shm")
    before = set(shared.glob("assistlab-rec-*"))
    script = KILLED.format(root=str(ROOT), stop=stop, path=str(path), options=options, both=both)
    proc = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, timeout=120)
    assert proc.returncode == -signal.SIGKILL, proc.stderr.decode()[-2000:]
    if not both:   # the recorder closes the file once it notices that the trial is gone
        for _ in range(100):
            if read_recording(path).footer:
                break
            time.sleep(0.1)
    rec = read_recording(path)
    if both:
        assert not rec.footer and rec.status == "running" and not rec.complete
    else:
        assert rec.footer and rec.status == "interrupted" and not rec.complete
    handed_over = 5 * CHUNK_STEPS if options else 5 * CHUNK_STEPS // BATCH_STEPS * BATCH_STEPS
    assert rec.rows == handed_over    # every batch handed over before the kill
    # the recorder unlinks the shared files once it has mapped them: none is left behind
    assert set(shared.glob("assistlab-rec-*")) <= before
    full = run_trial("none", human=FailingHuman(-1, None), seed=0).log
    log = rec.trial_log()
    for key in ("pos", "vel", "force_human", "force_robot"):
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


def test_recorder_rejects_bad_paths(tmp_path):
    from assistlab.models.errors import InputError

    with pytest.raises(InputError, match=r"\.rrd"):
        Recorder(tmp_path / "trial.npz")
    with pytest.raises(InputError, match="not writable|does not exist"):
        Recorder(tmp_path / "missing" / "trial.rrd")


def test_rrd_is_a_demonstration(tmp_path):
    import assistlab.trials.recording.reader  # noqa: F401  (registers the loader)
    from assistlab.models.demonstrations import Demonstration, load_demonstrations

    path = tmp_path / "demo.rrd"
    result = run_trial("none", seed=4, record=Recorder(path))
    (demo,) = load_demonstrations(path)
    want = Demonstration.from_trial_log(result.log)
    for key in ("t", "pos", "vel", "force"):
        assert np.array_equal(getattr(demo, key), getattr(want, key)), key


def test_non_recording_is_one_line_error(tmp_path):
    from assistlab.models.errors import InputError

    junk = tmp_path / "junk.rrd"
    junk.write_bytes(b"not a recording at all")
    with pytest.raises(InputError, match="junk.rrd: not a readable Rerun recording") as info:
        read_recording(junk)
    assert "\n" not in str(info.value)


def test_rerun_verifies_every_entity(assisted):
    """The rerun CLI (headless) loads and interprets every chunk: archetypes and components are known."""
    path, _, _ = assisted
    proc = subprocess.run([sys.executable, "-m", "rerun_cli", "rrd", "verify", str(path)],
                          capture_output=True, timeout=120)
    assert proc.returncode == 0, proc.stderr.decode()[-2000:]
    assert b"verified without error" in proc.stdout + proc.stderr


def test_study_app_id_survives_rerun(tmp_path):
    """Rerun rewrites '/' and '.' in application ids: ours avoid them."""
    from assistlab.trials.recording.recorder import app_id_for

    assert app_id_for(None) == "assistlab"
    assert app_id_for("pilot v1.2/a") == "assistlab-pilot_v1_2_a"
    path = tmp_path / "t.rrd"
    run_trial("none", seed=1, record=Recorder(path, app_id=app_id_for("pilot.2")))
    assert read_recording(path).application_id == "assistlab-pilot_2"


def test_default_blueprint_has_world_and_fig7_views(assisted):
    path, _, _ = assisted
    reader = rr.chunk.RrdReader(path)
    origins = set()
    for chunk in reader.stream(store=reader.blueprints()[0]):
        batch = chunk.to_record_batch()
        if "ViewBlueprint:space_origin" in batch.schema.names:
            origins.update(o for row in batch.column("ViewBlueprint:space_origin").to_pylist() for o in row)
    assert {"/", "/signals/gain/pos", "/signals/var/pos", "/signals/gain/vel", "/signals/var/vel",
            "/signals/var/force", "/signals/force", "/signals/error"} <= origins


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
    import re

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
    """The Recorder sends the blueprint as stored chunks through one kept blueprint stream
    (assistlab.trials.recording.streams); every file must hold what rerun's own path
    (``save(path, default_blueprint=Blueprint)``) writes."""
    from assistlab.trials.recording.recorder import default_blueprint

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


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="counts threads through /proc")
def test_recordings_do_not_leave_threads_behind(tmp_path):
    """rerun-sdk 0.41 keeps 2 threads per dropped stream and per default blueprint unless the
    recorder releases them: 12 recorded trials must not add threads to the recorder process,
    and the trial's own process runs no Rerun threads at all."""
    import os

    from assistlab.trials.recording import service as recorder_service

    def threads():
        return len(os.listdir("/proc/self/task"))

    run_trial("none", seed=1, time_limit=0.05, record=Recorder(tmp_path / "warm.rrd"))
    recorder = recorder_service.get()
    before, recorder_before = threads(), recorder.ping()[1]
    for i in range(12):
        run_trial("none", seed=i, time_limit=0.05, record=Recorder(tmp_path / f"{i}.rrd", app_id="assistlab-leak"))
    assert recorder_service.get() is recorder
    # one kept blueprint stream for the new app id (2 threads); without the release: +24 or more
    assert recorder.ping()[1] - recorder_before <= 2
    assert threads() == before


def _record_in_fork(folder):
    from assistlab.trials.recording import service as recorder_service

    path = folder / "child.rrd"
    run_trial("none", seed=2, time_limit=0.2, record=Recorder(path))
    return read_recording(path).complete, recorder_service.get().proc.pid


@pytest.mark.skipif(sys.platform != "linux", reason="fork start method")
def test_a_forked_child_records_through_its_own_recorder(tmp_path):
    """A forked child must not write into its parent's recorder socket: it starts its own
    recorder process, and the parent's keeps working after the child has gone."""
    import multiprocessing

    from assistlab.trials.recording import service as recorder_service

    run_trial("none", seed=1, time_limit=0.2, record=Recorder(tmp_path / "parent.rrd"))
    parent_recorder = recorder_service.get().proc.pid
    with multiprocessing.get_context("fork").Pool(1) as pool:
        complete, child_recorder = pool.apply(_record_in_fork, (tmp_path,))
    assert complete and child_recorder != parent_recorder
    run_trial("none", seed=3, time_limit=0.2, record=Recorder(tmp_path / "again.rrd"))
    assert recorder_service.get().proc.pid == parent_recorder
    assert read_recording(tmp_path / "again.rrd").complete
