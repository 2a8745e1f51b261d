"""SteeringController design (torus_fmu.core.control_design, its scipy cross-check in
torus_fmu.analysis.controller_check) and run-time law (torus_fmu.core.control_law).

Closed loop here is the run-time law driving the physics core directly (TorusModel +
the project's DOPRI5 stepper) at a fixed communication step with zero-order hold; the
same manoeuvres through the FMUs are in tests/fmu/test_steering_controller.py.

Requirements, on the paper's wheel:
* steady turn phi = 18 deg, |theta_dot| = 135 deg/s (green branch, unstable open loop),
  1 deg roll disturbance: |phi - 18 deg| <= 0.2 deg within 5 s and for 30 s after;
* roll steps 0 -> 15 -> -15 -> 0 deg at constant speed: settling (2 % band) < 2 s,
  overshoot < 20 %, speed within 1 % of speed_ref throughout.
"""

from __future__ import annotations

import ast
import copy
import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

import torus_fmu
from torus_fmu import paper_wheel
from torus_fmu.analysis import controller_check as control
from torus_fmu.analysis import stability as analysis
from torus_fmu.core import control_design, defaults, steady
from torus_fmu.core.control_law import GainSchedule, ScheduleError, SteeringLaw

DEG = math.pi / 180.0
PHI18 = 18.0 * DEG
THD135 = -135.0 * DEG  # forward rolling: theta_dot < 0


@pytest.fixture(scope="module")
def wheel():
    return paper_wheel()


@pytest.fixture(scope="module")
def schedule(wheel):
    """A fresh design of the packaged schedule, with scipy's Riccati solver (PBH test and a
    stable closed loop checked at every grid point)."""
    return control_design.default_schedule(wheel, riccati=control.scipy_riccati)


def augmented(wheel, phi, v, weights=None):
    """``(theta_dot*, psi_dot*, A_a, B_a, Q, R)`` as arrays at the green turn (phi, v)."""
    thd, psid = steady.steady_turn_at_speed(wheel, phi, v)
    w = dataclasses.asdict(weights or control_design.DesignWeights())
    mats = control_design.lqr_problem(wheel, (phi, 0.0, thd, psid), w)
    return (thd, psid, *(np.array(m) for m in mats))


@pytest.fixture(scope="module")
def turn(wheel):
    """The green steady turn at 18 deg, 135 deg/s: (psi_dot, speed)."""
    psid = steady.steady_yaw_rates(wheel, PHI18, THD135)[0]
    return psid, wheel.speed(PHI18, THD135, psid)


def law_on(schedule, **kw) -> SteeringLaw:
    return control.make_law(json.loads(json.dumps(schedule)), **kw)


def roll_steps(v_ref):
    """0 -> 15 -> -15 -> 0 deg at t = 1, 6, 11 s, constant speed."""
    levels = [(0.0, 0.0), (1.0, 15.0), (6.0, -15.0), (11.0, 0.0)]

    def refs(t):
        ref = 0.0
        for ts, lv in levels:
            if t >= ts - 1e-12:
                ref = lv
        return ref * DEG, v_ref

    return levels, refs


# ----------------------------------------------------------------------- design
def test_operating_point_is_the_green_steady_turn_at_the_speed(wheel, turn):
    psid, v = turn
    thd, psid2 = steady.steady_turn_at_speed(wheel, PHI18, v)
    assert thd == pytest.approx(THD135, rel=1e-10)
    assert psid2 == pytest.approx(psid, rel=1e-10)
    # an equilibrium of (6) with u = 0, on the smaller-|psi_dot| root of (10)
    assert max(abs(a) for a in wheel.rhs4((PHI18, 0.0, thd, psid2))) < 1e-10
    green, blue = steady.steady_yaw_rates(wheel, PHI18, thd)
    assert abs(psid2) < abs(blue)
    # upright: straight running
    thd0, psid0 = steady.steady_turn_at_speed(wheel, 0.0, v)
    assert psid0 == 0.0 and wheel.speed(0.0, thd0, 0.0) == pytest.approx(v, rel=1e-14)


