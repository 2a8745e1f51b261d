"""The design of the tracking law (analysis/tracking_design.py): the resampled plan, the
linearization along it, the Riccati differential equation against scipy."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

from torus_fmu.analysis.tracking_design import (
    design_tracking,
    linearize_along,
    tracked_states,
    wheel_model,
)
from torus_fmu.core import steady
from torus_fmu.core.defaults import TRACKING_WEIGHTS
from torus_fmu.core.dynamics import STATE_NAMES
from torus_fmu.core.tracking_law import TrackingPlan

MODEL = wheel_model()
RHS = MODEL.make_rhs()


def integrate(y0, torques, h: float) -> np.ndarray:
    """The states at the grid points of the held torques (scipy, tight tolerances)."""
    out = [np.asarray(y0, dtype=float)]
    for u in torques:
        sol = scipy.integrate.solve_ivp(lambda t, z, u=u: RHS(list(z), u[0], u[1]), (0.0, h),
                                        out[-1], rtol=1e-11, atol=1e-12)
        out.append(sol.y[:, -1])
    return np.array(out)


def steady_turn(phi: float = math.radians(18.0), theta_dot: float = -math.radians(135.0)):
    psid = steady.steady_yaw_rates(MODEL, phi, theta_dot)[0]
    return [phi, 0.0, 0.0, 0.0, 0.0, 0.0, theta_dot, psid]


def weights(tracked):
    Q = np.diag([1.0 / TRACKING_WEIGHTS[s] ** 2 for s in tracked])
    R = np.diag([1.0 / TRACKING_WEIGHTS["tau_drive"] ** 2,
                 1.0 / TRACKING_WEIGHTS["tau_steer"] ** 2])
    return Q, R


def test_along_a_steady_turn_the_gain_is_the_steady_lqr_gain():
    """A plan that holds the flagship turn: A, B are constant, so P(t) stays the algebraic
    Riccati solution of its end (scipy's), at every time."""
    n, h = 20, 0.05
    states = integrate(steady_turn(), np.zeros((n, 2)), h)
    data = design_tracking(np.linspace(0.0, n * h, n + 1), states, np.zeros((n, 2)))
    tracked = data["tracked"]
    assert tracked == list(tracked_states())
    A, B = linearize_along(MODEL, states[0], (0.0, 0.0), tracked)
    Q, R = weights(tracked)
    K = np.linalg.solve(R, B.T @ scipy.linalg.solve_continuous_are(A, B, Q, R))
    gains = np.array(data["gains"])
    assert np.max(np.abs(gains - K)) <= 1e-6 * np.max(np.abs(K))
    # unstable on its own (errors grow about as e^(1.1 t)), stable with the gain
    assert np.max(np.linalg.eigvals(A).real) > 1.0
    assert np.max(np.linalg.eigvals(A - B @ K).real) < 0.0


def test_the_riccati_equation_matches_scipy_along_a_manoeuvre():
    """From upright rolling, a steer torque pulse: P(0) by RK4 on the fine grid equals
    scipy's adaptive integration of the same equation."""
    n, h = 25, 0.04
    torques = np.zeros((n, 2))
    torques[:8, 1] = 0.8
    torques[8:16, 1] = -0.8
    y0 = [0.0] * len(STATE_NAMES)
    y0[STATE_NAMES.index("theta_dot")] = -10.0
    states = integrate(y0, torques, h)
    times = np.linspace(0.0, n * h, n + 1)
    data = design_tracking(times, states, torques, fixed=("psi", "y"))
    tracked = data["tracked"]
    assert tracked == ["phi", "phi_dot", "theta_dot", "psi_dot", "psi", "y"]
    t_f, x_f, u_f = (np.array(data[k]) for k in ("times", "states", "torques"))
    Q, R = weights(tracked)
    m = len(tracked)

    def rhs(t, p):
        k = min(np.searchsorted(t_f, t, side="right") - 1, len(u_f) - 1)
        w = (t - t_f[k]) / (t_f[k + 1] - t_f[k])
        A, B = linearize_along(MODEL, (1 - w) * x_f[k] + w * x_f[k + 1], u_f[k], tracked)
        P = p.reshape(m, m)
        PB = P @ B
        return -(A.T @ P + P @ A - PB @ np.linalg.solve(R, PB.T) + Q).ravel()

    A_T, B_T = linearize_along(MODEL, x_f[-1], u_f[-1], tracked)
    P_T = scipy.linalg.solve_continuous_are(A_T, B_T, Q, R)
    sol = scipy.integrate.solve_ivp(rhs, (t_f[-1], 0.0), P_T.ravel(), rtol=1e-9, atol=1e-6,
                                    max_step=0.005)
    _, B0 = linearize_along(MODEL, x_f[0], u_f[0], tracked)
    K0 = np.linalg.solve(R, B0.T @ sol.y[:, -1].reshape(m, m))
    assert np.max(np.abs(np.array(data["gains"][0]) - K0)) <= 1e-4 * np.max(np.abs(K0))
    # and the gain does vary along the manoeuvre
    assert np.max(np.abs(np.array(data["gains"][0]) - data["gains"][-1])) > 0.01 * np.max(
        np.abs(K0))


def test_the_resampled_plan_is_the_planned_motion_between_the_points():
    """Between two plan points the resampled state (cubic Hermite with the model's slopes)
    is the held-torque motion to the interpolation's accuracy."""
    n, h = 10, 0.02
    torques = np.column_stack([np.full(n, 0.5), np.linspace(-1.0, 1.0, n)])
    states = integrate(steady_turn(), torques, h)
    data = design_tracking(np.linspace(0.0, n * h, n + 1), states, torques,
                           resolution=0.005)
    plan = TrackingPlan(data)
    assert plan.n == 4 * n + 1
    fine = integrate(steady_turn(), np.repeat(torques, 4, axis=0), h / 4)
    err = np.max(np.abs(np.array(plan.states) - fine), axis=0)
    assert np.max(err) < 1e-7, dict(zip(STATE_NAMES, err))
    assert np.array_equal(np.array(plan.states)[::4], states)  # the plan's own points


def test_pose_rows_follow_the_kinematics():
    """The heading and position rows of A against central differences of (7)."""
    y = steady_turn()
    y[STATE_NAMES.index("psi")] = 0.7
    tracked = tracked_states(("x", "y"))
    A, _ = linearize_along(MODEL, y, (0.0, 0.0), tracked)
    full = np.zeros((len(tracked), len(tracked)))
    for j, s in enumerate(tracked):
        d = 1e-6
        yp, ym = list(y), list(y)
        yp[STATE_NAMES.index(s)] += d
        ym[STATE_NAMES.index(s)] -= d
        fp, fm = np.array(RHS(yp, 0.0, 0.0)), np.array(RHS(ym, 0.0, 0.0))
        full[:, j] = [(fp - fm)[STATE_NAMES.index(r)] / (2 * d) for r in tracked]
    np.testing.assert_allclose(A[4:], full[4:], rtol=1e-6, atol=1e-7)


def test_bad_plans_and_weights_are_refused():
    times = np.linspace(0.0, 1.0, 5)
    states = np.zeros((5, len(STATE_NAMES)))
    with pytest.raises(ValueError, match="a plan needs"):
        design_tracking(times, states[:4], np.zeros((4, 2)))
    states[2, 0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        design_tracking(times, states, np.zeros((4, 2)))
    with pytest.raises(ValueError, match="weights"):
        design_tracking(times, np.zeros((5, 8)), np.zeros((4, 2)), weights={"phi": 0.0})
