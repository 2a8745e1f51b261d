"""Steady turns (10), stability, integrability (8)-(9) and the paper's claims (Fig. 3)."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from torus_fmu import PolynomialProfile, StandardTorus, TorusModel, TorusParameters, paper_wheel
from torus_fmu.analysis import matrix_form
from torus_fmu.analysis import stability as analysis
from torus_fmu.analysis.reference import simulate
from torus_fmu.core import steady

DEG = math.pi / 180.0
PHI18 = 18.0 * DEG


@pytest.fixture(scope="module")
def wheel() -> TorusModel:
    return paper_wheel()


def poly_model() -> TorusModel:
    return TorusModel(TorusParameters(profile=PolynomialProfile(0.2, 0.1, k2=0.5, k4=-0.2)))


def uniform_disk(a: float, m: float = 2.0) -> TorusModel:
    return TorusModel(TorusParameters(m=m, Ix=m * a * a / 4, Iy=m * a * a / 2,
                                      profile=StandardTorus(a, 0.0)))


# ------------------------------------------------------------------ equilibria (10)
@pytest.mark.parametrize("phi_deg", [2.0, 10.0, 18.0, 30.0, 40.0])
@pytest.mark.parametrize("model_fn", [paper_wheel, poly_model])
def test_steady_turns_are_equilibria_of_6(model_fn, phi_deg):
    model = model_fn()
    phi = phi_deg * DEG
    crit = steady.critical_pitch_rate(model, phi)
    for speed in (crit * 1.001, crit * 1.5, 6.0):
        if speed < crit:
            continue
        for psid in steady.steady_yaw_rates(model, phi, -speed):
            f = model.rhs4((phi, 0.0, -speed, psid))
            assert max(abs(v) for v in f) < 1e-12
    with pytest.raises(ValueError):
        steady.steady_yaw_rates(model, phi, -0.99 * crit)
    # at the critical speed both roots meet
    g, b = steady.steady_yaw_rates(model, phi, -crit * (1 + 1e-12))
    assert g == pytest.approx(b, rel=1e-4)


def test_critical_speed_at_18_degrees(wheel):
    """Paper: at phi = 18 deg steady turning needs |theta_dot| >~ 107 deg/s."""
    crit = steady.critical_pitch_rate(wheel, PHI18) / DEG
    assert crit == pytest.approx(107.0, abs=1.0)


def test_upright_has_only_straight_running(wheel):
    assert steady.critical_pitch_rate(wheel, 0.0) == 0.0
    green, blue = steady.steady_yaw_rates(wheel, 0.0, -3.0)
    assert green == 0.0 and math.isnan(blue)


# ------------------------------------------------------------------ linearization
def test_reduced_lambda_squared_equals_linearization_eigenvalues(wheel):
    """lambda^2 = a + b.d (the linearized roll system (9)) vs eig of the 4x4 Jacobian:
    the other two eigenvalues are zero."""
    for phi_deg in (0.0, 6.0, 18.0, 34.0):
        phi = phi_deg * DEG
        crit = steady.critical_pitch_rate(wheel, phi)
        for speed in np.linspace(max(crit * 1.01, 0.2), 6.0, 7):
            for psid in steady.steady_yaw_rates(wheel, phi, -speed):
                if not math.isfinite(psid):
                    continue
                lam2 = analysis.equilibrium_lambda_squared(wheel, phi, -speed, psid)
                ev = analysis.equilibrium_eigenvalues(wheel, phi, -speed, psid)
                ev = ev[np.argsort(np.abs(ev))]
                scale = max(1.0, abs(lam2))
                assert np.max(np.abs(ev[:2])) < 1e-4 * math.sqrt(scale)
                assert (ev[2] * ev[2]).real == pytest.approx(lam2, abs=1e-7 * scale)
                assert (ev[3] * ev[3]).real == pytest.approx(lam2, abs=1e-7 * scale)


def test_signed_frequency_convention():
    assert analysis.signed_frequency(-4.0) == 2.0
    assert analysis.signed_frequency(9.0) == -3.0
    assert analysis.signed_frequency_from_eigenvalues(np.array([0, 0, 2j, -2j])) == 2.0
    assert analysis.signed_frequency_from_eigenvalues(np.array([0, 0, 3.0, -3.0])) == -3.0


# ------------------------------------------------------------------ the paper's claims
def test_green_branch_instability_interval_at_18_degrees(wheel):
    """Paper: green stable ~107-118 deg/s, unstable 118-152 deg/s, stable above."""
    bounds = analysis.stability_boundaries(wheel, PHI18, "green")
    assert len(bounds) == 2
    lo, hi = (b / DEG for b in bounds)
    assert lo == pytest.approx(118.0, abs=2.0)
    assert hi == pytest.approx(152.0, abs=2.0)
    crit = steady.critical_pitch_rate(wheel, PHI18) / DEG
    for speed_deg in np.linspace(crit + 0.05, 350.0, 300):
        lam2 = analysis.branch_lambda_squared(wheel, PHI18, speed_deg * DEG, "green")
        inside = lo < speed_deg < hi
        assert (lam2 > 0.0) == inside, speed_deg
    assert analysis.stability_boundaries(wheel, PHI18, "blue") == []


def test_no_blue_branch_is_unstable_anywhere_on_the_chart(wheel):
    chart = analysis.stability_chart(wheel, n_speeds=120)
    blue = chart.frequency["blue"]
    assert np.all(np.isnan(blue[0]))  # upright: straight running only
    finite = blue[np.isfinite(blue)]
    assert finite.size > 1500 and np.all(finite > 0.0)
    assert np.all(chart.critical[1:, 2] > 0.0)  # where the branches meet, too
    green = chart.frequency["green"]
    assert np.nanmin(green) < 0.0 < np.nanmax(green)  # the green branch is not


def test_chart_methods_agree(wheel):
    fast = analysis.stability_chart(wheel, phis_deg=[0, 8, 18, 30], n_speeds=60)
    eig = analysis.stability_chart(wheel, phis_deg=[0, 8, 18, 30], n_speeds=60, method="eig")
    for b in ("green", "blue"):
        assert np.array_equal(np.isnan(fast.frequency[b]), np.isnan(eig.frequency[b]))
        np.testing.assert_allclose(fast.frequency[b], eig.frequency[b], rtol=1e-6, atol=1e-6)


def _kick(model, phi, speed, branch, eps):
    psid = analysis.branch_yaw_rate(model, phi, -speed, branch)
    lam2 = analysis.equilibrium_lambda_squared(model, phi, -speed, psid)
    return psid, lam2, [phi, 0.0, 0.0, 0.0, 0.0, eps, -speed, psid]


def test_linearized_growth_rate_matches_nonlinear_simulation(wheel):
    """Green branch, 18 deg, 130 deg/s (unstable): a roll-rate kick eps grows as
    (eps/lambda) sinh(lambda t); lambda from the log of the roll deviation."""
    psid, lam2, y0 = _kick(wheel, PHI18, 130.0 * DEG, "green", 1e-6)
    assert lam2 > 0.0
    lam = math.sqrt(lam2)
    t1, t2 = 4.0, 8.0
    res = simulate(wheel, y0, (0.0, t2), t_eval=[t1, t2])
    dev = np.abs(res.y[0] - PHI18)
    growth = math.log(dev[1] / dev[0]) / (t2 - t1)
    assert growth == pytest.approx(lam, rel=0.02)
    assert dev[0] == pytest.approx(1e-6 / lam * math.sinh(lam * t1), rel=0.02)


@pytest.mark.parametrize("speed_deg,branch", [(200.0, "green"), (112.0, "green"),
                                              (150.0, "blue")])
def test_linearized_frequency_matches_nonlinear_simulation(wheel, speed_deg, branch):
    """Stable equilibria at 18 deg: the period of the roll oscillation after a small
    kick is 2 pi / omega."""
    psid, lam2, y0 = _kick(wheel, PHI18, speed_deg * DEG, branch, 1e-4)
    assert lam2 < 0.0
    omega = math.sqrt(-lam2)
    x0 = (y0[0], y0[5], y0[6], y0[7])
    period = analysis.period_by_events(wheel, x0, n_periods=3)
    assert period == pytest.approx(2 * math.pi / omega, rel=0.01)
    # and the roll stays close: Lyapunov stable
    res = simulate(wheel, y0, (0.0, 5 * period), t_eval=np.linspace(0, 5 * period, 200))
    assert np.max(np.abs(res.y[0] - PHI18)) < 3e-4 / omega


# ------------------------------------------------------------------ upright threshold
def _upright_lambda2(model: TorusModel, speed: float) -> float:
    """Independent derivation at phi = 0 (see analysis.upright_threshold):
    (Ix + m R^2) phi_dd + [(Iy + m R^2) Iy thd^2 / Ix - m g r] phi = 0."""
    p = model.params
    h0, rho0 = model.params.profile.h0, model.params.profile.rho0
    big_r, r = h0, h0 - rho0
    return -((p.Iy + p.m * big_r**2) * p.Iy * speed**2 / p.Ix - p.m * p.g * r) / (
        p.Ix + p.m * big_r**2)


@pytest.mark.parametrize("model_fn", [paper_wheel, poly_model, lambda: uniform_disk(0.35)])
def test_upright_threshold(model_fn):
    model = model_fn()
    thr = analysis.upright_threshold(model)
    p = model.params
    h0, rho0 = p.profile.h0, p.profile.rho0
    expected = math.sqrt(p.m * p.g * (h0 - rho0) * p.Ix / (p.Iy * (p.Iy + p.m * h0 * h0)))
    assert thr == pytest.approx(expected, rel=1e-14)
    for factor in (0.5, 0.97, 1.03, 2.0):
        speed = factor * thr
        ev = analysis.equilibrium_eigenvalues(model, 0.0, -speed, 0.0)
        lam = ev[np.argmax(np.abs(ev))]
        if factor < 1.0:  # real pair: unstable
            assert abs(lam.imag) < 1e-6 and abs(lam.real) > 1e-3
        else:  # imaginary pair: stable
            assert abs(lam.real) < 1e-6 and abs(lam.imag) > 1e-3
        assert (lam * lam).real == pytest.approx(_upright_lambda2(model, speed), rel=1e-7,
                                                 abs=1e-9)
    # the chart's scan finds the same threshold
    (found,) = analysis.stability_boundaries(model, 0.0, "green", speed_max=3 * thr)
    assert found == pytest.approx(thr, rel=1e-8)


@pytest.mark.parametrize("a", [0.1, 0.3, 1.0])
def test_thin_disk_limit_v2_greater_than_g_a_over_3(a):
    """Classical uniform rolling disk: straight running is stable iff v^2 > g a / 3."""
    model = uniform_disk(a)
    g = model.params.g
    v_crit = analysis.upright_threshold(model) * a
    assert v_crit**2 == pytest.approx(g * a / 3.0, rel=1e-13)

    def lam2_at(v):  # from the linearization of (6), v = -thd a
        ev = analysis.equilibrium_eigenvalues(model, 0.0, -v / a, 0.0)
        lam = ev[np.argmax(np.abs(ev))]
        return (lam * lam).real

    v0 = math.sqrt(g * a / 3.0)
    assert lam2_at(0.9 * v0) > 0.0 > lam2_at(1.1 * v0)
    root = brentq(lam2_at, 0.5 * v0, 2.0 * v0, xtol=1e-12)
    assert root == pytest.approx(v0, rel=1e-6)


# ------------------------------------------------------------------ integrability
def test_reduced_matrices_match_the_paper_and_the_matrix_form(wheel):
    """C(phi) of the paper's printed Nbar23 (standard torus: rho const, c2 = -r s,
    c3 = rho + r c, c4 = r + rho c) and the matrix form's Nbar at phid = 1."""
    p = wheel.params
    m, Ix, Iy, r, rho = p.m, p.Ix, p.Iy, 0.2, 0.1
    for phi in np.linspace(-1.2, 1.2, 13):
        s, c = math.sin(phi), math.cos(phi)
        c2, c3, c4 = -r * s, rho + r * c, r + rho * c
        c_paper = np.array([
            [-m * rho * s * c4, Iy * c + m * (2 * c3 - rho) * c4],
            [Iy * c + m * rho * s * c2, 2 * (Iy - Ix) * c * s - m * (2 * c3 - rho) * c2]])
        ibar23, cmat, amat = analysis.reduced_matrices(wheel, float(phi))
        np.testing.assert_allclose(cmat, c_paper, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(amat, -np.linalg.solve(ibar23, c_paper), rtol=1e-12,
                                   atol=1e-12)
        for w in ((1.0, 0.0), (0.0, 1.0)):
            mats = matrix_form.matrices(wheel, float(phi), np.array([1.0, *w]))
            np.testing.assert_allclose(mats["Nbar"][1:], cmat @ np.array(w), atol=1e-12)
            np.testing.assert_allclose(mats["Ibar"][1:, 1:], ibar23, rtol=1e-14)


def test_integrability_map_solves_its_ode(wheel):
    imap = analysis.IntegrabilityMap(wheel, phi_max=1.2)
    assert np.array_equal(imap(0.0), np.eye(2))
    h = 1e-5
    for phi in (-1.0, -0.3, 0.2, 0.9):
        dw = (imap(phi + h) - imap(phi - h)) / (2 * h)
        amat = analysis.reduced_matrices(wheel, phi)[2]
        np.testing.assert_allclose(dw, amat @ imap(phi), rtol=1e-7, atol=1e-8)
    w_arr = analysis.integrability_map(wheel, np.array([-0.5, 0.0, 0.7]))
    assert w_arr.shape == (3, 2, 2)
    np.testing.assert_allclose(w_arr[2], imap(0.7), rtol=1e-10)


@pytest.mark.parametrize("model_fn", [paper_wheel, poly_model])
def test_rates_follow_roll_on_undriven_motion(model_fn):
    """The pitch and yaw rates of a simulation of (6)+(7) are W(phi) W(phi0)^-1 w0."""
    model = model_fn()
    y0 = [0.35, 0.0, 0.0, 0.0, 0.0, -0.8, -7.0, 1.3]
    res = simulate(model, y0, (0.0, 6.0), t_eval=np.linspace(0.0, 6.0, 241))
    assert np.ptp(res.y[0]) > 0.1 and np.ptp(res.y[7]) > 0.1
    w = analysis.rates_from_roll(model, res.y[0], y0[0], y0[6:8])
    np.testing.assert_allclose(w[:, 0], res.y[6], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(w[:, 1], res.y[7], rtol=1e-9, atol=1e-9)
    # a different starting point on the same motion gives the same function of roll
    j = 97
    w2 = analysis.rates_from_roll(model, res.y[0], res.y[0, j], res.y[6:8, j])
    np.testing.assert_allclose(w2, w, rtol=1e-9, atol=1e-9)


def test_reduced_roll_system_energy_and_period(wheel):
    x0 = (0.3, 0.4, -8.0, 1.0)
    red = analysis.ReducedRollSystem(wheel, x0)
    a, b = red.turning_points()
    assert a < x0[0] < b
    # U(turning point) = E: the integrated kinetic gap agrees with the potential from W
    assert red.effective_potential(a) == pytest.approx(red.energy, rel=1e-12)
    assert red.effective_potential(b) == pytest.approx(red.energy, rel=1e-12)
    t_energy = analysis.period_by_energy(wheel, x0)
    t_events = analysis.period_by_events(wheel, x0)
    assert t_energy == pytest.approx(t_events, rel=1e-8)
    # the roll turning points are where the simulation's roll extrema are
    sol = solve_ivp(lambda t, x: wheel.rhs4(tuple(x)), (0, 2 * t_events), x0,
                    method="DOP853", rtol=1e-12, atol=1e-13, dense_output=True)
    phis = sol.sol(np.linspace(0, 2 * t_events, 4001))[0]
    assert phis.min() == pytest.approx(a, abs=1e-6) and phis.max() == pytest.approx(b, abs=1e-6)
    # periodic: the state returns after one period
    np.testing.assert_allclose(sol.sol(t_events), sol.sol(0.0), rtol=1e-7, atol=1e-8)
    # starting at a turning point (phid = 0) gives the same period
    x_turn = (b, 0.0, *red.rates(b))
    assert analysis.period_by_energy(wheel, x_turn) == pytest.approx(t_energy, rel=1e-8)


def test_small_oscillation_period_is_the_linearized_one(wheel):
    speed = 200.0 * DEG
    psid, lam2, y0 = _kick(wheel, PHI18, speed, "green", 1e-4)
    x0 = (y0[0], y0[5], y0[6], y0[7])
    assert analysis.period_by_energy(wheel, x0) == pytest.approx(
        2 * math.pi / math.sqrt(-lam2), rel=1e-3)


# ------------------------------------------------------------------ chart output
def test_write_stability_chart(wheel, tmp_path):
    chart = analysis.stability_chart(wheel, phis_deg=[0, 10, 18], n_speeds=50)
    csv_path, png_path = analysis.write_stability_chart(wheel, tmp_path, chart=chart)
    with csv_path.open() as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == ["phi_deg", "branch", "theta_dot_deg_s", "psi_dot",
                             "signed_frequency"]
    n_finite = sum(int(np.isfinite(chart.frequency[b]).sum()) for b in ("green", "blue"))
    assert len(rows) == n_finite
    upright = [r for r in rows if float(r["phi_deg"]) == 0.0]
    assert len(upright) == 50 and {r["branch"] for r in upright} == {"green"}
    assert all(float(r["psi_dot"]) == 0.0 for r in upright)
    r18 = [r for r in rows if float(r["phi_deg"]) == 18.0 and r["branch"] == "green"]
    assert min(float(r["theta_dot_deg_s"]) for r in r18) >= 106.8
    for r in r18:  # the CSV holds the chart's numbers
        speed = float(r["theta_dot_deg_s"]) * DEG
        lam2 = analysis.branch_lambda_squared(wheel, PHI18, speed, "green")
        assert float(r["signed_frequency"]) == pytest.approx(analysis.signed_frequency(lam2),
                                                             rel=1e-6, abs=1e-6)
    assert png_path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert png_path.stat().st_size > 10_000
