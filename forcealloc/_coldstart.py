"""The first run's compilation of the fast-path kernels: how much of it is still to do, and
what is compiling now.

The fast paths are numba kernels compiled on first call and cached on disk (``cache=True``:
next to the sources where that folder is writable — an editable install — and otherwise in
numba's per-user cache, ``NUMBA_CACHE_DIR`` or ``~/.cache/numba``, so an installed package
caches too).  A fresh install compiles them once, 1–2 min of CPU here; every later process
loads them in well under a second.  ``forcealloc reproduce`` uses this module to say so
before it starts, and to name the kernel being compiled while its first steps wait on it.

Reading numba's cache index goes through numba internals (``Dispatcher._cache``); where they
differ from what is expected the answers are ``None`` ("unknown"), never an error.
"""

from __future__ import annotations

import sys
import threading
import time
from typing import Any

__all__ = ["kernels", "uncompiled", "cache_folders", "CompileWatch"]


def kernels() -> list[Any]:
    """The cached numba dispatchers of the imported ``forcealloc`` modules (the fast-path
    kernels of the methods loaded so far)."""
    if "numba" not in sys.modules:
        return []
    from numba.core.dispatcher import Dispatcher

    seen: dict[int, Any] = {}
    for name, module in list(sys.modules.items()):
        if not name.startswith("forcealloc.") or module is None:
            continue
        for value in list(vars(module).values()):
            if isinstance(value, Dispatcher) and getattr(value, "_cache", None) is not None \
                    and type(value._cache).__name__ != "NullCache":
                seen[id(value)] = value
    return list(seen.values())


def _cached(dispatcher: Any) -> bool | None:
    """Whether ``dispatcher`` has a current entry in numba's on-disk cache (None: unknown)."""
    try:
        return bool(dispatcher._cache._cache_file._load_index())
    except Exception:                     # pragma: no cover - other numba internals
        return None


def uncompiled() -> tuple[int, int] | None:
    """(kernels with no current on-disk cache entry, kernels) over :func:`kernels`; None if
    numba's cache cannot be read."""
    ks = kernels()
    states = [_cached(k) for k in ks]
    if any(s is None for s in states):
        return None
    return sum(not s for s in states), len(ks)


def cache_folders() -> list[str]:
    """Where the kernels' cache files go (one folder per source folder, or numba's user cache)."""
    out: list[str] = []
    for k in kernels():
        try:
            path = str(k._cache._cache_path)
        except Exception:                 # pragma: no cover - other numba internals
            continue
        if path not in out:
            out.append(path)
    return out


class CompileWatch:
    """While open, counts the kernels numba compiles in this process and names the one it is
    compiling (``with CompileWatch() as w: ...``; ``w.done``, ``w.current``, ``w.seconds``).
    Nested compilations (a kernel's callees) count under the kernel that started them."""

    def __init__(self) -> None:
        self.done, self.seconds, self.current = 0, 0.0, None
        self._depth: dict[int, int] = {}
        self._start: dict[int, float] = {}
        self._listener = None

    def describe(self) -> str:
        """``compiling <kernel>`` while one compiles, else ``""``."""
        current = self.current
        return f"compiling {current}" if current else ""

    def __enter__(self) -> "CompileWatch":
        try:
            from numba.core import event
        except ImportError:               # pragma: no cover - numba is a dependency
            return self
        watch = self

        class _Listener(event.Listener):
            def on_start(self, ev: Any) -> None:
                t = threading.get_ident()
                depth = watch._depth.get(t, 0)
                if depth == 0:
                    watch._start[t] = time.perf_counter()
                    f = getattr(ev.data.get("dispatcher"), "py_func", None)
                    watch.current = (f"{f.__module__.removeprefix('forcealloc.')}.{f.__qualname__}"
                                     if f is not None else "a kernel")
                watch._depth[t] = depth + 1

            def on_end(self, ev: Any) -> None:
                t = threading.get_ident()
                watch._depth[t] = depth = watch._depth.get(t, 1) - 1
                if depth == 0:
                    watch.done += 1
                    watch.seconds += time.perf_counter() - watch._start.pop(t, time.perf_counter())
                    watch.current = None

        self._listener = _Listener()
        event.register("numba:compile", self._listener)
        return self

    def __exit__(self, *exc: Any) -> None:
        if self._listener is not None:
            from numba.core import event

            event.unregister("numba:compile", self._listener)
            self._listener = None
