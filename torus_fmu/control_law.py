"""Run-time steering/drive control law of the rolling torus (standard library only).

The SteeringController FMU carries a copy of this file: it must not import numpy,
scipy or any other part of :mod:`torus_fmu`. Everything is plain floats.

The design (:mod:`torus_fmu.control`) linearizes the paper's reduced 4-state system (6),
``x = (phi, phi_dot, theta_dot, psi_dot)``, ``u = (tau_drive, tau_steer)``, at the steady
turn (10) that has the reference roll angle ``phi_ref`` and the reference forward speed
``v_ref = psi_dot c2 - theta_dot c4`` (7) on the usual ("green") branch, augments it with
the integrals of the roll error and of the speed error, and solves an LQR problem there.
It stores, on a grid of ``(v_ref, phi_ref)``, the equilibrium ``(theta_dot*, psi_dot*)``,
the 2x6 gain matrix ``K`` and the 4x4 feedforward map ``F``. This module interpolates
that table bilinearly and applies, with ``phi_f``, ``v_f`` the references after
third-order filters (a roll step becomes a smooth path through steady turns) and
``d = (phi_dot_f, phi_ddot_f, phi_dddot_f, v_dot_f)``::

    (dthd, dpsid, tau_dr_ff, tau_st_ff) = F d
    e = (phi - phi_f, phi_dot - phi_dot_f, theta_dot - theta_dot* - dthd,
         psi_dot - psi_dot* - dpsid, z_phi, z_v)
    (tau_drive, tau_steer) = sat((tau_dr_ff, tau_st_ff) - K e)
    dz_phi/dt = phi - phi_f,   dz_v/dt = speed - v_f   (frozen while saturated)

with ``(theta_dot*, psi_dot*, K, F)`` interpolated at ``(phi_f, v_f)``.

At the equilibrium the control is zero, as it must be: a steady motion of (6) needs
``u = 0`` (with ``theta_st = 0``: rows 2-3 of (6) at ``phi_dot = 0``).

The second half of the module (:func:`design_schedule_stdlib`) is the design of
:mod:`torus_fmu.control` in plain floats -- steady turns and Jacobians from
:mod:`torus_fmu.steady`, the Riccati equation by the matrix sign function, the
feedforward map -- so that the FMU can redesign at initialization for wheel parameters
other than the packaged schedule's. It imports only the standard library and the core
modules the FMU carries with it (:mod:`torus_fmu.steady`, :mod:`torus_fmu.dynamics`).
"""

from __future__ import annotations

import math
from typing import Any

from .defaults import ROLL_OMEGA, SPEED_OMEGA
from .steady import jacobians, slowest_turn, speed_gradient, steady_turn_at_speed

__all__ = ["GainSchedule", "ScheduleError", "SteeringLaw", "MEASUREMENTS", "N_STATES",
           "care", "design_point_stdlib", "design_schedule_stdlib", "feedforward",
           "lqr_problem"]

#: the measured torus outputs the law uses, named as the RollingTorus outputs
MEASUREMENTS = ("phi", "phi_dot", "theta_dot", "psi_dot", "speed")
#: size of the LQR state (4 rate states of (6) + two integrators)
N_STATES = 6
SCHEDULE_FORMAT = "torus_fmu.gain_schedule/1"


class ScheduleError(ValueError):
    """A gain schedule that cannot be used (malformed, or wrong wheel)."""


def _locate(grid: list[float], x: float) -> tuple[int, float]:
    """Index i and weight w with ``x ~ (1 - w) grid[i] + w grid[i + 1]``, clamped to the grid."""
    n = len(grid)
    if n == 1 or x <= grid[0]:
        return 0, 0.0
    if x >= grid[-1]:
        return n - 2, 1.0
    lo, hi = 0, n - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if grid[mid] <= x:
            lo = mid
        else:
            hi = mid
    return lo, (x - grid[lo]) / (grid[lo + 1] - grid[lo])


