"""``fa.sweep``: evaluate a function over a parameter grid, serially or on a Dask cluster.

``sweep(fn, grid)`` calls ``fn(**point)`` for every point of the Cartesian product of
``grid`` (a dict name → values, in that order) and returns one row per point: the point's
values, then what ``fn`` returned (a dict), then ``error`` (empty when it succeeded).

* Serially without a client; with a ``dask.distributed.Client`` the points are submitted in
  chunks (at most ``chunk`` tasks in flight), results are gathered back into grid order, a
  task whose worker dies is retried (``retries``), and a point that still fails is reported in
  its row — never dropped.  An exception raised *by fn* is not retried: it is the point's
  answer (``error`` = its type and message).
* With ``out=`` every finished chunk is written at once, atomically (a temporary file, then a
  rename), as ``<out>.parts/part-<first point>-<points>-<digest>.parquet`` — named by the grid
  points it holds, so no part ever overwrites another — and the whole table is consolidated
  into ``out`` at the end; ``resume=True`` reads the parts already written and evaluates only
  the points that are missing: an interrupted or killed sweep loses nothing and recomputes
  nothing, and a damaged part (zero bytes, truncated, unreadable, left half-written) is
  deleted and its points computed again.  ``manifest.json`` in the parts folder records the
  grid of the latest run (parameters, number of points, a digest of the points); the parts
  themselves are matched to grid points by their values, so a resume with a changed grid
  keeps what still belongs to it.
* Results of mixed types: a result column that is not a number (or missing) at every point
  is stored as text everywhere (``str`` of each value), so any mix consolidates.
* A chunk whose worker dies after every retry is retried point by point, so only the point
  that kills its worker is reported as failed, not its chunk-mates.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

from ._progress import Progress
from .errors import ForceAllocError, ProblemError, SolverError

__all__ = ["sweep", "grid_points"]


def grid_points(grid: Mapping[str, Sequence[Any]]) -> list[dict[str, Any]]:
    """The Cartesian product of ``grid`` as a list of dicts, last key varying fastest."""
    if not isinstance(grid, Mapping) or not grid:
        raise ProblemError("grid must be a non-empty dict {parameter name: list of values}")
    names = list(grid)
    values = []
    for k in names:
        v = grid[k]
        if isinstance(v, (str, bytes)) or not isinstance(v, Iterable):
            v = [v]
        v = list(v)
        if not v:
            raise ProblemError(f"grid[{k!r}] is empty; give at least one value")
        values.append(v)
    return [dict(zip(names, combo)) for combo in itertools.product(*values)]


def _key(point: Mapping[str, Any]) -> str:
    return json.dumps({k: (float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else v)
                       for k, v in point.items()}, sort_keys=True, default=str)


class _Interrupts:
    """Ctrl-C during a serial sweep.  Python raises KeyboardInterrupt wherever the main thread
    is, also inside a garbage-collection callback (jax installs one; CVXPY imports jax when
    it is installed), where the exception is printed as "Exception ignored" and dropped — and
    the sweep ran on to its end.  Inside this guard every SIGINT is recorded, a
    KeyboardInterrupt dropped that way is kept off stderr, and ``check()`` (before each point)
    raises the recorded interrupt.  Outside the main thread, or when SIGINT is not Python's
    own handler, it does nothing."""

    def __enter__(self):
        self.hit, self._prev, self._hook = False, None, None
        prev = signal.getsignal(signal.SIGINT)
        if threading.current_thread() is threading.main_thread() and callable(prev):
            def on_sigint(signum, frame):
                self.hit = True
                prev(signum, frame)

            def unraisable(info, _before=sys.unraisablehook):
                if not (self.hit and isinstance(info.exc_value, KeyboardInterrupt)):
                    _before(info)

            self._prev, self._hook = prev, sys.unraisablehook
            signal.signal(signal.SIGINT, on_sigint)
            sys.unraisablehook = unraisable
        return self

    def check(self) -> None:
        if self.hit:
            raise KeyboardInterrupt

    def __exit__(self, *exc) -> None:
        if self._prev is not None:
            signal.signal(signal.SIGINT, self._prev)
            sys.unraisablehook = self._hook


def _evaluate(fn: Callable, point: dict) -> dict:
    """Run one point; an exception of fn becomes the row's ``error``."""
    t0 = time.perf_counter()
    try:
        res = fn(**point)
        if res is None:
            res = {}
        if not isinstance(res, Mapping):
            res = {"value": res}
        row = {**point, **dict(res), "error": ""}
    except Exception as exc:  # noqa: BLE001 - reported in the table, by design
        row = {**point, "error": f"{type(exc).__name__}: {exc}"}
    row["seconds"] = time.perf_counter() - t0
    return row


