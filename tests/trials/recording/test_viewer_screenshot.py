"""`assistlab review FILE.rrd --screenshot PNG`: the real Rerun viewer, headless.

The picture needs a graphics adapter (a GPU, or Mesa's lavapipe: Debian's
``mesa-vulkan-drivers``, which CI installs).  The picture tests (marker ``viewer``)
skip only where no adapter exists at all (the ``graphics_adapter`` fixture of
tests/conftest.py); a viewer that fails to start with an adapter present fails them.
The bad-input tests need no viewer and always run.
"""

import time

import numpy as np
import pytest

from assistlab.trials.benchmarks.recording import track_reference
from assistlab.trials.cli.main import main
from assistlab.trials.loop import run_trial
from assistlab.trials.recording.writer import Recorder


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    folder = tmp_path_factory.mktemp("shot")
    path = folder / "trial.rrd"
    run_trial("risk-neutral", human="leader", reference=track_reference(duration=4.0), seed=1,
              time_limit=3.0, record=Recorder(path))
    return path


@pytest.fixture(scope="module")
def viewer(recorded, graphics_adapter):
    """The recording, for tests that start the real viewer (skipped without any graphics adapter)."""
    return recorded


def _pixels(path):
    import pygame

    return pygame.surfarray.array3d(pygame.image.load(str(path))).astype(int)


def _changed(a, b) -> int:
    """Pixels of the views (the world and the plots: not the menu bar, not the blueprint tree,
    whose folding differs between two starts of the viewer, not the selection panel with
    file times, not the time panel, not the plots' last 35 px on the right, where the viewer's
    "Listening for gRPC connections" notice may or may not still show, by timing) whose colour
    differs visibly between two pictures.  Measured on lavapipe: 0 for the same moment twice,
    2,282 between 0.5 s and 3 s (before the right edge was left out)."""
    views = (slice(205, 1580), slice(50, 825))
    return int(np.count_nonzero(np.abs(a[views] - b[views]).sum(axis=2) > 60))


@pytest.mark.slow
@pytest.mark.viewer
def test_screenshot_shows_the_recording_at_the_asked_time(viewer, capsys):
    shots = {name: viewer.parent / f"{name}.png" for name in ("early", "early_again", "late")}
    assert main(["review", str(viewer), "--screenshot", str(shots["early"]), "--at", "0.5"]) == 0
    assert "sim_time 0.500 s" in capsys.readouterr().out
    assert main(["review", str(viewer), "--screenshot", str(shots["early_again"]), "--at", "0.5"]) == 0
    assert main(["review", str(viewer), "--screenshot", str(shots["late"])]) == 0   # default: the last row
    early, again, late = (_pixels(shots[k]) for k in ("early", "early_again", "late"))
    assert early.shape == late.shape == (1920, 1080, 3)
    assert len(np.unique(early.reshape(-1, 3), axis=0)) > 200       # drawn, not a blank frame
    # the same moment twice is the same picture (a paused cursor, not a playing one) ...
    assert _changed(early, again) < 100
    # ... and another moment moves the mass, the arrows and the time cursors
    assert _changed(early, late) > 1000


@pytest.mark.parametrize("argv, message", [
    (["--screenshot", "{dir}/x.png", "--at", "99"], "outside the recording"),
    (["--at", "1"], "--at needs --screenshot"),
    (["--screenshot", "{dir}/x.jpg"], "is a PNG"),
    (["--screenshot", "{dir}/missing/x.png"], "does not exist"),
    (["--screenshot", "{dir}/x.png", "--summary"], "in another call"),
    (["--screenshot", "{dir}/folder.png"], "is a folder"),
])
def test_screenshot_bad_input_exits_2_and_writes_nothing(recorded, argv, message, capsys):
    folder = recorded.parent
    (folder / "folder.png").mkdir(exist_ok=True)   # a folder where the picture would go
    argv = [a.format(dir=folder) for a in argv]
    before = set(folder.iterdir())
    assert main(["review", str(recorded), *argv]) == 2
    assert message in capsys.readouterr().err
    assert set(folder.iterdir()) == before


def test_screenshot_takes_one_recording_not_a_folder(recorded, capsys):
    assert main(["review", str(recorded.parent), "--screenshot", str(recorded.parent / "x.png")]) == 2
    assert "takes one recording" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.viewer
def test_live_streams_a_trial_into_a_running_viewer(viewer, viewer_port, tmp_path):
    """`--live` without a display: the trial streams to the (headless) viewer on port 9876,
    which then holds the recording with both timelines, up to the trial's last step."""
    from rerun.experimental import ViewerClient

    from assistlab.trials.recording.layout import VIEWER_PORT, viewer_listening
    from assistlab.trials.recording.viewer import _quiet_viewer_env, viewer_executable

    if viewer_listening():
        pytest.skip(f"port {VIEWER_PORT} is taken here")
    with _quiet_viewer_env():
        client = ViewerClient.spawn(headless=True, port=VIEWER_PORT, hide_welcome_screen=True,
                                    executable_path=viewer_executable())
        try:
            result = run_trial("none", seed=4, time_limit=1.5, record=Recorder(tmp_path / "live.rrd", live=True))
            last_ns = int(round(result.log["t"][-1] * 1e9))
            seen = {}
            for _ in range(50):
                seen = {t.name: t for r in client.get_state().recordings for t in r.timelines}
                if "sim_time" in seen and seen["sim_time"].end == last_ns:
                    break
                time.sleep(0.1)
            assert seen["sim_time"].end == last_ns
            assert seen["tick"].end == len(result.log["t"]) - 1
        finally:
            client.quit()


@pytest.mark.slow
@pytest.mark.viewer
def test_screenshot_of_a_recording_cut_inside_a_message(viewer, tmp_path, capsys):
    """A writer killed inside a message leaves a partial tail that the viewer refuses: the
    picture is taken of the complete messages, as `review --summary` reads them."""
    data = viewer.read_bytes()
    cut = tmp_path / "cut.rrd"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    assert main(["review", str(cut), "--summary"]) == 0
    assert "INCOMPLETE" in capsys.readouterr().out
    out = tmp_path / "cut.png"
    assert main(["review", str(cut), "--screenshot", str(out)]) == 0
    assert out.stat().st_size > 10_000 and cut.read_bytes() == data[: int(len(data) * 0.6)]
