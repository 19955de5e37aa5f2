"""Shared test set-up.

The layout mirrors the packages (tests/app/, tests/controllers/, tests/models/, tests/trials/...).
There is no ``__init__.py`` anywhere under tests/: pytest's default ``prepend`` import mode puts
this folder on ``sys.path`` (it holds the rootdir conftest), so helper modules such as
``reference_builders`` import by their plain name from any sub-folder.  Test files therefore need
unique basenames; pytest says so loudly if two collide.
"""

from __future__ import annotations

import contextlib
import fcntl
import glob
import json
import os
import shutil
import subprocess
from pathlib import Path

import installed_wheel
import pytest

# Headless pygame and matplotlib for every test (the window tests draw into real surfaces).
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")


def run_folder(tmp_path_factory) -> Path:
    """The folder all workers of this run share (pytest-xdist's lie side by side in it)."""
    root = tmp_path_factory.getbasetemp()
    return root.parent if os.environ.get("PYTEST_XDIST_WORKER") else root


@contextlib.contextmanager
def run_lock(tmp_path_factory, name: str):
    """An exclusive lock named ``name`` across the run's workers (a file lock in :func:`run_folder`)."""
    with open(run_folder(tmp_path_factory) / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


@pytest.fixture
def viewer_port(tmp_path_factory):
    """Hold the Rerun viewer's port 9876 for this test, across the parallel run's workers.

    The README's test command runs the suite in pytest-xdist workers; the tests whose outcome
    depends on what listens on 9876 (a viewer started there, ``--live`` refused without one)
    take this lock on a file that all workers of the run share, so they never overlap.
    """
    with run_lock(tmp_path_factory, "viewer-port"):
        yield


def vulkan_drivers() -> list[str]:
    """The Vulkan driver manifests the Vulkan loader would find here (GPU or Mesa's lavapipe).

    The Rerun viewer draws through wgpu, which on Linux needs a Vulkan driver; a DRM render
    node (/dev/dri/renderD*) counts too.  This only asks whether an adapter *exists*: whether
    it works is what the viewer tests test.  Search order of the Vulkan loader: the
    ``VK_DRIVER_FILES`` / ``VK_ICD_FILENAMES`` overrides, else ``icd.d`` under the XDG
    config and data folders and /etc/vulkan.
    """
    override = os.environ.get("VK_DRIVER_FILES") or os.environ.get("VK_ICD_FILENAMES")
    if override:
        return [f for f in override.split(os.pathsep) if Path(f).exists()]
    home = Path.home()
    roots = [os.environ.get("XDG_CONFIG_HOME", str(home / ".config")),
             *os.environ.get("XDG_CONFIG_DIRS", "/etc/xdg").split(os.pathsep), "/etc",
             os.environ.get("XDG_DATA_HOME", str(home / ".local/share")),
             *os.environ.get("XDG_DATA_DIRS", "/usr/local/share:/usr/share").split(os.pathsep)]
    found = [f for root in roots for f in sorted(glob.glob(os.path.join(root, "vulkan", "icd.d", "*.json")))]
    return found + sorted(glob.glob("/dev/dri/renderD*"))


@pytest.fixture(scope="session")
def graphics_adapter() -> list[str]:
    """Skip the test when this machine has no graphics adapter at all (the only reason the
    viewer tests may skip); any other failure of the viewer fails the test."""
    found = vulkan_drivers()
    if not found:
        pytest.skip("no graphics adapter: no Vulkan driver manifest and no /dev/dri render node "
                    "(install a GPU driver or mesa-vulkan-drivers)")
    return found



def _once(tmp_path_factory, name: str, make):
    """``make(folder)`` run once per run, whichever worker asks first, its JSON-able result shared.

    The others wait on the lock and read the result; where ``make`` raised, each of them raises
    the same error again (naming it), not an error of a half-made folder.
    """
    folder = run_folder(tmp_path_factory) / name
    with run_lock(tmp_path_factory, name):
        done = folder.with_suffix(".json")
        if not done.exists():
            shutil.rmtree(folder, ignore_errors=True)
            folder.mkdir()
            try:
                done.write_text(json.dumps({"result": make(folder)}))
            except Exception as exc:
                done.write_text(json.dumps({"error": f"{type(exc).__name__}: {exc}"}))
                raise
        record = json.loads(done.read_text())
    if "error" in record:
        raise RuntimeError(f"{name}, made by another worker of this run, failed: {record['error']}")
    return record["result"]


@pytest.fixture(scope="session")
def installed(tmp_path_factory):
    """(wheel, python, assistlab script) of a fresh venv holding the wheel built from this checkout alone (built
    once per run)."""
    made = _once(tmp_path_factory, "wheel", lambda folder: [str(p) for p in installed_wheel.install(folder)])
    return tuple(Path(p) for p in made)


@pytest.fixture(scope="session")
def installed_demo(installed, tmp_path_factory):
    """(completed process, output folder) of the installed script's ``assistlab demo``, run once per run from
    a shadowing analysis folder: the packaging test checks that it ran, the demo's tests what it wrote."""
    def run(folder):
        proc, out = installed_wheel.run_demo(installed[2], folder)
        return {"args": proc.args, "returncode": proc.returncode, "stdout": proc.stdout, "stderr": proc.stderr,
                "out": str(out)}

    rec = _once(tmp_path_factory, "analysis", run)
    return subprocess.CompletedProcess(rec["args"], rec["returncode"], rec["stdout"], rec["stderr"]), Path(rec["out"])
