"""Run-time steering/drive control law of the rolling torus (standard library only).

The SteeringController FMU carries a copy of this file (and of the packaged gain schedule,
``gain_schedule.json`` beside it): it imports only the standard library and the core's
:mod:`~torus_fmu.core.defaults`, :mod:`~torus_fmu.core.dynamics` and
:mod:`~torus_fmu.core.profiles`. Everything is plain floats.

The design (:mod:`torus_fmu.core.control_design`) linearizes the paper's reduced 4-state system
(6), ``x = (phi, phi_dot, theta_dot, psi_dot)``, ``u = (tau_drive, tau_steer)``, at the
steady turn (10) that has the reference roll angle ``phi_ref`` and the reference forward
speed ``v_ref = psi_dot c2 - theta_dot c4`` (7) on the usual ("green") branch, augments it
with the integrals of the roll error and of the speed error, and solves an LQR problem
there. It stores, on a grid of ``(v_ref, phi_ref)``, the equilibrium
``(theta_dot*, psi_dot*)``, the 2x6 gain matrix ``K`` and the 4x4 feedforward map ``F``.
This module interpolates that table (:class:`GainSchedule`) and applies, with ``phi_f``,
``v_f`` the references after third-order filters (a roll step becomes a smooth path
through steady turns) and ``d = (phi_dot_f, phi_ddot_f, phi_dddot_f, v_dot_f)``::

    (dthd, dpsid, tau_dr_ff, tau_st_ff) = F d
    theta_dot_v = (psi_dot c2(phi) - speed) / c4(phi)      (7) solved for theta_dot
    e = (phi - phi_f, phi_dot - phi_dot_f, theta_dot_v - theta_dot* - dthd,
         psi_dot - psi_dot* - dpsid, z_phi, z_v)
    (tau_drive, tau_steer) = sat((tau_dr_ff, tau_st_ff) - K e)
    dz_phi/dt = phi - phi_f,   dz_v/dt = speed - v_f   (frozen while saturated)

with ``(theta_dot*, psi_dot*, K, F)`` interpolated at ``(phi_f, v_f)`` and ``c2``, ``c4``
those of the schedule's wheel (the design's) at the measured roll angle.

**The speed loop measures the pitch rate through the speed.** ``theta_dot_v`` is the pitch
rate at which the design's wheel has the measured speed at the measured roll and yaw rate.
On that wheel it is the measured pitch rate (the plant's speed output is (7)), so the law
is the LQR design's; on a wheel of other radii it is not: the pitch rate the design's
wheel needs for ``v_ref`` (``theta_dot*``; upright ``-v_ref / (r + rho)``) is another speed
on that wheel, and the law fed back ``theta_dot - theta_dot*`` until this change, which
drove such a wheel towards the wrong speed while only the slow speed integrator pulled it
back: 1.0-1.4 % off at 6 s for rho x 0.7 in ``sweep robustness``, every miss of the
10^5-plant study on the speed. With ``theta_dot_v`` the proportional speed feedback has the
reference speed as its target on every wheel. (Feeding back ``speed - v_f`` with the gains
rewritten for it, ``K[:, 2] / (dv/dtheta_dot)``, the same law to first order, was tried:
it holds the speed as well, but on the design's wheel the nonlinear terms of (7) in a
large roll kick cost 24 of the 247 kicks of ``sweep basin`` at zero speed kick.) The
measured pitch rate is not read.

At the equilibrium the control is zero, as it must be: a steady motion of (6) needs
``u = 0`` (with ``theta_st = 0``: rows 2-3 of (6) at ``phi_dot = 0``).
"""

from __future__ import annotations

import json
import math
from bisect import bisect_right
from pathlib import Path
from typing import Any

from .defaults import PHI_GEOMETRY, ROLL_OMEGA, SPEED_OMEGA
from .dynamics import TorusModel, TorusParameters
from .profiles import StandardTorus

__all__ = ["GainSchedule", "ScheduleError", "SteeringLaw", "N_STATES", "PHI_GEOMETRY",
           "SCHEDULE_FILE", "SCHEDULE_FORMAT", "packaged_schedule"]

#: size of the LQR state (4 rate states of (6) + two integrators)
N_STATES = 6
SCHEDULE_FORMAT = "torus_fmu.gain_schedule/1"
#: the packaged schedule (the paper's wheel), a data file beside this module; the FMU
#: build copies it beside the FMU's copy of this module (in the FMU's resources)
SCHEDULE_FILE = Path(__file__).with_name("gain_schedule.json")


class ScheduleError(ValueError):
    """A gain schedule that cannot be used (malformed, or wrong wheel)."""


