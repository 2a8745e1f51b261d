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
from bisect import bisect_right as _bisect_right
from collections.abc import Callable, Sequence

from .defaults import PHI_GEOMETRY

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

    def problems(self, phi_max: float = PHI_GEOMETRY, n: int = 400) -> list[str]:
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

    def check(self, phi_max: float = PHI_GEOMETRY) -> None:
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
        number of uniform grid intervals on [0, pi/2] for the quadrature/interpolation.
    breakpoints:
        roll angles where rho is not smooth (e.g. a table's entries); they become
        grid nodes, so that every interval sees a smooth rho and the Hermite
        interpolation keeps its 4th-order accuracy.
    """

    def __init__(self, rho_func: Callable[[float], float], h0: float, n: int = 1024,
                 breakpoints: Sequence[float] = ()) -> None:
        if not (math.isfinite(h0) and h0 > 0.0):
            raise ProfileError(f"crown radius h0 = {h0!r} m must be finite and > 0")
        self._rho_func = rho_func
        self.h0 = float(h0)
        self.rho0 = float(rho_func(0.0))
        n = int(n)
        nodes = {HALF_PI * i / n for i in range(n)} | {HALF_PI}
        nodes |= {float(b) for b in breakpoints if 0.0 < b < HALF_PI}
        self._nodes = sorted(nodes)
        self._n = len(self._nodes) - 1
        # rho >= 0 is an assumption of the whole construction: check it on a fine grid.
        for i in range(4 * n + 1):
            phi = HALF_PI * i / (4 * n)
            val = rho_func(phi)
            if not (math.isfinite(val) and val >= 0.0):
                raise ProfileError(
                    f"curvature radius rho({phi:.4g} rad) = {val!r} m: must be finite and >= 0"
                )
        self._tabulate()

    def _tabulate(self) -> None:
        nodes, rho_func, h0 = self._nodes, self._rho_func, self.h0
        w = h = 0.0
        c2s, c3s, rhos = [], [], []
        for i, phi in enumerate(nodes):
            s, c = math.sin(phi), math.cos(phi)
            c2s.append(c * w + s * (h - h0))
            c3s.append(s * w - c * (h - h0))
            rhos.append(rho_func(phi))
            if i == self._n:
                break
            # integrate w, h over [phi, next node] (5-point Gauss-Legendre)
            half = 0.5 * (nodes[i + 1] - phi)
            mid = phi + half
            for xg, wg in zip(_GL_X, _GL_W):
                z = mid + half * xg
                rz = rho_func(z) * wg * half
                w += rz * math.cos(z)
                h += rz * math.sin(z)
        self._c2 = c2s
        self._c3 = c3s
        # exact derivatives at the nodes, scaled by the interval width for the
        # Hermite basis on the interval to the right of each node:
        # (value_i, value_{i+1}, slope_i * dx_i, slope_{i+1} * dx_i)
        self._dx = [nodes[i + 1] - nodes[i] for i in range(self._n)]
        self._inv_dx = [1.0 / d for d in self._dx]
        self._d2l = [(rhos[i] - c3s[i]) * self._dx[i] for i in range(self._n)]
        self._d2r = [(rhos[i + 1] - c3s[i + 1]) * self._dx[i] for i in range(self._n)]
        self._d3l = [c2s[i] * self._dx[i] for i in range(self._n)]
        self._d3r = [c2s[i + 1] * self._dx[i] for i in range(self._n)]

    def rho(self, phi: float) -> float:
        """Curvature radius at roll angle phi (m), even in phi."""
        return self._rho_func(abs(phi))

    def geometry(self, phi: float) -> tuple[float, float, float]:
        a = -phi if phi < 0.0 else phi
        i = _bisect_right(self._nodes, a) - 1
        if i >= self._n:
            i = self._n - 1
        t = (a - self._nodes[i]) * self._inv_dx[i]
        t2 = t * t
        t3 = t2 * t
        h00 = 2.0 * t3 - 3.0 * t2 + 1.0
        h10 = t3 - 2.0 * t2 + t
        h01 = 3.0 * t2 - 2.0 * t3
        h11 = t3 - t2
        c2t, c3t = self._c2, self._c3
        c2 = h00 * c2t[i] + h10 * self._d2l[i] + h01 * c2t[i + 1] + h11 * self._d2r[i]
        c3 = h00 * c3t[i] + h10 * self._d3l[i] + h01 * c3t[i + 1] + h11 * self._d3r[i]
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

    The table starts at phi = 0; rho is interpolated by a clamped cubic spline
    (C2, zero slope at both ends, so the even extension is smooth at phi = 0 and
    the constant hold beyond the last entry is C1). A C2 rho keeps the
    right-hand side smooth enough for high-order integrators (with a C1 monotone
    cubic the energy drift of an 8th-order integration at rtol 1e-12 was 1.2e-10,
    dominated by the breakpoints). The spline may overshoot between entries; a
    negative rho anywhere is rejected.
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
        slopes = _clamped_spline_slopes(xs, ys)

        def rho_func(p: float) -> float:
            if p >= xs[-1]:
                return ys[-1]
            hi = _bisect_right(xs, p)
            lo = hi - 1
            dx = xs[hi] - xs[lo]
            t = (p - xs[lo]) / dx
            t2, t3 = t * t, t * t * t
            return (
                (2 * t3 - 3 * t2 + 1) * ys[lo]
                + (t3 - 2 * t2 + t) * dx * slopes[lo]
                + (3 * t2 - 2 * t3) * ys[hi]
                + (t3 - t2) * dx * slopes[hi]
            )

        super().__init__(rho_func, h0, n, breakpoints=xs)


def _clamped_spline_slopes(xs: list[float], ys: list[float]) -> list[float]:
    """Node slopes of the C2 cubic spline with zero end slopes (Thomas algorithm)."""
    n = len(xs)
    d = [0.0] * n
    if n < 3:
        return d
    h = [xs[i + 1] - xs[i] for i in range(n - 1)]
    delta = [(ys[i + 1] - ys[i]) / h[i] for i in range(n - 1)]
    # interior rows i = 1..n-2: h_i d_{i-1} + 2 (h_{i-1} + h_i) d_i + h_{i-1} d_{i+1} = rhs_i
    sub = [h[i] for i in range(1, n - 1)]
    diag = [2.0 * (h[i - 1] + h[i]) for i in range(1, n - 1)]
    sup = [h[i - 1] for i in range(1, n - 1)]
    rhs = [3.0 * (h[i] * delta[i - 1] + h[i - 1] * delta[i]) for i in range(1, n - 1)]
    m = n - 2
    for k in range(1, m):
        w = sub[k] / diag[k - 1]
        diag[k] -= w * sup[k - 1]
        rhs[k] -= w * rhs[k - 1]
    sol = [0.0] * m
    sol[-1] = rhs[-1] / diag[-1]
    for k in range(m - 2, -1, -1):
        sol[k] = (rhs[k] - sup[k] * sol[k + 1]) / diag[k]
    d[1:-1] = sol
    return d


def profile_from_parameters(r: float, rho: float, k2: float = 0.0, k4: float = 0.0) -> Profile:
    """The profile the FMU parameters describe: a standard torus when k2 = k4 = 0."""
    if k2 == 0.0 and k4 == 0.0:
        return StandardTorus(r, rho)
    return PolynomialProfile(r, rho, k2, k4)
