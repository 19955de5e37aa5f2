"""A picture of a recording as the Rerun viewer shows it, taken without a display.

The viewer shipped with rerun-sdk runs headless (``rerun.experimental.ViewerClient``,
rerun-sdk 0.41): it opens the ``.rrd`` with its default blueprint (the world view beside
the Fig. 7-style time series), the time cursor is put at the asked moment, and the
picture is taken once two in a row agree (the views fetch their data as they draw).
It needs a graphics adapter; without a GPU, a software rasterizer does it (Mesa's
lavapipe: Debian's ``mesa-vulkan-drivers``).
"""

from __future__ import annotations

import contextlib
import os
import socket
import tempfile
import time
from pathlib import Path

from models.errors import InputError
from models.fileio import atomic_write_bytes

#: s spent at most waiting for the views to settle (a picture takes ~0.5 s here)
SETTLE_SECONDS = 10.0
#: what to install when no graphics adapter is found
ADAPTER_HINT = "a GPU driver or a software rasterizer (Debian/Ubuntu: apt install mesa-vulkan-drivers)"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def _quiet_viewer_env():
    """The spawned viewer inherits the environment: only its errors in the terminal, and a
    runtime folder for the graphics stack (which complains on every start without one)."""
    saved = {k: os.environ.get(k) for k in ("RUST_LOG", "XDG_RUNTIME_DIR")}
    os.environ["RUST_LOG"] = saved["RUST_LOG"] or "error"
    with tempfile.TemporaryDirectory(prefix="assistlab-viewer-") as runtime:
        os.environ["XDG_RUNTIME_DIR"] = saved["XDG_RUNTIME_DIR"] or runtime
        try:
            yield
        finally:
            for key, value in saved.items():
                if value is None:
                    os.environ.pop(key, None)
                else:
                    os.environ[key] = value


def viewer_executable() -> str:
    """The viewer binary of the installed rerun-sdk (not whatever ``rerun`` is on PATH)."""
    import rerun_cli

    return str(Path(rerun_cli.__file__).parent / "rerun")


def screenshot(recording: Path, out: Path, at: float | None = None) -> float:
    """Save the viewer's picture of ``recording`` at time ``at`` into ``out`` (PNG).

    Parameters
    ----------
    recording : Path
        One ``.rrd`` file.
    out : Path
        The PNG to write (replaced once the new picture is saved; its folder must exist).
    at : float, optional
        ``sim_time`` of the time cursor, s; default: the recording's last row.

    Returns
    -------
    float
        The ``sim_time`` shown, s.

    Raises
    ------
    InputError
        When ``at`` is outside the recording, or the headless viewer cannot start or
        save the picture (one line, naming what to install when no adapter is found).
    """
    from trials.rrd import read_recording

    duration = read_recording(recording).duration
    shown = duration if at is None else float(at)
    if not 0.0 <= shown <= duration + 1e-9:
        raise InputError(f"--at {at:g}: outside the recording ({recording}: 0 to {duration:g} s)")
    if not out.parent.is_dir():
        raise InputError(f"{out}: folder {out.parent} does not exist")
    with _quiet_viewer_env():
        png = _shoot(recording, shown)
    atomic_write_bytes(out, png)   # a failed shot leaves an older picture as it was
    return shown


def _shoot(recording: Path, shown: float) -> bytes:
    """The viewer's picture (PNG bytes) once it has settled."""
    from rerun.experimental import ViewerClient

    try:
        viewer = ViewerClient.spawn(headless=True, port=_free_port(), hide_welcome_screen=True,
                                    executable_path=viewer_executable())
    except Exception as exc:  # the viewer process could not start
        raise InputError(f"the headless Rerun viewer did not start ({type(exc).__name__}: {exc}); "
                         f"it needs {ADAPTER_HINT}") from None
    try:
        viewer.open(str(recording.resolve()))
        viewer.set_time("sim_time", duration=shown, play_state="paused")
        # the views fetch their chunks as they draw: wait until two pictures in a row agree
        previous, deadline = None, time.monotonic() + SETTLE_SECONDS
        while True:
            png = viewer.take_screenshot()
            if png == previous or time.monotonic() > deadline:
                break
            previous = png
    except Exception as exc:  # a viewer that panicked at start-up (no adapter) refuses the connection
        raise InputError(f"the headless Rerun viewer failed ({type(exc).__name__}: {str(exc)[:200]}); "
                         f"it needs {ADAPTER_HINT}") from None
    finally:
        try:
            viewer.quit()
        except Exception:  # it is gone already (e.g. it panicked): nothing left to stop
            pass
    return png
