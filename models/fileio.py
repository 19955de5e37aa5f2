"""Atomic file writes and checked ``.npz`` reads.

A results file is either complete or absent: we write to a temporary file in
the same folder, fsync it, and rename it over the target (rename is atomic on
POSIX), so a crash or Ctrl-C never leaves half a file behind.
"""

from __future__ import annotations

import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from models.errors import InputError


def _atomic_replace(path: Path, write) -> None:
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise InputError(f"{path}: cannot write ({exc.strerror or exc})") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def atomic_savez(path, **arrays) -> None:
    """Write ``arrays`` to ``path`` as an uncompressed ``.npz``, atomically."""
    _atomic_replace(Path(path), lambda fh: np.savez(fh, **arrays))


def atomic_write_bytes(path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    _atomic_replace(Path(path), lambda fh: fh.write(data))


def ensure_writable_dir(path) -> Path:
    """Create the folder ``path`` if needed and check that we may write in it.

    Raises
    ------
    InputError
        It cannot be created, or is not writable.
    """
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{path}: cannot create output folder ({exc.strerror or exc})") from None
    if not os.access(path, os.W_OK):
        raise InputError(f"{path}: output folder is not writable")
    return path


def atomic_write_text(path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    _atomic_replace(Path(path), lambda fh: fh.write(text.encode("utf-8")))


def load_npz(path, required: tuple[str, ...] = ()) -> dict[str, np.ndarray]:
    """Read an ``.npz`` into a dict, with one-line errors for the usual faults.

    Raises
    ------
    InputError
        The file is missing, unreadable, not an ``.npz``, or lacks a key of ``required``.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    try:
        with np.load(path, allow_pickle=False) as data:
            out = {k: data[k] for k in data.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise InputError(f"{path}: not a readable .npz file ({exc})") from None
    missing = [k for k in required if k not in out]
    if missing:
        raise InputError(f"{path}: missing key(s) {', '.join(missing)}")
    return out
