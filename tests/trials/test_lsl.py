"""Lab Streaming Layer through a real liblsl outlet and a real inlet on loopback: samples, time stamps,
clock offset, metadata, events."""

import json
import uuid
import xml.etree.ElementTree as ET

import numpy as np
import pytest

pylsl = pytest.importorskip("pylsl", reason="the lsl extra (pip install -e '.[lsl]')")

from assistlab.trials.loop import run_trial  # noqa: E402
from assistlab.trials.lsl import CHANNELS, LslOutlets, LslTrialStream, Tee, with_lsl  # noqa: E402


def _inlet(source: str):
    found = pylsl.resolve_byprop("source_id", source, timeout=30.0)
    assert len(found) == 1, f"no stream {source} on loopback"
    inlet = pylsl.StreamInlet(found[0], max_buflen=60, processing_flags=0)
    inlet.open_stream(timeout=5.0)
    return inlet


def _pull(inlet, want: int, dtype=float):
    data, stamps = [], []
    for _ in range(200):
        chunk, ts = inlet.pull_chunk(timeout=0.05, max_samples=20000)
        data += chunk
        stamps += ts
        if len(data) >= want:
            break
    return np.asarray(data, dtype=dtype), np.asarray(stamps)


@pytest.fixture(scope="module")
def streamed():
    """One 1.5 s assisted-free headless trial streamed to a signal and an event inlet."""
    source = f"assistlab-test-{uuid.uuid4().hex[:8]}"
    outlets = LslOutlets(source=source, study="lsl-test")
    signals, events = _inlet(f"{source}-signals"), _inlet(f"{source}-events")
    rec = with_lsl(None, outlets, participant="P01", block=1)
    result = run_trial("none", seed=4, time_limit=1.5, record=rec, info={"condition": "none"})
    n = result.log["t"].shape[0]
    data, stamps = _pull(signals, n)
    markers, mstamps = _pull(events, 2, dtype=object)
    offset = signals.time_correction(timeout=5.0)
    yield dict(result=result, data=data, stamps=stamps, markers=markers, mstamps=mstamps, offset=offset,
               info=signals.info(timeout=5.0), start=rec.t_begin)
    outlets.close()


def test_every_row_arrives_exactly(streamed):
    log = streamed["result"].log
    data = streamed["data"]
    n = log["t"].shape[0]
    assert data.shape == (n, len(CHANNELS))
    labels = [c[0] for c in CHANNELS]
    for label, key, col in (("pos_x", "pos", 0), ("pos_y", "pos", 1), ("vel_y", "vel", 1),
                            ("force_human_x", "force_human", 0), ("force_robot_y", "force_robot", 1)):
        assert np.array_equal(data[:, labels.index(label)], log[key][:, col])
    # a clock-indexed plan: the phase is the time; theta of 'none' is 0
    assert np.array_equal(data[:, labels.index("phase")], log["t"])
    assert np.all(data[:, labels.index("theta")] == 0.0)


def test_time_stamps_one_ms_apart_from_the_trial_start(streamed):
    stamps = streamed["stamps"]
    assert stamps[0] == pytest.approx(streamed["start"], abs=1e-9)
    np.testing.assert_allclose(np.diff(stamps), 1e-3, atol=1e-9)


def test_clock_offset_on_loopback_is_below_a_millisecond(streamed):
    assert abs(streamed["offset"]) < 1e-3


def test_metadata_names_every_channel_with_its_unit(streamed):
    info = streamed["info"]
    assert info.nominal_srate() == 1000.0 and info.channel_count() == len(CHANNELS)
    root = ET.fromstring(info.as_xml())
    chans = [(c.findtext("label"), c.findtext("unit")) for c in root.find("desc/channels")]
    assert chans == [(c[0], c[1]) for c in CHANNELS]
    assert root.findtext("desc/study") == "lsl-test"


def test_events_mark_trial_start_and_end(streamed):
    start, end = (json.loads(m[0]) for m in streamed["markers"][:2])
    assert start["event"] == "trial_start" and start["participant"] == "P01" and start["block"] == 1
    assert start["condition"] == "none"
    n = streamed["result"].log["t"].shape[0]
    assert end["event"] == "trial_end" and end["status"] == "complete" and end["rows"] == n
    assert end["metrics"]["human_effort_mean"] == pytest.approx(streamed["result"].metrics["human_effort_mean"])
    assert streamed["mstamps"][1] - streamed["mstamps"][0] == pytest.approx((n - 1) * 1e-3, abs=1e-9)


def test_tee_needs_a_recorder_and_takes_the_smallest_chunk():
    with pytest.raises(ValueError):
        Tee(None)

    class Rows:
        chunk_steps, path = 8000, "x.rrd"

    tee = Tee(Rows(), LslTrialStream(object(), chunk_steps=250))
    assert tee.chunk_steps == 250 and tee.path == "x.rrd" and not hasattr(tee, "frame")


