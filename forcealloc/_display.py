"""Short HTML summaries for notebooks (``_repr_html_``): a title and a two-column table."""

from __future__ import annotations

from html import escape
from typing import Any, Iterable


def html_table(title: str, rows: Iterable[tuple[str, Any]]) -> str:
    """``<table>`` of (key, value) rows under a bold title, everything escaped."""
    body = "".join(f"<tr><th style='text-align:left'>{escape(str(k))}</th>"
                   f"<td style='text-align:left'>{escape(str(v))}</td></tr>" for k, v in rows)
    return f"<div><b>{escape(title)}</b><table>{body}</table></div>"


def status_counts(status) -> str:
    """'optimal 38, infeasible 2' of an array of statuses."""
    import numpy as np

    u, c = np.unique(np.asarray(status, dtype=str), return_counts=True)
    return ", ".join(f"{k} {v}" for k, v in zip(u, c)) or "no samples"
