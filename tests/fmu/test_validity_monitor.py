"""RollingTorus's validity monitor: the no-slip assumption checked against mu_road.

Requirements: a friction-coefficient parameter ``mu_road`` (default
``torus_fmu.core.defaults.MU_ROAD``: the tests read it there) against which mu_required is
checked; where the required friction exceeds it, or the normal load gets close to zero,
a warning with the time, once per episode; ``slip_ends_run`` chooses whether that ends
the run (fmi2Discard, like a fall) or only warns (default); the output ``no_slip`` says
whether the assumption holds now.
"""

from __future__ import annotations

import random

import numpy as np
import pytest
from fmpy import read_model_description

from torus_fmu import paper_wheel
from torus_fmu.analysis.reference import simulate
from torus_fmu.core import defaults
from torus_fmu.cosim.fmi_driver import DISCARD, OK, WARNING, Slave
from torus_fmu.fmu.rolling_torus import LOW_LOAD

H = 0.01
#: leaned, rolling and turning: the lateral force swings with the roll oscillation
LEANED = {"phi": 0.2, "theta_dot": -12.0, "psi_dot": 0.5}
#: the same initial state as the FMU's initial-state parameters
LEANED_START = {f"{name}_start": value for name, value in LEANED.items()}


def _warnings(inst):
    return [m for m in inst.texts(status=WARNING, category="logStatusWarning")
            if "no-slip" in m]


def _times(messages) -> list[float]:
    """The times the messages begin with (``t = <time> s: ...``)."""
    return [float(m.split(" s:")[0][len("t = "):]) for m in messages]


def _no_slip(inst) -> bool:
    return inst.slave.getBoolean([inst.vr["no_slip"]])[0]


def test_the_interface_of_the_monitor(torus_fmu):
    md = read_model_description(str(torus_fmu))
    v = {x.name: x for x in md.modelVariables}
    assert v["mu_road"].causality == "parameter" and v["mu_road"].variability == "fixed"
    assert float(v["mu_road"].start) == defaults.MU_ROAD
    assert v["slip_ends_run"].type == "Boolean" and v["slip_ends_run"].start in ("false", False)
    assert v["no_slip"].type == "Boolean" and v["no_slip"].causality == "output"
    outputs = [u.variable.name for u in md.outputs]
    assert "no_slip" in outputs


def test_a_huge_drive_torque_warns_once_with_the_time_and_the_run_goes_on(torus_fmu):
    """The issue's case: tau_drive = -1e6 used to run on silently with mu_required in
    the thousands. Now: one warning at t = 0.1 s (where the torque is applied), no_slip
    false while it lasts; the default only warns, so every step is OK."""
    with Slave(torus_fmu, "huge") as inst:
        inst.initialize()
        statuses = [inst.step(H) for _ in range(10)]
        assert _no_slip(inst) and not _warnings(inst)
        inst.set(tau_drive=-1e6)
        statuses += [inst.step(H) for _ in range(5)]
        assert statuses == [OK] * 15
        w = _warnings(inst)
        assert len(w) == 1, w
        assert _times(w) == [pytest.approx(0.1, abs=1e-12)], w
        assert f"mu_road = {defaults.MU_ROAD!r}" in w[0], w
        assert not _no_slip(inst)
        assert inst.get("mu_required")[0] > 100.0


def test_one_warning_per_episode_and_no_slip_follows_the_state(torus_fmu):
    """Two torque pulses (each needs about 1.5 x the friction of a dry road): two
    episodes, two warnings, each with its start time; between them no_slip is true."""
    with Slave(torus_fmu, "episodes") as inst:
        inst.initialize()
        seen = []
        for k in range(60):
            pulse = 10 <= k < 20 or 40 <= k < 45
            inst.set(tau_drive=-100.0 if pulse else 0.0)
            assert inst.step(H) == OK
            seen.append(_no_slip(inst))
        w = _warnings(inst)
        assert _times(w) == pytest.approx([0.1, 0.4], abs=1e-12), w
        assert seen == [not (10 <= k < 20 or 40 <= k < 45) for k in range(60)]
        ends = [m for m in inst.texts(category="logEvents") if "holds again" in m]
        assert _times(ends) == pytest.approx([0.2, 0.45], abs=1e-12), ends


def _first_crossing(mu_road: float, duration: float) -> float:
    """When mu_required of the undriven leaned motion first exceeds ``mu_road``: the
    physics core's reference (scipy DOP853) on a fine grid, refined by bisection."""
    model = paper_wheel()
    y0 = [LEANED.get(n, 0.0) for n in ("phi", "theta", "psi", "x", "y", "phi_dot",
                                         "theta_dot", "psi_dot")]
    t = np.linspace(0.0, duration, 4001)
    res = simulate(model, y0, (0.0, duration), rtol=1e-11, atol=1e-13, t_eval=t)
    mu = np.array([model.mu_required(y[0], y[5], y[6], y[7]) for y in res.y.T])
    k = int(np.argmax(mu > mu_road))
    assert k > 0 and mu[k] > mu_road
    return float(t[k - 1]), float(t[k])