def _evaluate_chunk(fn: Callable, points: list[dict]) -> list[dict]:
    return [_evaluate(fn, p) for p in points]


def _parts_dir(out: Path) -> Path:
    return out.with_name(out.name + ".parts")


#: Key of the parquet schema metadata that marks a part as written by :func:`sweep`, with
#: the grid's parameter names.
PART_TAG = b"forcealloc.sweep"


def _part_ok(path: Path, names: list[str]) -> bool:
    """A readable part written by a sweep (its grid may have had more parameters: parts
    are matched to points by their values), with columns for these parameters."""
    import pyarrow.parquet as pq

    try:
        schema = pq.read_schema(path)
    except Exception:  # noqa: BLE001 - unreadable
        return False
    tag = (schema.metadata or {}).get(PART_TAG)
    try:
        ok = tag is not None and isinstance(json.loads(tag).get("parameters"), list)
    except (ValueError, AttributeError):
        return False
    return ok and set(names) | {"error", "seconds"} <= set(schema.names)


def _read_parts(out: Path, names: list[str]):
    """The rows of the parts already written; damaged parts — unreadable, not marked as a part
    as written by a sweep (:data:`PART_TAG`: any other file put under a part's name, whose
    columns merged in would add a column and turn integers into floats), or without these
    parameters' and the ``error`` / ``seconds`` columns — and temporary leftovers are
    deleted (their points are computed again)."""
    import pandas as pd

    d = _parts_dir(out)
    if not d.exists():
        return pd.DataFrame()
    for tmp in d.glob("*.tmp"):
        tmp.unlink()
    frames = []
    for f in sorted(d.glob("part-*.parquet")):
        df = None
        if _part_ok(f, names):
            try:
                df = pd.read_parquet(f)
            except Exception:  # noqa: BLE001 - any unreadable part is recomputed
                df = None
        if df is None:
            f.unlink()
        else:
            frames.append(df)
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def _check_out(out: Path) -> None:
    """``out`` can be written: not a directory, no ancestor a file (checked before any work,
    so a sweep does not run to the end and then fail to write)."""
    if out.is_dir():
        raise ProblemError(f"sweep: out={str(out)!r} is a directory; give a file path such as "
                           f"{str(out / 'results.parquet')!r}")
    for parent in out.parents:
        if parent.exists():
            if not parent.is_dir():
                raise ProblemError(f"sweep: out={str(out)!r} lies inside {str(parent)!r}, which is a "
                                   "file, not a directory")
            break


def _manifest(grid, points) -> dict:
    """What the parts of a sweep belong to: the grid's parameters, its points and a digest."""
    keys = [_key(p) for p in points]
    return {"parameters": list(grid), "points": len(points),
            "digest": hashlib.sha1("\n".join(keys).encode()).hexdigest()}


def _part_name(indices: list[int]) -> str:
    """``part-<first>-<count>-<digest>.parquet``: unique for the set of grid points held."""
    digest = hashlib.sha1(",".join(map(str, sorted(indices))).encode()).hexdigest()[:10]
    return f"part-{min(indices):07d}-{len(indices):05d}-{digest}.parquet"


def _textual(df, names: list[str]):
    """Result columns that are not numbers (or missing) everywhere become text everywhere."""
    import numpy as np
    import pandas as pd

    def is_number(v) -> bool:
        return v is None or (isinstance(v, (int, float, np.number)) and not isinstance(v, bool))

    for c in df.columns:
        if c in names or c == "error" or df[c].dtype != object:
            continue
        col = df[c]
        if col.map(is_number).all():
            df[c] = pd.to_numeric(col)
        else:
            df[c] = col.map(lambda v: "" if v is None or (isinstance(v, float) and math.isnan(v))
                            else str(v))
    return df