class GainSchedule:
    """Bilinear interpolation of the LQR gain schedule written by :mod:`torus_fmu.control`.

    ``data`` is the JSON-safe dict of :func:`torus_fmu.control.design_schedule`:
    ``phi_grid`` (rad, increasing), ``speed_grid`` (m/s, increasing), and per speed row
    ``theta_dot``, ``psi_dot`` (rad/s, one per roll grid value) and ``K`` (2x6 per point),
    ``phi_max`` (rad, the largest |phi_ref| with a steady turn at that speed, per row),
    plus ``params`` (the wheel the schedule was designed for).
    """

    def __init__(self, data: dict[str, Any]) -> None:
        try:
            if data.get("format") != SCHEDULE_FORMAT:
                raise ScheduleError(f"unknown gain schedule format {data.get('format')!r}")
            self.phi_grid = [float(v) for v in data["phi_grid"]]
            self.speed_grid = [float(v) for v in data["speed_grid"]]
            self.theta_dot = [[float(v) for v in row] for row in data["theta_dot"]]
            self.psi_dot = [[float(v) for v in row] for row in data["psi_dot"]]
            self.K = [[[[float(v) for v in krow] for krow in k] for k in row]
                      for row in data["K"]]
            self.F = [[[[float(v) for v in frow] for frow in f] for f in row]
                      for row in data["F"]]
            self.phi_max = [float(v) for v in data["phi_max"]]
            self.params = {str(k): float(v) for k, v in data["params"].items()}
        except (KeyError, TypeError, ValueError) as exc:
            if isinstance(exc, ScheduleError):
                raise
            raise ScheduleError(f"malformed gain schedule: {exc!r}") from exc
        n_phi, n_v = len(self.phi_grid), len(self.speed_grid)
        if n_phi < 2 or n_v < 2:
            raise ScheduleError("gain schedule needs at least 2 roll and 2 speed grid values")
        for grid in (self.phi_grid, self.speed_grid):
            if any(not b > a for a, b in zip(grid, grid[1:])):
                raise ScheduleError("gain schedule grids must be strictly increasing")
        shapes_ok = (
            len(self.theta_dot) == n_v and len(self.psi_dot) == n_v and len(self.K) == n_v
            and len(self.phi_max) == n_v
            and all(len(r) == n_phi for r in self.theta_dot)
            and all(len(r) == n_phi for r in self.psi_dot)
            and all(len(r) == n_phi and all(len(k) == 2 and all(len(kr) == N_STATES for kr in k)
                                            for k in r) for r in self.K)
            and len(self.F) == n_v
            and all(len(r) == n_phi and all(len(f) == 4 and all(len(fr) == 4 for fr in f)
                                            for f in r) for r in self.F)
        )
        if not shapes_ok:
            raise ScheduleError("gain schedule arrays do not match the grids")
        values = [v for r in self.theta_dot + self.psi_dot for v in r] + self.phi_max
        values += [g for tab in (self.K, self.F) for r in tab for k in r for kr in k for g in kr]
        if not all(math.isfinite(v) for v in values):
            raise ScheduleError("gain schedule contains non-finite values")

    def mismatch(self, params: dict[str, float], rel_tol: float = 1e-9) -> list[str]:
        """Names of wheel parameters that differ from those the schedule was designed for."""
        out = []
        for name, val in params.items():
            ref = self.params.get(name)
            if ref is None or not math.isclose(float(val), ref, rel_tol=rel_tol, abs_tol=1e-12):
                out.append(f"{name} = {val!r} (schedule designed for {ref!r})")
        return out

    def speed_range(self) -> tuple[float, float]:
        """The scheduled speed range (m/s); references outside it are clamped."""
        return self.speed_grid[0], self.speed_grid[-1]

    def roll_limit(self, v_ref: float) -> float:
        """Largest |phi_ref| (rad) the schedule supports at speed ``v_ref`` (interpolated)."""
        i, w = _locate(self.speed_grid, v_ref)
        lim = (1.0 - w) * self.phi_max[i] + w * self.phi_max[i + 1]
        return min(lim, self.phi_grid[-1], -self.phi_grid[0])

    def lookup(self, phi_ref: float, v_ref: float
               ) -> tuple[float, float, list[list[float]], list[list[float]]]:
        """``(theta_dot*, psi_dot*, K, F)`` at the reference, bilinear in (v_ref, phi_ref).

        The caller clamps the references to :meth:`speed_range` and :meth:`roll_limit`.
        """
        key = (phi_ref, v_ref)
        cached = self.__dict__.get("_lookup_cache")
        if cached is not None and cached[0] == key:
            return cached[1]  # steady references: the same point every step
        i, wv = _locate(self.speed_grid, v_ref)
        j, wp = _locate(self.phi_grid, phi_ref)
        w00 = (1.0 - wv) * (1.0 - wp)
        w01 = (1.0 - wv) * wp
        w10 = wv * (1.0 - wp)
        w11 = wv * wp

        def blend(tab: list[list[float]]) -> float:
            return (w00 * tab[i][j] + w01 * tab[i][j + 1]
                    + w10 * tab[i + 1][j] + w11 * tab[i + 1][j + 1])

        def blend_matrix(tab: list) -> list[list[float]]:
            m00, m01, m10, m11 = tab[i][j], tab[i][j + 1], tab[i + 1][j], tab[i + 1][j + 1]
            return [[w00 * m00[r][c] + w01 * m01[r][c] + w10 * m10[r][c] + w11 * m11[r][c]
                     for c in range(len(m00[0]))] for r in range(len(m00))]

        out = (blend(self.theta_dot), blend(self.psi_dot), blend_matrix(self.K),
               blend_matrix(self.F))
        self._lookup_cache = (key, out)
        return out