def test_a_crossing_inside_a_step_is_located_in_time(torus_fmu):
    """Constant (zero) inputs: the episode starts inside a communication step; its
    warning gives the time to the integrator's tolerance, not to the step grid."""
    model = paper_wheel()
    y0 = [LEANED.get(n, 0.0) for n in ("phi", "theta", "psi", "x", "y", "phi_dot",
                                         "theta_dot", "psi_dot")]
    mu0 = model.mu_required(y0[0], y0[5], y0[6], y0[7])
    res = simulate(model, y0, (0.0, 2.0), rtol=1e-11, atol=1e-13,
                   t_eval=np.linspace(0.0, 2.0, 2001))
    mus = [model.mu_required(y[0], y[5], y[6], y[7]) for y in res.y.T]
    mu_road = mu0 + 0.6 * (max(mus) - mu0)  # crossed on the way up
    lo, hi = _first_crossing(mu_road, 2.0)
    with Slave(torus_fmu, "located") as inst:
        inst.initialize(mu_road=mu_road, **LEANED_START)
        for _ in range(200):
            assert inst.step(0.1) == OK
            if _warnings(inst):
                break
        w = _warnings(inst)
        assert len(w) >= 1
        t_warn = _times(w)[0]
        assert lo - 1e-6 <= t_warn <= hi + 1e-6, (t_warn, lo, hi)
        assert abs(t_warn / 0.1 - round(t_warn / 0.1)) > 1e-3  # not a grid point


def test_slip_ends_run_stops_like_a_fall_at_the_last_valid_state(torus_fmu):
    with Slave(torus_fmu, "stop") as inst:
        inst.slave.setupExperiment(startTime=0.0)
        inst.slave.setBoolean([inst.vr["slip_ends_run"]], [True])
        inst.set(**LEANED_START, mu_road=0.085)  # the motion needs 0.077 .. 0.092
        inst.slave.enterInitializationMode()
        inst.slave.exitInitializationMode()
        statuses = []
        for _ in range(300):
            statuses.append(inst.step(H))
            if statuses[-1] != OK:
                break
        assert statuses[-1] == DISCARD and set(statuses[:-1]) == {OK}
        events = inst.texts(category="logStatusDiscard")
        assert len(events) == 1 and "no-slip assumption fails" in events[0], events
        assert "mu_required = " in events[0]
        mu, fn = inst.get("mu_required", "F_normal")
        assert 0.084 < mu <= 0.085 * (1 + 1e-6) and fn > 0.0  # the last valid state
        assert _no_slip(inst)
        assert inst.call("doStep", inst.time, H)[0] == DISCARD  # terminated
        assert not _warnings(inst)  # it ended instead of warning


def test_slip_ends_run_at_a_torque_jump_ends_at_that_communication_point(torus_fmu):
    with Slave(torus_fmu, "jump") as inst:
        inst.slave.setupExperiment(startTime=0.0)
        inst.slave.setBoolean([inst.vr["slip_ends_run"]], [True])
        inst.slave.enterInitializationMode()
        inst.slave.exitInitializationMode()
        assert [inst.step(H) for _ in range(5)] == [OK] * 5
        before = inst.state()
        inst.set(tau_drive=-1e6)
        assert inst.step(H) == DISCARD
        assert inst.state() == before
        events = inst.texts(category="logStatusDiscard")
        assert len(events) == 1 and "no-slip assumption fails" in events[0], events
        assert "at t = 0.05 s" in events[0], events


def test_a_low_normal_load_is_flagged_too(torus_fmu):
    """Upright, not rolling, but rolling over at 7 rad/s: the centripetal term leaves
    about 0.15 N of load (below LOW_LOAD m g = 1.4 N) while no friction is needed at all
    (mu_required = 0): the monitor warns at the start, because of the load."""
    with Slave(torus_fmu, "light") as inst:
        inst.initialize(phi_dot_start=7.0, theta_dot_start=0.0)
        w = _warnings(inst)
        assert len(w) == 1 and _times(w) == [0.0], w
        mu, fn, m, g = inst.get("mu_required", "F_normal", "m", "g")
        assert mu == 0.0 and 0.0 < fn < LOW_LOAD * m * g, (mu, fn)
        assert "F_normal = 0.147" in w[0] and not _no_slip(inst)


def test_rollback_restores_the_episode(torus_fmu):
    """A saved state inside an episode, restored: the episode is still on (no second
    warning while it lasts); restored before it: the warning comes again."""
    with Slave(torus_fmu, "rollback") as inst:
        inst.initialize()
        inst.step(H)
        before = inst.slave.getFMUstate()
        inst.set(tau_drive=-100.0)
        inst.step(H)
        inside = inst.slave.getFMUstate()
        inst.step(H)
        assert len(_warnings(inst)) == 1
        inst.slave.setFMUstate(inside)
        inst.time = 2 * H
        assert inst.step(H) == OK and len(_warnings(inst)) == 1
        inst.slave.setFMUstate(before)
        inst.time = H
        inst.set(tau_drive=-100.0)
        assert inst.step(H) == OK and len(_warnings(inst)) == 2
        for s in (before, inside):
            inst.slave.freeFMUstate(s)


def test_the_force_from_a_known_derivative_is_the_contact_force(seed):
    """TorusModel.contact_force_of (the monitor's, no solve of (6)) equals
    contact_force over random states and torques."""
    model = paper_wheel()
    rhs = model.make_rhs()
    rng = random.Random(seed)
    for _ in range(200):
        y = [rng.uniform(-1.0, 1.0), rng.uniform(-3, 3), rng.uniform(-3, 3), 0.0, 0.0,
             rng.uniform(-3, 3), rng.uniform(-20, 20), rng.uniform(-3, 3)]
        u = (rng.uniform(-5, 5), rng.uniform(-5, 5))
        got = model.contact_force_of(y, rhs(y, *u))
        want = model.contact_force(y[0], y[5], y[6], y[7], *u)
        assert got == pytest.approx(want, rel=1e-12, abs=1e-9)
