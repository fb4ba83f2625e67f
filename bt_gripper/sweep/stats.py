"""Success rates of sweep cells: counts, 95 % Wilson intervals, Fisher's exact test, the best cell."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

#: The two-sided 95 % normal quantile (scipy.stats.norm.ppf(0.975)).
Z95 = 1.959963984540054


@dataclass(frozen=True)
class Rate:
    """``successes`` of ``trials``, with its 95 % Wilson score interval."""

    successes: int
    trials: int

    @property
    def value(self) -> float | None:
        return self.successes / self.trials if self.trials else None

    @property
    def wilson(self) -> tuple[float, float] | None:
        return wilson_interval(self.successes, self.trials)

    def cell(self) -> str:
        """``12/15 80% [55-93]`` for a table; ``-`` without trials."""
        if not self.trials:
            return "-"
        low, high = self.wilson or (0.0, 0.0)
        pct = 100 * self.successes / self.trials
        return f"{self.successes}/{self.trials} {pct:.0f}% [{100 * low:.0f}-{100 * high:.0f}]"


def wilson_interval(successes: int, trials: int, z: float = Z95) -> tuple[float, float] | None:
    """The Wilson score interval of a binomial proportion (None without trials).

    Unlike the normal approximation it stays inside [0, 1] and is not empty at 0/n or n/n,
    which matters for the 5-15 trials of a sweep cell.
    """
    if trials <= 0:
        return None
    p = successes / trials
    z2 = z * z
    centre = (p + z2 / (2 * trials)) / (1 + z2 / trials)
    half = z * math.sqrt(p * (1 - p) / trials + z2 / (4 * trials * trials)) / (1 + z2 / trials)
    return max(0.0, centre - half), min(1.0, centre + half)


def fisher_p(a: Rate, b: Rate) -> float | None:
    """Two-sided Fisher exact p-value that two success rates differ (None without trials)."""
    if not a.trials or not b.trials:
        return None
    from scipy.stats import fisher_exact

    table = [[a.successes, a.trials - a.successes], [b.successes, b.trials - b.successes]]
    return float(fisher_exact(table).pvalue)


def best(rates: Sequence[tuple[str, Rate]]) -> tuple[str, Rate, int] | None:
    """The best (id, rate) by success rate, then Wilson lower bound, then order; and how many tie.

    ``ties``: the other cells with the same successes and trials.
    """
    scored = [(cid, r) for cid, r in rates if r.trials]
    if not scored:
        return None
    order = {cid: i for i, (cid, _) in enumerate(scored)}

    def key(item: tuple[str, Rate]) -> tuple[float, float, int]:
        cid, r = item
        return (-(r.value or 0.0), -(r.wilson or (0.0, 0.0))[0], order[cid])

    top_id, top = min(scored, key=key)
    ties = sum(
        1 for cid, r in scored if cid != top_id and (r.successes, r.trials) == (top.successes, top.trials)
    )
    return top_id, top, ties
