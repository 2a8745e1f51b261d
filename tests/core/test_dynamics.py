"""Reduced dynamics (6), kinematics (7), contact force and energy, against independent answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import simpson

from torus_fmu import (
    PolynomialProfile,
    StandardTorus,
    TabulatedProfile,
    TorusModel,
    TorusParameters,
    paper_wheel,
)
from torus_fmu.analysis import matrix_form
from torus_fmu.analysis.reference import centre_position, rotation_matrix, simulate
from torus_fmu.core import steady

TABLE_PHI = [0.0, 0.3, 0.6, 0.9, 1.2, 0.5 * math.pi]
TABLE_RHO = [0.1, 0.095, 0.085, 0.07, 0.06, 0.05]


def uniform_disk(a: float = 0.3, m: float = 5.0, **kw) -> TorusModel:
    """Uniform thin disk of radius a: Ix = m a^2 / 4, Iy = m a^2 / 2, rho = 0."""
    return TorusModel(TorusParameters(m=m, Ix=m * a * a / 4, Iy=m * a * a / 2,
                                      profile=StandardTorus(a, 0.0), **kw))


MODELS = {
    "torus": lambda **kw: TorusModel(TorusParameters(**kw)),
    "disk": uniform_disk,
    "polynomial": lambda **kw: TorusModel(TorusParameters(
        profile=PolynomialProfile(0.2, 0.1, k2=0.5, k4=-0.2), **kw)),
    "tabulated": lambda **kw: TorusModel(TorusParameters(
        profile=TabulatedProfile(TABLE_PHI, TABLE_RHO, h0=0.3), **kw)),
}

#: undriven initial states (STATE_NAMES order) that keep the wheel rolling for 10 s
Y0 = {
    "torus": [0.3, 0.0, 0.0, 0.0, 0.0, 0.5, -8.0, 1.0],
    "disk": [0.3, 0.0, 0.0, 0.0, 0.0, 0.5, -15.0, 1.0],
    "polynomial": [0.3, 0.0, 0.0, 0.0, 0.0, 0.5, -8.0, 1.0],
    "tabulated": [0.3, 0.0, 0.0, 0.0, 0.0, 0.5, -8.0, 1.0],
}

#: relative energy drift bound over 10 s at DOP853 rtol 1e-12 (the issue's target for
#: every profile; the tabulated rho is a C2 clamped spline, see TabulatedProfile).
DRIFT_BOUND = {"torus": 1e-10, "disk": 1e-10, "polynomial": 1e-10, "tabulated": 1e-10}


def _random_states(rng, n):
    for _ in range(n):
        yield (rng.uniform(-1.3, 1.3), rng.normal(0, 2), rng.normal(0, 10), rng.normal(0, 4),
               rng.normal(0, 2), rng.normal(0, 2))


# ------------------------------------------------------------------ matrix form
@pytest.mark.parametrize("name", list(MODELS))
def test_fast_rhs_equals_matrix_form(name, rng):
    """Closed-form solve of (6) vs the paper's matrices with a dense solve."""
    model = MODELS[name](castor_angle=0.35)
    for phi, phid, thd, psid, tdr, tst in _random_states(rng, 300):
        fast = np.array(model.accelerations(phi, phid, thd, psid, tdr, tst))
        ref = matrix_form.accelerations(model, phi, (phid, thd, psid), (tdr, tst))
        assert np.max(np.abs(fast - ref)) <= 1e-12 * max(1.0, np.max(np.abs(ref)))
        f_fast = np.array(model.contact_force(phi, phid, thd, psid, tdr, tst))
        f_ref = matrix_form.contact_force(model, phi, (phid, thd, psid), (tdr, tst))
        assert np.max(np.abs(f_fast - f_ref)) <= 1e-12 * max(1.0, np.max(np.abs(f_ref)))
        # the 8-state right-hand side carries the same accelerations
        y = [phi, 0.3, -0.7, 1.0, 2.0, phid, thd, psid]
        assert model.make_rhs()(y, tdr, tst)[5:] == pytest.approx(list(fast), rel=1e-15,
                                                                  abs=1e-15)


