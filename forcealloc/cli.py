"""The ``forcealloc`` console script.

Sub-commands:

``forcealloc reproduce [--out DIR] [--quick] [--only NAME ...]``
    Regenerate the papers' figures and tables, the paper's value beside ours (the main job).
``forcealloc compare --robot chen|jung_baek [--gait crawl|wave] [--methods ...]``
    The formulation-comparison table of one gait cycle.
``forcealloc sweep CONFIG.toml [--scheduler tcp://HOST:PORT] [--out results.parquet] [--resume]``
    A built-in parameter study (see :mod:`forcealloc.studies`), serially or on Dask.
``forcealloc methods``
    The method registry as a table (name, kind, backend, default solver, reference).
``forcealloc solve-demo``
    Solve a level four-foot stance with every method and print one line per method.
"""

from __future__ import annotations

import argparse
import os
import sys

__all__ = ["main"]


def _number(lo: float | None = None, hi: float | None = None, *, integer: bool = False,
            lo_open: bool = False, hi_open: bool = False):
    """An argparse type: a finite number (an integer with ``integer``) in [lo, hi] (lo
    excluded with ``lo_open``, hi with ``hi_open``), checked when the command line is parsed."""
    def parse(text: str):
        try:
            v = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {'an integer' if integer else 'a number'}")
        if not integer and v != v or v in (float("inf"), float("-inf")):
            raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
        if lo is not None and (v < lo or (lo_open and v == lo)):
            raise argparse.ArgumentTypeError(f"{text} must be {'>' if lo_open else '>='} {lo:g}")
        if hi is not None and (v > hi or (hi_open and v == hi)):
            raise argparse.ArgumentTypeError(f"{text} must be {'<' if hi_open else '<='} {hi:g}")
        return v
    return parse


def _writable_file(path: str) -> None:
    """Fail before any work if ``path`` cannot be written (its folder missing or a file)."""
    from pathlib import Path

    from forcealloc.errors import ProblemError

    p = Path(path)
    if p.is_dir():
        raise ProblemError(f"--out {path} is a folder; give a file name")
    if not p.parent.is_dir():
        raise ProblemError(f"--out {path}: folder {p.parent} does not exist")


def _writable_folder(path: str) -> None:
    from pathlib import Path

    from forcealloc.errors import ProblemError

    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ProblemError(f"--out {path} is a file; give a folder")
    for parent in p.parents:
        if parent.exists():
            if not parent.is_dir():
                raise ProblemError(f"--out {path}: {parent} is a file, not a folder")
            break


def _cmd_methods(args: argparse.Namespace) -> int:
    import pandas as pd

    import forcealloc as fa

    df = fa.methods()
    cols = ["name", "kind", "backend", "default_solver", "friction", "reference"]
    if args.markdown:
        from forcealloc.benchmarks.harness import markdown   # no tabulate needed

        print(markdown(df[cols]))
    else:
        with pd.option_context("display.max_colwidth", 80, "display.width", 200):
            print(df[cols].to_string(index=False))
    return 0


def _demo_stance():
    import forcealloc as fa

    feet = [(-0.3, 0.2, -0.243), (0.3, 0.2, -0.243), (-0.3, -0.2, -0.243), (0.3, -0.2, -0.243)]
    return fa.Stance(contacts=[fa.Contact(p, mu=0.5, name=f"leg {i + 1}") for i, p in enumerate(feet)],
                     load=fa.Wrench(force=(-5.0, 10.0, -250.0), moment=(1.0, 0.0, 0.0)))


def _cmd_solve_demo(args: argparse.Namespace) -> int:
    import forcealloc as fa

    s = _demo_stance()
    worst = 0
    for name in fa.method_names():
        try:
            sol = fa.solve(s, method=name)
        except fa.ForceAllocError as exc:
            print(f"{name}: {type(exc).__name__}: {exc}")
            continue
        print(sol.summary())
        worst = max(worst, 0 if sol.status == "optimal" else 1)
    return worst


def _freeze_imports() -> None:
    """Import every method's module (CVXPY, CasADi, the compiled kernels), then move what the
    process holds into the collector's permanent generation (``gc.freeze``): the ≈ 400 000
    objects of the imported libraries are no longer scanned by each full collection of a long
    run (measured: 2.8 s of 38 s of ``forcealloc reproduce`` in the collector, 1.9 s of it in
    full collections), and forked workers share them instead of copying the pages a
    collection touches.  A command-line process only; the library never touches the
    collector."""
    import gc

    import forcealloc as fa

    from forcealloc._lazy import import_cvxpy

    try:
        import_cvxpy()
    except ImportError:            # pragma: no cover - no CVXPY: the registry says so later
        pass
    fa.method_names()
    gc.freeze()


