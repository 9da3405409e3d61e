"""The progress display: a tqdm bar in a terminal, one plain line per step in a log file,
nothing when disabled."""

from __future__ import annotations

import io
import sys

from forcealloc import _progress


def test_lines_in_a_log_and_a_bar_in_a_terminal(monkeypatch):
    log = io.StringIO()
    monkeypatch.setattr(sys, "stderr", log)
    with _progress.Progress(3, "reproduce") as bar:
        for k in range(3):
            bar.step(f"part {k}")
    lines = log.getvalue().splitlines()
    assert len(lines) == 3 and lines[-1].startswith("reproduce 3/3") and "\r" not in log.getvalue()

    term = io.StringIO()
    monkeypatch.setattr(sys, "stderr", term)
    monkeypatch.setattr(_progress, "_tty", lambda: True)
    with _progress.Progress(3, "sweep") as bar:
        for _ in range(3):
            bar.step("x")
    out = term.getvalue()
    assert "\r" in out and "3/3" in out and "sweep" in out          # tqdm's redrawn bar

    quiet = io.StringIO()
    monkeypatch.setattr(sys, "stderr", quiet)
    with _progress.Progress(3, "compare", enabled=False) as bar:
        bar.step("x")
    assert quiet.getvalue() == ""


def test_heartbeat_fills_a_long_step_with_lines_saying_what_runs(monkeypatch):
    """A step that takes minutes (a first run compiling) still shows a line every ``every``
    seconds, with the status it is given; steps shown meanwhile reset the clock."""
    import time

    log = io.StringIO()
    monkeypatch.setattr(sys, "stderr", log)
    state = {"label": "compiling conic.contact_ipm._solve_all"}
    with _progress.Progress(2, "reproduce") as bar:
        bar.say("reproduce: 2 reproduction(s)")
        bar.heartbeat(lambda: state["label"], every=0.25)
        time.sleep(1.2)
        beats = [ln for ln in log.getvalue().splitlines() if "contact_ipm" in ln]
        assert 2 <= len(beats) <= 6, log.getvalue()
        assert all(ln.startswith("reproduce 0/2") for ln in beats)
        state["label"] = "running Chen Fig. 5"
        bar.step("one")
        time.sleep(0.6)
    lines = log.getvalue().splitlines()
    assert lines[0] == "reproduce: 2 reproduction(s)"
    assert any(ln.startswith("reproduce 1/2") and ln.endswith("running Chen Fig. 5") for ln in lines)
    n = len(lines)
    time.sleep(0.6)                                  # closed: the heartbeat stopped
    assert len(log.getvalue().splitlines()) == n


def test_compile_watch_names_the_kernel_being_compiled():
    """The listener sees a numba compilation start and end (a fresh kernel, not cached)."""
    import threading
    import time

    from numba import njit

    from forcealloc._coldstart import CompileWatch

    @njit(cache=False)
    def _fresh_kernel(x):
        s = 0.0
        for k in range(x.shape[0]):
            s += x[k] ** 2
        return s

    import numpy as np

    seen = []
    with CompileWatch() as watch:
        t = threading.Thread(target=lambda: [seen.append(watch.describe()) or time.sleep(0.001)
                                             for _ in range(3000) if not watch.done])
        t.start()
        assert _fresh_kernel(np.ones(3)) == 3.0
        t.join()
        assert watch.done == 1 and watch.current is None and watch.seconds > 0
    assert any("_fresh_kernel" in s for s in seen), seen[:3]
    _fresh_kernel(np.ones(3, dtype=np.int64))        # after the block: no longer counted
    assert watch.done == 1


def test_a_fresh_cache_is_reported_as_the_whole_set_of_kernels(tmp_path):
    """With an empty numba cache every fast-path kernel counts as not compiled, and the cache
    folder is the one numba was given (where an installed package writes its kernels)."""
    import os
    import subprocess

    code = ("import forcealloc as fa; fa.method_names(); from forcealloc import _coldstart as c; "
            "k, n = c.uncompiled(); print(k, n); print(c.cache_folders()[0])")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert out.returncode == 0, out.stderr
    counts, folder = out.stdout.splitlines()
    k, n = map(int, counts.split())
    assert k == n > 10 and folder.startswith(str(tmp_path))
