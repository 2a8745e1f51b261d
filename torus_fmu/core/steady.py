"""Steady turns (10) and the linearization of (6), in plain floats.

Standard library only: the analysis (:mod:`torus_fmu.analysis.stability`), the controller design
(:mod:`torus_fmu.analysis.controller_check`) and the SteeringController FMU's
initialization-time redesign
(:mod:`torus_fmu.core.control_law`) all use these functions, so each formula and each
numerical recipe here exists once.

* :func:`steady_turn_coefficients`, :func:`critical_pitch_rate`,
  :func:`steady_yaw_rates` -- the equilibrium condition (10), a quadratic in the yaw
  rate, its two roots (``green``: the usual, smaller |psi_dot|; ``blue``: the rapid one)
  and the critical pitch rate below which no steady turn exists at a roll angle.
* :func:`steady_turn_at_speed`, :func:`slowest_turn` -- the green turn at a given
  forward speed ``v = psi_dot c2 - theta_dot c4`` (7).
* :func:`jacobians` -- ``(A, B)`` of the reduced 4-state system (6) at a state/input by
  Richardson-extrapolated central differences of the fast right-hand side (relative
  accuracy ~1e-10); :func:`speed_gradient` -- ``dv/dx``.
"""

from __future__ import annotations

import math

from .dynamics import TorusModel

__all__ = [
    "critical_pitch_rate",
    "jacobians",
    "slowest_turn",
    "speed_gradient",
    "steady_turn_at_speed",
    "steady_turn_coefficients",
    "steady_yaw_rates",
]

Matrix = list[list[float]]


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


def _just_above_critical(model: TorusModel, phi: float) -> float:
    """A forward pitch rate just beyond the critical one (where two real roots exist)."""
    return -critical_pitch_rate(model, phi) * (1.0 + 1e-9) - 1e-12


def slowest_turn(model: TorusModel, phi: float) -> float:
    """Speed (m/s) of the green steady turn at the critical pitch rate: no slower turn exists."""
    if phi == 0.0:
        return 0.0
    thd = _just_above_critical(model, phi)
    return model.speed(phi, thd, steady_yaw_rates(model, phi, thd)[0])


def steady_turn_at_speed(model: TorusModel, phi: float, v: float) -> tuple[float, float]:
    """``(theta_dot, psi_dot)`` of the green steady turn (10) at roll ``phi``, speed ``v``.

    Forward motion (``v > 0``, ``theta_dot < 0``); Illinois regula falsi on theta_dot.
    Raises ``ValueError`` if no steady turn at this roll angle is that slow.
    """
    if not v > 0.0:
        raise ValueError("the design covers forward motion, v > 0")
    if phi == 0.0:
        return -v / model.geometry(0.0)[3], 0.0

    def err(thd: float) -> float:
        return model.speed(phi, thd, steady_yaw_rates(model, phi, thd)[0]) - v

    t_lo = _just_above_critical(model, phi)
    f_lo = err(t_lo)
    if f_lo >= 0.0:
        raise ValueError(f"no green steady turn at phi = {phi!r} rad as slow as {v!r} m/s "
                         f"(slowest {f_lo + v!r} m/s)")
    t_hi = 2.0 * t_lo - 1.0
    f_hi = err(t_hi)
    while f_hi < 0.0:
        t_hi *= 2.0
        f_hi = err(t_hi)
        if abs(t_hi) > 1e6:
            raise ValueError("steady turn search diverged")
    side = 0
    t = t_hi
    for _ in range(200):
        t = (t_lo * f_hi - t_hi * f_lo) / (f_hi - f_lo)
        f = err(t)
        if f == 0.0 or abs(t_hi - t_lo) <= 1e-15 * abs(t):
            break
        if (f > 0.0) == (f_hi > 0.0):
            t_hi, f_hi = t, f
            if side == 1:
                f_lo *= 0.5
            side = 1
        else:
            t_lo, f_lo = t, f
            if side == -1:
                f_hi *= 0.5
            side = -1
        if abs(f) <= 1e-15 * v:
            break
    return t, steady_yaw_rates(model, phi, t)[0]


def jacobians(model: TorusModel, x: tuple[float, float, float, float],
              u: tuple[float, float] = (0.0, 0.0)) -> tuple[Matrix, Matrix]:
    """``(A 4x4, B 4x2)`` of (6) at ``(x, u)``, ``x = (phi, phi_dot, theta_dot, psi_dot)``.

    Central differences with step ``h = 1e-3 max(1, |z|)`` and ``h / 2``, combined by
    Richardson extrapolation (error O(h^4)).
    """
    z0 = [float(v) for v in x] + [float(v) for v in u]

    def f(z: list[float]) -> tuple[float, ...]:
        return model.rhs4((z[0], z[1], z[2], z[3]), z[4], z[5])

    cols = []
    for j in range(6):
        h = 1e-3 * max(1.0, abs(z0[j]))

        def at(d: float, j: int = j) -> tuple[float, ...]:
            z = list(z0)
            z[j] += d
            return f(z)

        fp, fm, fp2, fm2 = at(h), at(-h), at(0.5 * h), at(-0.5 * h)
        cols.append([(4.0 * (a2 - b2) / h - (a1 - b1) / (2 * h)) / 3.0
                     for a1, b1, a2, b2 in zip(fp, fm, fp2, fm2)])
    A = [[cols[j][i] for j in range(4)] for i in range(4)]
    B = [[cols[4 + j][i] for j in range(2)] for i in range(4)]
    return A, B


def speed_gradient(model: TorusModel, x4: tuple[float, float, float, float]) -> list[float]:
    """``dv/dx`` of ``v = psi_dot c2 - theta_dot c4`` (7) by central differences."""
    phi, _, thd, psid = x4
    h = 1e-6
    return [(model.speed(phi + h, thd, psid) - model.speed(phi - h, thd, psid)) / (2 * h), 0.0,
            (model.speed(phi, thd + h, psid) - model.speed(phi, thd - h, psid)) / (2 * h),
            (model.speed(phi, thd, psid + h) - model.speed(phi, thd, psid - h)) / (2 * h)]
