"""Steady motions, linearization and stability of the rolling torus (paper sections 5-6).

The steady turns themselves -- the equilibrium condition (10), its two roots (``green``:
the usual, smaller |psi_dot|; ``blue``: the rapid one), the critical pitch rate, the turn
at a given speed -- are :mod:`torus_fmu.core.steady` (standard library); this module builds on
them with numpy/scipy.

* :func:`jacobians` -- Jacobians (A, B) of the reduced 4-state system (6) at a
  state/input, by Richardson-extrapolated central differences of the fast
  right-hand side (relative accuracy ~1e-10).
* :func:`equilibrium_eigenvalues` -- the linearization at an equilibrium has two
  zero eigenvalues and a pair +-lambda (real: unstable; imaginary: Lyapunov
  stable with natural frequency omega).
* :func:`equilibrium_lambda_squared` -- lambda^2 of that pair without an eigensolver
  (the linearization of the reduced roll system (9)); :func:`signed_frequency`,
  :func:`stability_boundaries`, :func:`upright_threshold` (straight running).
* :func:`reduced_matrices`, :class:`IntegrabilityMap`, :func:`integrability_map`,
  :func:`rates_from_roll` -- rows 2-3 of (6) with u = 0, ``w' = phid A(phi) w``, the
  fundamental matrix ``W' = A W, W(0) = I`` and ``w(phi) = W(phi) W(phi0)^-1 w0``.
* :class:`ReducedRollSystem`, :func:`period_by_energy`, :func:`period_by_events` --
  the 1-DOF conservative roll system (9) and the period of undriven motions.
* :func:`stability_chart`, :func:`write_stability_chart` (CSV + PNG),
  :func:`plot_stability_chart` -- the paper's Fig. 3; ``python -m torus_fmu.analysis.stability``.

Units: SI inside (rad, rad/s, natural frequencies in rad/s); degrees only in the
chart's axes and CSV columns named ``*_deg``.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from torus_fmu.core import steady
from torus_fmu.core.dynamics import TorusModel

__all__ = [
    "IntegrabilityMap",
    "ReducedRollSystem",
    "StabilityChart",
    "branch_lambda_squared",
    "branch_yaw_rate",
    "equilibrium_eigenvalues",
    "equilibrium_lambda_squared",
    "integrability_map",
    "jacobians",
    "period_by_energy",
    "period_by_events",
    "plot_stability_chart",
    "rates_from_roll",
    "reduced_matrices",
    "signed_frequency",
    "signed_frequency_from_eigenvalues",
    "stability_boundaries",
    "stability_chart",
    "upright_threshold",
    "write_stability_chart",
]


def jacobians(model: TorusModel, x: tuple[float, float, float, float],
              u: tuple[float, float] = (0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians ``A = df/dx`` (4x4) and ``B = df/du`` (4x2) of (6) at ``(x, u)``.

    ``x = (phi, phi_dot, theta_dot, psi_dot)``, ``u = (tau_drive, tau_steer)``; the
    arrays of :func:`torus_fmu.core.steady.jacobians` (Richardson central differences).
    """
    a, b = steady.jacobians(model, x, u)
    return np.array(a), np.array(b)


def equilibrium_eigenvalues(model: TorusModel, phi: float, theta_dot: float,
                            psi_dot: float) -> np.ndarray:
    """Eigenvalues of the linearization of (6) at the steady motion (phi, 0, thd, psid)."""
    a, _ = jacobians(model, (phi, 0.0, theta_dot, psi_dot))
    return np.linalg.eigvals(a)


# =========================================================================== integrability
#: default largest |phi| (rad) the integrability map is built on: Ibar23 becomes singular
#: as phi -> pi/2 for the standard torus (at pi/2, det Ibar23 = Iy m (c2 + c4)^2 = 0).
PHI_MAX_DEFAULT = 1.45