def test_no_operating_point_below_the_slowest_turn(wheel):
    v_min = steady.slowest_turn(wheel, 25 * DEG)
    assert v_min > 0.0
    with pytest.raises(ValueError, match="no green steady turn"):
        steady.steady_turn_at_speed(wheel, 25 * DEG, 0.9 * v_min)
    with pytest.raises(ValueError):
        steady.steady_turn_at_speed(wheel, 0.0, -1.0)


def test_open_loop_unstable_and_lqr_stabilizes_it(wheel, turn):
    _, v = turn
    thd, psid, Aa, Ba, Q, R = augmented(wheel, PHI18, v)
    ol = np.linalg.eigvals(Aa[:4, :4])
    # the paper's structure: two zero eigenvalues and a real pair +-lambda (unstable)
    assert np.sum(np.abs(ol) < 1e-6) == 2
    assert np.max(ol.real) > 0.5
    assert control.stabilizability_margin(Aa, Ba) > 1e-4  # stabilizable, with castor 0
    _, _, K, _ = control_design.design_point(wheel, PHI18, v,
                                             dataclasses.asdict(control_design.DesignWeights()))
    K = np.array(K)
    assert np.all(np.linalg.eigvals(Aa - Ba @ K).real < -0.1)
    # the gains are those of the Riccati solution: K = R^-1 B^T P with P >= 0 (scipy)
    import scipy.linalg
    P = scipy.linalg.solve_continuous_are(Aa, Ba, Q, R)
    assert np.allclose(K, np.linalg.solve(R, Ba.T @ P), rtol=1e-8)
    assert np.min(np.linalg.eigvalsh(0.5 * (P + P.T))) > 0.0
    with pytest.raises(ValueError, match="not stabilizable"):  # the cross-check's PBH test
        control.scipy_riccati([[1.0, 0.0], [0.0, -1.0]], [[0.0], [1.0]], np.eye(2), [[1.0]])


def test_steer_torque_reaches_roll_only_through_the_coupling(wheel, turn):
    """castor 0: B's roll row is zero; the full-rank controllability comes from A."""
    _, v = turn
    _, _, Aa, Ba, _, _ = augmented(wheel, PHI18, v)
    A, B = Aa[:4, :4], Ba[:4]
    assert np.all(np.abs(B[:2]) < 1e-9)
    ctrb = np.hstack([np.linalg.matrix_power(A, k) @ B for k in range(4)])
    assert np.linalg.matrix_rank(ctrb) == 4


def test_schedule_gains_vary_with_speed_and_roll(wheel, schedule):
    sch = GainSchedule(schedule)
    k_slow = sch.lookup(18 * DEG, 0.6)[2]
    k_fast = sch.lookup(18 * DEG, 2.5)[2]
    k_up = sch.lookup(0.0, 0.6)[2]
    assert not np.allclose(k_slow, k_fast, rtol=0.05)
    assert not np.allclose(k_slow, k_up, rtol=0.05)
    # every grid point's closed loop is stable (the stored gains on a fresh linearization)
    abscissa = []
    for i, v in enumerate(schedule["speed_grid"]):
        for j, phi in enumerate(schedule["phi_grid"]):
            if abs(phi) > schedule["phi_max"][i] + 1e-12:
                continue  # a repeated neighbour's design: never used there
            _, _, Aa, Ba, _, _ = augmented(wheel, phi, v)
            abscissa.append(np.max(np.linalg.eigvals(Aa - Ba @ np.array(schedule["K"][i][j]))
                                   .real))
    assert len(abscissa) > 300 and max(abscissa) < 0.0


def test_schedule_roll_limit_follows_the_existence_of_steady_turns(wheel, schedule):
    for v, lim in zip(schedule["speed_grid"], schedule["phi_max"]):
        if lim > 0.0:
            assert steady.slowest_turn(wheel, lim) < v
        nxt = lim + 2 * DEG
        if nxt <= 30 * DEG + 1e-12:
            assert steady.slowest_turn(wheel, nxt) * 1.15 >= v


