"""The default task model's cache: where it lives, and that a cached model is read, not rebuilt."""

from __future__ import annotations

from importlib.metadata import version

import numpy as np

from assistlab.trials.env import PTrackEnv
from assistlab.trials.env.defaults import CACHE_ENV, FILE_NAME, cache_dir, default_reference, default_reference_path


def test_cache_folder(monkeypatch, tmp_path):
    monkeypatch.delenv(CACHE_ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_dir() == tmp_path / "xdg" / "assistlab"
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "mine"))
    assert default_reference_path() == tmp_path / "mine" / version("assistlab") / FILE_NAME


def test_a_cached_model_is_read_not_rebuilt(monkeypatch, tmp_path, track_reference):
    monkeypatch.setenv(CACHE_ENV, str(tmp_path))
    path = default_reference_path()
    path.parent.mkdir(parents=True)
    track_reference.save(path)
    built = []
    ref = default_reference(echo=built.append)
    assert built == []
    np.testing.assert_array_equal(ref.mean, track_reference.mean)
    np.testing.assert_array_equal(ref.force_cov, track_reference.force_cov)
    # "default" is what the environment takes by default
    env = PTrackEnv()
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs[6:10], track_reference.mean[0])
