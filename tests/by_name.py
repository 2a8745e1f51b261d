"""Comparisons that name what differs: the variable, the worst case, its values.

``np.testing.assert_allclose`` over a table of outputs says "Mismatched elements 2500 /
27500"; these say which output, in how many cases, and the worst one (case, actual,
expected, relative error, and the case's inputs when given) -- with the seed of a random
sample, so that the failure can be rerun (``TORUS_FMU_TEST_SEED``, tests/conftest.py).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

__all__ = ["assert_close_by_name", "assert_results_close", "assert_same_names",
           "mismatches_by_name"]


def mismatches_by_name(actual, expected, names: Sequence[str], rtol: float,
                       atol: float = 0.0,
                       case: Callable[[int], str] | None = None) -> list[str]:
    """One line per column of ``actual``/``expected`` (shape ``(cases, len(names))``) that
    differs beyond ``atol + rtol |expected|`` (equal infinities and NaNs agree, as in
    numpy's assert_allclose): the name, how many cases, the worst case and its values."""
    a = np.asarray(actual, dtype=float)
    e = np.asarray(expected, dtype=float)
    if a.ndim == 1:
        a, e = a[:, None], e[:, None]
    if a.shape != e.shape or a.shape[1] != len(names):
        return [f"shapes differ: actual {a.shape}, expected {e.shape}, {len(names)} names"]
    lines = []
    with np.errstate(invalid="ignore", over="ignore"):
        err = np.abs(a - e)
        same = (a == e) | (np.isnan(a) & np.isnan(e))
        bad = ~same & ~(err <= atol + rtol * np.abs(e))
        rel = np.where(same, 0.0, err / np.maximum(np.abs(e), np.finfo(float).tiny))
    for j, name in enumerate(names):
        rows = np.flatnonzero(bad[:, j])
        if not rows.size:
            continue
        k = int(rows[np.argmax(np.nan_to_num(rel[rows, j], nan=np.inf))])
        line = (f"{name}: {rows.size} of {len(a)} cases differ; worst case {k}: actual "
                f"{float(a[k, j])!r}, expected {float(e[k, j])!r}, relative error "
                f"{float(rel[k, j]):.3g}")
        if case is not None:
            line += f" ({case(k)})"
        lines.append(line)
    return lines


def assert_close_by_name(actual, expected, names: Sequence[str], rtol: float,
                         atol: float = 0.0, case: Callable[[int], str] | None = None,
                         seed: int | None = None, what: str = "values") -> None:
    """Fail with :func:`mismatches_by_name`'s lines (and the seed) when any column differs."""
    __tracebackhide__ = True
    lines = mismatches_by_name(actual, expected, names, rtol, atol, case)
    if lines:
        head = (f"{len(lines)} of {len(names)} {what} differ beyond rtol = {rtol:g}, "
                f"atol = {atol:g}" + ("" if seed is None else f" (random seed {seed})"))
        raise AssertionError(head + ":\n  " + "\n  ".join(lines))


def assert_results_close(actual, expected, names: Sequence[str], rtol: float,
                         atol: float = 0.0) -> None:
    """Two simulation results (fmpy's structured arrays, a ``time`` column) agree in the
    columns ``names``; a failure names the column and the time of its worst row."""
    __tracebackhide__ = True
    t = np.asarray(expected["time"])
    assert_close_by_name(np.column_stack([actual[n] for n in names]),
                         np.column_stack([expected[n] for n in names]), names, rtol, atol,
                         case=lambda k: f"at t = {float(t[k])!r} s", what="outputs")


def assert_same_names(actual: Sequence[str], expected: Sequence[str],
                      what: str = "variables") -> None:
    """Two lists of names are equal, else say which are missing, extra or out of order."""
    __tracebackhide__ = True
    actual, expected = list(actual), list(expected)
    if actual == expected:
        return
    missing = [n for n in expected if n not in actual]
    extra = [n for n in actual if n not in expected]
    lines = []
    if missing:
        lines.append(f"missing: {', '.join(missing)}")
    if extra:
        lines.append(f"extra: {', '.join(extra)}")
    if not lines:
        k = next(i for i, (x, y) in enumerate(zip(actual, expected)) if x != y)
        lines.append(f"same names, other order: first difference at position {k} "
                     f"({actual[k]!r} instead of {expected[k]!r})")
    dup = sorted({n for n in actual if actual.count(n) > 1})
    if dup:
        lines.append(f"twice: {', '.join(dup)}")
    raise AssertionError(f"{what} differ: " + "; ".join(lines))