def test_packaged_schedule_file_matches_a_fresh_design(schedule):
    """torus_fmu/core/gain_schedule.json (carried by the FMU) is not stale, and is the text that
    ``python -m torus_fmu.analysis.controller_check`` writes."""
    from torus_fmu.core.control_law import SCHEDULE_FILE, packaged_schedule

    shipped = packaged_schedule()
    assert shipped["params"] == control_design.wheel_parameters(paper_wheel())
    assert shipped["phi_grid"] == pytest.approx(schedule["phi_grid"], rel=1e-11)
    assert shipped["speed_grid"] == pytest.approx(schedule["speed_grid"], rel=1e-11)
    for key in ("theta_dot", "psi_dot", "phi_max"):
        assert np.allclose(shipped[key], schedule[key], rtol=1e-8, atol=1e-10), key
    for key in ("K", "F"):
        a, b = np.array(shipped[key]), np.array(schedule[key])
        assert np.allclose(a, b, rtol=1e-6, atol=1e-6 * np.max(np.abs(b))), key
    assert SCHEDULE_FILE.read_text(encoding="utf-8") == control.schedule_text(shipped)


@pytest.mark.parametrize("change", [{}, {"m": 20.0}, {"castor_angle": 0.1},
                                    {"r": 0.25, "rho": 0.05, "Ix": 0.5}])
def test_stdlib_design_equals_the_scipy_design(change):
    """The stdlib Riccati solver (the FMU's initialization-time redesign) against the
    scipy cross-check, through the one schedule assembly."""
    model = paper_wheel(**change)
    phi_grid = [math.radians(d) for d in (-24, -12, -4, 0, 6, 18)]
    speed_grid = [0.3, 0.7, 1.9]
    ref = control_design.design_schedule(model, phi_grid, speed_grid,
                                         riccati=control.scipy_riccati)
    got = control_design.design_schedule(model, phi_grid, speed_grid)
    assert got["phi_max"] == ref["phi_max"]
    for key in ("theta_dot", "psi_dot"):
        assert np.allclose(got[key], ref[key], rtol=1e-12, atol=1e-13), key
    for key in ("K", "F"):
        a, b = np.array(got[key]), np.array(ref[key])
        assert np.allclose(a, b, rtol=1e-7, atol=1e-7 * np.max(np.abs(b))), key
    GainSchedule(got)  # usable by the run-time law


def test_stdlib_riccati_solver_against_scipy(rng):
    import scipy.linalg

    from torus_fmu.core.control_design import care

    for n, m in ((2, 1), (4, 2), (6, 2)):
        A = rng.normal(size=(n, n)) + 0.5 * np.eye(n)  # unstable
        B = rng.normal(size=(n, m))
        Q = np.diag(rng.uniform(0.5, 2.0, n))
        R = np.diag(rng.uniform(0.5, 2.0, m))
        X = np.array(care(A.tolist(), B.tolist(), Q.tolist(), R.tolist()))
        assert np.allclose(X, scipy.linalg.solve_continuous_are(A, B, Q, R), rtol=1e-8)
    with pytest.raises(ValueError):  # an unstable mode that no input reaches
        care([[1.0, 0.0], [0.0, -1.0]], [[0.0], [1.0]], [[1.0, 0.0], [0.0, 1.0]], [[1.0]])


# -------------------------------------------------------------------- run-time law
def test_control_law_and_design_import_only_the_standard_library():
    """...and, relatively, only core modules the SteeringController FMU carries, which in
    turn import only the standard library and each other."""
    import sys

    from torus_fmu.fmu.build import spec_by_name

    carried = set(spec_by_name("SteeringController").core_modules)
    pkg = Path(torus_fmu.__file__).parent / "core"
    todo, seen = ["control_law", "control_design"], set()
    while todo:
        name = todo.pop()
        seen.add(name)
        tree = ast.parse((pkg / f"{name}.py").read_text())
        for node in ast.walk(tree):
            mods = []
            if isinstance(node, ast.Import):
                mods = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    assert node.level == 1 and f"core.{node.module}" in carried, (name, node.module)
                    if node.module not in seen:
                        todo.append(node.module)
                    continue
                mods = [node.module]
            for mod in mods:
                assert mod.split(".")[0] in sys.stdlib_module_names, f"{name} imports {mod}"
    assert {"control_law", "control_design", "steady", "dynamics", "profiles",
            "defaults"} <= seen


