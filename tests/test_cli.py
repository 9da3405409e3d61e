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
    (["compare", "--out", "/nonexistent-dir/x.csv", "--methods", "pseudo_inverse"], 2,
     "does not exist"),
    (["compare", "--methods", "bogus"], 2, "unknown method 'bogus'"),
    (["reproduce", "--only", "nomatch"], 2, "matches no reproduction"),
    (["sweep", "/nonexistent/study.toml"], 2, "does not exist"),
    # a gait the robot does not walk, a flag of another robot: refused, never ignored
    (["compare", "--robot", "chen", "--gait", "wave"], 2, "walks the crawl"),
    (["compare", "--robot", "go1", "--case", "I"], 2, "--case applies to --robot chen only"),
    (["compare", "--robot", "chen", "--speed", "1.0"], 2, "--speed applies to --robot jung_baek"),
    (["compare", "--robot", "go1", "--duty-factor", "0.7"], 2, "--duty-factor applies to --robot"),
])
def test_failures_are_one_line_with_an_exit_status(args, status, words, tmp_path):
    proc = _run(*args)
    assert proc.returncode == status, proc.stderr
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("forcealloc: error: "), proc.stderr
    assert words in err[0]
    assert "Traceback" not in proc.stderr


def test_output_paths_are_checked_before_work_and_os_errors_are_status_1(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    proc = _run("reproduce", "--only", "Chen Fig. 5", "--quick", "--no-progress",
                "--out", str(blocker / "sub"))
    assert proc.returncode == 2 and "is a file, not a folder" in proc.stderr, proc.stderr
    # an OS error the checks cannot foresee (/proc refuses new folders): one line, status 1
    proc = _run("reproduce", "--only", "Chen Fig. 5", "--quick", "--no-progress",
                "--out", "/proc/forcealloc-test")
    assert proc.returncode == 1, proc.stderr
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("forcealloc: error: ") and "Traceback" not in proc.stderr


def test_methods_markdown_needs_no_tabulate():
    proc = _run("methods", "--markdown")
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert lines[0].startswith("| name | kind |") and lines[1].startswith("|---|")
    assert any("| socp_cone |" in line for line in lines)


@pytest.mark.parametrize("args,words", [
    (["compare", "--speed", "nan"], "not a finite number"),
    (["compare", "--duty-factor", "5"], "must be < 1"),
    (["compare", "--duty-factor", "1.0"], "must be < 1"),     # the help says 1/2 <= β < 1
    (["compare", "--duty-factor", "0.4"], "must be >= 0.5"),
    (["compare", "--samples", "-5"], "must be >= 2"),
    (["compare", "--samples", "0"], "must be >= 2"),
    (["bench", "--samples", "0"], "must be >= 1"),
])
def test_numbers_are_checked_when_parsed(args, words):
    proc = _run(*args)
    assert proc.returncode == 2 and words in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.parametrize("content,words", [
    (b"\x00\x01\xff\xfe", "not"),
    (b'study = "walkable_mu_crawl"\noptions = 5\n[grid]\ncase = ["I"]\n', "options must be a table"),
])
def test_bad_sweep_configs_are_one_line(tmp_path, content, words):
    cfg = tmp_path / "study.toml"
    cfg.write_bytes(content)
    for target in (cfg, tmp_path):                     # the file, and a folder given instead
        proc = _run("sweep", str(target), "--out", str(tmp_path / "r.parquet"))
        assert proc.returncode == 2, proc.stderr
        err = proc.stderr.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("forcealloc: error: ")
    assert words in _run("sweep", str(cfg)).stderr


def test_help_has_a_description_and_an_example_per_command():
    top = _run("--help").stdout
    assert "Example:" in top and "``" not in top
    for cmd in ("reproduce", "compare", "sweep", "bench", "methods", "solve-demo"):
        out = _run(cmd, "--help").stdout
        assert "Example:" in out, cmd
    assert "[grid]" in _run("sweep", "--help").stdout


def test_a_sweep_with_failed_points_exits_1_and_logs_progress_as_lines(tmp_path):
    """A point that fails when it runs (a stroke the pantograph cannot reach) — a config
    the checks cannot refuse beforehand."""
    cfg = tmp_path / "study.toml"
    cfg.write_text('study = "walkable_mu_wave"\n[grid]\nspeed = [0.8]\nduty_factor = [0.5]\n'
                   'stroke = [0.77, 5.0]\nmethod = ["pseudo_inverse"]\n[options]\nsamples = 24\n')
    proc = _run("sweep", str(cfg), "--out", str(tmp_path / "r.parquet"))
    assert proc.returncode == 1, proc.stderr
    assert "1 of 2 points failed" in proc.stderr
    assert "\r" not in proc.stderr                     # stderr is a file here, not a terminal
    assert sum(line.startswith("sweep ") and "/2 " in line for line in proc.stderr.splitlines()) >= 1
    assert "already stored" not in proc.stderr          # nothing was: a fresh sweep


@pytest.mark.parametrize("content,words", [
    ('study = "nope"\n[grid]\nx = [1]\n', "study must be one of"),
    ('study = "walkable_mu_crawl"\n', "[grid] table"),
    ('study = "walkable_mu_crawl"\n[grid\n', "not valid TOML"),
    # refused before the first point (they ran every point and exited 1):
    ('study = "walkable_mu_crawl"\n[grid]\ncase = ["I"]\nmethdo = ["qp_pyramid"]\n',
     "methdo, which walkable_mu_crawl does not take"),
    ('study = "walkable_mu_crawl"\n[grid]\ncase = ["I"]\nmethod = ["qp_pyramid"]\n'
     '[options]\nrtol = nan\n', "rtol = nan"),
    ('study = "walkable_mu_crawl"\n[grid]\ncase = ["I"]\nmethod = ["qp_pyramid", "bogus"]\n',
     "unknown method 'bogus'"),
    ('study = "walkable_mu_crawl"\n[grid]\ncase = ["III"]\nmethod = ["qp_pyramid"]\n', "case = 'III'"),
    ('study = "walkable_mu_crawl"\n[grid]\ncase = []\nmethod = ["qp_pyramid"]\n', "non-empty list"),
    ('study = "walkable_mu_crawl"\n[grid]\ncase = ["I"]\n', "needs method"),
    ('study = "walkable_mu_wave"\n[grid]\nspeed = [0.8]\nduty_factor = [1.5]\n'
     'method = ["pseudo_inverse"]\n', "duty_factor = 1.5"),
])
def test_config_errors_are_usage_errors(tmp_path, content, words):
    cfg = tmp_path / "study.toml"
    cfg.write_text(content)
    proc = _run("sweep", str(cfg), "--out", str(tmp_path / "r.parquet"))
    assert proc.returncode == 2 and words in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "r.parquet.parts").exists()      # no work was started