def packaged_schedule() -> dict[str, Any]:
    """The packaged gain schedule (:data:`SCHEDULE_FILE`) as a dict."""
    try:
        return json.loads(SCHEDULE_FILE.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ScheduleError(f"cannot read the packaged gain schedule {SCHEDULE_FILE}: "
                            f"{exc}") from exc


def _locate(grid: list[float], x: float) -> tuple[int, float]:
    """Index i and weight w with ``x ~ (1 - w) grid[i] + w grid[i + 1]``, clamped to the grid."""
    n = len(grid)
    if n == 1 or x <= grid[0]:
        return 0, 0.0
    if x >= grid[-1]:
        return n - 2, 1.0
    lo = bisect_right(grid, x) - 1  # grid[lo] <= x < grid[lo + 1]
    return lo, (x - grid[lo]) / (grid[lo + 1] - grid[lo])


def _slopes(grid: list[float], values: list[float]) -> list[float]:
    """Derivatives at the nodes: the three-point (second-order) formula of a non-uniform
    grid inside, the secant at both ends."""
    n = len(grid)
    out = [(values[1] - values[0]) / (grid[1] - grid[0])]
    for k in range(1, n - 1):
        h0, h1 = grid[k] - grid[k - 1], grid[k + 1] - grid[k]
        out.append((h0 * h0 * (values[k + 1] - values[k]) + h1 * h1 * (values[k] - values[k - 1]))
                   / (h0 * h1 * (h0 + h1)))
    out.append((values[-1] - values[-2]) / (grid[-1] - grid[-2]))
    return out


def _hermite(t: float, h: float) -> tuple[float, float, float, float]:
    """Cubic Hermite basis on a cell of width ``h`` at ``t`` in [0, 1]: the weights of
    ``(f0, f1, f0', f1')``."""
    t2 = t * t
    t3 = t2 * t
    return (2.0 * t3 - 3.0 * t2 + 1.0, 3.0 * t2 - 2.0 * t3, h * (t3 - 2.0 * t2 + t),
            h * (t3 - t2))


class GainSchedule:
    """Interpolation of the LQR gain schedule of
    :func:`torus_fmu.core.control_design.design_schedule`.

    ``data``: ``phi_grid`` (rad, increasing), ``speed_grid`` (m/s, increasing), and per
    speed row ``theta_dot``, ``psi_dot`` (rad/s, one per roll grid value), ``K`` (2x6 per
    point), ``F`` (4x4 per point), ``phi_max`` (rad, the largest |phi_ref| with a steady
    turn at that speed, per row), plus ``params`` (the wheel the schedule was designed for)
    and ``weights`` (the LQR weights it was designed with).

    The equilibrium ``(theta_dot*, psi_dot*)`` is interpolated by tensor-product cubic
    Hermite polynomials (node slopes from :func:`_slopes`), so that it and its derivatives
    are continuous in the reference: the law multiplies the equilibrium by gains of
    hundreds of N m per rad/s, and the kinks of a bilinear equilibrium at every node made
    the drive torque jump (about 0.09 N m per 5 ms step in the slalom at each 2 deg node).
    ``K`` and ``F`` are interpolated bilinearly (continuous; they multiply small errors and
    the reference's derivatives).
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
            self.weights = {str(k): float(v) for k, v in data["weights"].items()}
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
        params = self.params
        try:
            #: ``(rho, c2, c3, c4)`` of the schedule's wheel at a roll angle
            #: (:meth:`torus_fmu.core.dynamics.TorusModel.geometry`)
            self.geometry = TorusModel(TorusParameters(
                m=params["m"], Ix=params["Ix"], Iy=params["Iy"], g=params["g"],
                castor_angle=params["castor_angle"],
                profile=StandardTorus(params["r"], params["rho"]))).geometry
        except (KeyError, ValueError) as exc:
            raise ScheduleError(f"the gain schedule's wheel is not a standard torus the "
                                f"model accepts: {exc}") from exc
        #: the largest magnitude in the tables (bounds what the law can multiply)
        self.magnitude = max(abs(v) for v in values)
        self._lookup_cache: tuple = (None, None)
        # node slopes of the equilibrium tables, d/dphi along each speed row and d/dv along
        # each roll column
        self._eq = []
        for tab in (self.theta_dot, self.psi_dot):
            d_phi = [_slopes(self.phi_grid, row) for row in tab]
            cols = [_slopes(self.speed_grid, [tab[i][j] for i in range(n_v)])
                    for j in range(n_phi)]
            d_v = [[cols[j][i] for j in range(n_phi)] for i in range(n_v)]
            self._eq.append((tab, d_phi, d_v))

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
        """``(theta_dot*, psi_dot*, K, F)`` at the reference (see the class docstring).

        The caller clamps the references to :meth:`speed_range` and :meth:`roll_limit`.
        """
        key = (phi_ref, v_ref)
        cached = self._lookup_cache
        if cached[0] == key:
            return cached[1]  # steady references: the same point every step
        i, wv = _locate(self.speed_grid, v_ref)
        j, wp = _locate(self.phi_grid, phi_ref)
        w00 = (1.0 - wv) * (1.0 - wp)
        w01 = (1.0 - wv) * wp
        w10 = wv * (1.0 - wp)
        w11 = wv * wp

        sv, sp = self.speed_grid, self.phi_grid
        a0, a1, b0, b1 = _hermite(wv, sv[i + 1] - sv[i])
        c0, c1, d0, d1 = _hermite(wp, sp[j + 1] - sp[j])

        def smooth(tab: list[list[float]], d_phi: list[list[float]],
                   d_v: list[list[float]]) -> float:
            lo, hi = tab[i], tab[i + 1]
            return (a0 * (c0 * lo[j] + c1 * lo[j + 1] + d0 * d_phi[i][j] + d1 * d_phi[i][j + 1])
                    + a1 * (c0 * hi[j] + c1 * hi[j + 1] + d0 * d_phi[i + 1][j]
                            + d1 * d_phi[i + 1][j + 1])
                    + b0 * (c0 * d_v[i][j] + c1 * d_v[i][j + 1])
                    + b1 * (c0 * d_v[i + 1][j] + c1 * d_v[i + 1][j + 1]))

        def blend_matrix(tab: list) -> list[list[float]]:
            m00, m01, m10, m11 = tab[i][j], tab[i][j + 1], tab[i + 1][j], tab[i + 1][j + 1]
            return [[w00 * m00[r][c] + w01 * m01[r][c] + w10 * m10[r][c] + w11 * m11[r][c]
                     for c in range(len(m00[0]))] for r in range(len(m00))]

        out = (smooth(*self._eq[0]), smooth(*self._eq[1]), blend_matrix(self.K),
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
        #: the filters' targets: the reference inputs clamped to the scheduled region
        self.targets = self.references(self.phi_target, self.v_target)
        #: the set point: the filtered references clamped (kept up to date with the filters)
        self.set_point = self.references(self.phi_f, self.v_f)

    def set_references(self, phi_ref: float, v_ref: float) -> None:
        """New reference inputs (the filters' targets), held until changed."""
        if phi_ref != self.phi_target or v_ref != self.v_target:
            self.phi_target = float(phi_ref)
            self.v_target = float(v_ref)
            self.targets = self.references(self.phi_target, self.v_target)
            self._raw_key = None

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
        self.phi_f, self.v_f = self.set_point = self.references(phi_ref, v_ref)
        self.phi_dot_f = self.phi_ddot_f = self.v_dot_f = self.v_ddot_f = 0.0
        self.z_phi = self.z_v = 0.0
        self._raw_key = None

    def _raw(self, phi: float, phi_dot: float, psi_dot: float,
             speed: float) -> tuple[float, float]:
        """Unsaturated ``(tau_drive, tau_steer)`` at the filtered references.

        A pure function of the measurements and the internal state: a co-simulation step
        asks for it twice with the same arguments (the torques read after the inputs are
        set, then :meth:`advance`'s anti-windup test), so the last result is kept until the
        measurements or the state change (every method that changes the state clears it).
        """
        key = (phi, phi_dot, psi_dot, speed)
        if key == self._raw_key:
            return self._raw_val
        self._raw_val = val = self._raw_uncached(phi, phi_dot, psi_dot, speed)
        self._raw_key = key
        return val

    def _raw_uncached(self, phi: float, phi_dot: float, psi_dot: float,
                      speed: float) -> tuple[float, float]:
        phi_r, v_r = self.set_point
        thd_eq, psid_eq, K, F = self.schedule.lookup(phi_r, v_r)
        # d = (phi_dot_f, phi_ddot_f, phi_dddot_f, v_dot_f); the third derivative of the
        # filtered roll reference from the filter's own equation. The products are written
        # out (the same sums in the same order as sum(f * x for ...), bit for bit), with the
        # clamped references kept by the state: measured (timeit) 45 -> 9.4 us per call
        w = self.roll_omega
        d0, d1, d3 = self.phi_dot_f, self.phi_ddot_f, self.v_dot_f
        phi_t = self.targets[0]
        d2 = w * w * w * (phi_t - self.phi_f) - 3.0 * w * w * d0 - 3.0 * w * d1
        f0, f1, f2, f3 = F
        e0 = phi - phi_r
        e1 = phi_dot - d0
        # the geometry at the roll angle clamped to where the model guarantees c4 > 0
        # (a fallen wheel's |phi| > pi/2 gives no division by zero)
        pg = phi if -PHI_GEOMETRY <= phi <= PHI_GEOMETRY else (
            PHI_GEOMETRY if phi > PHI_GEOMETRY else -PHI_GEOMETRY if phi < -PHI_GEOMETRY else phi)
        _, c2, _, c4 = self.schedule.geometry(pg)
        e2 = ((psi_dot * c2 - speed) / c4 - thd_eq
              - (f0[0] * d0 + f0[1] * d1 + f0[2] * d2 + f0[3] * d3))
        e3 = psi_dot - psid_eq - (f1[0] * d0 + f1[1] * d1 + f1[2] * d2 + f1[3] * d3)
        e4, e5 = self.z_phi, self.z_v
        k0, k1 = K
        return ((f2[0] * d0 + f2[1] * d1 + f2[2] * d2 + f2[3] * d3)
                - (k0[0] * e0 + k0[1] * e1 + k0[2] * e2 + k0[3] * e3 + k0[4] * e4 + k0[5] * e5),
                (f3[0] * d0 + f3[1] * d1 + f3[2] * d2 + f3[3] * d3)
                - (k1[0] * e0 + k1[1] * e1 + k1[2] * e2 + k1[3] * e3 + k1[4] * e4 + k1[5] * e5))

    def output(self, phi: float, phi_dot: float, psi_dot: float,
               speed: float) -> tuple[float, float]:
        """``(tau_steer, tau_drive)`` (N m), each saturated at its limit, from the measured
        roll angle, roll rate, yaw rate and forward speed."""
        key = (phi, phi_dot, psi_dot, speed)  # the cache of _raw, inline (one call less)
        if key != self._raw_key:
            self._raw_val = self._raw_uncached(phi, phi_dot, psi_dot, speed)
            self._raw_key = key
        u_dr, u_st = self._raw_val
        m_st, m_dr = self.tau_steer_max, self.tau_drive_max
        # min(max(u, -m), m) without the builtin calls (NaN passes through as with them):
        # measured (timeit) 6.6 -> 1.2 us for the pair
        return (u_st if -m_st <= u_st <= m_st else
                (m_st if u_st > m_st else -m_st if u_st < -m_st else u_st),
                u_dr if -m_dr <= u_dr <= m_dr else
                (m_dr if u_dr > m_dr else -m_dr if u_dr < -m_dr else u_dr))

    def saturated(self, phi: float, phi_dot: float, psi_dot: float, speed: float) -> bool:
        """True when either torque is at its limit."""
        u_dr, u_st = self._raw(phi, phi_dot, psi_dot, speed)
        return abs(u_st) >= self.tau_steer_max or abs(u_dr) >= self.tau_drive_max

    def advance(self, dt: float, phi: float, phi_dot: float, psi_dot: float,
                speed: float) -> None:
        """Move the internal state over ``dt`` with the inputs (and references) held.

        The integrators (explicit Euler) use the errors at the start of the step and are
        frozen while a torque is saturated (conditional-integration anti-windup); the
        filters step exactly towards the clamped references.
        """
        u_dr, u_st = self._raw(phi, phi_dot, psi_dot, speed)  # (see saturated)
        if not (abs(u_st) >= self.tau_steer_max or abs(u_dr) >= self.tau_drive_max):
            phi_r, v_r = self.set_point
            self.z_phi += dt * (phi - phi_r)
            self.z_v += dt * (speed - v_r)
        phi_t, v_t = self.targets
        # a filter at rest on its target stays there (as _filter3 gives): skipped, and the
        # set point kept, when both are (constant references): advance 23 -> 11 us (timeit)
        moved = False
        if self.phi_f != phi_t or self.phi_dot_f != 0.0 or self.phi_ddot_f != 0.0:
            self.phi_f, self.phi_dot_f, self.phi_ddot_f = _filter3(
                self.phi_f, self.phi_dot_f, self.phi_ddot_f, phi_t, self.roll_omega, dt)
            moved = True
        if self.v_f != v_t or self.v_dot_f != 0.0 or self.v_ddot_f != 0.0:
            self.v_f, self.v_dot_f, self.v_ddot_f = _filter3(
                self.v_f, self.v_dot_f, self.v_ddot_f, v_t, self.speed_omega, dt)
            moved = True
        if moved:
            self.set_point = self.references(self.phi_f, self.v_f)
        self._raw_key = None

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
        self.targets = self.references(self.phi_target, self.v_target)
        self.set_point = self.references(self.phi_f, self.v_f)
        self._raw_key = None
