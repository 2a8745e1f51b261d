"""Contact profiles of the generalized torus (Hauser & Saccon 2007, section 2).

The tire is a surface of revolution about the axle. Its cross-section has the
radius of curvature rho(phi) at the point whose tangent is tilted by the roll
angle phi. Integrating it gives the profile in a local (w, h) frame (eq. before (1))::

    w(phi) = int_0^phi rho(z) cos z dz,      h(phi) = int_0^phi rho(z) sin z dz

and, with the centre of mass at (w0, h0) = (0, h0), the contact point in the
wheel heading frame (eq. (1))::

    c_h(phi) = Rx(phi) (0, w - w0, -(h - h0)) = (0, c2, c3)
    c2 = cos(phi) w + sin(phi) (h - h0),   c3 = sin(phi) w - cos(phi) (h - h0)
    c4 = cos(phi) c3 - sin(phi) c2          (must stay > 0)

with the identities c2' = rho - c3, c3' = c2, c4' = -rho sin(phi).

Every profile here answers :meth:`Profile.geometry`, returning
``(rho, c2, c3)`` at a roll angle as plain floats; this is the only way the
dynamics sees the profile, and it is cheap enough for the time-stepping hot
path. This module uses only the standard library (the FMUs carry a copy).

Profiles:

* :class:`StandardTorus` -- constant rho, closed form ``c_h = (0, -r sin phi,
  rho + r cos phi)``; ``rho = 0`` is the thin (knife-edge) disk.
* :class:`PolynomialProfile` -- ``rho(phi) = rho (1 + k2 phi^2 + k4 phi^4)``.
* :class:`TabulatedProfile` -- rho given as a table against phi (>= 0),
  interpolated by a C1 monotone cubic.

The last two are :class:`CurvatureProfile` instances: the integrals are done
once by composite Gauss-Legendre quadrature on a uniform grid of [0, pi/2],
then c2 and c3 are evaluated by cubic Hermite interpolation using their exact
derivatives (c3' = c2, c2' = rho - c3), which is accurate to ~1e-14 m with the
default grid and keeps the identities the energy balance relies on.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

HALF_PI = 0.5 * math.pi

__all__ = [
    "CurvatureProfile",
    "PolynomialProfile",
    "Profile",
    "ProfileError",
    "StandardTorus",
    "TabulatedProfile",
    "profile_from_parameters",
]


class ProfileError(ValueError):
    """A contact profile that breaks the paper's assumptions (rho < 0, c4 <= 0, ...)."""


class Profile:
    """Base class: a symmetric contact profile (rho even, c2 odd, c3 even)."""

    #: crown radius h0: distance from the axle to the tire crown (m)
    h0: float
    #: curvature radius at the crown rho(0) (m)
    rho0: float

    def geometry(self, phi: float) -> tuple[float, float, float]:
        """Return ``(rho(phi), c2(phi), c3(phi))`` (m) -- eq. (1)."""
        raise NotImplementedError

    def c_h(self, phi: float) -> tuple[float, float, float]:
        """Contact point in the wheel heading frame, ``(0, c2, c3)`` (m) -- eq. (1)."""
        _, c2, c3 = self.geometry(phi)
        return (0.0, c2, c3)

    def c4(self, phi: float) -> float:
        """z of the contact point in the rolled heading frame, ``c4 = c c3 - s c2`` (m)."""
        _, c2, c3 = self.geometry(phi)
        return math.cos(phi) * c3 - math.sin(phi) * c2

    def problems(self, phi_max: float = 0.5 * math.pi - 1e-6, n: int = 400) -> list[str]:
        """List the ways the profile breaks the paper's assumptions on ``|phi| <= phi_max``.

        Checked on ``n + 1`` uniformly spaced roll angles: rho >= 0 and c4 > 0
        (the contact point stays on the same side of the axle). Empty list = valid.
        """
        out: list[str] = []
        for i in range(n + 1):
            phi = phi_max * i / n
            rho, c2, c3 = self.geometry(phi)
            if not (rho >= 0.0) or not math.isfinite(rho):
                out.append(f"curvature radius rho({phi:.4g} rad) = {rho:.6g} m is negative")
                break
            c4 = math.cos(phi) * c3 - math.sin(phi) * c2
            if not (c4 > 0.0):
                out.append(
                    f"c4({phi:.4g} rad) = {c4:.6g} m <= 0: the contact point crosses the axle"
                )
                break
        return out

    def check(self, phi_max: float = 0.5 * math.pi - 1e-6) -> None:
        """Raise :class:`ProfileError` if :meth:`problems` finds any."""
        found = self.problems(phi_max)
        if found:
            raise ProfileError("; ".join(found))


