"""Reduced dynamics, kinematics, contact force and energy of the driven rolling torus.

Hauser & Saccon, "The driven rolling torus", IFAC 2007. Notation of the paper:
``phi`` roll (lean, positive leaned right), ``theta`` pitch (spin about the axle,
decreasing with forward motion), ``psi`` heading (increasing in a right turn);
north-east-down spatial frame (z down, gravity +g e3); ``s = sin phi``, ``c = cos phi``.

Equations implemented here (one source of truth each):

* generalized inertia ``Ibar(phi) = I(phi) + m Jcwh^T Jcwh``  (below eq. (6))::

      [[Ix + m (c2^2 + c3^2), 0, 0],
       [0, Iy + m c4^2, Iy s - m c2 c4],
       [0, Iy s - m c2 c4, Ix c^2 + Iy s^2 + m c2^2]]

* reduced dynamics (6): ``Ibar phi_ddot + Nbar + Gbar = Bbar u`` with
  ``Gbar = m g c2 e1``, ``Bbar = [[0, sin th_st], [1, 0], [s, cos th_st c]]`` and
  Nbar from the paper's printed components (section "Structure and detail")::

      Nbar1 = m rho c2 phid^2 - (Iy c + m c3 c4) thd psid + ((Ix - Iy) c s + m c2 c3) psid^2
      Nbar23 = phid C(phi) (thd, psid)
      C = [[-m rho s c4,        Iy c + m (2 c3 - rho) c4],
           [Iy c + m rho s c2,  2 (Iy - Ix) c s - m (2 c3 - rho) c2]]

  Ibar has a zero first row/column off the diagonal: phi_ddot from row 1, and
  (theta_ddot, psi_ddot) from a closed-form 2x2 solve of rows 2-3.

* kinematics (7), rolling without slipping: ``xdot = -Rz(psi) Jcwh(phi) phidot``,
  i.e. the centre-of-mass velocity in the heading frame is
  ``(psid c2 - thd c4, c3 phid, -c2 phid)``; holonomic height ``z = -c3``.

* contact force (tire on road, heading frame):
  ``f_h = m g e3 + m (Jcwh phi_ddot + Jtilde phidot)``.

* energy ``E = 1/2 phidot^T Ibar phidot + m g c3``; supplied power ``phidot^T Bbar u``.

The hot path (:meth:`TorusModel.make_rhs`) uses plain floats and :mod:`math`:
on a 4- or 8-element state numpy costs about 10x per call. An independent
matrix form written with numpy lives in :mod:`torus_fmu.analysis.matrix_form` for the
tests to cross-check this one. This module uses only the standard library.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from .defaults import PAPER_WHEEL, PHI_GEOMETRY
from .profiles import Profile, ProfileError, StandardTorus

__all__ = [
    "STATE_NAMES",
    "TorusModel",
    "TorusParameters",
    "paper_wheel",
]

#: order of the full state vector used for time stepping (pose + rates)
STATE_NAMES = ("phi", "theta", "psi", "x", "y", "phi_dot", "theta_dot", "psi_dot")


@dataclass(frozen=True)
class TorusParameters:
    """Inertial parameters of the wheel and its profile (SI units).

    ``Ix`` diametral and ``Iy`` axle moment of inertia (kg m^2), mass ``m`` (kg),
    gravity ``g`` (m/s^2), ``castor_angle`` theta_st of the steer axis (rad).
    """

    m: float = PAPER_WHEEL["m"]
    Ix: float = PAPER_WHEEL["Ix"]
    Iy: float = PAPER_WHEEL["Iy"]
    g: float = PAPER_WHEEL["g"]
    castor_angle: float = PAPER_WHEEL["castor_angle"]
    profile: Profile = field(
        default_factory=lambda: StandardTorus(PAPER_WHEEL["r"], PAPER_WHEEL["rho"]))

    def problems(self, phi_max: float = PHI_GEOMETRY) -> list[str]:
        """List what is wrong with these parameters (empty when valid)."""
        out = []
        for name in ("m", "Ix", "Iy"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val > 0.0):
                out.append(f"{name} = {val!r} must be finite and > 0")
        if not (math.isfinite(self.g) and self.g >= 0.0):
            out.append(f"g = {self.g!r} must be finite and >= 0")
        if not (math.isfinite(self.castor_angle) and abs(self.castor_angle) < 0.5 * math.pi):
            out.append(f"castor_angle = {self.castor_angle!r} rad must be finite, |.| < pi/2")
        out.extend(self.profile.problems(phi_max))
        return out


def paper_wheel(**overrides: float) -> TorusModel:
    """The paper's motorcycle wheel (:data:`torus_fmu.core.defaults.PAPER_WHEEL`), with
    overrides."""
    r = overrides.pop("r", PAPER_WHEEL["r"])
    rho = overrides.pop("rho", PAPER_WHEEL["rho"])
    return TorusModel(TorusParameters(profile=StandardTorus(r, rho), **overrides))


# --------------------------------------------------------------------------------
# The formulas shared by the hot path and the derived outputs (one source each).
def _inertia_entries(m: float, Ix: float, Iy: float, s: float, c: float, c2: float,
                     c3: float, c4: float) -> tuple[float, float, float, float]:
    """Non-zero entries ``(I11, I22, I23, I33)`` of ``Ibar(phi)`` (below (6))."""
    return (Ix + m * (c2 * c2 + c3 * c3), Iy + m * c4 * c4, Iy * s - m * c2 * c4,
            Ix * c * c + Iy * s * s + m * c2 * c2)


def _normal_load(m: float, g: float, rho: float, c2: float, c3: float, phid: float,
                 phidd: float) -> float:
    """Third component of ``f_h``: ``m g + m (c2 phi_ddot + (rho - c3) phi_dot^2)`` (N)."""
    return m * g + m * (c2 * phidd + (rho - c3) * phid * phid)


def _contact_force(m: float, g: float, rho: float, s: float, c2: float, c3: float, c4: float,
                   phid: float, thd: float, psid: float, phidd: float, thdd: float,
                   psidd: float) -> tuple[float, float, float]:
    """``f_h = m g e3 + m (Jcwh phi_ddot + Jtilde phidot)``, heading frame (N).

    ``Jtilde = psid hat(e3) Jcwh + phid Jcwh'`` with ``Jcwh' `` from the profile
    identities c2' = rho - c3, c3' = c2, c4' = -rho s.
    """
    # Jcwh phi_ddot + Jtilde phidot, first two rows (the third is _normal_load)
    f1 = (c4 * thdd - c2 * psidd) + psid * c3 * phid + phid * (-rho * s * thd - (rho - c3) * psid)
    f2 = -c3 * phidd + psid * (c4 * thd - c2 * psid) - phid * c2 * phid
    return (m * f1, m * f2, _normal_load(m, g, rho, c2, c3, phid, phidd))


def _kinetic_energy(i11: float, i22: float, i23: float, i33: float, phid: float, thd: float,
                    psid: float) -> float:
    """``T = 1/2 phidot^T Ibar phidot`` from the entries of Ibar (J)."""
    return 0.5 * (i11 * phid * phid + i22 * thd * thd + 2.0 * i23 * thd * psid
                  + i33 * psid * psid)


def _speed(c2: float, c4: float, thd: float, psid: float) -> float:
    """Forward speed of the centre of mass, ``v = psid c2 - thd c4`` (first component of
    (7) in the heading frame, m/s)."""
    return psid * c2 - thd * c4


def _contact_xy(x: float, y: float, psi: float, c2: float) -> tuple[float, float]:
    """Ground contact point ``x + Rz(psi) c_h`` (its x and y; c_h = (0, c2, c3)), m."""
    return x - math.sin(psi) * c2, y + math.cos(psi) * c2


def _mu(fl: float, ft: float, fn: float) -> float:
    """Friction coefficient the no-slip assumption needs, |tangential| / normal; inf when
    the normal load is not positive."""
    return math.hypot(fl, ft) / fn if fn > 0.0 else math.inf


def _power(sst: float, cst: float, s: float, c: float, phid: float, thd: float, psid: float,
           tau_dr: float, tau_st: float) -> float:
    """Supplied power ``phidot^T Bbar(phi) u`` (W)."""
    return phid * sst * tau_st + thd * tau_dr + psid * (s * tau_dr + cst * c * tau_st)


class TorusModel:
    """The driven rolling torus: right-hand side and derived quantities.

    All methods take plain floats. The rate state is ``(phi, phi_dot,
    theta_dot, psi_dot)`` (the paper's reduced 4-state system (6)); the full
    state for time stepping is :data:`STATE_NAMES` (adds theta, psi, x, y from (7)).
    """

    def __init__(self, params: TorusParameters | None = None, phi_max: float | None = None):
        self.params = params if params is not None else TorusParameters()
        found = self.params.problems(phi_max if phi_max is not None else PHI_GEOMETRY)
        if found:
            raise ProfileError("invalid torus parameters: " + "; ".join(found))
        self._sst = math.sin(self.params.castor_angle)
        self._cst = math.cos(self.params.castor_angle)
        self.accelerations = self._make_accelerations()

    # ------------------------------------------------------------------ hot path
    def _make_accelerations(self) -> Callable[..., tuple[float, float, float]]:
        """Build the closed-form solve of (6) for (phi_ddot, theta_ddot, psi_ddot)."""
        p = self.params
        m, Ix, Iy, g = p.m, p.Ix, p.Iy, p.g
        sst, cst = math.sin(p.castor_angle), math.cos(p.castor_angle)
        geometry = p.profile.geometry
        sin, cos = math.sin, math.cos
        dI = Ix - Iy
        mg = m * g
        inertia = _inertia_entries

        def core(s: float, c: float, rho: float, c2: float, c3: float, phid: float,
                 thd: float, psid: float, tau_dr: float,
                 tau_st: float) -> tuple[float, float, float]:
            """(6) given the geometry at phi: closed-form solve, see module docstring."""
            c4 = c * c3 - s * c2
            i11, i22, i23, i33 = inertia(m, Ix, Iy, s, c, c2, c3, c4)
            # Nbar components
            k = 2.0 * c3 - rho
            n1 = (
                m * rho * c2 * phid * phid
                - (Iy * c + m * c3 * c4) * thd * psid
                + (dI * c * s + m * c2 * c3) * psid * psid
            )
            n2 = phid * (-m * rho * s * c4 * thd + (Iy * c + m * k * c4) * psid)
            n3 = phid * ((Iy * c + m * rho * s * c2) * thd
                         + (-2.0 * dI * c * s - m * k * c2) * psid)
            # Bbar u - Nbar - Gbar
            r1 = sst * tau_st - n1 - mg * c2
            r2 = tau_dr - n2
            r3 = s * tau_dr + cst * c * tau_st - n3
            det = i22 * i33 - i23 * i23
            return (
                r1 / i11,
                (i33 * r2 - i23 * r3) / det,
                (i22 * r3 - i23 * r2) / det,
            )

        def accelerations(phi: float, phid: float, thd: float, psid: float,
                          tau_dr: float = 0.0, tau_st: float = 0.0) -> tuple[float, float, float]:
            """(phi_ddot, theta_ddot, psi_ddot) from (6), closed-form 2x2 solve."""
            rho, c2, c3 = geometry(phi)
            return core(sin(phi), cos(phi), rho, c2, c3, phid, thd, psid, tau_dr, tau_st)

        self._core = core
        return accelerations

    def make_rhs(self) -> Callable[[list, float, float], list]:
        """Right-hand side ``f(y, tau_dr, tau_st)`` of the full 8-state system.

        ``y = (phi, theta, psi, x, y, phi_dot, theta_dot, psi_dot)``; returns the
        list of derivatives: rates, kinematics (7) for x and y, and (6).
        """
        core = self._core
        geometry = self.params.profile.geometry
        sin, cos = math.sin, math.cos
        speed = _speed

        def rhs(y: list, tau_dr: float, tau_st: float) -> list:
            phi, psi, phid, thd, psid = y[0], y[2], y[5], y[6], y[7]
            rho, c2, c3 = geometry(phi)
            s, c = sin(phi), cos(phi)
            vx = speed(c2, c * c3 - s * c2, thd, psid)  # (7): heading-frame velocity
            vy = c3 * phid
            sp, cp = sin(psi), cos(psi)
            a = core(s, c, rho, c2, c3, phid, thd, psid, tau_dr, tau_st)
            return [phid, thd, psid, cp * vx - sp * vy, sp * vx + cp * vy, a[0], a[1], a[2]]

        return rhs

    def rhs4(self, x4: tuple[float, float, float, float], tau_dr: float = 0.0,
             tau_st: float = 0.0) -> tuple[float, float, float, float]:
        """The paper's reduced 4-state system (6): d/dt (phi, phi_dot, theta_dot, psi_dot)."""
        phi, phid, thd, psid = x4
        a = self.accelerations(phi, phid, thd, psid, tau_dr, tau_st)
        return (phid, a[0], a[1], a[2])

    # ------------------------------------------------------------- derived output
    def geometry(self, phi: float) -> tuple[float, float, float, float]:
        """``(rho, c2, c3, c4)`` at roll angle phi (m)."""
        rho, c2, c3 = self.params.profile.geometry(phi)
        return rho, c2, c3, math.cos(phi) * c3 - math.sin(phi) * c2

    def inertia(self, phi: float) -> tuple[float, float, float, float]:
        """The non-zero entries ``(I11, I22, I23, I33)`` of Ibar(phi)."""
        p = self.params
        _, c2, c3, c4 = self.geometry(phi)
        return _inertia_entries(p.m, p.Ix, p.Iy, math.sin(phi), math.cos(phi), c2, c3, c4)

    def kinetic_energy(self, phi: float, phid: float, thd: float, psid: float) -> float:
        """``T = 1/2 phidot^T Ibar phidot`` (J)."""
        return _kinetic_energy(*self.inertia(phi), phid, thd, psid)

    def potential_energy(self, phi: float) -> float:
        """``V = m g c3`` (J), zero level at the ground."""
        return self.params.m * self.params.g * self.params.profile.geometry(phi)[2]

    def energy(self, phi: float, phid: float, thd: float, psid: float) -> float:
        """Total energy ``E = T + V`` (J), conserved when u = 0."""
        return self.kinetic_energy(phi, phid, thd, psid) + self.potential_energy(phi)

    def power(self, phi: float, phid: float, thd: float, psid: float,
              tau_dr: float, tau_st: float) -> float:
        """Supplied power ``dE/dt = phidot^T Bbar(phi) u`` (W)."""
        return _power(self._sst, self._cst, math.sin(phi), math.cos(phi),
                      phid, thd, psid, tau_dr, tau_st)

    def speed(self, phi: float, thd: float, psid: float) -> float:
        """Forward speed of the centre of mass ``v = psid c2 - thd c4`` (m/s), (7)."""
        _, c2, _, c4 = self.geometry(phi)
        return _speed(c2, c4, thd, psid)

    def height(self, phi: float) -> float:
        """Holonomic z of the centre of mass, ``z = -c3(phi)`` (m, NED: negative above ground)."""
        return -self.params.profile.geometry(phi)[2]

    def contact_point(self, x: float, y: float, psi: float, phi: float) -> tuple[float, float]:
        """Ground contact point ``x + Rz(psi) c_h(phi)`` (its x, y; m)."""
        return _contact_xy(x, y, psi, self.params.profile.geometry(phi)[1])

    def contact_force(self, phi: float, phid: float, thd: float, psid: float,
                      tau_dr: float = 0.0, tau_st: float = 0.0) -> tuple[float, float, float]:
        """Force of the tire on the road in the heading frame ``(F_long, F_lat, F_normal)`` (N).

        ``f_h = m g e3 + m (Jcwh phi_ddot + Jtilde phidot)`` with
        ``Jtilde = psid hat(e3) Jcwh + phid Jcwh'``; F_normal > 0 while pressing on the road.
        """
        p = self.params
        rho, c2, c3, c4 = self.geometry(phi)
        phidd, thdd, psidd = self.accelerations(phi, phid, thd, psid, tau_dr, tau_st)
        return _contact_force(p.m, p.g, rho, math.sin(phi), c2, c3, c4, phid, thd, psid,
                              phidd, thdd, psidd)

    def normal_load(self, phi: float, phid: float, phidd: float) -> float:
        """Normal load F_normal (N) from roll, roll rate and roll acceleration.

        The third component of the contact force; cheap when phi_ddot is already known
        (e.g. from the right-hand side), which is how the FMU's lift-off event uses it.
        """
        p = self.params
        rho, c2, c3 = p.profile.geometry(phi)
        return _normal_load(p.m, p.g, rho, c2, c3, phid, phidd)

    def contact_force_of(self, y: list, f: list) -> tuple[float, float, float]:
        """The contact force ``(F_long, F_lat, F_normal)`` (N) at the full state ``y`` whose
        derivative ``f`` (the right-hand side, accelerations in ``f[5:8]``) is known:
        :meth:`contact_force` without solving (6) again (the FMU's validity monitor
        evaluates it at every internal step)."""
        p = self.params
        phi = y[0]
        rho, c2, c3, c4 = self.geometry(phi)
        return _contact_force(p.m, p.g, rho, math.sin(phi), c2, c3, c4, y[5], y[6], y[7],
                              f[5], f[6], f[7])

    def mu_required(self, phi: float, phid: float, thd: float, psid: float,
                    tau_dr: float = 0.0, tau_st: float = 0.0) -> float:
        """Friction coefficient the no-slip assumption needs, |tangential| / normal (1).

        ``inf`` when the normal load is zero or negative.
        """
        return _mu(*self.contact_force(phi, phid, thd, psid, tau_dr, tau_st))

    def outputs(self, y: list, tau_dr: float = 0.0, tau_st: float = 0.0,
                f: list | None = None) -> dict[str, float]:
        """Every derived output at the full state ``y`` (see :data:`STATE_NAMES`).

        z, speed, x_contact, y_contact, F_long, F_lat, F_normal, mu_required, energy,
        power -- in one pass (one geometry evaluation, one solve of (6)), built on the
        same formulas as the single-quantity methods above. ``f``: the right-hand side
        at ``(y, tau_dr, tau_st)`` when the caller has it (the solve of (6) is skipped).
        """
        p = self.params
        m = p.m
        phi, _, psi, x, yy, phid, thd, psid = y
        rho, c2, c3 = p.profile.geometry(phi)
        s, c = math.sin(phi), math.cos(phi)
        c4 = c * c3 - s * c2
        if f is None:
            phidd, thdd, psidd = self._core(s, c, rho, c2, c3, phid, thd, psid, tau_dr,
                                            tau_st)
        else:
            phidd, thdd, psidd = f[5], f[6], f[7]
        fl, ft, fn = _contact_force(m, p.g, rho, s, c2, c3, c4, phid, thd, psid,
                                    phidd, thdd, psidd)
        i11, i22, i23, i33 = _inertia_entries(m, p.Ix, p.Iy, s, c, c2, c3, c4)
        xc, yc = _contact_xy(x, yy, psi, c2)
        return {
            "z": -c3,
            "speed": _speed(c2, c4, thd, psid),
            "x_contact": xc,
            "y_contact": yc,
            "F_long": fl,
            "F_lat": ft,
            "F_normal": fn,
            "mu_required": _mu(fl, ft, fn),
            "energy": _kinetic_energy(i11, i22, i23, i33, phid, thd, psid) + m * p.g * c3,
            "power": _power(self._sst, self._cst, s, c, phid, thd, psid, tau_dr, tau_st),
        }
