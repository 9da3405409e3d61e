"""fa.sweep serially and on a real Dask LocalCluster; errors reported; resume recomputes nothing."""

from __future__ import annotations

import json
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
    written = fa.sweep.__globals__["_read_parts"](out)[0]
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