class StandardTorus(Profile):
    """Standard torus: constant tube radius ``rho``, wheel-plane radius ``r + rho``.

    ``c_h(phi) = (0, -r sin phi, rho + r cos phi)``, ``c4 = r + rho cos phi``
    (paper, "Motorcycle wheel example"). ``rho = 0`` is the thin disk of radius r.
    """

    __slots__ = ("r", "rho", "h0", "rho0")

    def __init__(self, r: float, rho: float) -> None:
        if not (math.isfinite(r) and r >= 0.0):
            raise ProfileError(f"r = {r!r} m: the tube-centre radius must be finite and >= 0")
        if not (math.isfinite(rho) and rho >= 0.0):
            raise ProfileError(f"rho = {rho!r} m: the tube radius must be finite and >= 0")
        if r + rho <= 0.0:
            raise ProfileError("r + rho must be > 0: the wheel has no size")
        self.r = float(r)
        self.rho = float(rho)
        self.h0 = self.r + self.rho
        self.rho0 = self.rho

    def geometry(self, phi: float) -> tuple[float, float, float]:
        return (self.rho, -self.r * math.sin(phi), self.rho + self.r * math.cos(phi))

    def __repr__(self) -> str:
        return f"StandardTorus(r={self.r!r}, rho={self.rho!r})"


# 5-point Gauss-Legendre nodes/weights on [-1, 1] (exact for degree 9).
_GL_X = (
    -0.9061798459386640,
    -0.5384693101056831,
    0.0,
    0.5384693101056831,
    0.9061798459386640,
)
_GL_W = (
    0.2369268850561891,
    0.4786286704993665,
    0.5688888888888889,
    0.4786286704993665,
    0.2369268850561891,
)


class CurvatureProfile(Profile):
    """General symmetric profile from an even curvature-radius function rho(phi).

    Parameters
    ----------
    rho_func:
        ``rho(phi)`` for ``phi >= 0`` (m); it is mirrored as an even function.
    h0:
        crown radius (m), the distance from the axle (centre of mass) to the crown.
    n:
        number of grid intervals on [0, pi/2] for the quadrature/interpolation.
    """

    def __init__(self, rho_func: Callable[[float], float], h0: float, n: int = 1024) -> None:
        if not (math.isfinite(h0) and h0 > 0.0):
            raise ProfileError(f"crown radius h0 = {h0!r} m must be finite and > 0")
        self._rho_func = rho_func
        self.h0 = float(h0)
        self.rho0 = float(rho_func(0.0))
        self._n = int(n)
        self._dx = HALF_PI / self._n
        self._inv_dx = 1.0 / self._dx
        # rho >= 0 is an assumption of the whole construction: check it on a fine grid.
        for i in range(4 * self._n + 1):
            phi = HALF_PI * i / (4 * self._n)
            val = rho_func(phi)
            if not (math.isfinite(val) and val >= 0.0):
                raise ProfileError(
                    f"curvature radius rho({phi:.4g} rad) = {val!r} m: must be finite and >= 0"
                )
        self._tabulate()

    def _tabulate(self) -> None:
        n, dx, rho_func, h0 = self._n, self._dx, self._rho_func, self.h0
        w = h = 0.0
        c2s, c3s, rhos = [], [], []
        for i in range(n + 1):
            phi = i * dx
            s, c = math.sin(phi), math.cos(phi)
            c2s.append(c * w + s * (h - h0))
            c3s.append(s * w - c * (h - h0))
            rhos.append(rho_func(phi))
            # integrate w, h over [phi, phi + dx]
            mid, half = phi + 0.5 * dx, 0.5 * dx
            for xg, wg in zip(_GL_X, _GL_W):
                z = mid + half * xg
                rz = rho_func(z) * wg * half
                w += rz * math.cos(z)
                h += rz * math.sin(z)
        self._c2 = c2s
        self._c3 = c3s
        # exact derivatives at the nodes, scaled by dx for the Hermite basis
        self._d2 = [(rhos[i] - c3s[i]) * dx for i in range(n + 1)]
        self._d3 = [c2s[i] * dx for i in range(n + 1)]

    def rho(self, phi: float) -> float:
        """Curvature radius at roll angle phi (m), even in phi."""
        return self._rho_func(abs(phi))

    def geometry(self, phi: float) -> tuple[float, float, float]:
        a = -phi if phi < 0.0 else phi
        u = a * self._inv_dx
        i = int(u)
        if i >= self._n:
            i = self._n - 1
        t = u - i
        t2 = t * t
        t3 = t2 * t
        h00 = 2.0 * t3 - 3.0 * t2 + 1.0
        h10 = t3 - 2.0 * t2 + t
        h01 = 3.0 * t2 - 2.0 * t3
        h11 = t3 - t2
        c2t, c3t, d2, d3 = self._c2, self._c3, self._d2, self._d3
        c2 = h00 * c2t[i] + h10 * d2[i] + h01 * c2t[i + 1] + h11 * d2[i + 1]
        c3 = h00 * c3t[i] + h10 * d3[i] + h01 * c3t[i + 1] + h11 * d3[i + 1]
        if phi < 0.0:
            c2 = -c2
        return (self._rho_func(a), c2, c3)