# ------------------------------------------------------------------ energy
@pytest.mark.parametrize("name", list(MODELS))
def test_energy_conserved_undriven(name):
    model = MODELS[name]()
    res = simulate(model, Y0[name], (0.0, 10.0), t_eval=np.linspace(0.0, 10.0, 1001))
    e = np.array([model.energy(res.y[0, j], *res.y[5:, j]) for j in range(res.t.size)])
    drift = np.max(np.abs(e - e[0])) / abs(e[0])
    assert drift < DRIFT_BOUND[name]
    # the motion really moved (not a trivially conserved equilibrium)
    assert np.ptp(res.y[0]) > 0.02 and np.ptp(res.y[3]) > 1.0


@pytest.mark.parametrize("name", list(MODELS))
def test_energy_rate_equals_power(name, rng):
    """dE/dt along the right-hand side = phidot^T Bbar u, at random states (4th-order
    central difference of E along the flow)."""
    model = MODELS[name](castor_angle=0.2)
    h = 1e-4
    for phi, phid, thd, psid, tdr, tst in _random_states(rng, 100):
        phi = 0.9 * phi
        x = np.array([phi, phid, thd, psid])
        f = np.array(model.rhs4(tuple(x), tdr, tst))

        def e_at(k, x=x, f=f):
            return model.energy(*(x + k * h * f))

        de = (8 * (e_at(1) - e_at(-1)) - (e_at(2) - e_at(-2))) / (12 * h)
        p = model.power(phi, phid, thd, psid, tdr, tst)
        scale = abs(model.kinetic_energy(phi, phid, thd, psid)) * max(1.0, np.max(np.abs(f)))
        assert de == pytest.approx(p, abs=1e-8 * scale)


def test_energy_balance_along_a_driven_trajectory():
    """E(t) - E(0) = int_0^t power dt with smooth torques (callable input) and with a
    piecewise-constant schedule (integrated per segment)."""
    model = paper_wheel(castor_angle=0.3)
    y0 = [0.2, 0.0, 0.0, 0.0, 0.0, 0.3, -9.0, 0.8]

    def u(t, y):
        return 0.8 * math.sin(1.3 * t), 0.4 * math.cos(2.1 * t)

    t = np.linspace(0.0, 4.0, 4001)
    res = simulate(model, y0, (0.0, 4.0), u=u, t_eval=t)
    e = np.array([model.energy(res.y[0, j], *res.y[5:, j]) for j in range(t.size)])
    pw = np.array([model.power(res.y[0, j], *res.y[5:, j], *res.u[:, j]) for j in range(t.size)])
    gained = simpson(pw, x=t)
    assert abs(e[-1] - e[0]) > 1.0  # the torques did real work
    assert e[-1] - e[0] == pytest.approx(gained, abs=1e-8 * abs(e[0]))

    sched = [(0.0, (1.0, 0.0)), (1.0, (-0.5, 0.3)), (2.5, (0.0, -0.4))]
    res = simulate(model, y0, (0.0, 4.0), u=sched, t_eval=t)
    e = np.array([model.energy(res.y[0, j], *res.y[5:, j]) for j in range(t.size)])
    gained = 0.0
    for a, b, pair in ((0.0, 1.0, (1.0, 0.0)), (1.0, 2.5, (-0.5, 0.3)), (2.5, 4.0, (0.0, -0.4))):
        sel = (t >= a - 1e-12) & (t <= b + 1e-12)  # the switching samples close both sides
        pw = [model.power(res.y[0, j], *res.y[5:, j], *pair) for j in np.flatnonzero(sel)]
        gained += simpson(np.array(pw), x=t[sel])
    assert e[-1] - e[0] == pytest.approx(gained, abs=1e-8 * abs(e[0]))
    assert np.all(res.u[:, np.isclose(t, 1.5)] == np.array([[-0.5], [0.3]]))


# ------------------------------------------------------------------ no slip
def _torus_lowest_point(R: np.ndarray, x: np.ndarray, r: float, rho: float) -> np.ndarray:
    """Lowest point (max z, NED) of a torus with tube-centre circle of radius r in the
    body x-z plane: independent geometry, no contact-profile formula used."""
    a = math.atan2(R[2, 2], R[2, 0])  # maximizes R31 cos a + R33 sin a
    centre = x + R @ np.array([r * math.cos(a), 0.0, r * math.sin(a)])
    return centre + np.array([0.0, 0.0, rho])


def _pose(model, y):
    return rotation_matrix(y[0], y[1], y[2]), centre_position(model, y)