def reduced_matrices(model: TorusModel, phi: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(Ibar23, C, A)`` at roll ``phi``: rows 2-3 of (6) with u = 0 (section "Integrability").

    Rows 2-3 read ``Ibar23 (thdd, psidd) + phid C(phi) (thd, psid) = 0``, so
    ``(thdd, psidd) = phid A(phi) w`` with ``A = -Ibar23^{-1} C``. Nothing is
    re-derived here: ``Ibar23`` comes from :meth:`TorusModel.inertia`, and ``A`` from
    the fast right-hand side itself, which is exactly linear in ``w`` at ``phid = 1``
    (its columns are the (theta, psi) accelerations for ``w = e1`` and ``w = e2``);
    ``C = -Ibar23 A``.
    """
    acc = model.accelerations
    _, a11, a21 = acc(phi, 1.0, 1.0, 0.0)
    _, a12, a22 = acc(phi, 1.0, 0.0, 1.0)
    amat = np.array([[a11, a12], [a21, a22]])
    _, i22, i23, i33 = model.inertia(phi)
    ibar23 = np.array([[i22, i23], [i23, i33]])
    return ibar23, -ibar23 @ amat, amat


def _a_entries(model: TorusModel, phi: float) -> tuple[float, float, float, float]:
    """The entries ``(A11, A12, A21, A22)`` of ``A(phi)`` as plain floats (hot loop)."""
    acc = model.accelerations
    _, a11, a21 = acc(phi, 1.0, 1.0, 0.0)
    _, a12, a22 = acc(phi, 1.0, 0.0, 1.0)
    return a11, a12, a21, a22


class IntegrabilityMap:
    """The fundamental matrix ``W(phi)``: ``W' = A(phi) W``, ``W(0) = I`` (paper, (8)-(9)).

    Built once on ``[-phi_max, phi_max]`` by two DOP853 integrations from 0 (one each
    way) with dense output; calling it then costs an interpolation. With u = 0 the
    pitch and yaw rates are functions of roll alone:
    ``w(phi) = W(phi) W(phi0)^{-1} w0`` (:meth:`rates`).
    """

    def __init__(self, model: TorusModel, phi_max: float = PHI_MAX_DEFAULT,
                 rtol: float = 1e-12, atol: float = 1e-14) -> None:
        if not 0.0 < phi_max < 0.5 * math.pi:
            raise ValueError(f"phi_max = {phi_max!r} rad must be in (0, pi/2)")
        self.model = model
        self.phi_max = float(phi_max)

        def fun(phi: float, wflat: np.ndarray) -> list[float]:
            a11, a12, a21, a22 = _a_entries(model, phi)
            w11, w12, w21, w22 = wflat
            return [a11 * w11 + a12 * w21, a11 * w12 + a12 * w22,
                    a21 * w11 + a22 * w21, a21 * w12 + a22 * w22]

        eye = np.array([1.0, 0.0, 0.0, 1.0])
        self._up = solve_ivp(fun, (0.0, self.phi_max), eye, method="DOP853", rtol=rtol,
                             atol=atol, dense_output=True).sol
        self._down = solve_ivp(fun, (0.0, -self.phi_max), eye, method="DOP853", rtol=rtol,
                               atol=atol, dense_output=True).sol

    def __call__(self, phi: float | np.ndarray) -> np.ndarray:
        """``W(phi)``: shape (2, 2) for a scalar, (n, 2, 2) for an array of roll angles."""
        arr = np.asarray(phi, dtype=float)
        flat = np.atleast_1d(arr)
        if np.any(np.abs(flat) > self.phi_max * (1.0 + 1e-12)):
            raise ValueError(f"|phi| must be <= phi_max = {self.phi_max} rad")
        out = np.empty((flat.size, 4))
        pos = flat >= 0.0
        if np.any(pos):
            out[pos] = self._up(flat[pos]).T
        if np.any(~pos):
            out[~pos] = self._down(flat[~pos]).T
        out = out.reshape(-1, 2, 2)
        return out[0] if arr.ndim == 0 else out

    def rates(self, phi: float | np.ndarray, phi0: float, w0: Sequence[float]) -> np.ndarray:
        """``(theta_dot, psi_dot)`` at roll ``phi`` on the undriven motion through
        ``(phi0, w0)``: ``W(phi) W(phi0)^{-1} w0`` (shape (2,) or (n, 2))."""
        c = np.linalg.solve(self(phi0), np.asarray(w0, dtype=float))
        return self(phi) @ c


def integrability_map(model: TorusModel, phi: float | np.ndarray,
                      phi_max: float | None = None) -> np.ndarray:
    """``W(phi)`` with ``W' = A W``, ``W(0) = I``, ``A = -Ibar23^{-1} C`` (before (9)).

    Shape (2, 2) for a scalar roll angle, (n, 2, 2) for an array. For many calls,
    build one :class:`IntegrabilityMap` and reuse it.
    """
    big = float(np.max(np.abs(phi))) if np.size(phi) else 0.0
    pm = phi_max if phi_max is not None else max(min(big * 1.01 + 1e-3, 1.55), 1e-3)
    return IntegrabilityMap(model, phi_max=pm)(phi)


def rates_from_roll(model: TorusModel, phi: float | np.ndarray, phi0: float,
                    w0: Sequence[float]) -> np.ndarray:
    """Pitch and yaw rates ``w = (theta_dot, psi_dot)`` as functions of roll on an
    undriven motion: ``w(phi) = W(phi) W(phi0)^{-1} w0`` (the paper's w-bar, (9))."""
    big = max(float(np.max(np.abs(phi))), abs(phi0))
    imap = IntegrabilityMap(model, phi_max=min(big * 1.01 + 1e-3, 1.55))
    return imap.rates(phi, phi0, w0)


# ============================================================ reduced 1-DOF roll system (9)
class ReducedRollSystem:
    """The one-degree-of-freedom conservative roll system (9) of an undriven motion.

    The motion through ``x0 = (phi0, phid0, thd0, psid0)`` has ``w(phi) =
    W(phi) W(phi0)^{-1} w0`` and ``phi_ddot = f(phi, phid, w(phi))`` (the first row
    of (6), evaluated by the fast right-hand side). Its energy
    ``E = 1/2 I11 phid^2 + U(phi)``, with the effective potential
    ``U(phi) = T(phi, 0, w(phi)) + m g c3(phi)`` (both from :class:`TorusModel`), is
    the first integral that makes almost every motion periodic.
    """

    def __init__(self, model: TorusModel, x0: Sequence[float],
                 phi_max: float = PHI_MAX_DEFAULT) -> None:
        self.model = model
        self.x0 = tuple(float(v) for v in x0)
        if abs(self.x0[0]) >= phi_max:
            raise ValueError("|phi0| must be < phi_max")
        self.map = IntegrabilityMap(model, phi_max=phi_max)
        self.phi_max = phi_max
        self._c = np.linalg.solve(self.map(self.x0[0]), np.array(self.x0[2:]))
        self.energy = model.energy(*self.x0)
        self._sols = None

    def rates(self, phi: float | np.ndarray) -> np.ndarray:
        """``w(phi) = (theta_dot, psi_dot)`` on this motion."""
        return self.map(phi) @ self._c

    def phi_ddot(self, phi: float, phid: float) -> float:
        """Right-hand side of (9): ``f(phi, phid, w(phi))``."""
        thd, psid = self.rates(phi)
        return self.model.accelerations(phi, phid, float(thd), float(psid))[0]

    def effective_potential(self, phi: float | np.ndarray) -> np.ndarray | float:
        """``U(phi) = 1/2 w^T Ibar23 w + m g c3`` (J) along this motion."""
        arr = np.atleast_1d(np.asarray(phi, dtype=float))
        w = self.rates(arr).reshape(-1, 2)
        m = self.model
        u = np.array([m.energy(p, 0.0, float(a), float(b)) for p, (a, b) in zip(arr, w)])
        return u[0] if np.ndim(phi) == 0 else u

    def _halves(self):
        """Integrate ``(w, G)`` in roll from phi0 both ways up to the turning points.

        ``G(phi) = E - U(phi) = 1/2 I11(phi0) phid0^2 + int_{phi0}^{phi} I11 f1(z, 0, w(z)) dz``
        (from ``U' = -I11 f1(phi, 0, w)``, the energy balance of (9)); integrating G
        instead of subtracting U from E keeps its relative accuracy near the turning
        points even for tiny oscillations. ``G = 0`` (terminal event) is a turning point.
        """
        if getattr(self, "_sols", None) is not None:
            return self._sols
        model, acc = self.model, self.model.accelerations
        phi0, phid0, thd0, psid0 = self.x0
        g0 = 0.5 * model.inertia(phi0)[0] * phid0 * phid0

        def fun(phi: float, z: np.ndarray) -> list[float]:
            a11, a12, a21, a22 = _a_entries(model, phi)
            thd, psid = z[0], z[1]
            f1 = acc(phi, 0.0, thd, psid)[0]
            return [a11 * thd + a12 * psid, a21 * thd + a22 * psid, model.inertia(phi)[0] * f1]

        def turning(phi: float, z: np.ndarray) -> float:
            return z[2]

        turning.terminal = True
        turning.direction = -1.0
        # absolute tolerance of G on its own scale: the kinetic energy at phi0, or (at a
        # turning point) the work of the roll force over 0.01 rad
        g_scale = max(g0, 1e-2 * abs(model.inertia(phi0)[0] * acc(phi0, 0.0, thd0, psid0)[0]),
                      1e-30)
        atol = [1e-14, 1e-14, 1e-14 * g_scale]
        out = {}
        for d in (-1.0, 1.0):
            if phid0 == 0.0 and d * acc(phi0, 0.0, thd0, psid0)[0] <= 0.0:
                out[d] = None  # phi0 is the turning point on this side
                continue
            sol = solve_ivp(fun, (phi0, d * self.phi_max), [thd0, psid0, g0], method="DOP853",
                            rtol=1e-12, atol=atol, events=turning, dense_output=True)
            if sol.status != 1:
                raise ValueError("the motion leaves |phi| < phi_max: no periodic roll found")
            out[d] = sol
        self._sols = out
        return out

    def turning_points(self) -> tuple[float, float]:
        """The roll angles ``phi_a < phi_b`` where ``phid = 0`` (``U = E``) around ``phi0``."""
        sols = self._halves()
        ends = [self.x0[0] if sols[d] is None else float(sols[d].t_events[0][0])
                for d in (-1.0, 1.0)]
        return ends[0], ends[1]

    def kinetic_gap(self, phi: np.ndarray) -> np.ndarray:
        """``E - U(phi) = 1/2 I11 phid^2`` (J) between the turning points."""
        sols = self._halves()
        phi = np.atleast_1d(np.asarray(phi, dtype=float))
        out = np.empty(phi.size)
        for d in (-1.0, 1.0):
            sel = (phi >= self.x0[0]) if d > 0 else (phi < self.x0[0])
            if np.any(sel):
                sol = sols[d]
                out[sel] = 0.0 if sol is None else sol.sol(phi[sel])[2]
        return out

    def period(self, n: int = 200) -> float:
        """Period of the roll oscillation (s) by the energy quadrature of (9).

        ``T = 2 int_a^b sqrt(I11(phi) / (2 (E - U(phi)))) dphi``, with
        ``phi = (a+b)/2 - (b-a)/2 cos(s)`` removing the square-root end singularities,
        then ``n``-point Gauss-Legendre in ``s`` on ``[0, pi]``.
        """
        a, b = self.turning_points()
        s, wts = np.polynomial.legendre.leggauss(n)
        s = 0.5 * math.pi * (s + 1.0)
        wts = 0.5 * math.pi * wts
        mid, half = 0.5 * (a + b), 0.5 * (b - a)
        phis = mid - half * np.cos(s)
        gap = self.kinetic_gap(phis)
        i11 = np.array([self.model.inertia(p)[0] for p in phis])
        integrand = np.sqrt(i11 / (2.0 * np.maximum(gap, 1e-300))) * half * np.sin(s)
        return float(2.0 * np.sum(wts * integrand))


def period_by_energy(model: TorusModel, x0: Sequence[float], n: int = 200) -> float:
    """Period (s) of the undriven roll motion through ``x0 = (phi, phid, thd, psid)``,
    from the energy first integral of the reduced system (9) (:class:`ReducedRollSystem`)."""
    return ReducedRollSystem(model, x0).period(n)


def period_by_events(model: TorusModel, x0: Sequence[float], n_periods: int = 2,
                     t_max: float = 60.0,
                     rtol: float = 1e-12, atol: float = 1e-13) -> float:
    """Period (s) of the undriven roll motion through ``x0``, measured in a DOP853
    integration of (6) as the mean time between successive downward zero crossings of
    ``phi_dot`` (maxima of phi); ``n_periods`` periods are averaged.
    Raises ``RuntimeError`` if fewer crossings occur before ``t_max``."""

    def fun(t: float, x: np.ndarray) -> tuple[float, float, float, float]:
        return model.rhs4((x[0], x[1], x[2], x[3]))

    def crossing(t: float, x: np.ndarray) -> float:
        return x[1]

    crossing.direction = -1.0
    sol = solve_ivp(fun, (0.0, t_max), np.asarray(x0, dtype=float), method="DOP853",
                    rtol=rtol, atol=atol, events=crossing)
    te = sol.t_events[0]
    te = te[te > 1e-9]
    if te.size < n_periods + 1:
        raise RuntimeError(f"only {te.size} roll maxima before t_max = {t_max} s")
    return float((te[n_periods] - te[0]) / n_periods)


# ========================================================================= stability
def equilibrium_lambda_squared(model: TorusModel, phi: float, theta_dot: float,
                               psi_dot: float, h: float = 1e-3) -> float:
    """``lambda^2`` of the non-zero eigenvalue pair at the steady motion
    ``(phi, 0, theta_dot, psi_dot)`` (section "Equilibria"), without an eigensolver.

    At an equilibrium the Jacobian of (6) has the structure
    ``[[0,1,0,0], [a,0,b1,b2], [0,d1,0,0], [0,d2,0,0]]`` (rows 3-4 are
    ``phid A(phi) w``), so the characteristic polynomial is
    ``lambda^2 (lambda^2 - a - b.d)`` and ``lambda^2 = a + b.d`` with
    ``a = df1/dphi``, ``b = df1/dw``, ``d = A(phi) w``: the linearization of the reduced
    roll system (9). ``a`` by Richardson-extrapolated central differences (step ``h``),
    ``b.d`` by one central difference along ``d``, exact because f1 is quadratic in w.
    """
    acc = model.accelerations
    thd, psid = theta_dot, psi_dot

    def f1(p: float, t: float, s: float) -> float:
        return acc(p, 0.0, t, s)[0]

    d1_ = (f1(phi + h, thd, psid) - f1(phi - h, thd, psid)) / (2.0 * h)
    d2_ = (f1(phi + 0.5 * h, thd, psid) - f1(phi - 0.5 * h, thd, psid)) / h
    a = (4.0 * d2_ - d1_) / 3.0
    _, dt, dp = acc(phi, 1.0, thd, psid)  # A(phi) w (rows 3-4 at phid = 1)
    dn = math.hypot(dt, dp)
    if dn == 0.0:
        return a
    eps = (1.0 + math.hypot(thd, psid)) / dn
    bd = (f1(phi, thd + eps * dt, psid + eps * dp)
          - f1(phi, thd - eps * dt, psid - eps * dp)) / (2.0 * eps)
    return a + bd


def signed_frequency(lambda_squared: float) -> float:
    """The paper's Fig. 3 ordinate (rad/s): ``omega > 0`` for an imaginary pair
    ``+-i omega`` (Lyapunov stable), ``-|lambda|`` for a real pair (unstable)."""
    if lambda_squared < 0.0:
        return math.sqrt(-lambda_squared)
    return -math.sqrt(lambda_squared)


def signed_frequency_from_eigenvalues(eigenvalues: np.ndarray) -> float:
    """Fig. 3 ordinate (rad/s) from the four eigenvalues of the 4x4 linearization:
    the pair of largest modulus gives ``lambda^2`` (the other two are zero)."""
    ev = np.asarray(eigenvalues)
    lam = ev[np.argmax(np.abs(ev))]
    return signed_frequency(float((lam * lam).real))


def branch_yaw_rate(model: TorusModel, phi: float, theta_dot: float, branch: str) -> float:
    """``psi_dot`` of the ``"green"`` (usual) or ``"blue"`` (rapid) root of (10);
    NaN below the critical pitch rate or for the absent blue branch at phi = 0."""
    if branch not in ("green", "blue"):
        raise ValueError("branch must be 'green' or 'blue'")
    try:
        green, blue = steady.steady_yaw_rates(model, phi, theta_dot)
    except ValueError:
        return math.nan
    return green if branch == "green" else blue


def branch_lambda_squared(model: TorusModel, phi: float, speed: float, branch: str) -> float:
    """``lambda^2`` (1/s^2) on a branch at roll ``phi`` and pitch-rate magnitude
    ``speed = |theta_dot|`` (rad/s; forward running, theta_dot = -speed)."""
    psid = branch_yaw_rate(model, phi, -speed, branch)
    if not math.isfinite(psid):
        return math.nan
    return equilibrium_lambda_squared(model, phi, -speed, psid)


def stability_boundaries(model: TorusModel, phi: float, branch: str = "green",
                         speed_max: float = math.radians(350.0), n_scan: int = 400
                         ) -> list[float]:
    """Pitch-rate magnitudes |theta_dot| (rad/s) where a branch changes stability
    (``lambda^2`` changes sign), from the critical speed up to ``speed_max``:
    a scan on ``n_scan`` points, then Brent's method on each sign change."""
    from scipy.optimize import brentq

    lo = steady.critical_pitch_rate(model, phi) * (1.0 + 1e-9) + 1e-12
    speeds = np.linspace(lo, speed_max, n_scan)
    vals = [branch_lambda_squared(model, phi, s, branch) for s in speeds]
    out = []
    for (s0, v0), (s1, v1) in zip(zip(speeds, vals), zip(speeds[1:], vals[1:])):
        if math.isfinite(v0) and math.isfinite(v1) and (v0 > 0.0) != (v1 > 0.0):
            out.append(brentq(lambda s: branch_lambda_squared(model, phi, s, branch),
                              s0, s1, xtol=1e-12, rtol=1e-12))
    return out


def upright_threshold(model: TorusModel) -> float:
    """Pitch-rate magnitude (rad/s) above which upright straight running is stable.

    Linearizing (6) at ``(0, 0, thd, 0)``: with ``R = c4(0) = c3(0)`` (crown radius h0)
    and ``r = -c2'(0) = h0 - rho0``, the yaw rate follows ``psid = -(Iy thd / Ix) phi``
    and the roll obeys
    ``(Ix + m R^2) phi_dd + [(Iy + m R^2) Iy thd^2 / Ix - m g r] phi = 0``,
    stable iff ``thd^2 > m g r Ix / (Iy (Iy + m R^2))``. For a uniform thin disk of
    radius a (Ix = m a^2/4, Iy = m a^2/2, rho = 0) this is the classical ``v^2 > g a / 3``.
    Returns 0 when ``r <= 0`` (upright is then stable at any speed).
    """
    p = model.params
    rho0, _, c3, _ = model.geometry(0.0)
    big_r = c3
    r = c3 - rho0
    num = p.m * p.g * r * p.Ix
    if num <= 0.0:
        return 0.0
    return math.sqrt(num / (p.Iy * (p.Iy + p.m * big_r * big_r)))


# ------------------------------------------------------------------- the chart (Fig. 3)
@dataclass
class StabilityChart:
    """The paper's Fig. 3: signed natural frequency of the steady motions.

    ``phis_deg`` (n_phi,) roll angles (deg); ``speeds_deg`` (n_speeds,) the
    pitch-rate magnitudes |theta_dot| (deg/s); for ``branch`` in ``"green"``,
    ``"blue"``: ``psi_dot[branch]`` (n_phi, n_speeds) yaw rates (rad/s, for forward
    running theta_dot = -|theta_dot| and a right lean) and ``frequency[branch]``
    (n_phi, n_speeds) the signed natural frequency (rad/s; > 0: omega of an
    imaginary pair, < 0: -|lambda| of a real pair); NaN where no equilibrium exists
    (below the critical speed; the blue branch at phi = 0, where only straight running
    exists and is reported as green). ``critical`` (n_phi, 3): critical |theta_dot|
    (deg/s), its double-root psi_dot (rad/s) and signed frequency (rad/s).
    """

    phis_deg: np.ndarray
    speeds_deg: np.ndarray
    psi_dot: dict[str, np.ndarray]
    frequency: dict[str, np.ndarray]
    critical: np.ndarray

    @classmethod
    def empty(cls, phis_deg: Iterable[float], n_speeds: int,
              theta_dot_max_deg: float) -> StabilityChart:
        """The chart's grid (speeds ``linspace(0, theta_dot_max_deg, n_speeds)``), every
        value NaN: :func:`stability_chart` and :func:`torus_fmu.cosim.linearization.stability_chart`
        fill it."""
        phis = np.asarray(list(phis_deg), dtype=float)
        speeds = np.linspace(0.0, float(theta_dot_max_deg), int(n_speeds))
        shape = (phis.size, speeds.size)
        return cls(phis, speeds, {b: np.full(shape, np.nan) for b in ("green", "blue")},
                   {b: np.full(shape, np.nan) for b in ("green", "blue")},
                   np.full((phis.size, 3), np.nan))

    def rows(self) -> list[tuple[float, str, float, float, float]]:
        """Long-format rows ``(phi_deg, branch, theta_dot_deg_s, psi_dot, signed_frequency)``
        for every existing equilibrium."""
        for i, phi_deg in enumerate(self.phis_deg):
            for branch in ("green", "blue"):
                for j, speed in enumerate(self.speeds_deg):
                    f = self.frequency[branch][i, j]
                    if math.isfinite(f):
                        yield (float(phi_deg), branch, float(speed),
                               float(self.psi_dot[branch][i, j]), float(f))


def stability_chart(model: TorusModel, phis_deg: Iterable[float] = range(0, 41, 2),
                    n_speeds: int = 400,
                    theta_dot_max_deg: float = 350.0, method: str = "reduced"
                    ) -> StabilityChart:
    """Compute the stability chart of the paper's Fig. 3 (both branches of (10)).

    For each roll angle and each |theta_dot| on ``linspace(0, theta_dot_max_deg,
    n_speeds)`` (deg/s), the steady yaw rates of (10) and the signed natural frequency
    (rad/s) of the linearization of (6). ``method="reduced"`` uses
    :func:`equilibrium_lambda_squared` (7 right-hand-side calls per point);
    ``method="eig"`` the eigenvalues of :func:`jacobians` (24 calls plus an
    eigensolver; slower, the cross-check).
    """
    if method not in ("reduced", "eig"):
        raise ValueError("method must be 'reduced' or 'eig'")
    empty = StabilityChart.empty(phis_deg, n_speeds, theta_dot_max_deg)
    phis, speeds, psi, freq, critical = (empty.phis_deg, empty.speeds_deg, empty.psi_dot,
                                         empty.frequency, empty.critical)

    def sfreq(phi: float, thd: float, psid: float) -> float:
        if method == "reduced":
            return signed_frequency(equilibrium_lambda_squared(model, phi, thd, psid))
        return signed_frequency_from_eigenvalues(
            equilibrium_eigenvalues(model, phi, thd, psid))

    for i, phi_deg in enumerate(phis):
        phi = math.radians(phi_deg)
        crit = steady.critical_pitch_rate(model, phi)
        a, b, k = steady.steady_turn_coefficients(model, phi)
        if abs(a) > 1e-15 or abs(k) > 1e-15:
            psid_c = b * (-crit) / (2.0 * a)
            critical[i] = (math.degrees(crit), psid_c, sfreq(phi, -crit, psid_c))
        for j, speed_deg in enumerate(speeds):
            thd = -math.radians(speed_deg)
            if abs(thd) < crit:
                continue
            try:
                roots = steady.steady_yaw_rates(model, phi, thd)
            except ValueError:
                continue
            for branch, psid in zip(("green", "blue"), roots):
                if math.isfinite(psid):
                    psi[branch][i, j] = psid
                    freq[branch][i, j] = sfreq(phi, thd, psid)
    return empty


def write_stability_chart(model: TorusModel, out_dir: str | Path, n_speeds: int = 400,
                          phis_deg: Iterable[float] = range(0, 41, 2),
                          theta_dot_max_deg: float = 350.0,
                          chart: StabilityChart | None = None) -> tuple[Path, Path]:
    """Compute (unless ``chart`` is given) and write the Fig. 3 chart to ``out_dir``.

    ``stability_chart.csv``: long format, columns ``phi_deg, branch,
    theta_dot_deg_s`` (|theta_dot|, deg/s), ``psi_dot`` (rad/s), ``signed_frequency``
    (rad/s). ``stability_chart.png``: green = usual branch, blue = rapid branch,
    x = |theta_dot| (deg/s), y = signed natural frequency (rad/s). Returns both paths.
    """
    if chart is None:
        chart = stability_chart(model, phis_deg=phis_deg, n_speeds=n_speeds,
                                theta_dot_max_deg=theta_dot_max_deg)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / "stability_chart.csv"
    with csv_path.open("w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(["phi_deg", "branch", "theta_dot_deg_s", "psi_dot", "signed_frequency"])
        for row in chart.rows():
            wr.writerow([f"{row[0]:g}", row[1], f"{row[2]:.12g}", f"{row[3]:.12g}",
                         f"{row[4]:.12g}"])
    png_path = out / "stability_chart.png"
    plot_stability_chart(chart, png_path)
    return csv_path, png_path


def plot_stability_chart(chart: StabilityChart, path: str | Path,
                         ylim: tuple[float, float] | None = (-5.0, 12.0),
                         highlight_deg: float = 18.0, label_every_deg: float = 6.0) -> Path:
    """Draw ``chart`` like the paper's Fig. 3 (matplotlib, Agg backend) into ``path``.

    ``ylim`` defaults to the paper's visible range (its ticks run -5 to 10); the blue
    branches of small roll angles rise far above it (up to ~300 rad/s at 2 deg) and are
    clipped. ``ylim=None`` shows everything. Each curve pair is labelled with its roll
    angle at its critical speed (where the two branches meet) every ``label_every_deg``
    degrees; the curve of ``highlight_deg`` (the paper's example) is drawn bold and
    labelled, with the speeds where its usual turn changes stability marked.
    """
    from .plotting import figure, save

    fig, ax = figure(figsize=(9.0, 6.0), dpi=120)
    colours = {"green": "tab:green", "blue": "tab:blue"}
    bold = {"green": "darkgreen", "blue": "navy"}
    for i, phi_deg in enumerate(chart.phis_deg):
        crit = chart.critical[i]
        hl = abs(phi_deg - highlight_deg) < 1e-9
        for branch in ("green", "blue"):
            f = chart.frequency[branch][i]
            ok = np.isfinite(f)
            if not np.any(ok):
                continue
            xs, ys = chart.speeds_deg[ok], f[ok]
            if np.all(np.isfinite(crit)):  # join both branches at the critical speed
                xs, ys = np.concatenate(([crit[0]], xs)), np.concatenate(([crit[2]], ys))
            ax.plot(xs, ys, color=bold[branch] if hl else colours[branch],
                    lw=2.4 if hl else (1.6 if phi_deg == 0 else 0.9), zorder=3 if hl else 2)
        labelled = hl or abs(phi_deg / label_every_deg - round(phi_deg / label_every_deg)) < 1e-9
        if not labelled:
            continue
        if np.all(np.isfinite(crit)) and (ylim is None or ylim[0] < crit[2] < ylim[1]):
            ax.annotate(f"{phi_deg:g}°", xy=(crit[0], crit[2]), xytext=(-3, 0),
                        textcoords="offset points", ha="right", va="center",
                        fontsize=9 if hl else 7, fontweight="bold" if hl else "normal",
                        color="k" if hl else "0.3")
        elif phi_deg == 0:
            f = chart.frequency["green"][i]
            j = int(np.argmax(np.isfinite(f)))
            ax.annotate("0° (upright)", xy=(chart.speeds_deg[j], f[j]), xytext=(4, 5),
                        textcoords="offset points", fontsize=7, color="0.3")
    # the highlighted roll angle: where its usual turn changes stability
    k = np.nonzero(np.abs(chart.phis_deg - highlight_deg) < 1e-9)[0]
    if len(k):
        f = chart.frequency["green"][k[0]]
        sgn = np.sign(f)
        idx = np.nonzero(np.isfinite(f[:-1]) & np.isfinite(f[1:]) & (sgn[:-1] * sgn[1:] < 0))[0]
        xs = [float(np.interp(0.0, sorted([f[j], f[j + 1]]),
                              [chart.speeds_deg[j], chart.speeds_deg[j + 1]]
                              if f[j] < f[j + 1] else
                              [chart.speeds_deg[j + 1], chart.speeds_deg[j]])) for j in idx]
        ax.plot(xs, [0.0] * len(xs), "ko", ms=4, zorder=4)
        if len(xs) >= 2:
            ax.annotate(f"ϕ = {highlight_deg:g}°: usual turn unstable\nfrom {xs[0]:.0f} to "
                        f"{xs[1]:.0f} deg/s", xy=(0.5 * (xs[0] + xs[1]), 0.0),
                        xytext=(0.5 * (xs[0] + xs[1]) + 40.0, -3.2), fontsize=8,
                        arrowprops={"arrowstyle": "->", "lw": 0.7})
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xlim(0.0, float(chart.speeds_deg[-1]))
    if ylim is not None:
        ax.set_ylim(*ylim)
    ax.set_xlabel(r"pitch rate $|\dot\theta|$ (deg/s)")
    ax.set_ylabel("signed natural frequency (rad/s)\n"
                  r"$\omega>0$: stable pair $\pm i\omega$;  $-|\lambda|$: unstable")
    phis = chart.phis_deg
    step = float(np.min(np.diff(phis))) if len(phis) > 1 else 0.0
    ax.set_title(f"Stability of the steady turns, roll angle {phis.min():g}° to {phis.max():g}°"
                 + (f" in {step:g}° steps" if step else "") + " (the paper's Fig. 3)")
    ax.plot([], [], color="tab:green", label="usual turning rate (green)")
    ax.plot([], [], color="tab:blue", label="rapid turning rate (blue)")
    ax.plot([], [], color="darkgreen", lw=2.4,
            label=f"ϕ = {highlight_deg:g}° (the paper's example)")
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(True, lw=0.3, alpha=0.5)
    return save(fig, path, dpi=120)


def main(argv: list[str] | None = None) -> int:
    """``python -m torus_fmu.analysis.stability [--out DIR] [--n-speeds N]``: write Fig. 3 for
    the paper's wheel and print the paths and the 18 deg numbers."""
    import argparse

    from torus_fmu.core.dynamics import paper_wheel

    ap = argparse.ArgumentParser(prog="python -m torus_fmu.analysis.stability",
                                 description="stability chart of the paper's Fig. 3")
    ap.add_argument("--out", default="results")
    ap.add_argument("--n-speeds", type=int, default=400)
    args = ap.parse_args(argv)
    model = paper_wheel()
    for p in write_stability_chart(model, args.out, n_speeds=args.n_speeds):
        print(p)
    phi = math.radians(18.0)
    crit = math.degrees(steady.critical_pitch_rate(model, phi))
    bounds = [math.degrees(s) for s in stability_boundaries(model, phi, "green")]
    print(f"phi = 18 deg: critical |theta_dot| = {crit:.2f} deg/s; green branch changes "
          f"stability at " + ", ".join(f"{b:.2f}" for b in bounds) + " deg/s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