class PolynomialProfile(CurvatureProfile):
    """``rho(phi) = rho (1 + k2 phi^2 + k4 phi^4)`` with crown radius ``h0 = r + rho``.

    ``k2 = k4 = 0`` is the standard torus (use :class:`StandardTorus` for speed).
    Positive k2 flattens the tire towards the shoulder (a rounder crown is k2 < 0).
    """

    def __init__(self, r: float, rho: float, k2: float = 0.0, k4: float = 0.0, n: int = 1024):
        for name, val in (("r", r), ("rho", rho), ("k2", k2), ("k4", k4)):
            if not math.isfinite(val):
                raise ProfileError(f"{name} = {val!r} must be finite")
        if r < 0.0:
            raise ProfileError(f"r = {r!r} m must be >= 0")
        if rho < 0.0:
            raise ProfileError(f"rho = {rho!r} m must be >= 0")
        self.r, self.rho, self.k2, self.k4 = float(r), float(rho), float(k2), float(k4)
        rho_, k2_, k4_ = self.rho, self.k2, self.k4

        def rho_func(phi: float) -> float:
            p2 = phi * phi
            return rho_ * (1.0 + p2 * (k2_ + k4_ * p2))

        super().__init__(rho_func, r + rho, n)

    def __repr__(self) -> str:
        return f"PolynomialProfile(r={self.r!r}, rho={self.rho!r}, k2={self.k2!r}, k4={self.k4!r})"


class TabulatedProfile(CurvatureProfile):
    """rho given as a table against phi >= 0 (rad), crown radius h0 (m).

    The table starts at phi = 0; rho is interpolated by a monotone C1 cubic
    (Fritsch-Carlson) with zero slope at phi = 0 (so the even extension is C1)
    and held constant beyond the last entry.
    """

    def __init__(
        self, phi: Sequence[float], rho: Sequence[float], h0: float, n: int = 1024
    ) -> None:
        xs = [float(v) for v in phi]
        ys = [float(v) for v in rho]
        if len(xs) != len(ys) or len(xs) < 2:
            raise ProfileError("the rho table needs at least two (phi, rho) pairs of equal length")
        if xs[0] != 0.0:
            raise ProfileError("the rho table must start at phi = 0")
        if any(b <= a for a, b in zip(xs, xs[1:])):
            raise ProfileError("the rho table's phi values must increase strictly")
        if any(not math.isfinite(v) for v in xs + ys):
            raise ProfileError("the rho table must hold finite numbers")
        self.table = (tuple(xs), tuple(ys))
        slopes = _pchip_slopes(xs, ys)
        slopes[0] = 0.0

        def rho_func(p: float) -> float:
            if p >= xs[-1]:
                return ys[-1]
            # binary search for the interval
            lo, hi = 0, len(xs) - 1
            while hi - lo > 1:
                mid = (lo + hi) >> 1
                if xs[mid] <= p:
                    lo = mid
                else:
                    hi = mid
            dx = xs[hi] - xs[lo]
            t = (p - xs[lo]) / dx
            t2, t3 = t * t, t * t * t
            return (
                (2 * t3 - 3 * t2 + 1) * ys[lo]
                + (t3 - 2 * t2 + t) * dx * slopes[lo]
                + (3 * t2 - 2 * t3) * ys[hi]
                + (t3 - t2) * dx * slopes[hi]
            )

        super().__init__(rho_func, h0, n)


def _pchip_slopes(xs: list[float], ys: list[float]) -> list[float]:
    """Fritsch-Carlson monotone slopes (shape preserving, C1)."""
    n = len(xs)
    delta = [(ys[i + 1] - ys[i]) / (xs[i + 1] - xs[i]) for i in range(n - 1)]
    d = [0.0] * n
    d[0], d[-1] = delta[0], delta[-1]
    for i in range(1, n - 1):
        if delta[i - 1] * delta[i] <= 0.0:
            d[i] = 0.0
        else:
            h1, h2 = xs[i] - xs[i - 1], xs[i + 1] - xs[i]
            w1, w2 = 2 * h2 + h1, h2 + 2 * h1
            d[i] = (w1 + w2) / (w1 / delta[i - 1] + w2 / delta[i])
    return d


def profile_from_parameters(r: float, rho: float, k2: float = 0.0, k4: float = 0.0) -> Profile:
    """The profile the FMU parameters describe: a standard torus when k2 = k4 = 0."""
    if k2 == 0.0 and k4 == 0.0:
        return StandardTorus(r, rho)
    return PolynomialProfile(r, rho, k2, k4)