@pytest.mark.parametrize("name", ["torus", "disk", "polynomial"])
def test_material_contact_point_has_zero_velocity(name):
    """No slip from the reconstructed 3-D pose: the body point that touches the road at
    t* has zero spatial velocity (5-point finite difference of x(t) + R(t) p_b)."""
    model = MODELS[name]()
    y0 = [0.25, 0.4, 0.3, 1.0, -2.0, 0.6, -9.0, 1.5]
    h = 1e-3
    res = simulate(model, y0, (0.0, 1.2), u=(0.4, 0.2), dense_output=True)
    for t_star in (0.37, 0.81, 1.1):
        y = res.sol(t_star)
        R, x = _pose(model, y)
        if name == "polynomial":
            xc, yc = model.contact_point(y[3], y[4], y[2], y[0])
            contact = np.array([xc, yc, 0.0])
        else:
            prof = model.params.profile
            contact = _torus_lowest_point(R, x, prof.r, prof.rho)
            assert contact[2] == pytest.approx(0.0, abs=1e-12)  # holonomic height z = -c3
            assert contact[:2] == pytest.approx(
                model.contact_point(y[3], y[4], y[2], y[0]), abs=1e-12)
        p_b = R.T @ (contact - x)

        def point(t, p_b=p_b):
            Rt, xt = _pose(model, res.sol(t))
            return xt + Rt @ p_b

        v = (8 * (point(t_star + h) - point(t_star - h))
             - (point(t_star + 2 * h) - point(t_star - 2 * h))) / (12 * h)
        v_centre = (centre_position(model, res.sol(t_star + h))
                    - centre_position(model, res.sol(t_star - h))) / (2 * h)
        speed = np.linalg.norm(v_centre)
        assert speed > 1.0
        assert np.linalg.norm(v) < 1e-7 * speed
        # a body point 1 mm away from the contact point does move (the check can fail)
        p_off = p_b + R.T @ np.array([1e-3, 0.0, 0.0])
        v_off = (point_off(res, model, p_off, t_star + h)
                 - point_off(res, model, p_off, t_star - h)) / (2 * h)
        assert np.linalg.norm(v_off) > 1e-4


def point_off(res, model, p_b, t):
    y = res.sol(t)
    R, x = _pose(model, y)
    return x + R @ p_b


# ------------------------------------------------------------------ Newton-Euler
def _angular_velocity(y) -> np.ndarray:
    """Spatial angular velocity of R = Rz(psi) Rx(phi) Ry(theta), derived independently:
    psi_dot e3 + phi_dot Rz e1 + theta_dot Rz Rx e2."""
    phi, psi = y[0], y[2]
    rz = rotation_matrix(0.0, 0.0, psi)
    rzx = rotation_matrix(phi, 0.0, psi)
    return (y[7] * np.array([0.0, 0.0, 1.0]) + y[5] * rz @ np.array([1.0, 0.0, 0.0])
            + y[6] * rzx @ np.array([0.0, 1.0, 0.0]))


@pytest.mark.parametrize("name", ["torus", "polynomial"])
def test_newton_euler_balance(name):
    """Independent check of (6), (7) and the contact force: along a driven trajectory,
    m x_ddot = m g e3 + F_road and dL/dt = (contact - x) x F_road + drive + steer torques,
    with L = R Ib R^T omega about the centre of mass and F_road = -Rz(psi) f_h."""
    model = MODELS[name](castor_angle=0.3)
    p = model.params
    ib = np.diag([p.Ix, p.Iy, p.Ix])
    tdr, tst = 0.7, -0.4
    y0 = [0.3, 0.1, 0.2, 0.0, 0.0, 0.4, -8.0, 1.2]
    res = simulate(model, y0, (0.0, 1.0), u=(tdr, tst), dense_output=True)
    h = 1e-3

    def momentum(t):
        y = res.sol(t)
        R = rotation_matrix(y[0], y[1], y[2])
        return R @ ib @ R.T @ _angular_velocity(y)

    def d5(fun, t):
        return (8 * (fun(t + h) - fun(t - h)) - (fun(t + 2 * h) - fun(t - 2 * h))) / (12 * h)

    def velocity(t):
        return d5(lambda s: centre_position(model, res.sol(s)), t)

    for t_star in (0.3, 0.6, 0.85):
        y = res.sol(t_star)
        phi, psi = y[0], y[2]
        rz = rotation_matrix(0.0, 0.0, psi)
        f_h = np.array(model.contact_force(phi, y[5], y[6], y[7], tdr, tst))
        f_road = -rz @ f_h  # force of the road on the tire
        acc = d5(velocity, t_star)
        assert p.m * acc == pytest.approx(p.m * p.g * np.array([0, 0, 1.0]) + f_road,
                                          abs=1e-5 * p.m * p.g)
        xc, yc = model.contact_point(y[3], y[4], psi, phi)
        arm = np.array([xc, yc, 0.0]) - centre_position(model, y)
        axle = rotation_matrix(phi, 0.0, psi) @ np.array([0.0, 1.0, 0.0])
        st = p.castor_angle
        steer = rotation_matrix(phi, 0.0, psi) @ np.array([math.sin(st), 0.0, math.cos(st)])
        torque = np.cross(arm, f_road) + tdr * axle + tst * steer
        assert d5(momentum, t_star) == pytest.approx(torque, abs=1e-6 * np.max(np.abs(torque)))