def test_schedule_interpolation_is_exact_at_the_nodes_and_clamped_outside(schedule):
    sch = GainSchedule(schedule)
    i, j = 5, 20
    v, phi = schedule["speed_grid"][i], schedule["phi_grid"][j]
    thd, psid, K, F = sch.lookup(phi, v)
    assert thd == schedule["theta_dot"][i][j] and psid == schedule["psi_dot"][i][j]
    assert K == schedule["K"][i][j] and F == schedule["F"][i][j]
    # the gains midway: the mean of the neighbours (bilinear)
    K_mid = sch.lookup(phi, 0.5 * (v + schedule["speed_grid"][i + 1]))[2]
    assert np.allclose(K_mid, 0.5 * (np.array(K) + np.array(schedule["K"][i + 1][j])),
                       rtol=1e-12, atol=0.0)
    # the operating point along a grid line: the cubic Hermite spline whose node slopes are
    # numpy's second-order differences (an independent implementation)
    from scipy.interpolate import CubicHermiteSpline

    phis, speeds = np.array(schedule["phi_grid"]), np.array(schedule["speed_grid"])
    for key, k in (("theta_dot", 0), ("psi_dot", 1)):
        row = np.array(schedule[key][i])
        along_phi = CubicHermiteSpline(phis, row, np.gradient(row, phis))
        col = np.array(schedule[key])[:, j]
        along_v = CubicHermiteSpline(speeds, col, np.gradient(col, speeds))
        for x in np.linspace(phis[0], phis[-1], 97):
            assert sch.lookup(x, v)[k] == pytest.approx(along_phi(x), rel=1e-12, abs=1e-14)
        for x in np.linspace(speeds[0], speeds[-1], 89):
            assert sch.lookup(phi, x)[k] == pytest.approx(along_v(x), rel=1e-12, abs=1e-14)
    law = SteeringLaw(sch, 20.0, 20.0)
    assert law.references(1.0, 100.0) == (sch.roll_limit(sch.speed_range()[1]),
                                          sch.speed_range()[1])
    assert law.references(-1.0, 0.0)[1] == sch.speed_range()[0]
    assert law.references(-1.0, 0.2)[0] == -sch.roll_limit(0.2)


def test_zero_torque_at_a_scheduled_operating_point(wheel, schedule):
    """At a grid node the stored point is a steady turn: zero torque, as (6) requires."""
    v = schedule["speed_grid"][8]
    thd, psid = steady.steady_turn_at_speed(wheel, PHI18, v)
    law = law_on(schedule)
    law.reset(PHI18, v)
    tau_st, tau_dr = law.output(PHI18, 0.0, psid, wheel.speed(PHI18, thd, psid))
    assert abs(tau_st) < 1e-8 and abs(tau_dr) < 1e-8
    # off the operating point the law pushes back (roll too large -> nonzero steer)
    assert abs(law.output(PHI18 + DEG, 0.0, psid, wheel.speed(PHI18 + DEG, thd, psid))[0]) > 0.1


def test_malformed_schedules_are_refused(schedule):
    bad = copy.deepcopy(schedule)
    bad["K"][0][0][0][0] = math.nan
    with pytest.raises(ScheduleError, match="non-finite"):
        GainSchedule(bad)
    bad = copy.deepcopy(schedule)
    bad["theta_dot"].pop()
    with pytest.raises(ScheduleError, match="do not match"):
        GainSchedule(bad)
    with pytest.raises(ScheduleError, match="format"):
        GainSchedule({**schedule, "format": "other"})
    with pytest.raises(ValueError):
        SteeringLaw(GainSchedule(schedule), 0.0, 1.0)
    assert GainSchedule(schedule).mismatch({"m": 14.7, "r": 0.2}) == []
    assert GainSchedule(schedule).mismatch({"m": 20.0})


