"""What every reproduction of ``forcealloc reproduce`` shares: the :class:`Verdict` row, figure
saving (matplotlib's Agg backend) and number formatting."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Verdict"]


@dataclass
class Verdict:
    """One row of the reproduction report: figure, quantity, the paper's value, ours, the
    verdict and its reason."""

    figure: str
    quantity: str
    paper: str
    ours: str
    verdict: str
    reason: str = ""


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save(fig, out: Path, name: str, files: list) -> None:
    path = out / f"{name}.png"
    fig.savefig(path, dpi=110, bbox_inches="tight")
    files.append(path)
    _plt().close(fig)


def _legs_plot(ax, times, values, legs, ylabel):
    for i, leg in enumerate(legs):
        ax.plot(times, values[:, i], label=leg)
    ax.set_xlabel("t / T")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)


def _fmt(x, nd=4):
    return "inf" if x == math.inf else ("nan" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{nd}g}")
