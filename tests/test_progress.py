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