def test_law_state_round_trip_continues_bit_for_bit(schedule, turn):
    psid, v = turn
    law = law_on(schedule)
    law.reset(PHI18, v)
    meas = (PHI18 + DEG, 0.1, psid)
    for _ in range(10):
        law.advance(0.005, *meas, v * 1.01)
    saved = json.loads(json.dumps(law.get_state()))
    a = [law.output(*meas, v)]
    law.advance(0.005, *meas, v)
    a.append(law.output(*meas, v))
    law.set_state(saved)
    b = [law.output(*meas, v)]
    law.advance(0.005, *meas, v)
    b.append(law.output(*meas, v))
    assert a == b
    with pytest.raises(ValueError):
        law.set_state({**saved, "z_v": math.nan})


# ------------------------------------------------------------- closed loop, core
def test_steady_turn_held_after_disturbance_while_open_loop_diverges(wheel, schedule, turn):
    psid, v = turn
    y0 = [PHI18 + 1.0 * DEG, 0.0, 0.0, 0.0, 0.0, 0.0, THD135, psid]
    cl = control.simulate_closed_loop(wheel, law_on(schedule), y0, 35.0, 0.005,
                                      lambda t: (PHI18, v))
    met = control.step_metrics(cl["t"], cl["phi"], 0.0, 35.0, y0[0], PHI18, 0.2 * DEG)
    assert met["settling_time"] <= 5.0
    assert cl["t"][-1] == pytest.approx(35.0)
    late = cl["t"] >= 5.0
    assert np.max(np.abs(cl["phi"][late] - PHI18)) <= 0.2 * DEG
    assert np.max(np.abs(cl["speed"][late] - v)) <= 0.01 * v
    assert np.max(np.abs(cl["tau_steer"])) <= defaults.TAU_STEER_MAX
    ol = control.simulate_closed_loop(wheel, None, y0, 35.0, 0.005, lambda t: (PHI18, v))
    dev = np.abs(ol["phi"] - PHI18)
    assert np.max(dev) > 5.0 * DEG  # leaves the 0.2 deg band by far
    # the divergence is the linearized instability of (6): x(t) ~ expm(A t) dx0 early on
    import scipy.linalg

    A, _ = analysis.jacobians(wheel, (PHI18, 0.0, THD135, psid))
    assert np.max(np.linalg.eigvals(A).real) > 1.0
    k = int(np.argmax(ol["t"] >= 0.5))
    lin = scipy.linalg.expm(A * ol["t"][k]) @ np.array([DEG, 0.0, 0.0, 0.0])
    assert dev[k] == pytest.approx(abs(lin[0]), rel=0.05)
    assert dev[k] > 3.0 * DEG


@pytest.mark.parametrize("dt", [0.001, 0.005])
def test_roll_steps_settle_fast_without_overshoot_at_constant_speed(wheel, schedule, turn, dt):
    _, v = turn
    levels, refs = roll_steps(v)
    thd0, _ = steady.steady_turn_at_speed(wheel, 0.0, v)
    r = control.simulate_closed_loop(wheel, law_on(schedule), [0, 0, 0, 0, 0, 0, thd0, 0.0],
                                     16.0, dt, refs)
    assert r["t"][-1] == pytest.approx(16.0)
    for (_, a), (tb, b) in zip(levels[:-1], levels[1:]):
        t_end = tb + 5.0 if tb < 11.0 else 16.0
        met = control.step_metrics(r["t"], r["phi"], tb, t_end, a * DEG, b * DEG,
                                   0.02 * abs(b - a) * DEG)
        assert met["settling_time"] < 2.0, (a, b, met)
        assert met["overshoot"] < 0.20, (a, b, met)
    assert np.max(np.abs(r["speed"] - v)) < 0.01 * v
    assert np.max(np.abs(r["tau_steer"])) < defaults.TAU_STEER_MAX


