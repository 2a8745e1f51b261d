"""Contact profiles (paper section 2, eq. (1)-(2)): geometry against exact answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from torus_fmu import (
    PolynomialProfile,
    ProfileError,
    StandardTorus,
    TabulatedProfile,
    TorusModel,
    TorusParameters,
)

TABLE_PHI = [0.0, 0.3, 0.6, 0.9, 1.2, 0.5 * math.pi]
TABLE_RHO = [0.1, 0.095, 0.085, 0.07, 0.06, 0.05]

PROFILES = {
    "torus": StandardTorus(0.2, 0.1),
    "disk": StandardTorus(0.3, 0.0),
    "polynomial": PolynomialProfile(0.2, 0.1, k2=0.5, k4=-0.2),
    "tabulated": TabulatedProfile(TABLE_PHI, TABLE_RHO, h0=0.3),
}


def _closed_form_polynomial(r: float, rho: float, k2: float, k4: float, phi: float):
    """Exact integrals of rho (1 + k2 z^2 + k4 z^4) cos z and sin z over [0, phi],
    then c2, c3 from eq. (1) with (w0, h0) = (0, r + rho) (derived by hand)."""
    s, c, p = math.sin(phi), math.cos(phi), phi
    s0 = s
    s2 = p * p * s + 2 * p * c - 2 * s
    s4 = p**4 * s + 4 * p**3 * c - 12 * p * p * s - 24 * p * c + 24 * s
    k0_ = 1 - c
    k2_ = -p * p * c + 2 * p * s + 2 * c - 2
    k4_ = -(p**4) * c + 4 * p**3 * s + 12 * p * p * c - 24 * p * s - 24 * c + 24
    w = rho * (s0 + k2 * s2 + k4 * s4)
    h = rho * (k0_ + k2 * k2_ + k4 * k4_)
    h0 = r + rho
    return c * w + s * (h - h0), s * w - c * (h - h0)


@pytest.mark.parametrize("k2,k4", [(0.5, -0.2), (-0.3, 0.05), (1.2, 0.0), (0.0, 0.4)])
def test_polynomial_profile_matches_closed_form_integrals(k2, k4):
    prof = PolynomialProfile(0.2, 0.1, k2=k2, k4=k4)
    for phi in np.linspace(-1.55, 1.55, 157):
        rho, c2, c3 = prof.geometry(float(phi))
        e2, e3 = _closed_form_polynomial(0.2, 0.1, k2, k4, abs(float(phi)))
        e2 = -e2 if phi < 0 else e2  # c2 is odd, c3 even
        assert rho == pytest.approx(0.1 * (1 + k2 * phi**2 + k4 * phi**4), rel=1e-14)
        assert c2 == pytest.approx(e2, abs=1e-13)
        assert c3 == pytest.approx(e3, abs=1e-13)


def test_standard_torus_closed_form():
    prof = StandardTorus(0.2, 0.1)
    for phi in np.linspace(-1.5, 1.5, 31):
        rho, c2, c3 = prof.geometry(float(phi))
        assert (rho, c2, c3) == pytest.approx((0.1, -0.2 * math.sin(phi),
                                               0.1 + 0.2 * math.cos(phi)), abs=1e-15)
        assert prof.c4(float(phi)) == pytest.approx(0.2 + 0.1 * math.cos(phi), abs=1e-15)


def test_constant_rho_profiles_reproduce_the_standard_torus(rng):
    std = StandardTorus(0.2, 0.1)
    poly = PolynomialProfile(0.2, 0.1)
    tab = TabulatedProfile([0.0, 0.7, 1.5], [0.1, 0.1, 0.1], h0=0.3)
    for phi in np.linspace(-1.55, 1.55, 311):
        ref = std.geometry(float(phi))
        assert poly.geometry(float(phi)) == pytest.approx(ref, abs=1e-14)
        assert tab.geometry(float(phi)) == pytest.approx(ref, abs=1e-14)
    # and the dynamics built on them agree
    m_std = TorusModel(TorusParameters(profile=std))
    m_poly = TorusModel(TorusParameters(profile=poly))
    for _ in range(50):
        x = (rng.uniform(-1.2, 1.2), rng.normal(), rng.normal(0, 8), rng.normal(0, 3))
        a, b = m_std.rhs4(x, 0.3, -0.2), m_poly.rhs4(x, 0.3, -0.2)
        assert np.allclose(a, b, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("name", list(PROFILES))
def test_profile_identities_numerically(name):
    """c2' = rho - c3, c3' = c2, c4' = -rho s (eq. (2)) by central differences."""
    prof = PROFILES[name]
    h = 1e-5
    for phi in np.linspace(-1.45, 1.45, 117):
        phi = float(phi)
        rho, c2, c3 = prof.geometry(phi)
        p_, m_ = prof.geometry(phi + h), prof.geometry(phi - h)
        d2 = (p_[1] - m_[1]) / (2 * h)
        d3 = (p_[2] - m_[2]) / (2 * h)
        d4 = (prof.c4(phi + h) - prof.c4(phi - h)) / (2 * h)
        assert d2 == pytest.approx(rho - c3, abs=1e-8)
        assert d3 == pytest.approx(c2, abs=1e-8)
        assert d4 == pytest.approx(-rho * math.sin(phi), abs=1e-8)