def _filter3(x: float, xd: float, xdd: float, target: float, omega: float,
             dt: float) -> tuple[float, float, float]:
    """Exact step of the filter ``omega^3 / (s + omega)^3`` (triple real pole) towards ``target``.

    With ``e = x - target``: ``e(t) = (a + b t + c t^2) exp(-omega t)``, ``a = e0``,
    ``b = e0' + omega a``, ``c = (e0'' + 2 omega b - omega^2 a) / 2``; returns
    ``(x, x', x'')`` at ``dt``. Unconditionally stable, smooth (continuous acceleration).
    """
    if omega * dt > 700.0:
        # exp(-700) ~ 1e-304: the filter has reached its target to double precision (and
        # the polynomial below would overflow to inf * 0 = NaN for absurdly long steps)
        return target, 0.0, 0.0
    a = x - target
    b = xd + omega * a
    c = 0.5 * (xdd + 2.0 * omega * b - omega * omega * a)
    decay = math.exp(-omega * dt)
    p = a + (b + c * dt) * dt
    dp = b + 2.0 * c * dt
    return (target + p * decay,
            (dp - omega * p) * decay,
            (2.0 * c - 2.0 * omega * dp + omega * omega * p) * decay)


class SteeringLaw:
    """The scheduled LQR law with reference filters, integral action, saturation, anti-windup.

    The references pass through third-order filters ``omega^3 / (s + omega)^3``
    (``roll_omega``, ``speed_omega``, rad/s): a step of ``phi_ref`` becomes a smooth path
    through the scheduled steady turns, along which the law is scheduled and whose rate is the
    roll-rate reference. Direct feedthrough: :meth:`output` is a pure function of the
    measurements and the internal state (filter states, ``z_phi``, ``z_v``);
    :meth:`advance` moves that state over one communication step with the inputs held
    (zero-order hold). Call :meth:`reset` with the references before the first step.
    """

    def __init__(self, schedule: GainSchedule, tau_steer_max: float, tau_drive_max: float,
                 roll_omega: float = ROLL_OMEGA, speed_omega: float = SPEED_OMEGA) -> None:
        for name, val in (("tau_steer_max", tau_steer_max), ("tau_drive_max", tau_drive_max),
                          ("roll_omega", roll_omega), ("speed_omega", speed_omega)):
            if not (math.isfinite(val) and val > 0.0):
                raise ValueError(f"{name} = {val!r} must be finite and > 0")
        self.schedule = schedule
        self.tau_steer_max = float(tau_steer_max)
        self.tau_drive_max = float(tau_drive_max)
        self.roll_omega = float(roll_omega)
        self.speed_omega = float(speed_omega)
        self.phi_f = self.phi_dot_f = self.phi_ddot_f = 0.0
        self.v_f = self.schedule.speed_range()[0]
        self.v_dot_f = self.v_ddot_f = 0.0
        self.z_phi = 0.0
        self.z_v = 0.0
        self.phi_target = 0.0
        self.v_target = self.v_f
        self._raw_key: tuple | None = None
        self._raw_val = (0.0, 0.0)
        self._ref_cache: dict[tuple[float, float], tuple[float, float]] = {}

    def set_references(self, phi_ref: float, v_ref: float) -> None:
        """New reference inputs (the filters' targets), held until changed."""
        self.phi_target = float(phi_ref)
        self.v_target = float(v_ref)

    def references(self, phi_ref: float, v_ref: float) -> tuple[float, float]:
        """The references clamped to the scheduled region (speed range, roll limit)."""
        cache = self._ref_cache
        out = cache.get((phi_ref, v_ref))
        if out is not None:
            return out
        v_lo, v_hi = self.schedule.speed_range()
        v = min(max(v_ref, v_lo), v_hi)
        lim = self.schedule.roll_limit(v)
        out = (min(max(phi_ref, -lim), lim), v)
        if len(cache) > 16:  # a few pairs recur within a step; keep the cache small
            cache.clear()
        cache[(phi_ref, v_ref)] = out
        return out

    def reset(self, phi_ref: float, v_ref: float) -> None:
        """Start the filters at rest at the (clamped) references; zero the integrators."""
        self.set_references(phi_ref, v_ref)
        self.phi_f, self.v_f = self.references(phi_ref, v_ref)
        self.phi_dot_f = self.phi_ddot_f = self.v_dot_f = self.v_ddot_f = 0.0
        self.z_phi = self.z_v = 0.0

    def _raw(self, phi: float, phi_dot: float, theta_dot: float,
             psi_dot: float) -> tuple[float, float]:
        """Unsaturated ``(tau_drive, tau_steer)`` at the filtered references.

        A pure function of the measurements and the internal state: a co-simulation step
        asks for it twice with the same arguments (the torques read after the inputs are
        set, then :meth:`advance`'s anti-windup test), so the last result is kept.
        """
        key = (phi, phi_dot, theta_dot, psi_dot, self.phi_f, self.phi_dot_f, self.phi_ddot_f,
               self.v_f, self.v_dot_f, self.z_phi, self.z_v, self.phi_target, self.v_target)
        if key == self._raw_key:
            return self._raw_val
        self._raw_val = val = self._raw_uncached(phi, phi_dot, theta_dot, psi_dot)
        self._raw_key = key
        return val

    def _raw_uncached(self, phi: float, phi_dot: float, theta_dot: float,
                      psi_dot: float) -> tuple[float, float]:
        phi_r, v_r = self.references(self.phi_f, self.v_f)
        thd_eq, psid_eq, K, F = self.schedule.lookup(phi_r, v_r)
        d = (self.phi_dot_f, self.phi_ddot_f, self._phi_dddot_f(), self.v_dot_f)
        ff = [sum(f * x for f, x in zip(row, d)) for row in F]
        e = (phi - phi_r, phi_dot - self.phi_dot_f, theta_dot - thd_eq - ff[0],
             psi_dot - psid_eq - ff[1], self.z_phi, self.z_v)
        k0, k1 = K
        return (ff[2] - sum(k * x for k, x in zip(k0, e)),
                ff[3] - sum(k * x for k, x in zip(k1, e)))

    def _phi_dddot_f(self) -> float:
        """Third derivative of the filtered roll reference, from the filter's own equation."""
        w = self.roll_omega
        phi_t, _ = self.references(self.phi_target, self.v_target)
        return (w * w * w * (phi_t - self.phi_f) - 3.0 * w * w * self.phi_dot_f
                - 3.0 * w * self.phi_ddot_f)

    def output(self, phi: float, phi_dot: float, theta_dot: float,
               psi_dot: float) -> tuple[float, float]:
        """``(tau_steer, tau_drive)`` (N m), each saturated at its limit."""
        u_dr, u_st = self._raw(phi, phi_dot, theta_dot, psi_dot)
        return (min(max(u_st, -self.tau_steer_max), self.tau_steer_max),
                min(max(u_dr, -self.tau_drive_max), self.tau_drive_max))

    def saturated(self, phi: float, phi_dot: float, theta_dot: float, psi_dot: float) -> bool:
        """True when either torque is at its limit."""
        u_dr, u_st = self._raw(phi, phi_dot, theta_dot, psi_dot)
        return abs(u_st) >= self.tau_steer_max or abs(u_dr) >= self.tau_drive_max

    def advance(self, dt: float, phi: float, phi_dot: float, theta_dot: float, psi_dot: float,
                speed: float) -> None:
        """Move the internal state over ``dt`` with the inputs (and references) held.

        The integrators (explicit Euler) use the errors at the start of the step and are
        frozen while a torque is saturated (conditional-integration anti-windup); the
        filters step exactly towards the clamped references.
        """
        if not self.saturated(phi, phi_dot, theta_dot, psi_dot):
            phi_r, v_r = self.references(self.phi_f, self.v_f)
            self.z_phi += dt * (phi - phi_r)
            self.z_v += dt * (speed - v_r)
        phi_t, v_t = self.references(self.phi_target, self.v_target)
        self.phi_f, self.phi_dot_f, self.phi_ddot_f = _filter3(
            self.phi_f, self.phi_dot_f, self.phi_ddot_f, phi_t, self.roll_omega, dt)
        self.v_f, self.v_dot_f, self.v_ddot_f = _filter3(
            self.v_f, self.v_dot_f, self.v_ddot_f, v_t, self.speed_omega, dt)

    _STATE = ("phi_f", "phi_dot_f", "phi_ddot_f", "v_f", "v_dot_f", "v_ddot_f", "z_phi", "z_v",
              "phi_target", "v_target")

    def get_state(self) -> dict[str, float]:
        """The internal state (JSON-safe)."""
        return {name: getattr(self, name) for name in self._STATE}

    def set_state(self, state: dict[str, float]) -> None:
        """Restore what :meth:`get_state` returned."""
        vals = {name: float(state[name]) for name in self._STATE}
        if not all(math.isfinite(v) for v in vals.values()):
            raise ValueError("non-finite controller state")
        for name, val in vals.items():
            setattr(self, name, val)