def _usable_cores() -> int:
    """The cores this process may run on (its affinity mask where the OS has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:          # pragma: no cover - macOS, Windows
        return max(1, os.cpu_count() or 1)


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from forcealloc.benchmarks.reproduce import reproduce

    _writable_folder(args.out)
    _freeze_imports()
    df, files = reproduce(args.out, quick=args.quick, progress=not args.no_progress, only=args.only,
                          jobs=args.jobs or _usable_cores())
    for line in _summary(df):
        print(line)
    from pathlib import Path

    n_png = len(list(Path(args.out).glob("*.png")))
    n_tab = len(list(Path(args.out).glob("*.csv")))
    print(f"\nwrote {n_png} figures and {n_tab} tables to {args.out}/ (REPORT.md has the reasons)")
    return 0


def _summary(df, width: int = 100) -> list[str]:
    """The verdicts as lines of at most ``width`` characters: per row its figure, verdict and
    quantity, then paper and ours, wrapped (REPORT.md has the table and the reasons)."""
    import textwrap

    out: list[str] = []
    for r in df.itertuples(index=False):
        head = f"{r.figure} — {r.verdict}: {r.quantity}"
        out += textwrap.wrap(head, width, subsequent_indent="    ")
        out += textwrap.wrap(f"paper {r.paper}  |  ours {r.ours}", width, initial_indent="    ",
                             subsequent_indent="    ")
    return out


def _cmd_bench(args: argparse.Namespace) -> int:
    from forcealloc.benchmarks import solve_time

    _writable_folder(args.out)

    if args.peers:
        from forcealloc.benchmarks import peers

        have = ", ".join(peers.available()) or "none"
        print(f"time per stance beside the peer solvers (installed: {have}; "
              "pip install -e \".[bench]\" for all):")
        df = peers.run(repeats=args.repeats if args.repeats != 15 else 5)
        for f in peers.write(df, args.out):
            print("wrote", f)
        return 0
    print("time per stance, fast path vs CVXPY (median over stances / repeats):")
    df = solve_time.run(args.samples, args.repeats, args.methods, progress=True)
    for f in solve_time.write(df, args.out):
        print("wrote", f)
    if not args.methods:
        from forcealloc.benchmarks import casadi_methods

        print("time per stance of the CasADi methods, batched vs per stance:")
        df = casadi_methods.run(repeats=min(args.repeats, 5))
        for f in casadi_methods.write(df, args.out):
            print("wrote", f)
        from forcealloc.benchmarks import gradients

        print("time per stance of the derivatives (fa.cycle_sensitivity), batched vs symbolic vs "
              "central differences:")
        df = gradients.run(repeats=min(args.repeats, 3))
        for f in gradients.write(df, args.out):
            print("wrote", f)
    return 0


#: The real robots of ``compare --robot`` (forcealloc.robots.urdf.KNOWN_ROBOTS).
_URDF_ROBOTS = ("go1", "solo12", "anymal")


def _only_for(args: argparse.Namespace, attr: str, flag: str, robot: str) -> None:
    """``flag`` applies to ``robot`` only: given with another robot it is an error, not ignored."""
    from forcealloc.errors import ProblemError

    if getattr(args, attr) is not None and args.robot != robot:
        raise ProblemError(f"{flag} applies to --robot {robot} only, not --robot {args.robot}; "
                           f"leave it out")


def _cmd_compare(args: argparse.Namespace) -> int:
    import pandas as pd

    import forcealloc as fa
    from forcealloc.errors import ProblemError

    if args.out:
        _writable_file(args.out)

    _only_for(args, "case", "--case", "chen")
    _only_for(args, "speed", "--speed", "jung_baek")
    _only_for(args, "duty_factor", "--duty-factor", "jung_baek")
    if args.robot in _URDF_ROBOTS:
        gait = args.gait or "crawl"
        if gait not in ("crawl", "trot"):
            raise ProblemError(f"the {args.robot} robot walks the crawl or trot gait "
                               f"(--gait crawl|trot), not --gait {gait}")
        make = fa.examples.urdf_crawl if gait == "crawl" else fa.examples.urdf_trot
        cycle = make(args.robot, samples=args.samples if args.samples is not None else 80)
    elif args.robot == "chen":
        if args.gait not in (None, "crawl"):
            raise ProblemError(f"the chen robot walks the crawl (--gait crawl), not --gait {args.gait}")
        cycle = fa.examples.chen_crawl(args.case or "II",
                                       samples=args.samples if args.samples is not None else 200)
    else:
        if args.gait not in (None, "wave"):
            raise ProblemError(f"the jung_baek robot walks the wave gait (--gait wave), not "
                               f"--gait {args.gait}")
        cycle = fa.examples.jung_baek_wave(1.6 if args.speed is None else args.speed,
                                           2 / 3 if args.duty_factor is None else args.duty_factor,
                                           samples=args.samples if args.samples is not None else 240)
    methods = args.methods or None
    df = fa.compare(cycle, methods=methods, walkable=not args.no_walkable,
                    progress=not args.no_progress)
    with pd.option_context("display.width", 250, "display.max_columns", 30):
        print(df.to_string(index=False))
    if args.out:
        df.to_csv(args.out, index=False)
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    import pandas as pd

    import forcealloc as fa
    from forcealloc.studies import bind, load_config

    fn, grid, options = load_config(args.config)
    _writable_file(args.out)
    # the methods (CVXPY, CasADi and what they import) load before the first point does: a
    # Ctrl-C inside a native module's import aborts the process instead of stopping the sweep
    fa.method_names()
    client = None
    if args.scheduler:
        from dask.distributed import Client

        client = Client(args.scheduler, timeout=10)      # unreachable: an OSError in 10 s
    try:
        table = fa.sweep(bind(fn, options), grid, client=client, progress=not args.no_progress,
                         out=args.out, resume=args.resume)
    finally:
        if client is not None:
            client.close()
    with pd.option_context("display.width", 220, "display.max_columns", 20):
        print(table.to_string(index=False))
    failed = int((table["error"] != "").sum())
    print(f"\n{len(table)} points, {failed} with errors; results in {args.out}")
    if failed:
        print(f"forcealloc: {failed} of {len(table)} points failed (their errors are in the "
              "table's 'error' column)", file=sys.stderr)
        return 1
    return 0


_SWEEP_EXAMPLE = """Example: forcealloc sweep study.toml --out results.parquet
with study.toml::

    study = "walkable_mu_crawl"
    [grid]
    case = ["I", "II"]
    method = ["qp_pyramid", "socp_cone"]
    [options]
    samples = 60