def _write_part(parts: Path, batch: list[tuple[int, dict]], names: list[str]) -> None:
    """One finished chunk, atomically: a temporary file renamed into place (results of mixed
    types as text, the rule of the consolidated table)."""
    import pandas as pd

    name = _part_name([i for i, _ in batch])
    rows = [{k: (str(v) if isinstance(v, (dict, list, tuple)) else v) for k, v in r.items()}
            for _, r in batch]
    import pyarrow as pa
    import pyarrow.parquet as pq

    df = _textual(pd.DataFrame(rows), names)
    table = pa.Table.from_pandas(df, preserve_index=False)
    meta = dict(table.schema.metadata or {})
    meta[PART_TAG] = json.dumps({"parameters": list(names)}).encode()
    tmp = parts / (name + ".tmp")
    pq.write_table(table.replace_schema_metadata(meta), tmp)
    os.replace(tmp, parts / name)


def sweep(fn: Callable[..., Mapping[str, Any]], grid: Mapping[str, Sequence[Any]], client=None,
          progress: bool = True, *, chunk: int | None = None, retries: int = 2,
          out: str | Path | None = None, resume: bool = False):
    """Evaluate ``fn(**point)`` over the grid; see the module docstring.

    Parameters
    ----------
    fn:
        A picklable function (module-level) returning a dict of results.
    grid:
        {parameter: values}; the rows come back in the product's order.
    client:
        A ``dask.distributed.Client`` (or None for a serial sweep).
    chunk:
        Points per task (default: spread over ~4 tasks per worker, at most 16 points).
    retries:
        Times a task is resubmitted when its worker dies.
    out, resume:
        Write finished chunks as they arrive and consolidate into ``out`` (parquet);
        ``resume`` skips points already written there.
    """
    import pandas as pd

    from . import _args

    if not callable(fn):
        raise ProblemError(f"sweep: fn must be a function fn(**point) -> dict, got {fn!r:.60}")
    if client is not None and not callable(getattr(client, "submit", None)):
        raise ProblemError(f"sweep: client must be a dask.distributed.Client or None, got {client!r:.60}")
    progress = _args.boolean(progress, "progress", "sweep")
    resume = _args.boolean(resume, "resume", "sweep")
    if chunk is not None:
        chunk = _args.integer(chunk, "chunk", "sweep", lo=1)
    retries = _args.integer(retries, "retries", "sweep", lo=0)
    if out is not None and (not isinstance(out, (str, Path)) or not str(out).strip()
                            or not Path(out).name):
        raise ProblemError(f"sweep: out must be a file path (str or Path) or None, got {out!r:.60}")
    if resume and out is None:
        raise ProblemError("sweep: resume=True needs out=... (the file whose parts are resumed)")
    points = grid_points(grid)
    names = list(grid)
    out_path = Path(out) if out is not None else None
    done_rows = pd.DataFrame()
    if out_path is not None:
        _check_out(out_path)
        parts = _parts_dir(out_path)
        manifest = _manifest(grid, points)
        if resume:
            done_rows = _read_parts(out_path, names)
        elif parts.exists():
            for f in itertools.chain(parts.glob("part-*.parquet"), parts.glob("*.tmp")):
                f.unlink()
        parts.mkdir(parents=True, exist_ok=True)
        tmp = parts / "manifest.json.tmp"
        tmp.write_text(json.dumps(manifest, indent=1))
        os.replace(tmp, parts / "manifest.json")
    done_keys = set()
    if len(done_rows):
        done_keys = {_key({k: r[k] for k in names}) for r in done_rows.to_dict("records")}
    todo = [(i, p) for i, p in enumerate(points) if _key(p) not in done_keys]
    bar = Progress(len(points), "sweep", progress)
    if len(todo) < len(points):                  # resumed: the stored points, said as such
        bar.step("already stored", len(points) - len(todo))
    results: dict[int, dict] = {}

    def record(batch: list[tuple[int, dict]]):
        for i, row in batch:
            results[i] = row
        if out_path is not None and batch:
            _write_part(_parts_dir(out_path), batch, names)
        bar.step("", len(batch))

    if client is None:
        step = chunk or 1
        with _Interrupts() as interrupts:
            for s in range(0, len(todo), step):
                rows = []
                for i, p in todo[s:s + step]:
                    interrupts.check()
                    rows.append((i, _evaluate(fn, p)))
                record(rows)
            interrupts.check()
    else:
        record_distributed(client, fn, todo, chunk, retries, record)
    bar.close()
    rows = done_rows.to_dict("records") if len(done_rows) else []
    by_key = {_key({k: r[k] for k in names}): r for r in rows}
    for i, r in results.items():
        by_key[_key(points[i])] = r
    table = pd.DataFrame([by_key[_key(p)] for p in points])
    cols = names + [c for c in table.columns if c not in names and c not in ("error", "seconds")] + ["error", "seconds"]
    table = table[[c for c in cols if c in table.columns]]
    table["error"] = table["error"].fillna("")
    table = _textual(table, names)
    if out_path is not None:
        tmp = out_path.with_name(out_path.name + ".tmp")
        table.to_parquet(tmp, index=False)
        os.replace(tmp, out_path)
    return table