# =====================================================================================
# Design at initialization, standard library only
# =====================================================================================
# The FMU ships a schedule designed by torus_fmu.control (numpy/scipy) for the paper's
# wheel. For other wheel parameters it redesigns at initialization with the functions
# below: the same design (operating points, linearization of (6), LQR, feedforward), in
# plain floats. They take a model object with the interface of
# torus_fmu.dynamics.TorusModel (rhs4, speed, geometry); tests/test_control.py checks
# them against torus_fmu.control.

Matrix = list[list[float]]


def _zeros(n: int, m: int) -> Matrix:
    return [[0.0] * m for _ in range(n)]


def _eye(n: int) -> Matrix:
    return [[1.0 if i == j else 0.0 for j in range(n)] for i in range(n)]


def _matmul(a: Matrix, b: Matrix) -> Matrix:
    bt = list(zip(*b))
    return [[sum(x * y for x, y in zip(row, col)) for col in bt] for row in a]


def _transpose(a: Matrix) -> Matrix:
    return [list(r) for r in zip(*a)]


def _inverse(a: Matrix) -> Matrix:
    """Gauss-Jordan inverse with partial pivoting; raises ValueError if singular."""
    n = len(a)
    m = [list(row) + [1.0 if i == j else 0.0 for j in range(n)] for i, row in enumerate(a)]
    for col in range(n):
        piv = max(range(col, n), key=lambda r: abs(m[r][col]))
        if m[piv][col] == 0.0 or not math.isfinite(m[piv][col]):
            raise ValueError("singular matrix")
        m[col], m[piv] = m[piv], m[col]
        p = m[col]
        inv_p = 1.0 / p[col]
        for k in range(2 * n):
            p[k] *= inv_p
        for r in range(n):
            if r != col:
                row = m[r]
                f = row[col]
                if f != 0.0:
                    for k in range(col, 2 * n):
                        row[k] -= f * p[k]
    return [row[n:] for row in m]


