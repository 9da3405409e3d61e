"""fa.sweep serially and on a real Dask LocalCluster; errors reported; resume recomputes nothing."""

from __future__ import annotations

import importlib
import json
import time
import subprocess
import sys

import pandas as pd
import pytest

import forcealloc as fa

GRID = {"case": ["I", "II"], "method": ["socp_cone", "chen_reduced_qp", "pseudo_inverse"]}


def crawl_point(case, method):
    """A small real study: required and walkable μ of a method over a short Chen crawl."""
    from forcealloc.studies import walkable_mu_crawl

    return walkable_mu_crawl(case, method, samples=20, rtol=5e-2)


def maybe_fail(x, y):
    if x == 2 and y == "b":
        raise ValueError("this point is broken on purpose")
    return {"product": x * len(y)}


def counted(x, log):
    with open(log, "a") as fh:
        fh.write(json.dumps(x) + "\n")
    return {"square": x * x}


class Interrupt(BaseException):
    """Stands in for Ctrl-C: not an Exception, so the sweep does not catch it."""


def interrupted_at(x, log, stop):
    if x == stop:
        raise Interrupt()
    return counted(x, log)


@pytest.fixture(scope="module")
def client():
    distributed = pytest.importorskip("dask.distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       host="127.0.0.1", dashboard_address="127.0.0.1:0")
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


def test_grid_order_and_columns():
    df = fa.sweep(maybe_fail, {"x": [1, 2], "y": ["a", "b"]}, progress=False)
    assert list(df.columns[:2]) == ["x", "y"]
    assert df[["x", "y"]].values.tolist() == [[1, "a"], [1, "b"], [2, "a"], [2, "b"]]
    assert df["product"].iloc[:3].tolist() == [1, 1, 2]


def test_a_failing_point_is_reported_and_the_rest_complete():
    df = fa.sweep(maybe_fail, {"x": [1, 2], "y": ["a", "b"]}, progress=False)
    assert len(df) == 4
    bad = df[df.error != ""]
    assert len(bad) == 1 and "ValueError: this point is broken on purpose" in bad.error.iloc[0]
    assert (df.error == "").sum() == 3


def test_serial_and_local_cluster_give_equal_tables(client):
    serial = fa.sweep(crawl_point, GRID, progress=False)
    dist = fa.sweep(crawl_point, GRID, client=client, progress=False, chunk=1)
    cols = [c for c in serial.columns if c != "seconds"]
    pd.testing.assert_frame_equal(serial[cols], dist[cols])
    assert (serial.error == "").all()


def test_errors_on_the_cluster_too(client):
    df = fa.sweep(maybe_fail, {"x": [1, 2, 3], "y": ["a", "b"]}, client=client, progress=False)
    assert len(df) == 6 and (df.error != "").sum() == 1


def test_resume_recomputes_nothing_already_written(tmp_path):
    log = tmp_path / "calls.log"
    out = tmp_path / "res.parquet"
    grid = {"x": list(range(6)), "log": [str(log)]}
    with pytest.raises(Interrupt):
        fa.sweep(interrupted_at, {**grid, "stop": [3]}, progress=False, out=out)
    written = fa.sweep.__globals__["_read_parts"](out, ["x", "log"])
    assert sorted(written.x) == [0, 1, 2]                       # partial results are on disk
    calls_before = log.read_text().split()
    df = fa.sweep(counted, grid, progress=False, out=out, resume=True)
    calls_after = log.read_text().split()
    new = calls_after[len(calls_before):]
    assert sorted(map(int, new)) == [3, 4, 5]                   # only the missing points
    assert df.x.tolist() == list(range(6)) and df.square.tolist() == [x * x for x in range(6)]
    assert pd.read_parquet(out).x.tolist() == list(range(6))


def test_sweep_cli_with_toml_and_resume(tmp_path):
    cfg = tmp_path / "study.toml"
    cfg.write_text('study = "walkable_mu_crawl"\n[grid]\ncase = ["II"]\nmethod = ["socp_cone", "pseudo_inverse"]\n'
                   "[options]\nsamples = 20\nrtol = 0.05\n")
    out = tmp_path / "r.parquet"
    cmd = [sys.executable, "-m", "forcealloc.cli", "sweep", str(cfg), "--out", str(out), "--no-progress"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    df = pd.read_parquet(out)
    assert df.method.tolist() == ["socp_cone", "pseudo_inverse"]
    assert (df.error == "").all() and df.walkable_mu.notna().all()
    proc = subprocess.run(cmd + ["--resume"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0 and "2 points, 0 with errors" in proc.stdout


def test_bad_grid_and_config(tmp_path):
    with pytest.raises(fa.ProblemError):
        fa.sweep(counted, {}, progress=False)
    with pytest.raises(fa.ProblemError, match="empty"):
        fa.sweep(counted, {"x": []}, progress=False)
    from forcealloc.studies import load_config

    bad = tmp_path / "bad.toml"
    bad.write_text('study = "nope"\n[grid]\nx = [1]\n')
    with pytest.raises(fa.ProblemError, match="study must be one of"):
        load_config(bad)


def mixed(x):
    return {"value": "text" if x == 1 else x * 0.5, "count": x}


def _written(tmp_path, points):
    """A finished sweep of ``counted`` in chunks of 2 with parts on disk: (log, out, grid,
    table, part files)."""
    log, out = tmp_path / "calls.log", tmp_path / "res.parquet"
    grid = {"x": list(range(points)), "log": [str(log)]}
    clean = fa.sweep(counted, grid, progress=False, out=out, chunk=2)
    return log, out, grid, clean, sorted((tmp_path / "res.parquet.parts").glob("part-*.parquet"))


def test_damaged_parts_are_recomputed_and_nothing_else(tmp_path):
    log, out, grid, clean, parts = _written(tmp_path, 8)
    assert len(parts) == 4 and len({p.name for p in parts}) == 4
    held = [pd.read_parquet(p).x.tolist() for p in parts]
    parts[0].write_bytes(b"")                                    # zero bytes
    parts[1].write_bytes(parts[1].read_bytes()[: len(parts[1].read_bytes()) // 2])  # truncated
    (parts[0].parent / "part-junk.parquet.tmp").write_bytes(b"half-written")
    before = len(log.read_text().split())
    df = fa.sweep(counted, grid, progress=False, out=out, resume=True, chunk=2)
    again = sorted(map(int, log.read_text().split()[before:]))
    assert again == sorted(held[0] + held[1])                    # exactly the damaged points
    pd.testing.assert_frame_equal(df.drop(columns="seconds"), clean.drop(columns="seconds"))
    assert not list(parts[0].parent.glob("*.tmp"))


def test_results_of_mixed_types_consolidate_as_text(tmp_path):
    out = tmp_path / "mixed.parquet"
    df = fa.sweep(mixed, {"x": [0, 1, 2, 3]}, progress=False, out=out, chunk=1)
    assert df.value.tolist() == ["0.0", "text", "1.0", "1.5"]   # one rule: text everywhere
    assert df["count"].tolist() == [0, 1, 2, 3]
    again = fa.sweep(mixed, {"x": [0, 1, 2, 3]}, progress=False, out=out, resume=True)
    pd.testing.assert_frame_equal(again.drop(columns="seconds"), df.drop(columns="seconds"))


@pytest.mark.parametrize("after_parts", [3, 17, 41])
def test_a_killed_sweep_resumes_to_the_clean_table(tmp_path, after_parts):
    """SIGKILL in the middle of a sweep (parts being written), a damaged part on top: the
    resumed table equals a clean run's."""
    import signal
    import time

    log = tmp_path / "calls.log"
    out = tmp_path / "killed.parquet"
    code = (f"import sys; sys.path.insert(0, {str(tmp_path.parent)!r}); "
            "import forcealloc as fa; from test_sweep_helpers import slow_counted; "
            f"fa.sweep(slow_counted, {{'x': list(range(60)), 'log': [{str(log)!r}]}}, "
            f"progress=False, out={str(out)!r}, chunk=1)")
    helpers = tmp_path.parent / "test_sweep_helpers.py"
    helpers.write_text("import json, time\n\ndef slow_counted(x, log):\n    time.sleep(0.03)\n"
                       "    with open(log, 'a') as fh:\n        fh.write(json.dumps(x) + '\\n')\n"
                       "    return {'square': x * x}\n")
    proc = subprocess.Popen([sys.executable, "-c", code])
    parts_dir = tmp_path / "killed.parquet.parts"
    t0 = time.time()
    while len(list(parts_dir.glob("part-*.parquet"))) < after_parts and time.time() - t0 < 120:
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)                  # in the middle of writing parts
    proc.wait()
    parts = sorted(parts_dir.glob("part-*.parquet"))
    assert after_parts <= len(parts) < 60
    parts[-1].write_bytes(parts[-1].read_bytes()[:7])     # and one part damaged on top
    import importlib.util

    spec = importlib.util.spec_from_file_location("test_sweep_helpers", helpers)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["test_sweep_helpers"] = mod
    spec.loader.exec_module(mod)
    grid = {"x": list(range(60)), "log": [str(log)]}
    df = fa.sweep(mod.slow_counted, grid, progress=False, out=out, resume=True, chunk=1)
    clean = fa.sweep(mod.slow_counted, grid, progress=False, out=tmp_path / "clean.parquet")
    pd.testing.assert_frame_equal(df.drop(columns="seconds"), clean.drop(columns="seconds"))
    pd.testing.assert_frame_equal(pd.read_parquet(out).drop(columns="seconds"),
                                  clean.drop(columns="seconds"))


def kills_its_worker(x):
    import os

    if x == 4:
        os._exit(1)                      # the worker process dies, as a segfault would
    return {"double": 2 * x}


def test_only_the_point_that_kills_its_worker_fails(client):
    df = fa.sweep(kills_its_worker, {"x": list(range(6))}, client=client, progress=False,
                  chunk=3, retries=0)
    assert df.x.tolist() == list(range(6))
    bad = df.error != ""
    assert bad.tolist() == [x == 4 for x in range(6)]             # chunk-mates 3 and 5 succeed
    assert "worker failure" in df.error[4]
    assert df.double[~bad].tolist() == [0, 2, 4, 6, 10]


def test_a_cluster_left_without_workers_fails_the_sweep_instead_of_waiting_forever(
        tmp_path, monkeypatch):
    """A CI run hung here: a nanny that cannot restart a killed worker under load leaves the
    cluster with none, and the pending points waited forever.  With no worker for
    WORKERLESS_GRACE the sweep raises, saying what to do; what was done is stored."""
    distributed = pytest.importorskip("dask.distributed")
    S = importlib.import_module("forcealloc.sweep")      # fa.sweep is the function

    monkeypatch.setattr(S, "WORKERLESS_GRACE", 3.0)
    cluster = distributed.LocalCluster(n_workers=0, processes=True, host="127.0.0.1",
                                       dashboard_address="127.0.0.1:0")
    try:
        with distributed.Client(cluster) as c:
            t0 = time.monotonic()
            with pytest.raises(fa.SolverError, match="no worker for 3 s.*resume=True"):
                fa.sweep(kills_its_worker, {"x": [1, 2]}, client=c, progress=False,
                         out=tmp_path / "r.parquet")
            assert time.monotonic() - t0 < 60
    finally:
        cluster.close()


def test_the_manifest_records_the_grid(tmp_path):
    out = tmp_path / "r.parquet"
    log = tmp_path / "calls.log"
    fa.sweep(counted, {"x": [1, 2], "log": [str(log)]}, progress=False, out=out)
    manifest = json.loads((tmp_path / "r.parquet.parts" / "manifest.json").read_text())
    assert manifest["parameters"] == ["x", "log"] and manifest["points"] == 2


def test_an_interrupt_dropped_inside_a_gc_callback_still_stops_the_sweep(capsys):
    """A Ctrl-C that lands in a garbage-collection callback (jax installs one) is raised
    there, printed as "Exception ignored" and dropped by Python; the serial sweep records
    every SIGINT and stops before the next point, without that message."""
    import gc
    import signal

    calls, fired = [], []

    def in_gc(phase, info):
        if phase == "start" and len(calls) == 2 and not fired:
            fired.append(True)
            signal.raise_signal(signal.SIGINT)
            fired.append(sum(range(10)))            # bytecode: the handler runs in here

    def fn(k):
        calls.append(k)
        if k == 1:
            gc.collect()
        return {"k": k}

    gc.callbacks.append(in_gc)
    try:
        with pytest.raises(KeyboardInterrupt):
            fa.sweep(fn, {"k": [0, 1, 2, 3]}, progress=False)
    finally:
        gc.callbacks.remove(in_gc)
    assert fired and calls == [0, 1]
    assert "Exception ignored" not in capsys.readouterr().err
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler     # restored


def test_an_out_that_cannot_be_written_is_refused_before_any_point(tmp_path):
    """sweep(out=<a directory>) ran every point and then failed to write; out=<file>/x.parquet
    too — both are refused before the first evaluation."""
    log = tmp_path / "calls.log"
    afile = tmp_path / "plain.txt"
    afile.write_text("x")
    for out, words in ((tmp_path, "is a directory"), (afile / "x.parquet", "which is a file")):
        with pytest.raises(fa.ProblemError, match=words):
            fa.sweep(counted, {"x": [1, 2], "log": [str(log)]}, progress=False, out=out)
    assert not log.exists()                                     # nothing was evaluated


def test_a_foreign_file_under_a_parts_name_is_not_merged_on_resume(tmp_path):
    log, out, grid, clean, parts = _written(tmp_path, 4)
    held = pd.read_parquet(parts[0])
    foreign = held.assign(extra=1.5)                    # the right rows, one column too many
    foreign.to_parquet(parts[0], index=False)
    before = len(log.read_text().split())
    df = fa.sweep(counted, grid, progress=False, out=out, resume=True, chunk=2)
    again = sorted(map(int, log.read_text().split()[before:]))
    assert again == sorted(held.x.tolist())             # its points were computed again
    assert "extra" not in df.columns
    pd.testing.assert_frame_equal(df.drop(columns="seconds"), clean.drop(columns="seconds"))
