"""What every reproduction of ``forcealloc reproduce`` shares: the :class:`Verdict` row, figure
saving (matplotlib's Agg backend) and number formatting."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Verdict", "by_tolerance", "judged", "TOLERANCE_VERDICTS"]


@dataclass
class Verdict:
    """One row of the reproduction report: figure, quantity, the paper's value, ours, the
    verdict and its reason, and the criterion the verdict was decided by — written in the code
    before the number is computed: a relative tolerance (``rtol``, with ``paper_value`` and
    ``our_value``: "matches" within it, "close" within twice it, else "deviates", see
    :func:`by_tolerance`) or, for a qualitative claim, the test of the claim in words."""

    figure: str
    quantity: str
    paper: str
    ours: str
    verdict: str
    reason: str = ""
    criterion: str = ""
    paper_value: float = math.nan
    our_value: float = math.nan
    rtol: float = math.nan


#: The verdicts a row with a tolerance can have, in :func:`by_tolerance`'s order.
TOLERANCE_VERDICTS = ("matches", "close", "deviates")


def by_tolerance(ours: float, paper: float, rtol: float) -> str:
    """"matches" when |ours − paper| ≤ rtol·|paper|, "close" within 2·rtol, else "deviates"
    (a non-finite value deviates)."""
    if not (math.isfinite(ours) and math.isfinite(paper)):
        return "deviates"
    err = abs(ours - paper)
    return ("matches" if err <= rtol * abs(paper) else
            "close" if err <= 2 * rtol * abs(paper) else "deviates")


def judged(figure: str, quantity: str, paper: str, ours_text: str, ours: float, paper_value: float,
           rtol: float, why: str, reason: str = "") -> Verdict:
    """A row decided by tolerance: ``why`` says where ``rtol`` comes from (the paper's
    reading precision); the reason is kept only when the row does not match."""
    verdict = by_tolerance(ours, paper_value, rtol)
    crit = (f"within {100 * rtol:g} % of the paper's {paper_value:g} ({why}); close within "
            f"{200 * rtol:g} %")
    return Verdict(figure, quantity, paper, ours_text, verdict,
                   "" if verdict == "matches" else reason, crit, paper_value, ours, rtol)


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