def _det_abs_log(a: Matrix) -> float:
    """log |det a| by LU with partial pivoting."""
    n = len(a)
    m = [list(r) for r in a]
    acc = 0.0
    for col in range(n):
        piv = max(range(col, n), key=lambda r: abs(m[r][col]))
        if m[piv][col] == 0.0:
            return -math.inf
        m[col], m[piv] = m[piv], m[col]
        p = m[col]
        acc += math.log(abs(p[col]))
        for r in range(col + 1, n):
            f = m[r][col] / p[col]
            if f != 0.0:
                row = m[r]
                for k in range(col, n):
                    row[k] -= f * p[k]
    return acc


def _solve2(a11: float, a12: float, a21: float, a22: float, b1: float,
            b2: float) -> tuple[float, float]:
    det = a11 * a22 - a12 * a21
    if det == 0.0 or not math.isfinite(det):
        raise ValueError("singular 2x2 system")
    return (a22 * b1 - a12 * b2) / det, (a11 * b2 - a21 * b1) / det


def care(A: Matrix, B: Matrix, Q: Matrix, R: Matrix, tol: float = 1e-13,
         max_iter: int = 100) -> Matrix:
    """Stabilizing solution X of ``A^T X + X A - X B R^-1 B^T X + Q = 0``.

    Matrix sign function of the Hamiltonian ``H = [[A, -G], [-Q, -A^T]]``,
    ``G = B R^-1 B^T``, by the scaled Newton iteration ``Z <- (Z / c + c Z^-1) / 2``,
    ``c = |det Z|^(1/2n)``; then ``[W12; W22 + I] X = -[W11 + I; W21]`` (least squares).
    Raises ValueError when it does not converge (e.g. not stabilizable).
    """
    n = len(A)
    G = _matmul(_matmul(B, _inverse(R)), _transpose(B))
    Z = [A[i] + [-g for g in G[i]] for i in range(n)]
    Z += [[-q for q in Q[i]] + [-A[j][i] for j in range(n)] for i in range(n)]
    N = 2 * n
    for _ in range(max_iter):
        Zi = _inverse(Z)
        c = math.exp(_det_abs_log(Z) / N)
        Zn = [[0.5 * (Z[i][j] / c + c * Zi[i][j]) for j in range(N)] for i in range(N)]
        diff = math.sqrt(sum((Zn[i][j] - Z[i][j]) ** 2 for i in range(N) for j in range(N)))
        norm = math.sqrt(sum(v * v for row in Zn for v in row))
        Z = Zn
        if diff <= tol * norm:
            break
    else:
        raise ValueError("CARE: the sign iteration did not converge")
    M = [Z[i][n:] for i in range(n)] + [[Z[n + i][n + j] + (1.0 if i == j else 0.0)
                                         for j in range(n)] for i in range(n)]
    Nm = [[-(Z[i][j] + (1.0 if i == j else 0.0)) for j in range(n)] for i in range(n)]
    Nm += [[-Z[n + i][j] for j in range(n)] for i in range(n)]
    Mt = _transpose(M)
    X = _matmul(_inverse(_matmul(Mt, M)), _matmul(Mt, Nm))
    X = [[0.5 * (X[i][j] + X[j][i]) for j in range(n)] for i in range(n)]
    if not all(math.isfinite(v) for row in X for v in row):
        raise ValueError("CARE: non-finite solution")
    return X


