"""Run-time steering/drive control law of the rolling torus (standard library only).

The SteeringController FMU carries a copy of this file: it must not import numpy,
scipy or any other part of :mod:`torus_fmu`. Everything is plain floats.

The design (:mod:`torus_fmu.control`) linearizes the paper's reduced 4-state system (6),
``x = (phi, phi_dot, theta_dot, psi_dot)``, ``u = (tau_drive, tau_steer)``, at the steady
turn (10) that has the reference roll angle ``phi_ref`` and the reference forward speed
``v_ref = psi_dot c2 - theta_dot c4`` (7) on the usual ("green") branch, augments it with
the integrals of the roll error and of the speed error, and solves an LQR problem there.
It stores, on a grid of ``(v_ref, phi_ref)``, the equilibrium ``(theta_dot*, psi_dot*)``
and the 2x6 gain matrix ``K``. This module interpolates that table bilinearly and
applies::

    e = (phi - phi_ref, phi_dot, theta_dot - theta_dot*, psi_dot - psi_dot*, z_phi, z_v)
    (tau_drive, tau_steer) = sat(-K e)
    dz_phi/dt = phi - phi_ref,   dz_v/dt = speed - v_ref   (frozen while saturated)

At the equilibrium the control is zero, as it must be: a steady motion of (6) needs
``u = 0`` (with ``theta_st = 0``: rows 2-3 of (6) at ``phi_dot = 0``).
"""

from __future__ import annotations

import math
from typing import Any

__all__ = ["GainSchedule", "ScheduleError", "SteeringLaw", "MEASUREMENTS", "N_STATES"]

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
        )
        if not shapes_ok:
            raise ScheduleError("gain schedule arrays do not match the grids")
        values = [v for r in self.theta_dot + self.psi_dot for v in r] + self.phi_max
        values += [g for r in self.K for k in r for kr in k for g in kr]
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

    def lookup(self, phi_ref: float, v_ref: float) -> tuple[float, float, list[list[float]]]:
        """``(theta_dot*, psi_dot*, K)`` at the reference, bilinear in (v_ref, phi_ref).

        The caller clamps the references to :meth:`speed_range` and :meth:`roll_limit`.
        """
        i, wv = _locate(self.speed_grid, v_ref)
        j, wp = _locate(self.phi_grid, phi_ref)
        w00 = (1.0 - wv) * (1.0 - wp)
        w01 = (1.0 - wv) * wp
        w10 = wv * (1.0 - wp)
        w11 = wv * wp

        def blend(tab: list[list[float]]) -> float:
            return (w00 * tab[i][j] + w01 * tab[i][j + 1]
                    + w10 * tab[i + 1][j] + w11 * tab[i + 1][j + 1])

        k00, k01, k10, k11 = self.K[i][j], self.K[i][j + 1], self.K[i + 1][j], self.K[i + 1][j + 1]
        gains = [[w00 * k00[r][c] + w01 * k01[r][c] + w10 * k10[r][c] + w11 * k11[r][c]
                  for c in range(N_STATES)] for r in range(2)]
        return blend(self.theta_dot), blend(self.psi_dot), gains


class SteeringLaw:
    """The scheduled LQR law with integral action, saturation and anti-windup.

    Direct feedthrough: :meth:`output` is a pure function of the measurements, the
    references and the integrator state ``(z_phi, z_v)``; :meth:`advance` integrates the
    integrators over one communication step with the inputs held (zero-order hold).
    """

    def __init__(self, schedule: GainSchedule, tau_steer_max: float, tau_drive_max: float) -> None:
        if not (tau_steer_max > 0.0 and tau_drive_max > 0.0):
            raise ValueError("torque limits must be > 0")
        if not (math.isfinite(tau_steer_max) and math.isfinite(tau_drive_max)):
            raise ValueError("torque limits must be finite")
        self.schedule = schedule
        self.tau_steer_max = float(tau_steer_max)
        self.tau_drive_max = float(tau_drive_max)
        self.z_phi = 0.0
        self.z_v = 0.0

    def references(self, phi_ref: float, v_ref: float) -> tuple[float, float]:
        """The references clamped to the scheduled region (speed range, roll limit)."""
        v_lo, v_hi = self.schedule.speed_range()
        v = min(max(v_ref, v_lo), v_hi)
        lim = self.schedule.roll_limit(v)
        return min(max(phi_ref, -lim), lim), v

    def _raw(self, phi: float, phi_dot: float, theta_dot: float, psi_dot: float,
             phi_ref: float, v_ref: float) -> tuple[float, float, float, float]:
        """Unsaturated (tau_drive, tau_steer) and the clamped references."""
        phi_r, v_r = self.references(phi_ref, v_ref)
        thd_eq, psid_eq, K = self.schedule.lookup(phi_r, v_r)
        e = (phi - phi_r, phi_dot, theta_dot - thd_eq, psi_dot - psid_eq, self.z_phi, self.z_v)
        k0, k1 = K
        u_dr = -sum(k * x for k, x in zip(k0, e))
        u_st = -sum(k * x for k, x in zip(k1, e))
        return u_dr, u_st, phi_r, v_r

    def output(self, phi: float, phi_dot: float, theta_dot: float, psi_dot: float,
               phi_ref: float, v_ref: float) -> tuple[float, float]:
        """``(tau_steer, tau_drive)`` (N m), each saturated at its limit."""
        u_dr, u_st, _, _ = self._raw(phi, phi_dot, theta_dot, psi_dot, phi_ref, v_ref)
        return (min(max(u_st, -self.tau_steer_max), self.tau_steer_max),
                min(max(u_dr, -self.tau_drive_max), self.tau_drive_max))

    def saturated(self, phi: float, phi_dot: float, theta_dot: float, psi_dot: float,
                  phi_ref: float, v_ref: float) -> bool:
        """True when either torque is at its limit."""
        u_dr, u_st, _, _ = self._raw(phi, phi_dot, theta_dot, psi_dot, phi_ref, v_ref)
        return abs(u_st) > self.tau_steer_max or abs(u_dr) > self.tau_drive_max

    def advance(self, dt: float, phi: float, phi_dot: float, theta_dot: float, psi_dot: float,
                speed: float, phi_ref: float, v_ref: float) -> None:
        """Integrate ``z_phi``, ``z_v`` over ``dt`` (explicit Euler, inputs held).

        Anti-windup by conditional integration: the integrators are frozen while a
        torque is saturated.
        """
        if self.saturated(phi, phi_dot, theta_dot, psi_dot, phi_ref, v_ref):
            return
        phi_r, v_r = self.references(phi_ref, v_ref)
        self.z_phi += dt * (phi - phi_r)
        self.z_v += dt * (speed - v_r)

    def reset(self) -> None:
        """Zero the integrators."""
        self.z_phi = 0.0
        self.z_v = 0.0

    def get_state(self) -> dict[str, float]:
        """The internal state (JSON-safe)."""
        return {"z_phi": self.z_phi, "z_v": self.z_v}

    def set_state(self, state: dict[str, float]) -> None:
        """Restore what :meth:`get_state` returned."""
        z_phi, z_v = float(state["z_phi"]), float(state["z_v"])
        if not (math.isfinite(z_phi) and math.isfinite(z_v)):
            raise ValueError("non-finite integrator state")
        self.z_phi, self.z_v = z_phi, z_v