def _failed(batch, retries, exc) -> list[tuple[int, dict]]:
    msg = f"worker failure after {retries} retries: {type(exc).__name__}: {exc}"
    return [(i, {**p, "error": msg, "seconds": math.nan}) for i, p in batch]


#: A cluster without a single worker for this long [s] cannot finish the sweep: its pending
#: points would wait forever (a nanny that could not restart a killed worker under load).
WORKERLESS_GRACE = 120.0
#: How often [s] the waits look at the cluster.
_POLL = 2.0


class _Watch:
    """Waits on futures without ever waiting forever: every :data:`_POLL` seconds it looks at
    the cluster, and raises :class:`~forcealloc.SolverError` once it has had no worker for
    ``grace`` seconds (the points done so far are stored; ``resume=True`` continues)."""

    def __init__(self, client, grace: float | None = None):
        self.client, self.since = client, None
        self.grace = WORKERLESS_GRACE if grace is None else grace

    def check(self) -> None:
        try:
            n = len(self.client.scheduler_info().get("workers", {}))
        except Exception:  # noqa: BLE001 - a scheduler that does not answer has no workers
            n = 0
        now = time.monotonic()
        if n:
            self.since = None
            return
        self.since = now if self.since is None else self.since
        if now - self.since >= self.grace:
            raise SolverError(f"sweep: the Dask cluster has had no worker for {self.grace:g} s "
                              "(every worker died and none restarted); the points done so far "
                              "are stored — restart the cluster and run again with resume=True")

    def wait_any(self, futures) -> set:
        """The futures of ``futures`` that are done (at least one)."""
        import asyncio

        from dask.distributed import wait

        while True:
            try:
                done, _ = wait(list(futures), timeout=_POLL, return_when="FIRST_COMPLETED")
            except (TimeoutError, asyncio.TimeoutError):
                done = set()
            if done:
                return set(done)
            self.check()

    def result(self, fut):
        self.wait_any([fut])
        return fut.result()


def record_distributed(client, fn, todo, chunk, retries, record, *,
                       grace: float | None = None):
    """Submit ``todo`` in chunks with bounded in-flight tasks; report worker failures as rows;
    never wait on a cluster left without workers for more than ``grace`` seconds (default
    :data:`WORKERLESS_GRACE`)."""
    try:
        n_workers = max(1, len(client.scheduler_info().get("workers", {})))
    except Exception:  # pragma: no cover
        n_workers = 1
    size = chunk or max(1, min(16, math.ceil(len(todo) / (4 * n_workers)) or 1))
    batches = [todo[s:s + size] for s in range(0, len(todo), size)]
    in_flight = 2 * n_workers
    pending = {}
    it = iter(batches)
    watch = _Watch(client, grace)

    def submit(b):
        fut = client.submit(_evaluate_chunk, fn, [p for _, p in b], retries=retries, pure=False)
        pending[fut] = b

    for b in itertools.islice(it, in_flight):
        submit(b)
    while pending:
        for fut in watch.wait_any(pending):
            b = pending.pop(fut)
            try:
                rows = fut.result()
                record(list(zip([i for i, _ in b], rows)))
            except Exception as exc:  # worker died after every retry, or the task could not run
                if len(b) == 1:
                    record(_failed(b, retries, exc))
                else:             # point by point, one at a time: only the killing point fails
                    for single in ([x] for x in b):
                        f1 = client.submit(_evaluate_chunk, fn, [single[0][1]], retries=retries,
                                           pure=False)
                        try:
                            record(list(zip([single[0][0]], watch.result(f1))))
                        except Exception as exc1:  # noqa: BLE001 - this point kills its worker
                            if isinstance(exc1, ForceAllocError):
                                raise
                            record(_failed(single, retries, exc1))
            nxt = next(it, None)
            if nxt is not None:
                submit(nxt)