def lqr_problem(model: Any, x4: tuple[float, float, float, float],
                weights: dict[str, float]) -> tuple[Matrix, Matrix, Matrix, Matrix]:
    """``(A_a 6x6, B_a 6x2, Q, R)``: (6) linearized at ``x4`` plus the roll and speed
    error integrators, and the Bryson weights (see :mod:`torus_fmu.control`)."""
    A, B = jacobians(model, x4)
    cv = speed_gradient(model, x4)
    Aa = _zeros(6, 6)
    for i in range(4):
        Aa[i][:4] = A[i]
    Aa[4][0] = 1.0
    Aa[5][:4] = cv
    Ba = [list(B[i]) for i in range(4)] + [[0.0, 0.0], [0.0, 0.0]]
    w = weights
    diag = [1 / w["phi"] ** 2, 1 / w["phi_dot"] ** 2, 0.0, 1 / w["psi_dot"] ** 2,
            1 / w["int_phi"] ** 2, 1 / w["int_speed"] ** 2]
    cva = cv + [0.0, 0.0]
    Q = [[(diag[i] if i == j else 0.0) + cva[i] * cva[j] / w["speed"] ** 2 for j in range(6)]
         for i in range(6)]
    R = [[1 / w["tau_drive"] ** 2, 0.0], [0.0, 1 / w["tau_steer"] ** 2]]
    return Aa, Ba, Q, R


