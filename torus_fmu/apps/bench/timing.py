"""What the benchmark sections share (:mod:`torus_fmu.apps.bench.suite`,
:mod:`torus_fmu.apps.bench.native_speed`,
the viewer's and the sweeps' sections): the representative motion and the timing of cases
in interleaved rounds. Imports nothing of the project, so every section can import it.
"""

from __future__ import annotations

import gc
import statistics
import time
from collections.abc import Callable, Sequence

__all__ = ["START", "interleaved_medians", "median_time", "timed"]

#: a representative motion: leaned, rolling and turning, oscillating in roll (undriven it
#: is periodic, see analysis.period_by_events); the default start (straight upright
#: rolling) is an equilibrium the integrator crosses in a few huge steps
START = {"phi_start": 0.2, "theta_dot_start": -12.0, "psi_dot_start": 0.5}


def timed(fn: Callable[[], object]) -> float:
    """Wall time of one call of ``fn`` (s), after a garbage collection."""
    gc.collect()
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def median_time(fn: Callable[[], object], repeats: int) -> float:
    """Median wall time (s) of ``repeats`` calls of ``fn``."""
    return statistics.median(timed(fn) for _ in range(repeats))


def interleaved_medians(cases: Sequence[Callable[[], object]], repeats: int) -> list[float]:
    """Median wall time (s) of each case, timed in ``repeats`` interleaved rounds (every
    case once per round), so that a change of the machine's speed during the run shifts
    all of them alike and their ratios hold."""
    times: list[list[float]] = [[] for _ in cases]
    for _ in range(repeats):
        for ts, fn in zip(times, cases):
            ts.append(timed(fn))
    return [statistics.median(ts) for ts in times]