@pytest.mark.parametrize("name", list(PROFILES))
def test_profile_symmetry_and_crown(name):
    prof = PROFILES[name]
    rho0, c20, c30 = prof.geometry(0.0)
    assert c20 == 0.0 and c30 == pytest.approx(prof.h0, abs=1e-15)
    assert rho0 == pytest.approx(prof.rho0, abs=1e-15)
    for phi in (0.1, 0.7, 1.3):
        a, b = prof.geometry(phi), prof.geometry(-phi)
        assert a[0] == b[0] and a[1] == -b[1] and a[2] == b[2]
        assert prof.c4(phi) > 0.0


def test_tabulated_profile_follows_a_smooth_rho():
    """A dense table of the polynomial rho gives nearly the polynomial profile."""
    phis = np.linspace(0.0, 0.5 * math.pi, 200)
    rho = 0.1 * (1 + 0.5 * phis**2 - 0.2 * phis**4)
    tab = TabulatedProfile(phis, rho, h0=0.3)
    poly = PolynomialProfile(0.2, 0.1, k2=0.5, k4=-0.2)
    for phi in np.linspace(-1.5, 1.5, 61):
        assert tab.geometry(float(phi)) == pytest.approx(poly.geometry(float(phi)), abs=1e-7)


def test_bad_profiles_are_rejected():
    with pytest.raises(ProfileError):
        StandardTorus(0.2, -0.1)
    with pytest.raises(ProfileError):
        PolynomialProfile(0.2, -0.1)
    with pytest.raises(ProfileError, match="rho"):  # rho(pi/2) = 0.1 (1 - 6.1) < 0
        PolynomialProfile(0.2, 0.1, k2=0.0, k4=-1.0)
    with pytest.raises(ProfileError):
        TabulatedProfile([0.0, 0.5, 1.0], [0.1, -0.01, 0.1], h0=0.3)
    with pytest.raises(ProfileError):
        TabulatedProfile([0.1, 0.5], [0.1, 0.1], h0=0.3)  # must start at 0
    with pytest.raises(ProfileError):
        TabulatedProfile([0.0, 0.5, 0.5], [0.1, 0.1, 0.1], h0=0.3)  # not increasing
    with pytest.raises(ProfileError):
        PolynomialProfile(0.2, 0.1, k2=math.nan)


def test_c4_crossing_the_axle_is_rejected_in_the_working_range():
    """c4 = h0 - int rho sin <= 0 beyond some roll angle: rejected there, accepted below."""
    prof = PolynomialProfile(0.05, 0.1, k2=5.0)  # int_0^{pi/2} rho sin = 0.67 m > h0 = 0.15 m
    assert prof.c4(1.5) <= 0.0 < prof.c4(0.3)
    assert any("c4" in p for p in prof.problems())
    with pytest.raises(ProfileError, match="c4"):
        prof.check()
    with pytest.raises(ProfileError, match="c4"):
        TorusModel(TorusParameters(profile=prof))
    TorusModel(TorusParameters(profile=prof), phi_max=0.3)  # fine on |phi| <= 0.3


def test_tabulated_rho_is_the_clamped_cubic_spline():
    """The table interpolant equals scipy's clamped CubicSpline (an independent C2 spline)."""
    from scipy.interpolate import CubicSpline

    phis = [0.0, 0.3, 0.7, 1.0, 1.6]
    rhos = [0.1, 0.12, 0.09, 0.11, 0.1]
    tab = TabulatedProfile(phis, rhos, h0=0.3)
    spline = CubicSpline(phis, rhos, bc_type="clamped")
    for p in np.linspace(0.0, 1.6, 97):
        assert tab.rho(p) == pytest.approx(float(spline(p)), abs=1e-14)
        assert tab.rho(-p) == tab.rho(p)
    assert tab.rho(1.7) == rhos[-1]
