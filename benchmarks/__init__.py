"""Benchmarks: the comparison harness, the paper reproductions and the solve-time benchmark.

Shipped as ``forcealloc.benchmarks`` (the repository folder is ``benchmarks/``) so the
``forcealloc reproduce`` / ``compare`` commands work from any install; imported only by the CLI
and by users, never by the core.
"""