"""


def main(argv: list[str] | None = None) -> int:
    """Run the ``forcealloc`` console script with ``argv`` (default: sys.argv); the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.version:
        import forcealloc as fa

        print(fa.__version__)
        return 0
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    return _run(args, owns_process=argv is None)


def build_parser() -> argparse.ArgumentParser:
    """The ``forcealloc`` command's argument parser (the CLI reference is generated from it)."""
    parser = argparse.ArgumentParser(
        prog="forcealloc",
        description="Optimal foot-force distribution for legged robots: reproduce the papers, "
                    "compare the methods over a gait cycle, run parameter sweeps, benchmark.",
        epilog="Example: forcealloc reproduce --quick   (forcealloc COMMAND --help for each)")
    parser.add_argument("--version", action="store_true", help="print the version and exit")
    sub = parser.add_subparsers(dest="command")
    p = sub.add_parser("reproduce", help="regenerate the papers' figures and tables (the main job)", description="Regenerate Chen et al.'s and Jung & Baek's figures and tables with ours beside theirs, and REPORT.md with a verdict and its reason for each.",
                       epilog='Example: forcealloc reproduce --quick --out reproduce-out')
    p.add_argument("--out", default="reproduce-out", help="output folder (default reproduce-out)")
    p.add_argument("--quick", action="store_true", help="coarse samples and sweeps (about a third of the full run's time)")
    p.add_argument("--only", nargs="*", help="run only reproductions whose name contains these")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--jobs", type=_number(1, integer=True), default=None,
                   help="worker processes (default: the cores this process may use); the "
                        "cross-method table's timed solves run alone afterwards either way")
    p.set_defaults(func=_cmd_reproduce)
    p = sub.add_parser("compare", help="comparison table of the methods over one gait cycle", description='The comparison table (optimality, continuity, friction, time) of the methods over one gait cycle of a built-in robot.',
                       epilog='Example: forcealloc compare --robot jung_baek --speed 1.2 --methods qp_pyramid socp_cone')
    p.add_argument("--robot", choices=["chen", "jung_baek", *_URDF_ROBOTS], default="chen",
                   help="a paper's robot, or a real one from example-robot-data (its body on a "
                        "centre-of-mass plan)")
    p.add_argument("--gait", choices=["crawl", "wave", "trot"], default=None)
    p.add_argument("--case", default=None, help="Chen's load case: I, II or fig5 (--robot chen; default II)")
    p.add_argument("--speed", type=_number(0.0, 10.0), default=None,
                   help="wave gait body speed [m/s] (--robot jung_baek; default 1.6)")
    p.add_argument("--duty-factor", type=_number(0.5, 1.0, hi_open=True), default=None,
                   help="wave gait duty factor β, 1/2 <= β < 1 (--robot jung_baek; default 2/3)")
    p.add_argument("--samples", type=_number(2, integer=True), default=None,
                   help="samples per cycle (≥ 2; default per robot)")
    p.add_argument("--methods", nargs="*", help="registry names (default: all applicable)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-walkable", action="store_true", help="skip the walkable-μ bisection")
    p.add_argument("--out", default=None, help="also write the table as CSV")
    p.set_defaults(func=_cmd_compare)
    p = sub.add_parser("sweep", help="run a parameter study from a TOML file (serially or on Dask)", description='Run a built-in parameter study (forcealloc.studies: walkable_mu_wave, walkable_mu_crawl) from a TOML file, serially or on a Dask cluster; --resume keeps the points already written.',
                       epilog=_SWEEP_EXAMPLE,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("config", help="study file (TOML), see forcealloc.studies")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address, e.g. tcp://127.0.0.1:8786")
    p.add_argument("--out", default="results.parquet", help="results file (parquet)")
    p.add_argument("--resume", action="store_true", help="keep points already written, compute the rest")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=_cmd_sweep)
    p = sub.add_parser("bench", help="time per stance of every fast path against the CVXPY path", description='Time per stance of every fast path beside the CVXPY path (or, with --peers, beside DAQP, CasADi, quadprog, OSQP, Clarabel and QOCO), in one run.',
                       epilog='Example: forcealloc bench --peers --out bench-out')
    p.add_argument("--samples", type=_number(1, integer=True), default=1000,
                   help="stances in the random sequence (1000)")
    p.add_argument("--repeats", type=_number(1, integer=True), default=15,
                   help="timed calls of the fast path (15)")
    p.add_argument("--methods", nargs="*", help="methods to time (default: all with a fast path)")
    p.add_argument("--out", default="bench-out",
                   help="folder for the tables (default bench-out; benchmarks/results refreshes "
                        "the committed ones)")
    p.add_argument("--peers", action="store_true",
                   help="time lp/qp/socp from raw arrays beside DAQP, CasADi, quadprog, OSQP, "
                        "Clarabel, QOCO (the [bench] extra), m = 4…32, B = 10…10000")
    p.set_defaults(func=_cmd_bench)
    p = sub.add_parser("methods", help="list the registered force-distribution methods", description='The registered force-distribution methods (name, kind, backend, default solver, friction model, reference).',
                       epilog='Example: forcealloc methods --markdown')
    p.add_argument("--markdown", action="store_true", help="print a Markdown table")
    p.set_defaults(func=_cmd_methods)
    p = sub.add_parser("solve-demo", help="solve one four-foot stance with every method", description='Solve one level four-foot stance with every method, one line each.',
                       epilog='Example: forcealloc solve-demo')
    p.set_defaults(func=_cmd_solve_demo)
    return parser


