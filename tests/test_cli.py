"""The console script as a user meets it: failures are one line on stderr with an honest exit
status, never a traceback; `methods --markdown` works on a plain install."""

from __future__ import annotations

import subprocess
import sys

import pytest


def _run(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "forcealloc.cli", *args], capture_output=True,
                          text=True, timeout=timeout)


@pytest.mark.parametrize("args,status,words", [
    (["compare", "--case", "Z"], 2, "case must be one of"),
    (["compare", "--methods", "bogus"], 2, "unknown method 'bogus'"),
    (["reproduce", "--only", "nomatch"], 2, "matches no reproduction"),
    (["sweep", "/nonexistent/study.toml"], 2, "does not exist"),
])
def test_failures_are_one_line_with_an_exit_status(args, status, words, tmp_path):
    proc = _run(*args)
    assert proc.returncode == status, proc.stderr
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("forcealloc: error: "), proc.stderr
    assert words in err[0]
    assert "Traceback" not in proc.stderr


def test_an_os_error_of_a_run_is_one_line_with_status_1(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    proc = _run("reproduce", "--only", "Chen Fig. 5", "--quick", "--no-progress",
                "--out", str(blocker / "sub"))
    assert proc.returncode == 1, proc.stderr
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("forcealloc: error: ") and "Traceback" not in proc.stderr


def test_methods_markdown_needs_no_tabulate():
    proc = _run("methods", "--markdown")
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert lines[0].startswith("| name | kind |") and lines[1].startswith("|---|")
    assert any("| socp_cone |" in line for line in lines)