# ------------------------------------------------------------------ kinematics, outputs
def test_speed_height_and_outputs_consistent():
    model = paper_wheel()
    y = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -10.0, 0.0]
    out = model.outputs(y)
    assert out["speed"] == pytest.approx(10.0 * 0.3, rel=1e-15)  # upright v = -thd (r + rho)
    assert out["z"] == pytest.approx(-0.3, rel=1e-15)
    assert out["F_normal"] == pytest.approx(14.7 * 9.81, rel=1e-14)
    assert out["F_long"] == pytest.approx(0.0, abs=1e-12)
    assert out["mu_required"] == pytest.approx(0.0, abs=1e-12)
    rhs = model.make_rhs()(y, 0.0, 0.0)
    assert rhs[3] == pytest.approx(3.0, rel=1e-15) and rhs[4] == 0.0


# ------------------------------------------------------------------ exact motions
def test_straight_running_and_steady_turn_exact_paths():
    """Exact solutions of (6)+(7): upright straight running at constant speed, and a
    steady turn of (10) tracing a circle of radius v / psi_dot."""
    model = paper_wheel()
    t = np.linspace(0.0, 3.0, 31)
    res = simulate(model, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -10.0, 0.0], (0.0, 3.0), t_eval=t)
    np.testing.assert_allclose(res.state("theta"), -10.0 * t, rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(res.state("x"), 3.0 * t, rtol=1e-13, atol=1e-12)
    assert np.all(res.state("phi") == 0.0) and np.all(res.state("y") == 0.0)

    phi, thd = 0.3, -4.0
    psid = steady.steady_yaw_rates(model, phi, thd)[0]
    v = model.speed(phi, thd, psid)
    res = simulate(model, [phi, 0.0, 0.0, 0.0, 0.0, 0.0, thd, psid], (0.0, 3.0), t_eval=t)
    np.testing.assert_allclose(res.state("phi"), phi, atol=1e-10)
    np.testing.assert_allclose(res.state("psi"), psid * t, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(res.state("x"), v / psid * np.sin(psid * t), atol=1e-9)
    np.testing.assert_allclose(res.state("y"), v / psid * (1 - np.cos(psid * t)), atol=1e-9)


def test_reference_schedule_restarts_at_switching_times():
    """A schedule equals chaining constant-input runs by hand; samples at a switching
    time carry the new input."""
    model = paper_wheel()
    y0 = [0.2, 0.0, 0.0, 0.0, 0.0, 0.3, -9.0, 0.8]
    sched = [(0.0, (0.5, 0.0)), (0.7, (-0.2, 0.3))]
    res = simulate(model, y0, (0.0, 1.5), u=sched, t_eval=[0.0, 0.7, 1.5])
    first = simulate(model, y0, (0.0, 0.7), u=(0.5, 0.0))
    second = simulate(model, first.y[:, -1], (0.7, 1.5), u=(-0.2, 0.3))
    np.testing.assert_allclose(res.y[:, 1], first.y[:, -1], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(res.y[:, 2], second.y[:, -1], rtol=1e-12, atol=1e-12)
    assert res.u[:, 0].tolist() == [0.5, 0.0] and res.u[:, 1].tolist() == [-0.2, 0.3]
    own = simulate(model, y0, (0.0, 1.5), u=sched)  # solver's own points, no duplicates
    assert np.all(np.diff(own.t) > 0.0) and own.t[-1] == 1.5