def test_torque_limits_hold_and_integrators_do_not_wind_up(wheel, schedule, turn):
    psid, v = turn
    y0 = [PHI18 + 1.0 * DEG, 0.0, 0.0, 0.0, 0.0, 0.0, THD135, psid]
    law = law_on(schedule, tau_steer_max=6.0, tau_drive_max=3.0)
    r = control.simulate_closed_loop(wheel, law, y0, 10.0, 0.005, lambda t: (PHI18, v))
    assert np.max(np.abs(r["tau_steer"])) <= 6.0
    assert np.max(np.abs(r["tau_drive"])) <= 3.0
    assert np.any(np.abs(r["tau_steer"]) == 6.0)  # the limit was active
    assert abs(r["phi"][-1] - PHI18) < 0.2 * DEG  # and the loop still recovered


def test_speed_reference_step_through_the_unstable_window(wheel, schedule):
    """18 deg roll; speed from the stable low-speed branch through the unstable window."""
    v_lo = steady.slowest_turn(wheel, PHI18) * 1.5
    v_hi = 1.2
    thd, psid = steady.steady_turn_at_speed(wheel, PHI18, v_lo)
    r = control.simulate_closed_loop(wheel, law_on(schedule), [PHI18, 0, 0, 0, 0, 0, thd, psid],
                                     15.0, 0.005, lambda t: (PHI18, v_lo if t < 1.0 else v_hi))
    assert r["t"][-1] == pytest.approx(15.0)
    assert np.max(np.abs(r["phi"] - PHI18)) < 1.0 * DEG
    assert abs(r["speed"][-1] - v_hi) < 0.01 * v_hi
    # it passed the open-loop unstable pitch rates 118..152 deg/s
    assert np.min(r["theta_dot"]) < -152 * DEG and np.max(r["theta_dot"]) > -118 * DEG


@pytest.mark.parametrize("plant_change", [{"m": 14.7 * 1.1}, {"m": 14.7 * 0.9, "Iy": 0.64 * 1.1},
                                          {"Ix": 0.38 * 1.2, "rho": 0.11}])
def test_integral_action_holds_the_turn_on_a_mismatched_wheel(schedule, turn, plant_change):
    """Designed for the paper's wheel, run on a wheel with 10-20 % different parameters."""
    psid, v = turn
    plant = paper_wheel(**plant_change)
    y0 = [PHI18 + 1.0 * DEG, 0.0, 0.0, 0.0, 0.0, 0.0, THD135, psid]
    r = control.simulate_closed_loop(plant, law_on(schedule), y0, 20.0, 0.005,
                                     lambda t: (PHI18, v))
    late = r["t"] >= 5.0
    assert r["t"][-1] == pytest.approx(20.0)
    assert np.max(np.abs(r["phi"][late] - PHI18)) < 0.2 * DEG
    assert np.max(np.abs(r["speed"][late] - v)) < 0.01 * v


def test_reference_filter_survives_absurdly_long_steps():
    """A huge step lands the filter on its target (no inf * 0 = NaN)."""
    from torus_fmu.core.control_law import _filter3

    for dt in (1e3, 1e300, 1.7e308):
        x, xd, xdd = _filter3(0.1, 0.5, -2.0, 0.3, 5.0, dt)
        assert (x, xd, xdd) == (0.3, 0.0, 0.0)
    # and a normal step is the exact solution of the filter (matches a fine Euler march)
    x, xd, xdd = _filter3(0.0, 0.0, 0.0, 1.0, 5.0, 0.2)
    s = [0.0, 0.0, 0.0]
    h = 1e-5
    for _ in range(20000):
        e, ed, edd = s[0] - 1.0, s[1], s[2]
        s = [s[0] + h * ed, s[1] + h * edd,
             s[2] + h * (-(5.0 ** 3) * e - 3 * 25.0 * ed - 3 * 5.0 * edd)]
    assert x == pytest.approx(s[0], abs=1e-5) and xd == pytest.approx(s[1], abs=1e-4)