def test_compare_out_naming_a_folder_fails_before_work(tmp_path):
    proc = _run("compare", "--out", str(tmp_path), "--methods", "pseudo_inverse")
    assert proc.returncode == 2 and "is a folder" in proc.stderr


def test_an_unreachable_scheduler_is_one_line(tmp_path):
    cfg = tmp_path / "study.toml"
    cfg.write_text('study = "walkable_mu_crawl"\n[grid]\ncase = ["I"]\nmethod = ["qp_pyramid"]\n')
    proc = _run("sweep", str(cfg), "--scheduler", "tcp://127.0.0.1:9", "--out",
                str(tmp_path / "r.parquet"), timeout=120)
    assert proc.returncode == 1, proc.stderr
    assert proc.stderr.strip().splitlines()[-1].startswith("forcealloc: error: ")
    assert "Traceback" not in proc.stderr


def test_ctrl_c_is_one_line_and_status_130(tmp_path):
    import signal
    import time

    cfg = tmp_path / "study.toml"
    cfg.write_text('study = "walkable_mu_crawl"\n[grid]\ncase = ["I", "II", "fig5"]\n'
                   'method = ["compact_dual_lp", "jung_baek_opt", "socp_cone"]\n')
    proc = subprocess.Popen([sys.executable, "-m", "forcealloc.cli", "sweep", str(cfg), "--out",
                             str(tmp_path / "r.parquet"), "--no-progress"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    parts = tmp_path / "r.parquet.parts"
    t0 = time.time()
    while not parts.exists() and time.time() - t0 < 120:   # the sweep has started
        time.sleep(0.05)
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert err.strip().splitlines() == ["forcealloc: interrupted"]


def test_reproduce_imports_cvxpy_without_jax_and_loses_no_solver():
    """The CLI imports CVXPY with jax refused where mpax (the only solver that needs it) is
    absent: the same installed solvers as a plain ``import cvxpy``, no jax loaded — also not
    later, at the first solve through CVXPY — and jax still importable afterwards."""
    pytest.importorskip("jax")
    import importlib.util

    if importlib.util.find_spec("mpax") is not None:
        pytest.skip("mpax is installed: CVXPY's probe needs jax, nothing is refused")
    plain = subprocess.run([sys.executable, "-c", "import cvxpy.reductions.solvers.defines as d; "
                            "print(sorted(d.INSTALLED_SOLVERS))"], capture_output=True, text=True)
    code = ("import sys; from forcealloc.cli import _freeze_imports; _freeze_imports(); "
            "import cvxpy.reductions.solvers.defines as d; print(sorted(d.INSTALLED_SOLVERS)); "
            "import forcealloc as fa; s = fa.solve(fa.examples.random_sequence(1, seed=3)[0], 'compact_dual_lp'); "
            "print(s.status, 'jax' in sys.modules); import jax; print(jax.numpy.ones(2).sum())")
    ours = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert plain.returncode == 0 and ours.returncode == 0, ours.stderr
    lines = ours.stdout.splitlines()
    assert lines[0] == plain.stdout.strip() and "HIGHS" in lines[0]
    assert lines[1] == "optimal False" and lines[2] == "2.0"


def test_compare_on_a_real_robot_takes_only_its_gaits():
    """A real robot walks the crawl or the trot; --gait wave was silently a trot before."""
    from forcealloc.cli import _URDF_ROBOTS
    from forcealloc.robots.urdf import KNOWN_ROBOTS

    assert set(_URDF_ROBOTS) == set(KNOWN_ROBOTS)
    proc = subprocess.run([sys.executable, "-m", "forcealloc.cli", "compare", "--robot", "go1",
                           "--gait", "wave", "--samples", "4"], capture_output=True, text=True)
    assert proc.returncode == 2 and "crawl or trot" in proc.stderr
    assert proc.stderr.startswith("forcealloc: error: ")


def test_the_reproduce_summary_fits_a_terminal():
    """Every verdict of the committed run as lines of at most 100 characters (they reached 302),
    with the paper's value and ours for each row."""
    from pathlib import Path

    import pandas as pd

    from forcealloc.cli import _summary

    df = pd.read_csv(Path(__file__).parents[1] / "benchmarks/results/reproduce/verdicts.csv")
    lines = _summary(df)
    assert max(map(len, lines)) <= 100
    text = "\n".join(lines)
    for r in df.itertuples():
        assert r.figure in text and str(r.verdict) in text
