"""Steady motions, linearization and stability of the rolling torus (paper sections 5-6).

* :func:`steady_turn_coefficients`, :func:`steady_yaw_rates`,
  :func:`critical_pitch_rate` -- the equilibrium condition (10), a quadratic in
  the yaw rate, its two roots (``green``: the usual, smaller |psi_dot|;
  ``blue``: the rapid one) and the critical pitch rate below which no steady
  turn exists at a given roll angle.
* :func:`linearize` -- Jacobians (A, B) of the reduced 4-state system (6) at a
  state/input, by Richardson-extrapolated central differences of the fast
  right-hand side (relative accuracy ~1e-10).
* :func:`equilibrium_eigenvalues` -- the linearization at an equilibrium has two
  zero eigenvalues and a pair +-lambda (real: unstable; imaginary: Lyapunov
  stable with natural frequency omega).
"""

from __future__ import annotations

import math

import numpy as np

from .dynamics import TorusModel

__all__ = [
    "critical_pitch_rate",
    "equilibrium_eigenvalues",
    "linearize",
    "steady_turn_coefficients",
    "steady_yaw_rates",
]


def steady_turn_coefficients(model: TorusModel, phi: float) -> tuple[float, float, float]:
    """Coefficients ``(a, b, k)`` of (10): ``a psid^2 - b thd psid + k = 0``.

    ``a = (Ix - Iy) c s + m c2 c3``, ``b = Iy c + m c3 c4``, ``k = m g c2``.
    """
    p = model.params
    _, c2, c3, c4 = model.geometry(phi)
    s, c = math.sin(phi), math.cos(phi)
    return ((p.Ix - p.Iy) * c * s + p.m * c2 * c3, p.Iy * c + p.m * c3 * c4, p.m * p.g * c2)


def critical_pitch_rate(model: TorusModel, phi: float) -> float:
    """Smallest |theta_dot| (rad/s) with a steady turn at roll ``phi``:
    ``thd^2 >= 4 k a / b^2`` (below (10)); 0 when upright."""
    a, b, k = steady_turn_coefficients(model, phi)
    disc = 4.0 * a * k / (b * b)
    return math.sqrt(disc) if disc > 0.0 else 0.0


def steady_yaw_rates(model: TorusModel, phi: float, theta_dot: float) -> tuple[float, float]:
    """The two roots psi_dot of (10): ``(green, blue)`` = (smaller, larger |psi_dot|).

    Raises ``ValueError`` below the critical pitch rate (no real root). At
    ``phi = 0`` (a = k = 0) only straight running exists: returns ``(0, nan)``.
    """
    a, b, k = steady_turn_coefficients(model, phi)
    if abs(a) < 1e-15 and abs(k) < 1e-15:
        return 0.0, math.nan
    disc = (b * theta_dot) ** 2 - 4.0 * a * k
    if disc < 0.0:
        raise ValueError(
            f"no steady turn at phi = {phi!r} rad and theta_dot = {theta_dot!r} rad/s: "
            f"|theta_dot| must be >= {critical_pitch_rate(model, phi)!r} rad/s")
    sq = math.sqrt(disc)
    bt = b * theta_dot
    # numerically stable roots: q = (bt + sign(bt) sq)/2, roots q/a and k/q
    q = 0.5 * (bt + math.copysign(sq, bt)) if bt != 0.0 else 0.5 * sq
    r1 = q / a if a != 0.0 else math.nan
    r2 = k / q if q != 0.0 else math.nan
    roots = sorted((r for r in (r1, r2) if math.isfinite(r)), key=abs)
    if len(roots) == 1:
        return roots[0], math.nan
    return roots[0], roots[1]


def linearize(model: TorusModel, x: tuple[float, float, float, float],
              u: tuple[float, float] = (0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians ``A = df/dx`` (4x4) and ``B = df/du`` (4x2) of (6) at ``(x, u)``.

    ``x = (phi, phi_dot, theta_dot, psi_dot)``, ``u = (tau_drive, tau_steer)``.
    """
    z0 = np.array(list(x) + list(u), dtype=float)

    def f(z: np.ndarray) -> np.ndarray:
        return np.array(model.rhs4((z[0], z[1], z[2], z[3]), z[4], z[5]))

    jac = np.empty((4, 6))
    for j in range(6):
        h = 1e-3 * max(1.0, abs(z0[j]))
        e = np.zeros(6)
        e[j] = h
        d1 = (f(z0 + e) - f(z0 - e)) / (2 * h)
        d2 = (f(z0 + 0.5 * e) - f(z0 - 0.5 * e)) / h
        jac[:, j] = (4.0 * d2 - d1) / 3.0  # Richardson: O(h^4)
    return jac[:, :4], jac[:, 4:]


def equilibrium_eigenvalues(model: TorusModel, phi: float, theta_dot: float,
                            psi_dot: float) -> np.ndarray:
    """Eigenvalues of the linearization of (6) at the steady motion (phi, 0, thd, psid)."""
    a, _ = linearize(model, (phi, 0.0, theta_dot, psi_dot))
    return np.linalg.eigvals(a)
