"""Statistics of a sweep's outcomes: a proportion's 95 % interval, a sensitivity ranking.

* :func:`wilson_interval` -- the Wilson score interval of a binomial proportion (right
  also near 0 and 1, where the normal approximation's interval leaves [0, 1]);
* :func:`sensitivity` -- which sampled inputs decide a yes/no outcome, by Monte Carlo
  filtering (regional sensitivity analysis, Hornberger & Spear 1981): the two-sample
  Kolmogorov-Smirnov distance between an input's samples where the outcome holds and
  where it does not (0: the input does not matter; 1: it alone separates them), with
  the outcome's probability in the input's lowest and highest tenth.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

__all__ = ["Sensitivity", "binned_probability", "sensitivity", "wilson_interval"]

#: the normal quantile of a two-sided 95 % interval
Z95 = 1.959963984540054


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of ``k`` successes in ``n`` trials (95 % by default)."""
    if n <= 0:
        return math.nan, math.nan
    p = k / n
    den = 1.0 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4 * n * n)) / den
    return (0.0 if k == 0 else max(0.0, mid - half)), (1.0 if k == n else min(1.0, mid + half))


class Sensitivity(NamedTuple):
    """One input's influence on the outcome (see the module docstring)."""

    name: str
    ks_distance: float
    p_value: float
    p_low: float     # outcome probability in the input's lowest tenth of samples
    p_high: float    # ... and in its highest tenth


def sensitivity(table: Any, inputs: Sequence[str], outcome: str) -> list[Sensitivity]:
    """The inputs ranked by their Kolmogorov-Smirnov distance (largest first)."""
    import numpy as np
    from scipy.stats import ks_2samp

    y = table[outcome].to_numpy(dtype=bool)
    out = []
    for name in inputs:
        x = table[name].to_numpy(dtype=float)
        if y.all() or not y.any():
            d, p = 0.0, 1.0
        else:
            res = ks_2samp(x[y], x[~y])
            d, p = float(res.statistic), float(res.pvalue)
        lo, hi = np.quantile(x, [0.1, 0.9])
        out.append(Sensitivity(name, d, p, float(y[x <= lo].mean()), float(y[x >= hi].mean())))
    return sorted(out, key=lambda s: -s.ks_distance)


def binned_probability(x: Any, y: Any, bins: int = 20) -> tuple[Any, Any, Any, Any]:
    """``(centres, probability, low, high)``: the outcome ``y``'s probability in equal-width
    bins of ``x`` with each bin's 95 % Wilson interval."""
    import numpy as np

    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=bool)
    edges = np.linspace(x.min(), x.max(), bins + 1)
    which = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, bins - 1)
    n = np.bincount(which, minlength=bins)
    k = np.bincount(which, weights=y, minlength=bins)
    p = np.where(n > 0, k / np.maximum(n, 1), np.nan)
    ci = np.array([wilson_interval(int(a), int(b)) for a, b in zip(k, n)])
    return 0.5 * (edges[1:] + edges[:-1]), p, ci[:, 0], ci[:, 1]
