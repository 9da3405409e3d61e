"""Progress of long runs (reproduce, sweeps, compare): a tqdm bar in a terminal, plain lines in
a log file (one per step, no carriage-return runs), nothing when disabled."""

from __future__ import annotations

import sys
import time


class Progress:
    """``Progress(total, desc)``; ``step(label, n=1)`` after each unit of work; ``close()``
    (or use as a context manager)."""

    def __init__(self, total: int, desc: str = "", enabled: bool = True):
        self.total, self.desc, self.enabled = int(total), desc, bool(enabled)
        self.n, self.t0, self._bar = 0, time.perf_counter(), None
        if self.enabled and _tty():
            from tqdm import tqdm

            self._bar = tqdm(total=self.total, desc=desc, file=sys.stderr, leave=True,
                             dynamic_ncols=True)

    def step(self, label: str = "", n: int = 1) -> None:
        """Advance by ``n``, showing ``label``."""
        self.n += n
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.set_postfix_str(label[:40], refresh=False)
            self._bar.update(n)
        else:
            sys.stderr.write(f"{self.desc} {self.n}/{self.total} {time.perf_counter() - self.t0:6.1f} s"
                             + (f"  {label}" if label else "") + "\n")
            sys.stderr.flush()

    def close(self) -> None:
        """Finish the bar (a no-op for lines)."""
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
