"""`assistlab play` from the command line: a headless screenshot, and bad input or no video driver as one line, exit 2."""

import numpy as np
import pygame
import pytest

from assistlab.app.window import COLORS
from assistlab.trials.cli.main import main


def test_play_headless_cli_writes_a_screenshot(tmp_path, capsys):
    shot = tmp_path / "shot.png"
    assert main(["play", "--headless", "--autopilot", "leader", "--frames", "90", "--screenshot", str(shot)]) == 0
    img = pygame.surfarray.array3d(pygame.image.load(str(shot))).transpose(1, 0, 2)
    assert img.shape == (720, 960, 3)
    assert np.count_nonzero(np.all(img == COLORS["corridor"], axis=-1)) > 5000
    assert "90 frames" in capsys.readouterr().out


@pytest.mark.parametrize("argv, words", [
    (["--headless"], "--frames"),
    (["--headless", "--frames", "5", "--autopilot", "nobody"], "nobody"),
    (["--headless", "--frames", "5", "--input", "gamepad"], "gamepad"),
    (["--headless", "--frames", "5", "--screenshot", "/nonexistent-dir/x.png"], "nonexistent-dir"),
])
def test_play_bad_input_exits_2_with_one_line(argv, words, capsys):
    # (--controller a-d without --reference is not bad input: play then uses the built-in task model)
    assert main(["play", *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and words in err


def test_play_without_a_video_driver_exits_2(monkeypatch, capsys):
    monkeypatch.setenv("SDL_VIDEODRIVER", "nonexistent")
    assert main(["play", "--frames", "3"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--headless" in err


def test_controller_params_reach_the_starting_controller_and_its_saved_runs(tmp_path, capsys):
    import json

    out = tmp_path / "runs"
    assert main(["play", "--headless", "--autopilot", "leader", "--frames", "1100", "--controller", "adaptive-risk",
                 "--controller-param", "seeking=0.5", "--out", str(out)]) == 0
    runs = sorted(out.glob("run-*/trial.npz"))
    assert runs
    info = json.loads(str(np.load(runs[0])["info"]))
    assert info["controller"] == "adaptive-risk" and info["controller_params"]["seeking"] == 0.5
    assert len(info["reference_sha256"]) == 64
    assert main(["play", "--headless", "--frames", "5", "--controller", "b", "--controller-param", "seekin=1"]) == 2
    assert "seekin" in capsys.readouterr().err