def feedforward(model: Any, phi: float, v: float, Aa: Matrix, Ba: Matrix) -> Matrix:
    """Linear feedforward along a smooth reference path, from the linearization of (6).

    Maps ``d = (phi_dot_r, phi_ddot_r, phi_dddot_r, v_dot_r)`` to
    ``(dtheta_dot, dpsi_dot, tau_drive, tau_steer)``: the rate offsets from the steady
    turn that give the roll acceleration ``phi_ddot_r`` at constant speed (row 1 of (6)
    with ``C_v dx = 0``), and the torques that move the rates along the path: rows 2-3 of
    (6), ``(theta_ddot, psi_ddot) = A[2:4, 1] phi_dot + B[2:4] u``, must equal the time
    derivative of the rate reference ``(theta_dot*, psi_dot*)(phi_r, v_r) + offsets``.
    ``Aa, Ba`` are the augmented matrices of :func:`lqr_problem` (rows 0-3 are (6), row 5
    of ``Aa`` is the speed gradient).
    """
    A, B, cv = Aa, Ba, Aa[5]
    g_t, g_p = _solve2(A[1][2], A[1][3], cv[2], cv[3], 1.0, 0.0)
    h = 1e-5
    tp, pp = steady_turn_at_speed(model, phi + h, v)
    tm, pm = steady_turn_at_speed(model, phi - h, v)
    thd_phi, psid_phi = (tp - tm) / (2 * h), (pp - pm) / (2 * h)
    hv = 1e-6 * max(1.0, v)
    tp, pp = steady_turn_at_speed(model, phi, v + hv)
    tm, pm = steady_turn_at_speed(model, phi, v - hv)
    thd_v, psid_v = (tp - tm) / (2 * hv), (pp - pm) / (2 * hv)
    need = [[thd_phi - A[2][1], 0.0, g_t, thd_v], [psid_phi - A[3][1], 0.0, g_p, psid_v]]
    F = _zeros(4, 4)
    F[0][1], F[1][1] = g_t, g_p
    for c in range(4):
        F[2][c], F[3][c] = _solve2(B[2][0], B[2][1], B[3][0], B[3][1], need[0][c], need[1][c])
    return F


def design_point_stdlib(model: Any, phi: float, v: float,
                        weights: dict[str, float]) -> tuple[float, float, Matrix, Matrix]:
    """``(theta_dot*, psi_dot*, K 2x6, F 4x4)`` at (phi, v): LQR on :func:`lqr_problem`
    with this module's Riccati solver :func:`care`, and :func:`feedforward`.
    (:func:`torus_fmu.control.design_point` solves the same problem with scipy.)
    """
    thd, psid = steady_turn_at_speed(model, phi, v)
    Aa, Ba, Q, R = lqr_problem(model, (phi, 0.0, thd, psid), weights)
    X = care(Aa, Ba, Q, R)
    K = _matmul(_matmul(_inverse(R), _transpose(Ba)), X)
    return thd, psid, K, feedforward(model, phi, v, Aa, Ba)


def design_schedule_stdlib(model: Any, phi_grid: list[float], speed_grid: list[float],
                           weights: dict[str, float], params: dict[str, float],
                           margin: float = 1.15) -> dict[str, Any]:
    """The gain schedule of :func:`torus_fmu.control.design_schedule`, in plain floats.

    Same layout (usable by :class:`GainSchedule`), without the closed loop eigenvalues.
    Raises ValueError if the design fails at a grid point (e.g. not stabilizable).
    """
    if 0.0 not in phi_grid:
        raise ValueError("the roll grid must contain 0 (straight running)")
    j0 = phi_grid.index(0.0)
    out: dict[str, Any] = {"format": SCHEDULE_FORMAT, "params": dict(params),
                           "weights": dict(weights), "phi_grid": list(phi_grid),
                           "speed_grid": list(speed_grid), "phi_max": [], "theta_dot": [],
                           "psi_dot": [], "K": [], "F": [],
                           "description": "redesigned at initialization (control_law, stdlib)"}
    for v in speed_grid:
        row: dict[int, tuple] = {}
        for j, phi in enumerate(phi_grid):
            if phi != 0.0 and slowest_turn(model, phi) * margin >= v:
                continue
            row[j] = design_point_stdlib(model, phi, v, weights)
        lo = hi = j0
        while lo - 1 in row:
            lo -= 1
        while hi + 1 in row:
            hi += 1
        out["phi_max"].append(min(-phi_grid[lo], phi_grid[hi]))
        pts = [row[min(max(j, lo), hi)] for j in range(len(phi_grid))]
        out["theta_dot"].append([p[0] for p in pts])
        out["psi_dot"].append([p[1] for p in pts])
        out["K"].append([p[2] for p in pts])
        out["F"].append([p[3] for p in pts])
    return out
