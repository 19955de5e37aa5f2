"""Where a study's trials run: local worker processes or a Dask cluster, and how Ctrl-C stops them.

:class:`WorkerPool` puts both behind one submit / as-completed interface;
:class:`StopRequest` turns the first Ctrl-C into "finish the trials in flight,
keep them, then stop", and :func:`drain` hands results over as they finish.

A local worker dies with the study process (:func:`_start_worker`): a study
killed outright (SIGKILL, the OOM killer) leaves no worker that sleeps on under
PID 1 or finishes its trial and writes it into ``--out`` behind the user's back.
On Linux the kernel kills it (``prctl(PR_SET_PDEATHSIG, SIGKILL)``); everywhere a
thread of the worker also watches its parent's pid and ends it, with one line on
stderr, within ``PARENT_POLL`` s of the parent's death.  The trial in flight is
lost, as the study's own is: it reruns with the same seed on resume.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import multiprocessing
import os
import signal
import sys
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

from assistlab.controllers.recursion_axes import compiled_pass
from assistlab.models.basics.errors import InputError

PR_SET_PDEATHSIG = 1     #: <linux/prctl.h>
PARENT_POLL = 0.2        #: s between a worker's checks that its parent still lives (the portable watch)


def _die_with_parent() -> bool:
    """``prctl(PR_SET_PDEATHSIG, SIGKILL)``: the kernel kills this process when its parent's thread that forked it
    exits.  True where it took (Linux), False elsewhere."""
    if not sys.platform.startswith("linux"):
        return False
    libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    return libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0


def _orphaned(parent: int) -> None:
    print(f"assistlab study worker {os.getpid()}: the study process {parent} is gone; stopping without writing",
          file=sys.stderr, flush=True)
    os._exit(70)     # no cleanup, no flush of anything half-written: the trial reruns on resume


def _watch_parent(parent: int) -> None:
    """Thread body: end this worker once its parent ``parent`` is gone (it is reparented: getppid changes)."""
    while os.getppid() == parent:
        time.sleep(PARENT_POLL)
    _orphaned(parent)


def _start_worker(parent: int) -> None:
    """Worker initializer: die with the study process ``parent``, and leave Ctrl-C to it.

    The pool's workers are started by the study's main thread, which lives as long as the
    study, so the death signal means the study's death.  The parent may have died between
    the fork and the prctl: checked once more after it.
    """
    _die_with_parent()
    if os.getppid() != parent:
        _orphaned(parent)
    threading.Thread(target=_watch_parent, args=(parent,), name="parent-watch", daemon=True).start()
    signal.signal(signal.SIGINT, signal.SIG_IGN)    # the parent alone decides when a study stops
    if hasattr(signal, "pthread_sigmask"):
        # spawned with SIGINT blocked (_sigint_blocked): a Ctrl-C pending since is dropped here
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


@contextlib.contextmanager
def _sigint_blocked():
    """SIGINT blocked while a local worker may be spawned (a ``submit``).

    A spawned worker imports for 1-2 s before its initializer ignores SIGINT; it
    inherits the blocked signal mask, so a Ctrl-C to the process group in that
    time stays pending in it (and is dropped by the initializer) instead of
    killing it and breaking the pool.  In the parent the Ctrl-C is only delayed
    to the end of the submit, then stops the study as usual (:class:`StopRequest`).
    """
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def start_method() -> str:
    """How local workers start: ``fork`` on Linux while this process has not imported rerun, else ``spawn``.

    A forked worker starts with this process's imports (numpy, scipy, hmmlearn, pymunk,
    the controllers): a spawned one imports them again, ~1-3 s a worker, which the
    88-trial study's ``--workers 2`` paid on top of its ~20 s.  Rerun's runtime
    threads (started by ``import rerun``) do not survive a fork, so a process that has
    recorded (a script, a test) spawns its workers; ``assistlab study`` imports rerun only
    in the workers.  macOS and Windows always spawn.
    """
    if sys.platform.startswith("linux") and "rerun" not in sys.modules:
        return "fork"
    return "spawn"


class WorkerPool:
    """Local processes or a Dask cluster behind one submit/wait interface."""

    def __init__(self, workers: int, scheduler: str | None):
        self.client = None
        self.executor = None
        if scheduler:
            try:
                from distributed import Client
            except ImportError:
                raise InputError("--scheduler needs dask.distributed: pip install 'assistlab[dask]'") from None
            try:
                self.client = Client(scheduler, timeout="5s")
            except (OSError, TimeoutError, ValueError) as exc:
                raise InputError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
        elif workers > 1:
            method = start_method()
            if method == "fork":
                # the compiled Riccati pass, loaded once here (numba's import and cache, ~0.4 s) rather than in every worker
                compiled_pass()
            self.executor = ProcessPoolExecutor(max_workers=workers, initializer=_start_worker,
                                                initargs=(os.getpid(),), mp_context=multiprocessing.get_context(method))
        #: how many trials run side by side (a Dask cluster's workers when it connected, at least 1)
        self.size = max(1, len(self.client.scheduler_info().get("workers", {}))) if self.client is not None \
            else max(1, workers)
        #: workers are forked (cheap to start again)
        self.forks = self.executor is not None and start_method() == "fork"

    @property
    def parallel(self) -> bool:
        return self.client is not None or self.executor is not None

    def submit(self, fn, *args, **kwargs):
        if self.client is not None:
            return self.client.submit(fn, *args, pure=False, **kwargs)
        with _sigint_blocked():
            return self.executor.submit(fn, *args, **kwargs)

    def as_completed(self, futures):
        """Yield futures as they finish."""
        if self.client is not None:
            from distributed import as_completed
            yield from as_completed(futures)
            return
        pending = set(futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            yield from done

    def close(self, cancel: bool = False):
        if self.executor is not None:
            self.executor.shutdown(wait=True, cancel_futures=cancel)
        if self.client is not None:
            self.client.close()


class StopRequest:
    """Ctrl-C during a study: finish the trials in flight, keep them, then stop.

    The first SIGINT only sets ``requested`` (a KeyboardInterrupt raised inside
    pymunk's or cffi's callbacks would be swallowed there); the study checks it
    between trials.  A second SIGINT stops at once.
    """

    def __enter__(self):
        self.requested = False
        self._old = None
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, signum, frame):
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        print("\nCtrl-C: stopping after the trials in flight (Ctrl-C again to stop at once)", file=sys.stderr)

    def checkpoint(self) -> None:
        if self.requested:
            raise KeyboardInterrupt

    def __exit__(self, *exc):
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
        return False


def drain(pool: WorkerPool, futures: list, handle, stop: StopRequest) -> None:
    """Hand each result to ``handle`` as it finishes; on a stop request keep those in flight, drop the rest."""
    taken = set()
    for fut in pool.as_completed(futures):
        handle(fut.result())
        taken.add(fut)
        if stop.requested:
            for f in futures:
                f.cancel()
            for f in futures:
                if f not in taken and not f.cancelled():
                    handle(f.result())
            raise KeyboardInterrupt
