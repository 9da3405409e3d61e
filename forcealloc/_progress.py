"""Progress of long runs (reproduce, sweeps, compare): a tqdm bar in a terminal, plain lines in
a log file (one per step, no carriage-return runs), nothing when disabled.

A step can take minutes (the first run of ``forcealloc reproduce`` compiles the fast-path
kernels before its first step ends), so :meth:`Progress.heartbeat` adds a line — or a bar
refresh — every ``every`` seconds in which no step was shown, saying what the run is doing.
"""

from __future__ import annotations

import sys
import threading
import time
from typing import Callable


class Progress:
    """``Progress(total, desc)``; ``step(label, n=1)`` after each unit of work; ``close()``
    (or use as a context manager)."""

    def __init__(self, total: int, desc: str = "", enabled: bool = True):
        self.total, self.desc, self.enabled = int(total), desc, bool(enabled)
        self.n, self.t0, self._bar = 0, time.perf_counter(), None
        self._lock = threading.Lock()
        self._last = self.t0                      # when a line was last written
        self._stop: threading.Event | None = None
        if self.enabled and _tty():
            from tqdm import tqdm

            self._bar = tqdm(total=self.total, desc=desc, file=sys.stderr, leave=True,
                             dynamic_ncols=True)

    def step(self, label: str = "", n: int = 1) -> None:
        """Advance by ``n``, showing ``label``."""
        with self._lock:
            self.n += n
            if not self.enabled:
                return
            if self._bar is not None:
                self._bar.set_postfix_str(label[:40], refresh=False)
                self._bar.update(n)
            else:
                self._line(label)

    def say(self, text: str) -> None:
        """One line of its own (above the bar in a terminal), e.g. what a slow phase does."""
        with self._lock:
            if not self.enabled:
                return
            if self._bar is not None:
                self._bar.write(text, file=sys.stderr)
            else:
                sys.stderr.write(text + "\n")
                sys.stderr.flush()
            self._last = time.perf_counter()

    def heartbeat(self, status: Callable[[], str], every: float = 10.0) -> None:
        """From now until :meth:`close`: whenever ``every`` seconds pass without a line, one
        more, ``desc n/total  t s  status()`` (in a terminal, the bar's label and a redraw).
        ``status`` runs on a daemon thread; an exception in it shows as the label instead."""
        if not self.enabled or self._stop is not None:
            return
        self._stop = stop = threading.Event()

        def beat() -> None:
            while not stop.wait(min(1.0, every)):
                with self._lock:
                    if stop.is_set() or time.perf_counter() - self._last < every:
                        continue
                    try:
                        label = status()
                    except Exception as exc:   # pragma: no cover - a status that fails
                        label = f"({type(exc).__name__}: {exc})"
                    if self._bar is not None:
                        self._bar.set_postfix_str(label[:60], refresh=True)
                        self._last = time.perf_counter()
                    else:
                        self._line(label)

        threading.Thread(target=beat, name=f"{self.desc or 'progress'}-heartbeat",
                         daemon=True).start()

    def _line(self, label: str) -> None:
        sys.stderr.write(f"{self.desc} {self.n}/{self.total} {time.perf_counter() - self.t0:6.1f} s"
                         + (f"  {label}" if label else "") + "\n")
        sys.stderr.flush()
        self._last = time.perf_counter()

    def close(self) -> None:
        """Stop the heartbeat; finish the bar (a no-op for lines)."""
        if self._stop is not None:
            self._stop.set()
        with self._lock:
            if self._bar is not None:
                self._bar.close()
                self._bar = None

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _tty() -> bool:
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):  # pragma: no cover - a closed or odd stream
        return False
