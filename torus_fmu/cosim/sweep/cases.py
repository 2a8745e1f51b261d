"""The cases of a sweep: grids, seeded random and Latin-hypercube samples, products.

A case is a flat mapping ``name -> value`` (float, int, str or bool): any parameter,
initial condition, disturbance or controller setting the sweep's scenario function reads.
A sweep's case list is plain data, so it can be built from these helpers, by hand, or
from a table. Each case gets a stable key (:func:`case_key`) from its position and
values; the result store uses it to resume without running a finished case twice.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

__all__ = ["Case", "case_key", "grid", "product", "sample"]

Case = dict[str, Any]

#: sampling methods of :func:`sample`
METHODS = ("lhs", "random", "sobol")


def grid(**axes: Iterable[Any]) -> list[Case]:
    """Every combination of the axes' values (the last axis varies fastest).

    ``grid(phi_deg=[10, 20], speed=[1.0, 2.0])`` gives four cases.
    """
    names = list(axes)
    values = [list(v) for v in axes.values()]
    for n, v in zip(names, values):
        if not v:
            raise ValueError(f"axis {n!r} has no values")
    return [dict(zip(names, combo)) for combo in itertools.product(*values)]


def sample(n: int, bounds: Mapping[str, tuple[float, float]], seed: int,
           method: str = "lhs") -> list[Case]:
    """``n`` cases drawn in the box ``bounds = {name: (low, high)}``.

    ``method``: ``"lhs"`` (Latin hypercube, :class:`scipy.stats.qmc.LatinHypercube`),
    ``"sobol"`` (scrambled Sobol', :class:`scipy.stats.qmc.Sobol`) or ``"random"``
    (independent uniform). The same ``seed`` gives the same cases.
    """
    from scipy.stats import qmc

    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if n < 1:
        raise ValueError("n must be >= 1")
    names = list(bounds)
    lo = [float(bounds[k][0]) for k in names]
    hi = [float(bounds[k][1]) for k in names]
    for k, a, b in zip(names, lo, hi):
        if not (math.isfinite(a) and math.isfinite(b) and a < b):
            raise ValueError(f"bounds of {k!r} must be finite with low < high, got ({a}, {b})")
    d = len(names)
    if method == "lhs":
        u = qmc.LatinHypercube(d=d, seed=seed).random(n)
    elif method == "sobol":
        u = qmc.Sobol(d=d, seed=seed).random(n)
    else:
        import numpy as np

        u = np.random.default_rng(seed).random((n, d))
    x = qmc.scale(u, lo, hi)
    return [{k: float(v) for k, v in zip(names, row)} for row in x]


def product(*case_lists: Sequence[Case]) -> list[Case]:
    """Every combination of one case from each list, merged (e.g. a grid x samples)."""
    out = []
    for combo in itertools.product(*case_lists):
        merged: Case = {}
        for c in combo:
            clash = set(merged) & set(c)
            if clash:
                raise ValueError(f"the case lists share the names {sorted(clash)}")
            merged.update(c)
        out.append(merged)
    return out


def _plain(value: Any) -> Any:
    """A case value as a JSON scalar (numpy scalars included)."""
    if isinstance(value, (bool, int, float, str)) or value is None:
        return value
    if hasattr(value, "item"):
        return value.item()
    raise TypeError(f"case values must be numbers, strings or booleans, got {value!r}")


def normalize(case: Mapping[str, Any]) -> Case:
    """The case with plain Python scalars (numpy scalars converted); checks the names."""
    out = {}
    for k, v in case.items():
        if not isinstance(k, str) or not k:
            raise TypeError(f"case names must be non-empty strings, got {k!r}")
        out[k] = _plain(v)
    return out


def case_key(index: int, case: Mapping[str, Any]) -> str:
    """A stable identifier of case number ``index`` with these values (16 hex digits)."""
    text = json.dumps([int(index), normalize(case)], sort_keys=True, allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]