def _run(args: argparse.Namespace, owns_process: bool = False) -> int:
    """The sub-command, its failures as one line on stderr: ``forcealloc: error: …`` with exit
    status 2 for bad input (ProblemError, an unknown method), 1 for a run that failed (another
    ForceAllocError, an OS error), 130 for Ctrl-C (``owns_process``: run as the command, so
    an interrupt ends the process with that status at once, see :func:`_interrupted`)."""
    from forcealloc.errors import ForceAllocError, MethodNotFound, ProblemError

    try:
        return args.func(args)
    except KeyboardInterrupt:
        print("forcealloc: interrupted", file=sys.stderr)
        return _interrupted(owns_process)
    except (ProblemError, MethodNotFound) as exc:
        print(f"forcealloc: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except (ForceAllocError, OSError) as exc:
        print(f"forcealloc: error: {_one_line(exc)}", file=sys.stderr)
        return 1


def _interrupted(owns_process: bool) -> int:
    """Status 130 — and, when ``main`` runs as the ``forcealloc`` command (``owns_process``),
    the exit itself, now.  By the time the interrupt reaches here every ``with`` block (a
    sweep's Dask cluster, its part files) has been unwound; what is left is interpreter
    shutdown, where CPython exits *by* SIGINT (status −2, not 130) whenever the Ctrl-C also
    surfaced inside a native extension — measured: one run in three under load.  The streams
    are flushed first, so nothing printed is lost."""
    import os
    import threading

    if not (owns_process and threading.current_thread() is threading.main_thread()):
        return 130
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # pragma: no cover - a closed stream
            pass
    os._exit(130)


def _one_line(exc: BaseException) -> str:
    """The exception's message on one line (KeyError quotes its message: unquoted here)."""
    text = exc.args[0] if isinstance(exc, KeyError) and exc.args else str(exc)
    return " ".join(str(text).split()) or type(exc).__name__


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