@pytest.mark.slow
def test_play_streams_its_runs(tmp_path):
    """``play --lsl`` at the headless window: what an inlet receives is the saved run's rows."""
    import os
    import socket
    import threading

    from assistlab.trials.cli.main import main

    out = tmp_path / "play"
    codes = []
    thread = threading.Thread(target=lambda: codes.append(main(
        # on the wall clock: on a simulated clock the 200 frames took under a second on a fast machine, and the
        # outlets were gone before the inlet resolved them
        ["play", "--headless", "--realtime", "--autopilot", "leader", "--frames", "270", "--time-limit", "4", "--lsl",
         "--out", str(out)])))
    thread.start()
    rows = []
    try:
        inlet = _inlet(f"assistlab-{socket.gethostname()}-{os.getpid()}-signals")
        while thread.is_alive():
            rows += inlet.pull_chunk(timeout=0.1, max_samples=20000)[0]
        rows += inlet.pull_chunk(timeout=0.5, max_samples=20000)[0]
    finally:
        thread.join()
    assert codes == [0]
    with np.load(out / "run-001" / "trial.npz") as f:
        pos = f["pos"]
    got = np.asarray(rows)[:, :2]
    # the inlet connected during the session: from the row it connected at on, the rows are the run's
    first = np.flatnonzero((pos[:, 0] == got[0, 0]) & (pos[:, 1] == got[0, 1]))
    assert first.size, "the streamed rows are not the run's"
    k = int(first[0])
    m = min(got.shape[0], pos.shape[0] - k)
    assert m > 100 and np.array_equal(got[:m], pos[k:k + m])


@pytest.mark.slow
def test_an_operator_study_streams_its_trials_and_session_events(tmp_path):
    """``study --lsl``'s outlets, to a real inlet: every trial's start and end, blocks, questionnaires, the end."""
    import threading

    from assistlab.trials.operator.console import Console
    from assistlab.trials.operator.participant import OperatorSessions
    from assistlab.trials.study.runner import run_study
    from assistlab.trials.study.spec import parse_study

    source = f"assistlab-test-{uuid.uuid4().hex[:8]}"
    outlets = LslOutlets(source=source, study="lsl-study")
    events = _inlet(f"{source}-events")
    study = parse_study({"study": {"name": "lsl-study", "seed": 3}, "participants": [{"human": "operator"}],
                         "acquisition": {"states": 4}, "conditions": [{"name": "b", "controller": "risk-neutral"}],
                         "evaluation": {"time_limit": 2.0}, "session": {"break_seconds": 0}}, "s.toml")
    import io
    sessions = OperatorSessions(console=Console(stream=io.StringIO(), keys=None), lsl=outlets, headless=True,
                                autopilot="leader", size=(480, 360))
    thread = threading.Thread(target=run_study, args=(study, tmp_path), kwargs=dict(
        record=None, progress=False, operator=sessions))
    thread.start()
    got = []
    while thread.is_alive():
        got += inlet_strings(events)
    thread.join()
    got += inlet_strings(events, 0.5)
    outlets.close()
    kinds = [json.loads(m)["event"] for m in got]
    assert kinds[0] == "session_start" and kinds[-1] == "session_end"
    assert kinds.count("trial_start") == kinds.count("trial_end") == 3
    starts = [json.loads(m) for m in got if json.loads(m)["event"] == "trial_start"]
    assert [s["stage"] for s in starts] == ["acquisition", "acquisition", "evaluation"]
    assert all(s["participant"] == "P01" for s in starts) and starts[-1]["block"] == 1
    assert "questionnaire" in kinds


def inlet_strings(inlet, timeout=0.1):
    return [s[0] for s in inlet.pull_chunk(timeout=timeout, max_samples=1000)[0]]


def test_closing_the_outlets_lets_a_connected_consumer_receive_every_queued_sample():
    """liblsl has no flush: an outlet destroyed right after a push drops what it still queued (measured with no
    linger: 18,800-36,300 of 60,000 rows arrived); close() keeps the outlets open LINGER s while a consumer is
    connected."""
    import threading

    source = f"assistlab-test-{uuid.uuid4().hex[:8]}"
    outlets = LslOutlets(source=source)
    found = pylsl.resolve_byprop("source_id", f"{source}-signals", timeout=30.0)
    inlet = pylsl.StreamInlet(found[0], max_buflen=120, processing_flags=0, recover=False)
    inlet.open_stream(timeout=5.0)
    n = 60_000
    rows = np.random.default_rng(0).normal(size=(n, len(CHANNELS)))

    def host():
        outlets.push(rows, pylsl.local_clock(), 1e-3)
        outlets.close()

    thread = threading.Thread(target=host)
    thread.start()
    got = []
    try:
        while len(got) < n:
            chunk, _ = inlet.pull_chunk(timeout=0.05, max_samples=100_000)
            got += chunk
    except pylsl.util.LostError:         # the outlet is gone: whatever did not arrive by now is lost
        pass
    thread.join(30)
    assert len(got) == n
    np.testing.assert_array_equal(np.asarray(got), rows)
    outlets.close()                      # a second close does nothing
