"""Measuring the non-zero eigenvalue pair of a steady turn from a simulated trajectory.

Near a steady turn the roll rate carries only the pair ``+-lambda`` of the linearization
of (6) (the two zero modes are neighbouring steady turns with ``phi_dot = 0``), so in the
linear regime ``phi_dot(t) = A exp(lambda t) + B exp(-lambda t)`` with ``lambda`` real
(unstable) or ``+-i omega`` (stable). Sampled every ``h`` such a signal obeys exactly

    y[k + m] + y[k - m] = 2 c y[k],   c = cosh(lambda m h)   (or cos(omega m h)),

for any lag ``m``. :func:`signed_frequency_from_samples` fits ``c`` by least squares over
the samples (linear prediction, the two-exponential case of Prony's method) and returns
the paper's Fig. 3 ordinate: ``omega > 0`` for an oscillation, ``-|lambda|`` for growth.
A first fit at lag 1 gives the scale; the second uses the lag that puts
``|lambda| m h`` near 0.5 (well conditioned for slow modes, unambiguous for fast ones:
``omega h`` must stay below pi, the Nyquist limit of the sampling).
"""

from __future__ import annotations

import math

import numpy as np

#: the recovery band and the time by which a case must be inside it for good
BAND_DEG, HOLD_FROM_S = 0.2, 5.0

__all__ = ["signed_frequency_from_samples"]


def _c(y: np.ndarray, m: int) -> float:
    mid = y[m:len(y) - m]
    den = 2.0 * float(mid @ mid)
    if den == 0.0:
        return math.nan
    return float(mid @ (y[2 * m:] + y[:len(y) - 2 * m])) / den


def _signed(c: float, lag_time: float) -> float:
    if not math.isfinite(c):
        return math.nan
    if c >= 1.0:
        return -math.acosh(c) / lag_time
    return math.acos(max(c, -1.0)) / lag_time


def signed_frequency_from_samples(y: np.ndarray, h: float) -> tuple[float, int]:
    """``(signed frequency in rad/s, lag used)`` of equally spaced samples ``y`` (step ``h``)
    of a two-exponential signal (see the module docstring); ``(nan, 0)`` with < 8 samples."""
    y = np.asarray(y, dtype=float)
    n = len(y)
    if n < 8 or not h > 0.0:
        return math.nan, 0
    rough = _signed(_c(y, 1), h)
    m_max = max(1, (n - 1) // 4)
    if not math.isfinite(rough):
        return math.nan, 0
    m = m_max if rough == 0.0 else int(min(m_max, max(1, round(0.5 / (abs(rough) * h)))))
    return _signed(_c(y, m), m * h), m
