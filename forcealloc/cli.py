"""The ``forcealloc`` console script.

Sub-commands available so far:

``forcealloc methods``
    The method registry as a table (name, kind, backend, default solver, reference).
``forcealloc solve-demo``
    Solve a level four-foot stance with every method and print one line per method.
"""

from __future__ import annotations

import argparse
import sys

__all__ = ["main"]


def _cmd_methods(args: argparse.Namespace) -> int:
    import pandas as pd

    import forcealloc as fa

    df = fa.methods()
    cols = ["name", "kind", "backend", "default_solver", "friction", "reference"]
    if args.markdown:
        print(df[cols].to_markdown(index=False) if hasattr(df, "to_markdown") else df[cols])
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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="forcealloc", description=__doc__.split("\n\n")[0])
    parser.add_argument("--version", action="store_true", help="print the version and exit")
    sub = parser.add_subparsers(dest="command")
    p = sub.add_parser("methods", help="list the registered force-distribution methods")
    p.add_argument("--markdown", action="store_true", help="print a Markdown table")
    p.set_defaults(func=_cmd_methods)
    p = sub.add_parser("solve-demo", help="solve one four-foot stance with every method")
    p.set_defaults(func=_cmd_solve_demo)
    args = parser.parse_args(argv)
    if args.version:
        import forcealloc as fa

        print(fa.__version__)
        return 0
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    return args.func(args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