class _BilinearEquilibrium(GainSchedule):
    """The old law: the operating point interpolated bilinearly (kinks at every node)."""

    def lookup(self, phi_ref, v_ref):
        from torus_fmu.core.control_law import _locate

        _, _, K, F = super().lookup(phi_ref, v_ref)
        i, wv = _locate(self.speed_grid, v_ref)
        j, wp = _locate(self.phi_grid, phi_ref)

        def blend(t):
            return ((1 - wv) * ((1 - wp) * t[i][j] + wp * t[i][j + 1])
                    + wv * ((1 - wp) * t[i + 1][j] + wp * t[i + 1][j + 1]))

        return blend(self.theta_dot), blend(self.psi_dot), K, F


@pytest.mark.parametrize("schedule_class, smooth", [(GainSchedule, True),
                                                     (_BilinearEquilibrium, False)])
def test_slalom_torques_do_not_jump_at_the_schedule_nodes(wheel, schedule_class, smooth):
    """The slalom (15 deg sine roll reference, 4 s period, 1.5 m/s, 5 ms steps) crosses a
    2 deg roll node of the schedule every ~0.1 s. The torques must be smooth there: the
    largest change of tau_drive from one step to the next, and its second difference
    (which a jump or kink shows and a smooth trend does not). Measured: 0.0031 and 0.0001
    N m over 9 s of this slalom; with the operating point interpolated bilinearly (the old
    law) 0.089 and 0.098."""
    v = 1.5
    law = SteeringLaw(schedule_class(control_law_packaged()), defaults.TAU_STEER_MAX,
                      defaults.TAU_DRIVE_MAX)
    thd0 = steady.steady_turn_at_speed(wheel, 0.0, v)[0]

    def refs(t):
        return (15 * DEG * math.sin(2 * math.pi * (t - 1.0) / 4.0) if t >= 1.0 else 0.0), v

    r = control.simulate_closed_loop(wheel, law, [0, 0, 0, 0, 0, 0, thd0, 0.0], 3.0, 0.005,
                                     refs)
    assert np.ptp(r["phi"]) > 12 * DEG  # crossed 6 nodes
    tau = r["tau_drive"]
    step, second = np.max(np.abs(np.diff(tau))), np.max(np.abs(np.diff(tau, 2)))
    if smooth:
        assert step < 0.01 and second < 0.002, (step, second)
    else:  # the test sees the jumps of the old law
        assert step > 0.05 and second > 0.05, (step, second)


def control_law_packaged():
    from torus_fmu.core.control_law import packaged_schedule

    return packaged_schedule()


def test_the_speed_loop_measures_the_pitch_rate_through_the_speed(wheel, schedule, turn):
    """On the design's wheel the law's torques are those of the measured pitch rate: the
    same torques when the speed is that of a perturbed pitch rate, and a speed off by dv
    acts as a pitch rate off by -dv / c4. A fallen wheel's roll angle (|phi| > pi/2, where
    the geometry is clamped) gives finite, saturated torques."""
    psid, v = turn
    law = law_on(schedule)
    law.reset(PHI18, v)
    thd = steady.steady_turn_at_speed(wheel, PHI18, v)[0]
    c4 = wheel.geometry(PHI18)[3]
    base = law.output(PHI18, 0.0, psid, wheel.speed(PHI18, thd, psid))
    off = law.output(PHI18, 0.0, psid, wheel.speed(PHI18, thd + 0.01, psid))
    assert off[1] == pytest.approx(base[1] - 0.01 * np.array(GainSchedule(schedule).lookup(
        PHI18, v)[2])[0][2], rel=1e-9)
    assert off == pytest.approx(law.output(PHI18, 0.0, psid, v - 0.01 * c4), rel=1e-12)
    for phi in (10.0, -10.0, 1e300):
        tau_st, tau_dr = law.output(phi, 0.0, psid, v)
        assert abs(tau_st) == defaults.TAU_STEER_MAX and abs(tau_dr) == defaults.TAU_DRIVE_MAX
