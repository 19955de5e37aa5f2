"""A progress line for long work: counts, rate and the estimated time left."""

from __future__ import annotations

import sys
import time


def _clock(seconds: float) -> str:
    seconds = max(0, int(round(seconds)))
    return f"{seconds // 3600:d}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"


class Progress:
    """Prints ``label [#####.....] done/total  elapsed  ETA`` to stderr.

    On a terminal the line redraws in place; elsewhere (CI, a log file) it
    prints a line per tenth of the work, so logs stay short.
    """

    def __init__(self, total: int, label: str = "trials", stream=None, enabled: bool = True):
        self.total = max(int(total), 0)
        self.label = label
        self.stream = stream or sys.stderr
        self.enabled = enabled and self.total > 0
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.start = time.monotonic()
        self.done = 0
        self._last_decile = -1

    def update(self, done: int | None = None, note: str = "") -> None:
        """Set (or advance by one) the count of finished items and redraw."""
        self.done = self.done + 1 if done is None else done
        if not self.enabled:
            return
        elapsed = time.monotonic() - self.start
        frac = self.done / self.total if self.total else 1.0
        eta = elapsed / frac * (1 - frac) if frac > 0 else float("nan")
        bar = "#" * int(20 * frac) + "." * (20 - int(20 * frac))
        eta_text = _clock(eta) if eta == eta else "?"
        line = (f"{self.label} [{bar}] {self.done}/{self.total}  elapsed {_clock(elapsed)}  "
                f"ETA {eta_text}{'  ' + note if note else ''}")
        if self.tty:
            self.stream.write("\r" + line + "\x1b[K")
            if self.done >= self.total:
                self.stream.write("\n")
        else:
            decile = int(10 * frac)
            if decile == self._last_decile and self.done < self.total:
                return
            self._last_decile = decile
            self.stream.write(line + "\n")
        self.stream.flush()
