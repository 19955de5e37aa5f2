"""The recorder process: writes the trials' Rerun recordings beside the trial, on another core.

A trial's own process hands its rows over through shared memory and short
messages; one long-lived child process per trial process (started with the
first :class:`assistlab.trials.recording.recorder.Recorder`) turns them into ``.rrd`` files with
:class:`assistlab.trials.recording.writer.RecordingWriter`.  Rerun's work (Arrow conversion,
encoding, compression, opening and closing files, its threads) then costs the
trial only the copy of its rows and the wait for the file's last rows and
footer at the end of the trial (``assistlab bench --only recording``).

Protocol (pickled tuples over a Unix socket pair, in order; ``token`` numbers a recording):

- ``("open", token, spec, segments, plan_path, layout)``: start a recording
  (:class:`assistlab.trials.recording.writer.RecordingWriter` ``spec``); its log rows live in
  the shared files ``segments``, float64 ``(SEGMENT_ROWS, len(ROW_COLUMNS))``
  each, its plan's schedules in ``plan_path`` (float64, flat; ``layout`` maps
  name -> (offset, shape));
- ``("segment", token, path)``: one more log segment (a trial past ``SEGMENT_ROWS`` rows);
- ``("rows", token, k0, k1)``: rows ``k0:k1`` are in place;
- ``("jpeg", token, entity, k, bytes)``, ``("close", token, status, metrics)``;
- ``("drop", token, path)``: the client removed the shared file ``path``;
- ``("ping", token)``.

Replies: ``("closed", token, rows or None)`` once a file is closed,
``("error", token, message)`` when writing fails, ``("pong", token, cpu_s, threads)``.

Faults: the recorder ignores Ctrl-C (it runs in its own session; the trial
process ends the recording), and when the trial process dies, even by
SIGKILL, it closes an open recording as ``interrupted`` with what was handed
over, writes the footer and exits.  POSIX only (a socket pair passed to the child).
"""

from __future__ import annotations

import atexit
import itertools
import os
import select
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time
from multiprocessing.connection import Connection
from pathlib import Path

import numpy as np

#: rows of one shared log segment (32.8 s at 1 kHz)
SEGMENT_ROWS = 1 << 15
#: columns of a shared log row
ROW_COLUMNS = ("x", "y", "vx", "vy", "hx", "hy", "rx", "ry")
#: the trial-log arrays ((n, 2) each) and their columns in a shared row
LOG_SLICES = {"pos": slice(0, 2), "vel": slice(2, 4), "force_human": slice(4, 6), "force_robot": slice(6, 8)}
#: s to wait for a recording's close before giving up on the recorder process
CLOSE_TIMEOUT = 120.0
#: s a message may wait for room in the socket (a healthy recorder drains it within ms)
SEND_TIMEOUT = 10.0
#: s a broken recorder gets to close its recordings (on the end of its socket) before it is killed
GRACE = 5.0


class RecordingError(RuntimeError):
    """The recorder process failed to write a recording, or died."""


def _pieces(k0: int, k1: int):
    """Rows ``k0:k1`` by segment: ``(segment index, first, end)`` within that segment."""
    for i in range(k0 // SEGMENT_ROWS, (k1 - 1) // SEGMENT_ROWS + 1):
        yield i, max(k0, i * SEGMENT_ROWS) - i * SEGMENT_ROWS, min(k1, (i + 1) * SEGMENT_ROWS) - i * SEGMENT_ROWS


def _shared_dir() -> str | None:
    """Where the shared files go: RAM (``/dev/shm``) where there is one, else the temp folder."""
    return "/dev/shm" if os.path.isdir("/dev/shm") and os.access("/dev/shm", os.W_OK) else None


def _map(path: str, shape, mode: str) -> np.ndarray:
    return np.memmap(path, dtype=np.float64, mode=mode, shape=shape)


def _new_shared(n_values: int) -> tuple[str, np.ndarray]:
    """A new shared file of ``n_values`` float64, mapped read-write.

    Its blocks are allocated now: a sparse file in a full ``/dev/shm`` would
    end the process with SIGBUS at the first write that does not fit.
    """
    folder = _shared_dir()
    size = 8 * max(n_values, 1)
    fd, path = tempfile.mkstemp(prefix="assistlab-rec-", suffix=".f64", dir=folder)
    try:
        if hasattr(os, "posix_fallocate"):
            os.posix_fallocate(fd, 0, size)
        else:   # macOS: no posix_fallocate; its temp folder is on disk, where truncate allocates lazily
            os.ftruncate(fd, size)
    except OSError as exc:
        os.close(fd)
        _remove(path)
        raise RecordingError(f"no room for {size / 1e6:.1f} MB of shared memory in "
                             f"{folder or tempfile.gettempdir()} ({exc.strerror})") from None
    os.close(fd)
    return path, _map(path, (max(n_values, 1),), "r+")


class _Lease:
    """The shared files of one recording: log segments of ``SEGMENT_ROWS`` rows and the plan.

    Leases go back to a pool once their recording is closed, so that a study's
    trials reuse files whose pages are already mapped.
    """

    def __init__(self):
        self.segments: list[tuple[str, np.ndarray]] = []
        self.plan: tuple[str, np.ndarray] | None = None

    def files(self) -> list[str]:
        return [path for path, _ in self.segments] + ([self.plan[0]] if self.plan else [])


class RecorderProcess:
    """The trial process's handle on its recorder process (one per process: :func:`get`).

    Thread-safe: recordings may run in several threads of one process (a Dask
    worker's tasks); each has its own shared files.
    """

    def __init__(self):
        mine, theirs = socket.socketpair()
        # a stuck recorder must not block the trial for good once the socket's buffer is full
        # (~200 kB: eight operator-window frames); a blocked send then raises, and breaks
        mine.setsockopt(socket.SOL_SOCKET, socket.SO_SNDTIMEO,
                        struct.pack("ll", int(SEND_TIMEOUT), int(SEND_TIMEOUT % 1 * 1e6)))
        package_root = str(Path(__file__).resolve().parents[1])
        boot = ("import sys; sys.path.insert(0, sys.argv[2]); "
                "from assistlab.trials.recording.service import serve; serve(int(sys.argv[1]))")
        # -P: not the current folder first on sys.path (a random.py there would replace the stdlib's)
        self.proc = subprocess.Popen([sys.executable, "-P", "-c", boot, str(theirs.fileno()), package_root],
                                     pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL,
                                     start_new_session=True)
        theirs.close()
        self.conn = Connection(mine.detach())
        self.pid = os.getpid()
        self._send_lock = threading.Lock()
        self._recv_lock = threading.Lock()
        self._tokens = itertools.count(1)
        self._leases: dict[int, _Lease] = {}      # open recordings
        self._free: list[_Lease] = []
        self._abandoned: dict[int, _Lease] = {}   # closes whose wait was cut short (Ctrl-C)
        self._errors: dict[int, str] = {}
        self._replies: dict[int, object] = {}
        #: set when the socket may hold half a message (a send or receive cut short) or the
        #: recorder stopped answering: :func:`get` then starts a new recorder process
        self.broken = False
        self._killed = False   # by us, in _break

    # -- sending ----------------------------------------------------------------
    def send(self, message: tuple, *, unless_full: bool = False) -> bool:
        """Send one message; with ``unless_full``, drop it (return False) if the socket has no room
        (a window frame is not worth waiting for)."""
        with self._send_lock:
            if self.broken:
                raise RecordingError(self._gone())
            if unless_full and not select.select([], [self.conn.fileno()], [], 0)[1]:
                return False
            try:
                self.conn.send(message)
            except BlockingIOError:   # no room for SEND_TIMEOUT s: the recorder is stuck
                self._break(kill=True)
                raise RecordingError(self._gone(f"took no message for {SEND_TIMEOUT:g} s")) from None
            except OSError:
                self._break()
                raise RecordingError(self._gone()) from None
            except BaseException:   # Ctrl-C inside a send: half a message may be out
                self._break()
                raise
            return True

    def open(self, spec: dict, plan: dict) -> int:
        """Start a recording; ``plan`` maps name -> schedule (T, width), copied to shared memory.

        Returns the recording's token.
        """
        with self._send_lock:
            lease = self._free.pop() if self._free else _Lease()
        layout, total = {}, 0
        for name, values in plan.items():
            layout[name] = (total, values.shape)
            total += values.size
        if lease.plan is None or lease.plan[1].size < total:
            if lease.plan is not None:
                self.send(("drop", 0, lease.plan[0]))
                _remove(lease.plan[0])
            lease.plan = _new_shared(max(total, 1 << 16))
        flat = lease.plan[1]
        for name, values in plan.items():
            offset, shape = layout[name]
            flat[offset:offset + values.size].reshape(shape)[...] = values
        token = next(self._tokens)
        self._leases[token] = lease
        self.send(("open", token, spec, [path for path, _ in lease.segments], lease.plan[0], layout))
        return token

    def rows(self, token: int, k0: int, k1: int, log) -> None:
        """Copy rows ``k0:k1`` of the log (views, see ``assistlab.trials.loop.LogView.views``) and hand them over."""
        lease = self._leases[token]
        while len(lease.segments) * SEGMENT_ROWS < k1:
            path, flat = _new_shared(SEGMENT_ROWS * len(ROW_COLUMNS))
            lease.segments.append((path, flat.reshape(SEGMENT_ROWS, len(ROW_COLUMNS))))
            self.send(("segment", token, path))
        for i, a, b in _pieces(k0, k1):
            seg, rows = lease.segments[i][1][a:b], slice(i * SEGMENT_ROWS + a, i * SEGMENT_ROWS + b)
            for key, cols in LOG_SLICES.items():
                seg[:, cols] = log[key][rows]
        self.send(("rows", token, k0, k1))

    # -- replies ----------------------------------------------------------------
    def error(self, token: int) -> str | None:
        """The recorder's error for ``token`` so far, without waiting (if another thread is
        reading replies, it files this one's errors too)."""
        if self._recv_lock.acquire(blocking=False):
            try:
                while self._poll(0.0):
                    pass
            finally:
                self._recv_lock.release()
        return self._errors.get(token)

    def close(self, token: int, status: str, metrics: dict | None) -> int:
        """Close the recording and wait for its footer; returns the rows written.

        Raises RecordingError if anything of this recording failed.
        """
        lease = self._leases.pop(token)
        try:
            self.send(("close", token, status, metrics))
            rows = self._wait(token)
        except BaseException:
            # its files stay untouched until the recorder says it is done with them
            self._abandoned[token] = lease
            raise
        # the recorder is done with the lease's files: the next recording may overwrite them
        while len(lease.segments) > 1:   # a long trial's extra segments are not kept
            path, _ = lease.segments.pop()
            self.send(("drop", token, path))
            _remove(path)
        with self._send_lock:
            self._free.append(lease)
        message = self._errors.pop(token, None)
        if message is not None:
            raise RecordingError(message)
        return rows

    def ping(self) -> tuple[float, int]:
        """The recorder's CPU time (s, all its threads) and thread count; waits for it to be ready."""
        token = next(self._tokens)
        self.send(("ping", token))
        return self._wait(token)

    def _wait(self, token: int):
        deadline = time.monotonic() + CLOSE_TIMEOUT
        while True:
            with self._recv_lock:
                if token in self._replies:
                    return self._replies.pop(token)
                left = deadline - time.monotonic()
                if left <= 0 or self.proc.poll() is not None:
                    # dead, or stuck (a viewer it started may hold its socket open)
                    self._break(kill=True)
                    raise RecordingError(self._gone(f"did not answer within {CLOSE_TIMEOUT:g} s"))
                # short polls: another thread's reply may be what arrives
                self._poll(min(left, 0.05))

    def _poll(self, timeout: float) -> bool:
        """Read one reply if one comes within ``timeout`` s (``_recv_lock`` held)."""
        if self.broken:
            raise RecordingError(self._gone())
        try:
            if not self.conn.poll(timeout):
                return False
        except (EOFError, OSError):
            self._break()
            raise RecordingError(self._gone()) from None
        try:
            reply = self.conn.recv()
        except (EOFError, OSError):
            self._break()
            raise RecordingError(self._gone()) from None
        except BaseException:   # Ctrl-C inside a receive: the rest of the reply is still to come
            self._break()
            raise
        kind, token = reply[0], reply[1]
        if kind == "error":
            self._errors.setdefault(token, reply[2])
        elif token in self._abandoned:   # a close nobody waits for any more: its files are free
            self._errors.pop(token, None)
            self._free.append(self._abandoned.pop(token))
        else:   # "closed" (rows) or "pong" (cpu, threads)
            self._replies[token] = reply[2] if kind == "closed" else tuple(reply[2:])
        return True

    def _break(self, kill: bool = False) -> None:
        """Give up on this recorder process; :func:`get` starts another.

        A stuck one (``kill``) is killed now.  Otherwise (it died, or a Ctrl-C cut a message
        short) it gets the end of its socket when this handle shuts down, then closes its
        recordings as interrupted, with their footers, within ``GRACE`` s.
        """
        self.broken = True
        if kill and self.proc.poll() is None:
            self._killed = True
            self.proc.kill()

    def _gone(self, stuck: str = "is not answering") -> str:
        try:
            code = self.proc.wait(0.5)   # reap it, for its exit code
        except subprocess.TimeoutExpired:
            code = None
        state = stuck if code is None or self._killed else f"exited with code {code}"
        return f"the recorder process (pid {self.proc.pid}) {state}"

    # -- shutdown -----------------------------------------------------------------
    def shutdown(self, timeout: float = 60.0) -> None:
        """End the recorder process (it closes what is open) and remove the shared files."""
        if os.getpid() != self.pid:
            return   # a forked child's copy: the parent's recorder is not ours to stop
        # not while another thread is inside a send or a receive
        locks = [lock for lock in (self._send_lock, self._recv_lock) if lock.acquire(timeout=1.0)]
        try:
            self.conn.close()
        except OSError:
            pass
        finally:
            for lock in locks:
                lock.release()
        try:
            self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        for lease in [*self._free, *self._abandoned.values(), *self._leases.values()]:
            for path in lease.files():
                _remove(path)   # most are gone already: the recorder unlinks what it has mapped
        # its mappings go with it
        self._free, self._abandoned, self._leases = [], {}, {}


def _remove(path: str) -> None:
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass


_PROCESS: RecorderProcess | None = None
_GET_LOCK = threading.Lock()


def get() -> RecorderProcess:
    """This process's recorder process, started on first use (and again if it died or broke)."""
    global _PROCESS
    with _GET_LOCK:   # a Dask worker's first tasks start together
        old = _PROCESS
        if old is None or old.pid != os.getpid() or old.broken or old.proc.poll() is not None:
            if old is not None and old.pid == os.getpid():
                old.shutdown(timeout=GRACE)
                atexit.unregister(old.shutdown)
            _PROCESS = RecorderProcess()
            atexit.register(_PROCESS.shutdown)
        return _PROCESS


def _after_fork_in_child() -> None:
    # the parent's socket must not carry the child's messages too: forget it and start a
    # recorder of our own when one is needed; closing this copy of the socket leaves the
    # parent's open, and lets the parent's recorder see the end of its trial process even
    # while a forked child lives on
    global _PROCESS
    if _PROCESS is not None:
        try:
            _PROCESS.conn.close()
        except OSError:
            pass
        _PROCESS = None


os.register_at_fork(after_in_child=_after_fork_in_child)


# -- the recorder process ---------------------------------------------------------

def serve(fd: int) -> None:
    """The recorder process's loop: write what the trial process sends until it goes away."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    os.set_inheritable(fd, False)   # a viewer started for --live must not keep our socket open
    conn = Connection(fd)
    try:
        import rerun as rr

        from assistlab.trials.recording import streams as rerun_streams
        from assistlab.trials.recording.writer import RecordingWriter
    except Exception as exc:   # pragma: no cover - a broken install
        print(f"assistlab recorder: cannot start: {type(exc).__name__}: {exc}", file=sys.stderr)
        sys.exit(1)
    rr.set_strict_mode(True)   # a logging problem is an error the trial process hears of, never a warning
    maps: dict[str, np.ndarray] = {}        # shared file -> its mapping
    open_: dict[int, tuple] = {}            # token -> (writer, segment views, plan)

    def mapped(path):
        if path not in maps:
            maps[path] = _map(path, (os.path.getsize(path) // 8,), "r")
            # both sides hold a mapping now, which outlives the name: nothing is left behind
            # in /dev/shm however either process ends
            _remove(path)
        return maps[path]

    def reply(message):
        try:
            conn.send(message)
        except OSError:
            pass

    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            break
        kind, token = message[0], message[1]
        try:
            if kind == "open":
                spec, segments, plan_path, layout = message[2:]
                flat = mapped(plan_path)
                plan = {name: flat[o:o + int(np.prod(shape))].reshape(shape) for name, (o, shape) in layout.items()}
                views = [mapped(p).reshape(SEGMENT_ROWS, len(ROW_COLUMNS)) for p in segments]
                open_[token] = (RecordingWriter(spec), views, plan)
            elif kind == "segment":
                if token in open_:
                    open_[token][1].append(mapped(message[2]).reshape(SEGMENT_ROWS, len(ROW_COLUMNS)))
            elif kind == "rows":
                if token in open_:
                    writer, views, plan = open_[token]
                    k0, k1 = message[2], message[3]
                    writer.rows(k0, k1, _rows(views, k0, k1), plan)
            elif kind == "jpeg":
                if token in open_:
                    open_[token][0].jpeg(message[2], message[3], message[4])
            elif kind == "close":
                entry = open_.pop(token, None)
                rows = entry[0].close(message[2], message[3]) if entry else None
                reply(("closed", token, rows))
                rerun_streams.release_closed_streams()   # after the reply: not the trial's wait
            elif kind == "drop":
                maps.pop(message[2], None)
            elif kind == "ping":
                reply(("pong", token, time.process_time(), _threads()))
        except Exception as exc:
            reply(("error", token, f"{type(exc).__name__}: {exc}"))
            if kind == "close":
                reply(("closed", token, None))
            elif kind in ("open", "rows", "jpeg"):
                entry = open_.pop(token, None)   # later messages of this recording are dropped
                if entry is not None:
                    _close_quietly(entry[0], "interrupted")
    # the trial process is gone (it exited, or was killed): keep what it handed over
    for writer, _, _ in open_.values():
        _close_quietly(writer, "interrupted")


def _rows(segments: list, k0: int, k1: int) -> dict:
    """Rows ``k0:k1`` of the shared log as the writer's ``log`` dict (views where they can be)."""
    parts = [segments[i][a:b] for i, a, b in _pieces(k0, k1)]
    block = parts[0] if len(parts) == 1 else np.concatenate(parts)
    return {key: block[:, cols] for key, cols in LOG_SLICES.items()}


def _close_quietly(writer, status: str) -> None:
    try:
        writer.close(status, None)
    except Exception:
        pass


def _threads() -> int:
    try:
        return len(os.listdir("/proc/self/task"))
    except OSError:
        return threading.active_count()
